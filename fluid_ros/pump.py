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

from fluid_ros.physiology import ParameterError, require_range


@dataclass(frozen=True)
class PumpLimits:
    """Hard limits of the pump [mL/min, mL, s]."""

    u_max_ml_min: float
    u_min_ml_min: float = 0.0
    volume_cap_ml: float | None = None
    resolution_ml_min: float = 0.1
    safe_rate_ml_min: float = 0.0
    command_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        require_range('pump.u_max_ml_min', self.u_max_ml_min, 0.0, 1000.0, lo_open=True)
        require_range('pump.u_min_ml_min', self.u_min_ml_min, 0.0, self.u_max_ml_min)
        require_range('pump.resolution_ml_min', self.resolution_ml_min, 0.0, 10.0)
        require_range('pump.safe_rate_ml_min', self.safe_rate_ml_min, 0.0, self.u_max_ml_min)
        require_range('pump.command_timeout_s', self.command_timeout_s, 0.0, 3600.0, lo_open=True)
        if self.volume_cap_ml is not None:
            require_range('pump.volume_cap_ml', self.volume_cap_ml, 0.0, 20000.0, lo_open=True)


@dataclass(frozen=True)
class Accepted:
    """The rate the pump will run at, and why it differs from the command (if it does)."""

    rate_ml_min: float
    rejected: bool
    reason: str = ''


class PumpSafety:
    """Validates and limits commands; tracks the delivered volume for the cap."""

    def __init__(self, limits: PumpLimits) -> None:
        self.limits = limits
        self.infused_ml = 0.0
        self.rejections = 0

    def accept(self, command_ml_min: float, period_min: float) -> Accepted:
        """Rate to run for the next ``period_min`` minutes given a command [mL/min]."""
        lim = self.limits
        if isinstance(command_ml_min, bool) or not isinstance(command_ml_min, (int, float)) \
                or not math.isfinite(command_ml_min):
            self.rejections += 1
            return Accepted(self.cap_rate(lim.safe_rate_ml_min, period_min), True,
                            f'rejected non-finite command {command_ml_min!r}')
        if command_ml_min < 0.0:
            self.rejections += 1
            return Accepted(self.cap_rate(lim.safe_rate_ml_min, period_min), True,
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
        capped = self.cap_rate(rate, period_min)
        if capped < rate:
            reason = f'volume cap: rate {rate:g} limited to {capped:g} mL/min'
        return Accepted(capped, False, reason)

    def cap_rate(self, rate_ml_min: float, period_min: float) -> float:
        """Largest rate ≤ ``rate`` that keeps the volume cap over ``period_min``."""
        cap = self.limits.volume_cap_ml
        if cap is None or period_min <= 0.0:
            return rate_ml_min
        return max(0.0, min(rate_ml_min, (cap - self.infused_ml) / period_min))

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
    """Trips when no valid command arrived for ``timeout_s`` on a monotonic clock."""

    def __init__(self, timeout_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout_s = require_range('pump.command_timeout_s', timeout_s, 0.0, 3600.0,
                                       lo_open=True)
        self._clock = clock
        self._last = clock()

    def kick(self) -> None:
        """A valid command arrived."""
        self._last = self._clock()

    @property
    def silence_s(self) -> float:
        """Seconds since the last valid command."""
        return self._clock() - self._last

    @property
    def tripped(self) -> bool:
        """True when the pump must be in its safe state."""
        return self.silence_s > self.timeout_s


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
    """An ideal pump with an optional response lag (a pure delay of ``lag_s``)."""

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


class FaultLatch:
    """The HIL resume rule for a pump after a device fault.

    The pump stays stopped until (1) communication is healthy again *and* (2) a new
    valid command arrives after that.

    Neither alone resumes: a pump that answers again is not yet told what to do, and a
    command sent while the device is still failing is not confirmed.
    """

    def __init__(self) -> None:
        self.fault: str | None = None
        self.healthy = False

    @property
    def holding(self) -> bool:
        """True while commands must not reach the device."""
        return self.fault is not None

    def trip(self, kind: str) -> bool:
        """Record a fault; True if it is a new one (not a repeat while holding)."""
        first = self.fault is None
        self.fault, self.healthy = kind, False
        return first

    def communication_ok(self) -> bool:
        """The device answered; True on the transition to healthy while holding."""
        if self.fault is not None and not self.healthy:
            self.healthy = True
            return True
        return False

    def valid_command(self) -> str | None:
        """A valid command arrived; returns the fault it clears, if it resumes delivery."""
        if self.fault is not None and self.healthy:
            cleared, self.fault = self.fault, None
            return cleared
        return None
