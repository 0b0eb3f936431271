"""Controller-side gate for measurements (blood volume, hemoglobin or hematocrit samples).

A controller never acts on a measurement it cannot trust: non-finite values, values
outside a plausibility window, out-of-order and stale samples are rejected with a reason
(reported as a diagnostic). A period without a new sample is normal for an intermittent
sensor (the controller coasts on its estimate); a period with no message at all is sensor
or link loss, not noise: the controller goes to its fallback at once (a dead sensor or
patient link must not leave the pump dosing open loop). So does a controller whose last
usable sample is older than its gap ``max_gap_min``, or that has had more than
``max_consecutive_rejects`` unusable samples in a row. The same gate serves RHC and PID.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fluid_ros.errors import ParameterError
from fluid_ros.patient.sensor import Sample

# Plausible readings of the concentration sensors: beyond them a patient is not alive or
# the sample is not blood (assumed; the BV window is measurement.*_plausible_ml).
PLAUSIBLE = {'hemoglobin': (2.0, 25.0), 'lab-hematocrit': (0.05, 0.75)}


@dataclass(frozen=True)
class GateResult:
    """Outcome of checking one measurement (``value_ml``: in the sample's unit)."""

    accepted: bool
    value_ml: float | None
    reason: str = ''
    sample: Sample | None = None     # the accepted sample, with its time
    new: bool = True                 # False: no new sample this period (not a rejection)


class MeasurementGate:
    """Accepts plausible, fresh, in-order samples; counts rejections and the gap [min].

    Parameters
    ----------
    min_ml, max_ml : float
        The plausibility window of a blood-volume reading [mL], 0 ≤ min < max (the
        concentration sensors' windows are ``PLAUSIBLE``).
    max_consecutive_rejects : int
        How many unusable samples in a row are tolerated before the gate is ``lost``.
    max_gap_min : float, optional
        The longest time without a usable sample [min] before the gate is ``lost``.
        Default inf.

    Raises
    ------
    ParameterError
        If the window is not finite with 0 ≤ ``min_ml`` < ``max_ml``, if
        ``max_consecutive_rejects`` < 0, or if ``max_gap_min`` is not > 0.
    """

    def __init__(self, min_ml: float, max_ml: float, max_consecutive_rejects: int,
                 max_gap_min: float = math.inf) -> None:
        if not (math.isfinite(min_ml) and math.isfinite(max_ml) and 0.0 <= min_ml < max_ml):
            raise ParameterError('measurement: need 0 ≤ min_plausible_ml < max_plausible_ml')
        if max_consecutive_rejects < 0:
            raise ParameterError('measurement.max_consecutive_rejects must be ≥ 0')
        if not max_gap_min > 0:
            raise ParameterError('measurement.max_gap_min must be > 0')
        self.min_ml, self.max_ml = float(min_ml), float(max_ml)
        self.max_consecutive_rejects = int(max_consecutive_rejects)
        self.max_gap_min = float(max_gap_min)
        self.consecutive_rejects = 0
        self.total_rejects = 0
        self.missing = False             # the last period had no message at all
        self.last_sample_min = 0.0       # time of the last accepted sample (t = 0: at rest)
        self.gap_min = 0.0               # now − last_sample_min

    def check(self, value: float | Sample | None, stale: bool = False,
              t_min: float | None = None) -> GateResult:
        """Check one period's input: a sample, a bare BV [mL] (taken now), or None (nothing).

        A ``Sample`` with a NaN time is "no new sample this period" (an intermittent sensor).
        """
        sample = value if isinstance(value, Sample) or value is None else \
            Sample(math.nan if t_min is None else float(t_min), value)
        self.missing = sample is None
        if t_min is not None:
            self.gap_min = float(t_min) - self.last_sample_min
        if sample is not None and math.isnan(sample.t_sample_min) and \
                isinstance(value, Sample):
            return GateResult(False, None, '', None, new=False)
        reason = self._reason(sample, stale)
        if reason:
            self.consecutive_rejects += 1
            self.total_rejects += 1
            return GateResult(False, None, reason)
        self.consecutive_rejects = 0
        if math.isfinite(sample.t_sample_min):
            self.last_sample_min = sample.t_sample_min
            if t_min is not None:
                self.gap_min = float(t_min) - self.last_sample_min
        return GateResult(True, float(sample.value), sample=sample)

    def _reason(self, s: Sample | None, stale: bool) -> str:
        if s is None:
            return 'no measurement this period'
        v = s.value
        if stale:
            return 'stale measurement (not newer than the last one used)'
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f'non-finite measurement {v!r}'
        if math.isfinite(s.t_sample_min) and s.t_sample_min < self.last_sample_min - 1e-9:
            return (f'sample taken at {s.t_sample_min:g} min is older than the last one used '
                    f'({self.last_sample_min:g} min)')
        if s.kind in PLAUSIBLE:
            lo, hi = PLAUSIBLE[s.kind]
            if not lo <= v <= hi:
                return f'{s.kind} reading {v:g} outside the plausible [{lo:g}, {hi:g}]'
            return ''
        if v < self.min_ml:
            return f'measurement {v:.1f} mL below plausible minimum {self.min_ml:.0f} mL'
        if v > self.max_ml:
            return f'measurement {v:.1f} mL above plausible maximum {self.max_ml:.0f} mL'
        return ''

    @property
    def lost(self) -> bool:
        """True if the controller must hold its fallback dose now.

        That is: the last period had no message, more than ``max_consecutive_rejects``
        samples in a row were unusable, or the gap exceeds ``max_gap_min``.
        """
        return (self.missing or self.consecutive_rejects > self.max_consecutive_rejects
                or self.gap_min > self.max_gap_min + 1e-9)


class DilutionTransform:
    """V̂_B = V_B0 · z₀ / z: blood volume from a concentration reading by dilution.

    z₀ is the first usable sample, taken as the baseline at V_B0 (``scenario.initial_bv_ml``):
    the measured-feedback PID's view of BV from a hemoglobin or hematocrit sensor. Blind to
    a bleed of whole blood (it keeps z), and one baseline draw's error stays in every value
    (the RHC's EKF, control/dilution.py, has neither flaw). A blood-volume sample passes.

    Parameters
    ----------
    baseline_bv_ml : float
        V_B0 [mL], the blood volume taken for the baseline sample z₀.
    """

    def __init__(self, baseline_bv_ml: float) -> None:
        self.baseline_bv_ml = float(baseline_bv_ml)
        self.z0: float | None = None

    def bv_ml(self, s: Sample) -> float:
        """The BV [mL] this sample implies."""
        if s.kind == 'blood-volume':
            return float(s.value)
        if self.z0 is None:
            self.z0 = float(s.value)
        return self.baseline_bv_ml * self.z0 / float(s.value)
