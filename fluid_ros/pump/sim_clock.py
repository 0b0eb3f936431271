"""Which sim-clock readings a node may follow (no ROS here).

Sim time is the patient's: it publishes ``/<loop>/clock`` and every other node of the loop
follows it (``use_sim_time``). The pump integrates delivered volume over that clock and the
controller numbers its periods by it, so a clock that jumps is a dose. The writer of the
clock is locked like the pump's command writer (``authority.CommandAuthority``, in the
nodes); this module judges the *readings* of the locked writer, the second line of defence:

* never non-finite, never negative, never backwards (a reading below the last accepted one);
* paced: sim time may not run ahead of ``real_time_factor`` × the wall time elapsed since
  the first accepted reading, by more than ``tolerance`` (relative) plus ``slack_s`` of wall
  time (delivery jitter: two readings may arrive in one burst). Cumulative, so a reading
  that is lost on the way (the clock is keep-last) does not matter.

lockstep has no rate bound: sim time advances only when the pump reports a period, and the
pump accounts per period of the patient's grid (a lost or skipped reading never makes
volume); a per-reading bound refused honest readings once readings had been lost.

A refused reading leaves the node's sim time where it was; what the node then does (the
pump: its safe state) is the node's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# paced: how far sim time may run ahead of real_time_factor × wall time (relative), and the
# wall-time slack for readings delivered late or in a burst [s]
PACED_TOLERANCE = 0.5      # assumed (engineering margin, not physiology)
PACED_SLACK_S = 1.0        # assumed
EPS_S = 1e-6               # rounding of a reading to whole nanoseconds, and float error [s]


@dataclass
class ClockGuard:
    """The progression checks on one node's clock readings.

    ``mode``: ``lockstep`` or ``paced``; ``period_s``: the control period Δ [s];
    ``real_time_factor``: paced sim seconds per wall second.
    """

    mode: str
    period_s: float
    real_time_factor: float = 1.0
    tolerance: float = PACED_TOLERANCE
    slack_s: float = PACED_SLACK_S

    def __post_init__(self) -> None:
        if self.mode not in ('lockstep', 'paced'):
            raise ValueError(f'clock guard: mode {self.mode!r} is not lockstep or paced')
        if not (self.period_s > 0 and self.real_time_factor > 0):
            raise ValueError('clock guard: the period and the real-time factor must be > 0')
        self.last_s: float | None = None           # the last accepted reading [s]
        self._anchor: tuple[float, float] | None = None   # paced: (sim s, wall s) of the first

    def admit(self, t_s: float, wall_s: float) -> str | None:
        """Accept the reading ``t_s`` [sim s] received at ``wall_s`` [steady s], or say why not."""
        if not (math.isfinite(t_s) and t_s >= 0.0):
            return f'impossible clock reading {t_s!r} s'
        last = self.last_s
        if last is not None and t_s < last - EPS_S:
            return f'clock ran backwards from {last:.6g} s to {t_s:.6g} s'
        if self.mode == 'paced':
            if self._anchor is None:
                self._anchor = (t_s, wall_s)
            t0, w0 = self._anchor
            allowed = self.real_time_factor * (max(0.0, wall_s - w0) * (1.0 + self.tolerance)
                                               + self.slack_s)
            if t_s - t0 > allowed + EPS_S:
                return (f'clock ran ahead: {t_s - t0:.6g} sim-s in {wall_s - w0:.3f} wall-s '
                        f'(paced ×{self.real_time_factor:g} allows {allowed:.6g})')
        self.last_s = t_s
        return None


def credit_min(sim_dt_min: float, wall_dt_s: float, real_time_factor: float,
               tolerance: float = PACED_TOLERANCE) -> float:
    """paced: the sim minutes a pump may credit delivery for, whatever its clock says.

    Bounded by the wall time that really passed (× ``real_time_factor``, with the clock's
    tolerance): a clock that jumps cannot make volume that was not pumped.

    Parameters
    ----------
    sim_dt_min : float
        The sim time [min] the clock says passed since the last credit.
    wall_dt_s : float
        The steady wall time [s] that passed meanwhile.
    real_time_factor : float
        Sim time per wall time.
    tolerance : float, optional
        How far (relative) sim time may run ahead of the wall time. Default
        ``PACED_TOLERANCE``.

    Returns
    -------
    float
        The credited sim time [min]: ``sim_dt_min`` clipped to
        [0, ``wall_dt_s`` × ``real_time_factor`` × (1 + ``tolerance``) / 60].
    """
    bound = max(0.0, wall_dt_s) * real_time_factor * (1.0 + tolerance) / 60.0
    return min(max(0.0, sim_dt_min), bound)


CLOCK_WAIT_S = 1.0     # lockstep: how long a command waits for its period's clock [s]; assumed


@dataclass
class PeriodGate:
    """lockstep: a command waits for the clock reading of its period, at most ``wait_s``.

    The pump accounts volume per control period of the patient's clock, and a second
    command in a period it has accounted replaces the first (safety.deliver_period). A
    command that reaches the pump before the clock reading of its own period (the reading
    delayed, or lost and repaired, under load) would replace the last period's volume
    instead of adding its own: the pump's total then falls one period short of the
    patient's (seen: 58.3 mL in some sessions of a saturated 200-patient trial). So such a
    command is held until a reading of a later period comes in. One that waits ``wait_s``
    in vain is released as a duplicate of the last period (the old rule), and no command
    waits again until the clock moves. Items are released in the order they came.
    """

    wait_s: float = CLOCK_WAIT_S

    def __post_init__(self) -> None:
        self.accounted: int | None = None    # the last period a command was accounted in
        self.stale: int | None = None        # a period whose successor's clock never came
        self.held: list = []
        self._since = 0.0

    def offer(self, item: object, period: int, now: float) -> list:
        """A command at ``period`` (the clock's): what to execute now, in order."""
        if self.held or (self.accounted is not None and period <= self.accounted
                         and self.stale != self.accounted):
            if not self.held:
                self._since = now
            self.held.append(item)
            return []
        return [item]

    def clock(self, period: int) -> list:
        """A clock reading at ``period``: the held commands, if it is a later period."""
        if self.held and self.accounted is not None and period > self.accounted:
            return self._release()
        return []

    def expired(self, now: float) -> list:
        """The held commands, once they have waited ``wait_s`` in vain (then no more waits)."""
        if self.held and now - self._since >= self.wait_s:
            self.stale = self.accounted
            return self._release()
        return []

    def account(self, period: int) -> None:
        """A command was accounted in ``period``."""
        self.accounted = period

    def clear(self) -> list:
        """Drop what is held (the pump stopped); what was dropped."""
        return self._release()

    def _release(self) -> list:
        out, self.held = self.held, []
        return out


class HeldCommands:
    """Which of the controller's commands the pump runs now, holds, or drops.

    lockstep: a command waits for its period's clock reading (:class:`PeriodGate`); one
    that comes while the pump is inactive waits for the activation (the patient's clock
    waits with it), unless the pump will not be active again (stopped, or the session
    over): then it is dropped. paced: an active pump runs every command at once, an
    inactive one drops it (its time has passed).

    Parameters
    ----------
    lockstep : bool
        The loop's mode: True for lockstep, False for paced.
    wait_s : float, optional
        lockstep: the longest a command waits for its period's clock [s]. Default
        ``CLOCK_WAIT_S``.
    """

    def __init__(self, lockstep: bool, wait_s: float = CLOCK_WAIT_S) -> None:
        self.lockstep = lockstep
        self.gate = PeriodGate(wait_s)
        self.waiting: object | None = None      # lockstep: the command of an inactive pump

    def offer(self, command: object, period: int, now: float, active: bool,
              may_activate: bool) -> list:
        """A command at the clock's ``period`` (steady time ``now``): what to run now, in order.

        ``active``: the pump accepts commands; ``may_activate``: an inactive one may be
        activated again in this session (a fault), not stopped for good or ended.
        """
        if not active:
            if self.lockstep and may_activate:
                self.waiting = command
            return []
        if not self.lockstep:
            return [command]
        return self.gate.offer(command, period, now)

    def activated(self) -> list:
        """The pump became active: the command that waited for it, if any."""
        command, self.waiting = self.waiting, None
        return [] if command is None else [command]

    def clock(self, period: int) -> list:
        """A clock reading at ``period``: the commands it releases."""
        return self.gate.clock(period)

    def expired(self, now: float) -> list:
        """The commands that waited for their clock in vain (run as the last period's)."""
        return self.gate.expired(now)

    def account(self, period: int) -> None:
        """A command was accounted in ``period``."""
        self.gate.account(period)

    def halted(self) -> list:
        """The pump stopped: what waited for the clock dies with the activation."""
        return self.gate.clear()
