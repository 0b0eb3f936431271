"""The patient-model interface: what a family of virtual patients declares and does.

A *family* is a published model of how blood volume (and, where it has them, the other
compartments and the circulation) responds to an infusion u(t) and a hemorrhage v(t)
[mL/min]. It declares

* its parameters (``FamilyParam``: dotted name, unit, default, range, provenance);
* its state (``state_names``), its start (``initial_state``);
* its step over h [min] under a constant infusion rate and a constant bleed rate (ZOH),
  batched over leading array axes (the clairvoyant reference steps 61 dosings at once);
* its outputs (``OUTPUTS``; NaN where the family has none).

Red cells are in every family's state: a bleed removes whole blood at the current
hematocrit H = V_RBC / V_B, so dV_RBC/dt = −v·H; a crystalloid or colloid adds
plasma-side volume only; blood adds red cells at its own hematocrit (``Infusion``).
Hemoglobin follows as Hb = H · MCHC (``patient.mchc_g_dl``).

A family is chosen by ``patient.model``; the controllers never see which one runs.
May import ``errors`` and the other ``patient`` modules.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.typing import NDArray

from fluid_ros.errors import ParameterError, require_range

FloatArray = NDArray[np.float64]

# What a family reports at every control instant (msg_docs/topics.md, patient/step).
OUTPUTS = ('true_bv_ml', 'plasma_ml', 'rbc_ml', 'hematocrit', 'hemoglobin_g_dl',
           'interstitial_gain_ml', 'urine_ml', 'cardiac_output_l_min', 'map_mmhg')
FLUIDS = ('crystalloid', 'colloid', 'blood')


@dataclass(frozen=True)
class FamilyParam:
    """One parameter of a family: full dotted name, unit, default, closed range, source."""

    name: str
    default: float
    unit: str
    lo: float
    hi: float
    description: str
    provenance: str


@dataclass(frozen=True)
class SessionStart:
    """What every family is started from (``scenario.*``, ``patient.*``, ``infusion.*``).

    ``initial_bv_ml`` V_B(0) [mL]; ``hematocrit0`` H(0) [-]; ``prior_loss_ml`` blood lost
    before t = 0 [mL] (the paper's patient: 900 mL withdrawn); ``fluid`` what the pump
    infuses; ``blood_hct`` the hematocrit of infused blood [-]; ``mchc_g_dl`` [g/dL].
    """

    initial_bv_ml: float
    hematocrit0: float = 0.40
    prior_loss_ml: float = 900.0
    fluid: str = 'crystalloid'
    blood_hct: float = 0.40
    mchc_g_dl: float = 33.0

    def __post_init__(self) -> None:
        require_range('scenario.initial_bv_ml', self.initial_bv_ml, 500.0, 12000.0)
        require_range('patient.hematocrit0', self.hematocrit0, 0.05, 0.75)
        require_range('patient.prior_loss_ml', self.prior_loss_ml, 0.0, 10000.0)
        require_range('infusion.blood_hct', self.blood_hct, 0.0, 0.9)
        require_range('patient.mchc_g_dl', self.mchc_g_dl, 20.0, 40.0)
        if self.fluid not in FLUIDS:
            raise ParameterError(f'infusion.fluid: {self.fluid!r} is not one of {list(FLUIDS)}')

    @property
    def infused_hct(self) -> float:
        """Hematocrit of what the pump infuses [-]: 0 unless it is blood."""
        return self.blood_hct if self.fluid == 'blood' else 0.0


class PatientFamily(ABC):
    """A virtual-patient model: state, parameters, ZOH step and outputs.

    Parameters
    ----------
    values : Mapping[str, Any]
        Parameter values by full dotted name (``FamilyParam.name``); a parameter absent
        from it takes its default. Each is range-checked and kept in ``self.p``.
    start : SessionStart
        What the family is started from, kept as ``self.start``.

    Raises
    ------
    ParameterError
        If a parameter value is not a finite number within its ``FamilyParam`` range
        (from ``require_range``).
    """

    name: ClassVar[str]
    source: ClassVar[str]                      # the publication(s) the equations come from
    params: ClassVar[tuple[FamilyParam, ...]]
    state_names: ClassVar[tuple[str, ...]]

    def __init__(self, values: Mapping[str, Any], start: SessionStart) -> None:
        self.start = start
        self.p = {fp.name: require_range(fp.name, values.get(fp.name, fp.default), fp.lo, fp.hi)
                  for fp in self.params}

    def unphysiological(self, x: FloatArray) -> list[str]:
        """The outputs of states ``x`` (one or a batch) outside the physiological limits.

        As text, one per output; none by default (a family whose model cannot leave them).
        """
        return []

    @abstractmethod
    def initial_state(self) -> FloatArray:
        """The state at t = 0 (at rest: no fluid shift under way)."""

    @abstractmethod
    def step(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
             h_min: float) -> FloatArray:
        """State after h [min] of constant infusion (scalar or batch) and bleed [mL/min]."""

    def step_volume(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
                    h_min: float) -> FloatArray:
        """:meth:`step` where only V_B must be right (the oracles: run.reachability).

        A family whose other states do not feed back into V_B may leave them behind (e.g.
        bighamian2016's red cells); by default, the full step.
        """
        return self.step(x, rate_ml_min, bleed_ml_min, h_min)

    @abstractmethod
    def bolus(self, x: FloatArray, volume_ml: float) -> FloatArray:
        """State after an instantaneous infusion of ``volume_ml`` [mL].

        The limit of ever shorter, ever faster infusions of that volume; < 0 takes it back.
        """

    @abstractmethod
    def blood_volume_ml(self, x: FloatArray) -> Any:
        """True blood volume V_B [mL] (batched like x)."""

    @abstractmethod
    def outputs(self, x: FloatArray) -> dict[str, float]:
        """Every name of ``OUTPUTS``: its value, NaN where the family has none."""

    # ----- shared red-cell accounting -----
    def blood_outputs(self, bv_ml: float, rbc_ml: float) -> dict[str, float]:
        """V_B, plasma V_B − V_RBC, V_RBC, H = V_RBC/V_B and Hb = H·MCHC; the rest NaN."""
        hct = rbc_ml / bv_ml if bv_ml > 0 else math.nan
        out = dict.fromkeys(OUTPUTS, math.nan)
        out.update(true_bv_ml=float(bv_ml), plasma_ml=float(bv_ml - rbc_ml),
                   rbc_ml=float(rbc_ml), hematocrit=float(hct),
                   hemoglobin_g_dl=float(hct * self.start.mchc_g_dl))
        return out

    def rbc_rate(self, rbc_ml: Any, bv_ml: Any, rate_ml_min: Any,
                 bleed_ml_min: float) -> Any:
        """dV_RBC/dt = u·H_in − v·V_RBC/V_B (whole blood out, infused cells in).

        In whatever volume unit the family keeps (mL; the FDA model's L), per min.
        """
        return rate_ml_min * self.start.infused_hct - bleed_ml_min * rbc_ml / bv_ml


def rk4(f: Any, x: FloatArray, h_min: float, n_sub: int) -> FloatArray:
    """X after h [min] of ẋ = f(x) by n_sub classical Runge–Kutta steps (batched x).

    Parameters
    ----------
    f : callable
        The right-hand side, ``f(x)`` → ẋ, of the same shape as ``x``.
    x : FloatArray
        The state at the start (one state or a batch along leading axes).
    h_min : float
        The step length h [min].
    n_sub : int
        The number of equal RK4 substeps of h.

    Returns
    -------
    FloatArray
        The state after h [min].
    """
    dt = h_min / n_sub
    for _ in range(n_sub):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def substeps(h_min: float, max_sub_min: float) -> int:
    """Number of equal substeps of h [min] no longer than max_sub_min [min] (≥ 1).

    Parameters
    ----------
    h_min : float
        The step length h [min].
    max_sub_min : float
        The longest substep allowed [min].

    Returns
    -------
    int
        max(1, ⌈h / max_sub_min − 1e-9⌉): the 1e-9 keeps an exact multiple from being
        rounded up by rounding error.
    """
    return max(1, math.ceil(h_min / max_sub_min - 1e-9))
