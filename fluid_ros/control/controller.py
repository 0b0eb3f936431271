"""What every controller shares: the decision record and the output safety net.

Both the RHC and the PID return a :class:`Decision` once per control period.
Whatever a controller computes, :meth:`Controller.step` only lets out a finite
rate inside [u_min, u_max] that also respects the remaining total-volume cap —
the first of the independent limit checks (the pump is the last one).
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from fluid_ros.control.measurement import GateResult, MeasurementGate
from fluid_ros.control.observer import MultiRateFilter
from fluid_ros.errors import ParameterError
from fluid_ros.ocp.problem import OcpBounds
from fluid_ros.patient.sensor import Sample

OK, DEGRADED, FALLBACK = 'ok', 'degraded', 'fallback'
# a status as a number in records (0 ok, 1 degraded, 2 fallback: the DiagnosticStatus levels)
STATUS_CODE = {OK: 0.0, DEGRADED: 1.0, FALLBACK: 2.0}


@dataclass
class Decision:
    """One control decision, for the pump, the recorder and the metrics."""

    t_min: float
    rate_ml_min: float
    status: str                      # ok | degraded | fallback
    reasons: list[str] = field(default_factory=list)
    compute_time_s: float = 0.0
    measurement_ml: float | None = None
    measurement_accepted: bool = False
    estimate_bv_ml: float | None = None
    estimate_loss_ml_min: float | None = None   # v̂ = v̂_ff + d̂ (observer.py)
    urgent: bool = False             # the RHC's dose-when-it-matters rule fired
    plan: Any = None                 # rbf_galerkin.Plan for the RHC


def decision_flags(dec: Decision) -> dict[str, bool]:
    """What a decision's reasons say, as 0/1 fields (record_schema.DECISION_FLAGS).

    The solver failed; a backup solver solved it; the controller holds its fallback for
    want of a sample (measurement.max_gap_min).

    Parameters
    ----------
    dec : Decision
        The decision whose ``reasons`` (and ``status``) are read.

    Returns
    -------
    dict of str to bool
        ``solver_failed`` (a reason starts with 'solver failed'), ``backup_solve`` (a
        reason contains 'solved by') and ``sample_lost`` (status fallback and a reason
        starts with 'measurements lost').
    """
    return {'solver_failed': any(r.startswith('solver failed') for r in dec.reasons),
            'backup_solve': any('solved by' in r for r in dec.reasons),
            'sample_lost': dec.status == FALLBACK and any(
                r.startswith('measurements lost') for r in dec.reasons)}


def _bv_reading(measurement: float | Sample | None) -> float | None:
    """The BV [mL] a period's input reads, for the decision record.

    None for a concentration sensor: its reading is in the step record instead.
    """
    if isinstance(measurement, Sample):
        return measurement.value if measurement.kind == 'blood-volume' else None
    return measurement if isinstance(measurement, (int, float)) else None


class Controller(ABC):
    """Base: measurement gate, then the controller's law, then output limits.

    Parameters
    ----------
    bounds : OcpBounds
        The rate bounds [mL/min] and optional total-volume cap [mL] every output is held
        to (:meth:`limit`).
    gate : MeasurementGate
        The gate every period's measurement passes first.
    period_min : float
        The control period Δ [min].
    fallback_rate_ml_min : float, optional
        The rate [mL/min] held when measurements are lost or a rate is not finite.
        Default 0.

    Raises
    ------
    ParameterError
        If ``fallback_rate_ml_min`` is outside [u_min, u_max].
    """

    name = 'controller'

    def __init__(self, bounds: OcpBounds, gate: MeasurementGate, period_min: float,
                 fallback_rate_ml_min: float = 0.0) -> None:
        self.bounds, self.gate = bounds, gate
        self.period_min = float(period_min)
        if not (bounds.u_min_ml_min <= fallback_rate_ml_min <= bounds.u_max_ml_min):
            raise ParameterError('fallback_rate_ml_min must lie within the rate bounds')
        self.fallback_rate_ml_min = float(fallback_rate_ml_min)
        self.last_rate_ml_min = 0.0          # what this controller last asked for
        self.applied_rate_ml_min = 0.0       # what was delivered over the last period

    def step(self, t_min: float, measurement_ml: float | Sample | None,
             infused_volume_ml: float, stale: bool = False,
             applied_rate_ml_min: float | None = None) -> Decision:
        """One control period: gate the measurement, compute, limit the output.

        ``measurement_ml``: a bare BV [mL] taken now, a ``Sample`` (any sensor kind, with its
        own time; a NaN time: no new sample this period), or None (no message at all).
        ``applied_rate_ml_min`` is the rate the pump reports having delivered over the
        previous period (it differs from the command by the pump's resolution, its limits,
        or a fault); without it the controller assumes its own last command.
        """
        t_start = time.perf_counter()
        self.applied_rate_ml_min = (self.last_rate_ml_min if applied_rate_ml_min is None
                                    or not math.isfinite(applied_rate_ml_min)
                                    else float(applied_rate_ml_min))
        g = self.gate.check(measurement_ml, stale=stale, t_min=t_min)
        reasons = [] if g.accepted or not g.new else [g.reason]
        if self.gate.lost:
            gate = self.gate
            why = (f'measurements lost: {gate.consecutive_rejects} unusable in a row'
                   if gate.missing or gate.consecutive_rejects > gate.max_consecutive_rejects
                   else f'measurements lost: no usable sample for {gate.gap_min:g} min '
                        f'(gap {gate.max_gap_min:g} min)')
            rate, status, extra = self._fallback(t_min, why)
            reasons += extra
            dec = Decision(t_min, rate, status, reasons)
        else:
            dec = self._compute(t_min, g, infused_volume_ml)
            dec.reasons = reasons + dec.reasons
            if dec.status == OK and not g.accepted and g.new:
                dec.status = DEGRADED
        dec.measurement_ml = _bv_reading(measurement_ml)
        dec.measurement_accepted = g.accepted
        dec.rate_ml_min = self.limit(dec.rate_ml_min, infused_volume_ml, dec.reasons)
        self.last_rate_ml_min = dec.rate_ml_min
        dec.compute_time_s = time.perf_counter() - t_start
        return dec

    def fuse(self, observer: MultiRateFilter, g: GateResult, t_min: float) -> None:
        """Fuse an accepted sample into ``observer`` at the time it was taken."""
        s = g.sample
        ago = 0 if s is None or not math.isfinite(s.t_sample_min) else \
            round((t_min - s.t_sample_min) / self.period_min)
        observer.fuse(g.value_ml, ago)

    def limit(self, rate: float, infused_volume_ml: float, reasons: list[str]) -> float:
        """Clamp to [u_min, u_max] and to what the volume cap still allows this period."""
        b = self.bounds
        if not math.isfinite(rate):
            reasons.append(f'non-finite rate {rate!r} replaced by fallback')
            rate = self.fallback_rate_ml_min
        hi = b.u_max_ml_min
        if b.volume_cap_ml is not None:
            hi = min(hi, max(0.0, b.volume_cap_ml - infused_volume_ml) / self.period_min)
        lo = min(b.u_min_ml_min, hi)
        if rate > hi + 1e-9 or rate < lo - 1e-9:
            if abs(rate - min(max(rate, lo), hi)) > 0.01:
                reasons.append(f'rate {rate:.3f} mL/min limited to [{lo:.3f}, {hi:.3f}]')
        return float(min(max(rate, lo), hi))

    def _fallback(self, t_min: float, why: str) -> tuple[float, str, list[str]]:
        return self.fallback_rate_ml_min, FALLBACK, [why, f'fallback rate '
                                                    f'{self.fallback_rate_ml_min:g} mL/min']

    @abstractmethod
    def _compute(self, t_min: float, g: GateResult, infused_volume_ml: float) -> Decision:
        """The control law proper."""

    def describe(self) -> dict[str, Any]:
        """Settings for reports."""
        return {'name': self.name}
