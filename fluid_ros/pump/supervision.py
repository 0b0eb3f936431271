"""The pump supervisor's lifecycle driving: phases, outcomes, their table, the decisions.

The supervisor (nodes/supervisor.py, in the pump's process) brings its pump to active and
keeps it there: configure, then activate within ``supervisor.activate_timeout_s``; a pump
that deactivated itself (a device fault) is re-activated every ``RETRY_S`` while
``supervisor.resume_after_fault`` (the pump accepts ``activate`` only when the device is
healthy); a pump stopped on ``pump/stop`` is never re-activated. ROS-free: the pump is
anything with :class:`Lifecycle`'s methods, the time is passed in, so a test drives every
failure without waiting.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol

from fluid_ros.state_machine import StateMachine

RETRY_S = 1.0       # between two activation attempts [s] (assumed)


class Phase(enum.Enum):
    """Where the supervisor is with its pump."""

    CONFIGURING = 'configuring'  # the first tick configures the pump
    ACTIVATING = 'activating'    # configured: activate, retried every RETRY_S
    ACTIVE = 'active'            # the pump doses on valid commands
    HELD = 'held'                # stopped on pump/stop, or a fault not to resume from
    FAILED = 'failed'            # the loop has no pump (the process exits 3)


class Outcome(enum.Enum):
    """What happened to the pump at one tick."""

    CONFIGURED = 'configured'
    CONFIGURE_REFUSED = 'configure refused'
    ACTIVATED = 'activated'
    ACTIVATE_REFUSED = 'activate refused'       # not healthy yet: tried again
    STOPPED = 'stopped'                         # pump/stop: never re-activated
    FAULT_RESUME = 'left active, resume'        # a device fault, resume_after_fault
    FAULT_HOLD = 'left active, hold'
    LEFT_LIFECYCLE = 'left the lifecycle'       # unconfigured or finalized
    TIMEOUT = 'activate timeout'


P, Oc = Phase, Outcome
TRANSITIONS: dict[tuple[Phase, Outcome], Phase] = {
    (P.CONFIGURING, Oc.CONFIGURED): P.ACTIVATING,
    (P.CONFIGURING, Oc.CONFIGURE_REFUSED): P.FAILED,
    (P.ACTIVATING, Oc.ACTIVATED): P.ACTIVE,
    (P.ACTIVATING, Oc.ACTIVATE_REFUSED): P.ACTIVATING,
    (P.ACTIVATING, Oc.STOPPED): P.HELD,
    (P.ACTIVATING, Oc.TIMEOUT): P.FAILED,
    (P.ACTIVE, Oc.FAULT_RESUME): P.ACTIVATING,
    (P.ACTIVE, Oc.FAULT_HOLD): P.HELD,
    (P.ACTIVE, Oc.LEFT_LIFECYCLE): P.FAILED,
}


class Lifecycle(Protocol):
    """What the supervisor needs of its pump (``nodes.pump.PumpNode``, a LifecycleNode)."""

    stopped: str | None             # why pump/stop stopped it, or None

    def is_active(self) -> bool: ...

    def left_lifecycle(self) -> bool: ...

    def configure(self) -> bool: ...

    def activate(self) -> bool: ...


@dataclass
class Supervision:
    """The supervisor's decisions, one :meth:`tick` at a time.

    Parameters
    ----------
    activate_timeout_s : float
        How long the pump may take to become active at start-up [s]
        (``supervisor.activate_timeout_s``).
    resume_after_fault : bool
        Re-activate a pump that left active on a device fault.
    started_at : float
        When the supervisor started [s, the caller's monotonic clock].
    """

    activate_timeout_s: float
    resume_after_fault: bool
    started_at: float
    fsm: StateMachine[Phase, Outcome] = field(
        default_factory=lambda: StateMachine(TRANSITIONS, Phase.CONFIGURING))
    faults: int = 0
    next_try: float = 0.0

    @property
    def phase(self) -> Phase:
        """The current phase."""
        return self.fsm.state

    def tick(self, pump: Lifecycle, now: float) -> tuple[Outcome, str] | None:
        """Act on the pump once; what happened and its message, or None if nothing did."""
        outcome = self._decide(pump, now)
        if outcome is None:
            return None
        self.fsm.fire(outcome)
        if outcome in (Oc.ACTIVATE_REFUSED, Oc.FAULT_RESUME, Oc.FAULT_HOLD):
            self.next_try = now + RETRY_S
        return outcome, self.message(outcome)

    def _decide(self, pump: Lifecycle, now: float) -> Outcome | None:
        if self.phase is P.CONFIGURING:
            return Oc.CONFIGURED if pump.configure() else Oc.CONFIGURE_REFUSED
        if self.phase is P.ACTIVATING:
            if self.faults == 0 and now - self.started_at > self.activate_timeout_s:
                return Oc.TIMEOUT
            if now < self.next_try:
                return None
            if pump.stopped is not None:
                return Oc.STOPPED
            return Oc.ACTIVATED if pump.activate() else Oc.ACTIVATE_REFUSED
        if self.phase is P.ACTIVE and not pump.is_active():
            if pump.left_lifecycle():
                return Oc.LEFT_LIFECYCLE
            self.faults += 1
            return Oc.FAULT_RESUME if self.resume_after_fault and pump.stopped is None \
                else Oc.FAULT_HOLD
        return None

    def message(self, outcome: Outcome) -> str:
        """The supervisor's words for an outcome (its diagnostics)."""
        return {
            Oc.CONFIGURED: 'pump configured',
            Oc.CONFIGURE_REFUSED: 'pump refused to configure (see its log): not starting',
            Oc.ACTIVATED: 'pump active',
            Oc.ACTIVATE_REFUSED: 'pump not ready to activate: trying again',
            Oc.STOPPED: 'pump stopped on pump/stop: not activating it',
            Oc.FAULT_RESUME: f'pump left active (fault {self.faults}); re-activating when '
                            'healthy',
            Oc.FAULT_HOLD: f'pump left active (fault {self.faults}); holding',
            Oc.LEFT_LIFECYCLE: 'pump left the lifecycle: the loop has no pump',
            Oc.TIMEOUT: f'pump not active after {self.activate_timeout_s:g} s',
        }[outcome]
