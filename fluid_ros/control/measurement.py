"""Controller-side gate for blood-volume measurements.

A controller never acts on a measurement it cannot trust: non-finite values,
values outside a plausibility window, and missing or stale samples are rejected
with a reason (reported as a diagnostic), and after too many rejections in a row
the controller goes to its fallback. A period with no sample at all is sensor loss, not
noise: the controller goes to its fallback at once (a dead sensor or patient link must
not leave the pump dosing open loop). The same gate serves RHC and PID.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fluid_ros.errors import ParameterError


@dataclass(frozen=True)
class GateResult:
    """Outcome of checking one measurement."""

    accepted: bool
    value_ml: float | None
    reason: str = ''


class MeasurementGate:
    """Accepts BV measurements in [min_ml, max_ml] that are fresh; counts rejections."""

    def __init__(self, min_ml: float, max_ml: float, max_consecutive_rejects: int) -> None:
        if not (math.isfinite(min_ml) and math.isfinite(max_ml) and 0.0 <= min_ml < max_ml):
            raise ParameterError('measurement: need 0 ≤ min_plausible_ml < max_plausible_ml')
        if max_consecutive_rejects < 0:
            raise ParameterError('measurement.max_consecutive_rejects must be ≥ 0')
        self.min_ml, self.max_ml = float(min_ml), float(max_ml)
        self.max_consecutive_rejects = int(max_consecutive_rejects)
        self.consecutive_rejects = 0
        self.total_rejects = 0
        self.missing = False             # the last period had no sample at all

    def check(self, value_ml: float | None, stale: bool = False) -> GateResult:
        """Check one sample; ``None`` means none arrived this period."""
        reason = ''
        self.missing = value_ml is None
        if value_ml is None:
            reason = 'no measurement this period'
        elif stale:
            reason = 'stale measurement (not newer than the last one used)'
        elif not isinstance(value_ml, (int, float)) or not math.isfinite(value_ml):
            reason = f'non-finite measurement {value_ml!r}'
        elif value_ml < self.min_ml:
            reason = f'measurement {value_ml:.1f} mL below plausible minimum {self.min_ml:.0f} mL'
        elif value_ml > self.max_ml:
            reason = f'measurement {value_ml:.1f} mL above plausible maximum {self.max_ml:.0f} mL'
        if reason:
            self.consecutive_rejects += 1
            self.total_rejects += 1
            return GateResult(False, None, reason)
        self.consecutive_rejects = 0
        return GateResult(True, float(value_ml))

    @property
    def lost(self) -> bool:
        """True if the last period had no sample, or too many in a row were unusable.

        "Too many": more than ``max_consecutive_rejects``.
        """
        return self.missing or self.consecutive_rejects > self.max_consecutive_rejects
