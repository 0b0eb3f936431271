"""The virtual patient's body: a family (``patient.family``) stepped under infusion and bleed.

Used by the in-process loop (``run.sim``) and the ``patient`` node alike. Splits every
period at the hemorrhage profile's breakpoints, so each family's ZOH step sees a constant
bleed. May import the other ``patient`` modules.
"""

from __future__ import annotations

from fluid_ros.patient.family import PatientFamily
from fluid_ros.patient.physiology import HemorrhageProfile


class Patient:
    """The true patient: one family's state, the bleed profile, the sim time [min].

    Starts at the family's ``initial_state()`` at sim time 0 min.

    Parameters
    ----------
    family : PatientFamily
        The virtual-patient model whose state this patient carries.
    bleed : HemorrhageProfile
        The hemorrhage rate v(t) [mL/min] over sim time.
    """

    def __init__(self, family: PatientFamily, bleed: HemorrhageProfile) -> None:
        self.family, self.bleed = family, bleed
        self.x = family.initial_state()
        self.t_min = 0.0

    @property
    def bv_ml(self) -> float:
        """True blood volume [mL]."""
        return float(self.family.blood_volume_ml(self.x))

    def outputs(self) -> dict[str, float]:
        """Every ``family.OUTPUTS`` value now (NaN where the family has none)."""
        return self.family.outputs(self.x)

    def advance(self, rate_ml_min: float, dt_min: float, volume_only: bool = False) -> None:
        """Integrate for ``dt`` [min] under a constant infusion rate [mL/min].

        ``volume_only``: only V_B must be right (``PatientFamily.step_volume``).
        """
        t_end = self.t_min + dt_min
        cuts = [self.t_min, *self.bleed.breakpoints_between(self.t_min, t_end), t_end]
        step = self.family.step_volume if volume_only else self.family.step
        for a, b in zip(cuts[:-1], cuts[1:]):
            self.x = step(self.x, rate_ml_min, self.bleed.rate_ml_min(a), b - a)
        self.t_min = t_end

    def receive_bolus(self, volume_ml: float) -> None:
        """An instantaneous infusion of ``volume_ml`` [mL] (may be < 0: a correction)."""
        self.x = self.family.bolus(self.x, volume_ml)
