"""Infusion-pump safety logic and a simulated pump (no ROS here).

:class:`PumpSafety` is the last line of defence between any controller and the
fluid: every command goes through :meth:`PumpSafety.accept`, which rejects
non-finite and negative commands (→ safe rate), clamps to [u_min, u_max],
quantises to the pump's resolution, and limits delivery so the total-volume cap
is never passed. :class:`CommandWatchdog` trips to the safe state when commands
stop arriving; it always runs on a monotonic (steady) clock, never on sim time.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

from fluid_ros.errors import ParameterError, require_range

# Slack on any comparison of a reported volume with another account of it [mL]: the pump's
# 0.1 mL/min rate resolution over one minute (assumed). The patient's bound on the pump's
# volume reports and the pump's check of its volume at the session end both use it.
VOLUME_SLACK_ML = 0.1


@dataclass(frozen=True)
class PumpLimits:
    """Hard limits of the pump [mL/min, mL, s]."""

    u_max_ml_min: float
    u_min_ml_min: float = 0.0
    volume_cap_ml: float | None = None
    resolution_ml_min: float = 0.1
    safe_rate_ml_min: float = 0.0

    def __post_init__(self) -> None:
        require_range('pump.u_max_ml_min', self.u_max_ml_min, 0.0, 1000.0, lo_open=True)
        require_range('pump.u_min_ml_min', self.u_min_ml_min, 0.0, self.u_max_ml_min)
        require_range('pump.resolution_ml_min', self.resolution_ml_min, 0.0, 10.0)
        require_range('pump.safe_rate_ml_min', self.safe_rate_ml_min, 0.0, self.u_max_ml_min)
        if self.volume_cap_ml is not None:
            require_range('pump.volume_cap_ml', self.volume_cap_ml, 0.0, 20000.0, lo_open=True)


@dataclass(frozen=True)
class Accepted:
    """The rate the pump will run at, and why it differs from the command (if it does)."""

    rate_ml_min: float
    rejected: bool
    reason: str = ''


class PumpSafety:
    """Validates and limits commands; tracks the delivered volume for the cap.

    Parameters
    ----------
    limits : PumpLimits
        The pump's hard limits; the delivered volume ``infused_ml`` starts at 0 mL.
    """

    def __init__(self, limits: PumpLimits) -> None:
        self.limits = limits
        self.infused_ml = 0.0
        self.rejections = 0
        self._period: int | None = None      # lockstep: period whose volume is committed
        self._before_period_ml = 0.0         # infused before that period

    def accept(self, command_ml_min: float, period_min: float,
               period: int | None = None) -> Accepted:
        """Rate to run for the next ``period_min`` minutes given a command [mL/min].

        ``period``: lockstep period index the command is for (see :meth:`cap_rate`).
        """
        lim = self.limits
        if isinstance(command_ml_min, bool) or not isinstance(command_ml_min, (int, float)) \
                or not math.isfinite(command_ml_min):
            self.rejections += 1
            return Accepted(self.cap_rate(lim.safe_rate_ml_min, period_min, period), True,
                            f'rejected non-finite command {command_ml_min!r}')
        if command_ml_min < 0.0:
            self.rejections += 1
            return Accepted(self.cap_rate(lim.safe_rate_ml_min, period_min, period), True,
                            f'rejected negative command {command_ml_min:g} mL/min')
        reason = ''
        rate = min(max(float(command_ml_min), lim.u_min_ml_min), lim.u_max_ml_min)
        if rate != command_ml_min:
            reason = f'command {command_ml_min:g} mL/min clamped to {rate:g}'
        if lim.resolution_ml_min > 0.0:
            # Round down: never deliver more than asked (min() guards float round-up,
            # e.g. 583 · 0.1 = 58.300000000000004 > 58.3).
            rate = min(rate, math.floor(rate / lim.resolution_ml_min + 1e-9)
                       * lim.resolution_ml_min)
        capped = self.cap_rate(rate, period_min, period)
        if capped < rate:
            reason = '; '.join(filter(None, (reason, f'volume cap: rate {rate:g} limited to '
                                                       f'{capped:g} mL/min')))
        return Accepted(capped, False, reason)

    def cap_rate(self, rate_ml_min: float, period_min: float,
                 period: int | None = None) -> float:
        """Largest rate ≤ ``rate`` that keeps the volume cap over ``period_min``.

        ``period``: the lockstep period the rate is for; a rate that replaces the one
        already committed for that period is checked against the volume before it.
        """
        cap = self.limits.volume_cap_ml
        if cap is None or period_min <= 0.0:
            return rate_ml_min
        base = self._before_period_ml if period is not None and period == self._period \
            else self.infused_ml
        return max(0.0, min(rate_ml_min, (cap - base) / period_min))

    def account_device_period(self, period: int, volume_ml: float) -> None:
        """lockstep, a simulated device: the volume it put in over control period ``period``.

        What reached the patient (pump/profiles.py): within the device's accuracy of what
        was accepted, or more in a free-flow fault; never capped here, since the cap limits
        what the pump is set to (:meth:`accept`), not what a faulty device lets through.
        """
        if not (math.isfinite(volume_ml) and volume_ml >= 0.0):
            raise ParameterError(f'pump: refusing to account {volume_ml!r} mL')
        if self._period is None or period != self._period:
            if self._period is not None and period < self._period:
                raise ParameterError(f'pump: period {period} is before period {self._period}')
            self._period, self._before_period_ml = period, self.infused_ml
        self.infused_ml = self._before_period_ml + float(volume_ml)

    def deliver_period(self, period: int, rate_ml_min: float, period_min: float) -> float:
        """lockstep: the rate delivered over control period ``period`` (sim time).

        Volume is accounted per period of sim time, not per message: a second rate for
        the same period *replaces* the first (the patient integrates one rate per
        period), so a burst of commands cannot use up the cap. Returns the volume
        committed for the period [mL].
        """
        if self._period is None or period != self._period:
            if self._period is not None and period < self._period:
                raise ParameterError(f'pump: period {period} is before period {self._period}')
            self._period, self._before_period_ml = period, self.infused_ml
        self.infused_ml = self._before_period_ml
        return self.deliver(rate_ml_min, period_min)

    def check_measured(self, rate_ml_min: float, stated_accuracy: float) -> str:
        """A reason if a *measured* rate is impossible for this pump, else ''.

        Above u_max·(1 + stated accuracy) the device delivers more than it may: a fault,
        not a reading to clip or discard.
        """
        limit = self.limits.u_max_ml_min * (1.0 + stated_accuracy)
        if not math.isfinite(rate_ml_min) or rate_ml_min < 0.0:
            return f'measured rate {rate_ml_min!r} mL/min is not a rate'
        if rate_ml_min > limit:
            return (f'measured rate {rate_ml_min:.2f} mL/min above u_max '
                    f'{self.limits.u_max_ml_min:g} + {stated_accuracy:.0%} accuracy')
        return ''

    def deliver(self, rate_ml_min: float, period_min: float) -> float:
        """Account for delivery at ``rate`` for ``period_min``; returns volume given [mL]."""
        if not (math.isfinite(rate_ml_min) and 0.0 <= rate_ml_min <= self.limits.u_max_ml_min):
            raise ParameterError(f'pump: refusing to deliver at {rate_ml_min!r} mL/min')
        vol = rate_ml_min * period_min
        if self.limits.volume_cap_ml is not None:
            vol = min(vol, max(0.0, self.limits.volume_cap_ml - self.infused_ml))
        self.infused_ml += vol
        return vol


class CommandWatchdog:
    """Trips when no valid command came for too long, in control periods and in wall time.

    Expressed in control periods of sim time (``timeout_periods`` × Δ), so that a healthy
    run at any real-time factor never trips it, with a wall-clock ceiling on the steady
    clock (``wall_ceiling_s``, which the caller scales with the real-time factor), so that
    it still trips when sim time itself stops (lockstep, a dead patient). See
    :func:`wall_ceiling_s`.

    Parameters
    ----------
    timeout_periods : float
        Control periods of sim time without a valid command before it trips, in (1, 100]
        (``pump.command_timeout_periods``).
    period_min : float
        The control period Δ [min], in (0, 600] (``scenario.control_period_min``).
    wall_ceiling_s : float
        Wall seconds [s] on ``clock`` without a valid command before it trips, in
        (0, 1e6] (``pump.command_timeout_s``).
    clock : Callable[[], float], optional
        The steady clock [s]. Default ``time.monotonic``. The silence counts from the
        watchdog's creation.

    Raises
    ------
    ParameterError
        From ``require_range``, when a value is out of its range.
    """

    def __init__(self, timeout_periods: float, period_min: float, wall_ceiling_s: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout_periods = require_range('pump.command_timeout_periods', timeout_periods,
                                             1.0, 100.0, lo_open=True)
        self.period_min = require_range('scenario.control_period_min', period_min, 0.0,
                                        600.0, lo_open=True)
        self.wall_ceiling_s = require_range('pump.command_timeout_s', wall_ceiling_s, 0.0,
                                            1e6, lo_open=True)
        self._clock = clock
        self._last = clock()
        self._last_sim_s: float | None = None

    def kick(self, sim_s: float | None = None) -> None:
        """A valid command arrived (at sim time ``sim_s``, if the caller follows one)."""
        self._last = self._clock()
        self._last_sim_s = sim_s

    @property
    def silence_s(self) -> float:
        """Wall seconds since the last valid command."""
        return self._clock() - self._last

    def tripped(self, sim_s: float | None = None) -> bool:
        """True when the pump must be in its safe state."""
        if self.silence_s > self.wall_ceiling_s:
            return True
        return (sim_s is not None and self._last_sim_s is not None
                and sim_s - self._last_sim_s > self.timeout_periods * self.period_min * 60.0)


def wall_ceiling_s(mode: str, timeout_periods: float, period_min: float,
                   real_time_factor: float, slack_s: float) -> float:
    """The watchdog's wall-clock ceiling [s].

    paced: ``timeout_periods`` control periods of wall time at the real-time factor, plus
    ``slack_s``; lockstep (sim time advances only with the loop): ``slack_s`` alone.

    Parameters
    ----------
    mode : str
        ``graph.mode``: ``'paced'``, or any other (``'lockstep'``), which gets ``slack_s``.
    timeout_periods : float
        The watchdog's timeout in control periods.
    period_min : float
        The control period Δ [min].
    real_time_factor : float
        paced: sim time per wall time.
    slack_s : float
        The allowance [s] on top (alone, when not paced).

    Returns
    -------
    float
        The ceiling [s].
    """
    if mode == 'paced':
        return timeout_periods * period_min * 60.0 / real_time_factor + slack_s
    return slack_s


class PumpBackend(ABC):
    """What the pump node drives: a simulated pump here, a serial device on a bench.

    ``set_rate`` returns True once the device confirmed the rate; ``delivered_rate``
    is what the device reports delivering (not what was asked).
    """

    name = 'backend'

    @abstractmethod
    def set_rate(self, rate_ml_min: float, now_s: float) -> bool:
        """Command a rate (already limited by PumpSafety)."""

    @abstractmethod
    def delivered_rate(self, now_s: float) -> float:
        """Rate the device is delivering at ``now_s`` [mL/min]."""

    @abstractmethod
    def stop(self) -> None:
        """Last words on shutdown: stop delivering (idempotent)."""


class SimulatedPumpBackend(PumpBackend):
    """An ideal pump with an optional response lag (a pure delay of ``lag_s``).

    Parameters
    ----------
    lag_s : float, optional
        The delay [s] from a set rate to its delivery, in [0, 60]
        (``pump.response_lag_s``). Default 0.0: at once.

    Raises
    ------
    ParameterError
        From ``require_range``, when ``lag_s`` is out of range.
    """

    name = 'simulated'

    def __init__(self, lag_s: float = 0.0) -> None:
        self.lag_s = require_range('pump.response_lag_s', lag_s, 0.0, 60.0)
        self._rate = 0.0
        self._pending: list[tuple[float, float]] = []    # (effective at s, rate)

    def set_rate(self, rate_ml_min: float, now_s: float) -> bool:
        if self.lag_s == 0.0:
            self._rate, self._pending = float(rate_ml_min), []
        else:
            self._pending.append((now_s + self.lag_s, float(rate_ml_min)))
        return True

    def delivered_rate(self, now_s: float) -> float:
        while self._pending and self._pending[0][0] <= now_s:
            self._rate = self._pending.pop(0)[1]
        return self._rate

    def stop(self) -> None:
        self._rate, self._pending = 0.0, []
