"""The virtual patient's body: eq. (7) stepped exactly under infusion and hemorrhage.

Used by the in-process loop (``run.sim``) and the ``patient`` node alike. May import
``patient.physiology`` only.
"""

from __future__ import annotations

from fluid_ros.patient.physiology import BighamianModel, HemorrhageProfile


class Patient:
    """The true patient: exact stepping of eq. (7) with the hemorrhage profile."""

    def __init__(self, model: BighamianModel, bleed: HemorrhageProfile, initial_bv_ml: float):
        self.model, self.bleed = model, bleed
        self.x = model.state_at_rest(initial_bv_ml)
        self.t_min = 0.0

    @property
    def bv_ml(self) -> float:
        """True blood volume [mL]."""
        return float(self.model.blood_volume_ml(self.x))

    def advance(self, rate_ml_min: float, dt_min: float) -> None:
        """Integrate exactly for ``dt`` under a constant infusion rate."""
        t_end = self.t_min + dt_min
        cuts = [self.t_min, *self.bleed.breakpoints_between(self.t_min, t_end), t_end]
        for a, b in zip(cuts[:-1], cuts[1:]):
            self.x = self.model.step(self.x, rate_ml_min - self.bleed.rate_ml_min(a), b - a)
        self.t_min = t_end
