"""A loop's start-up and shutdown as the launcher sees it: states, events, transition table.

One :class:`LoopMachine` per control loop, in the style of nav2's lifecycle manager: the
launcher (graph/launcher.py) feeds it events — what the loop's nodes report on the ROS
graph (``nodes/monitor.py``: /diagnostics, ``patient/step``, ``patient/session_end``),
its processes' exits, the launcher's own stop finishing — and acts on the state it enters
(stop the loop, drained or at once). Every state that waits has a deadline
(:class:`Deadlines`), itself an event: a loop that never gets its pump active, never starts
(a missing recorder: the readiness chain never completes) or stops stepping (a lost
response) is failed by the launcher even if its own nodes' timeouts did not end it first.
ROS-free and clock-free: the caller passes ``now`` [s, any monotonic clock], so a test
drives every transition without waiting. The table is msg_docs/architecture.md's.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Mapping

from fluid_ros.state_machine import StateMachine


class State(enum.Enum):
    """Where a loop is, from its processes' start to the end of its recording."""

    STARTING = 'starting'        # processes started; the supervisor brings the pump up
    CONNECTING = 'connecting'    # pump active; the readiness chain matches the loop's peers
    RUNNING = 'running'          # the patient's step records come in
    ENDED = 'ended'              # the patient's session end is in; the patient leaves
    SAFING = 'safing'            # a controller failed: its pump's safe state is awaited
    SAFE = 'safe'                # the pump is in its safe state: its report is recorded
    DRAINING = 'draining'        # a clean session: the loop is stopped, its recorder drains
    FAILING = 'failing'          # a failed loop: it is stopped, its bag closed as it is
    DONE = 'done'                # terminal: clean session, recording closed
    FAILED = 'failed'            # terminal: the loop failed (reasons say why)


class Event(enum.Enum):
    """What can happen to a loop."""

    PUMP_ACTIVE = 'pump active'              # the supervisor's report (/diagnostics)
    STEP = 'step'                            # a patient/step record
    SESSION_END = 'session end'              # patient/session_end
    PATIENT_DONE = 'patient done'            # the patient's process exited 0
    NODE_FAILED = 'node failed'              # a patient or pump process exited non-zero
    CONTROLLER_FAILED = 'controller failed'  # the controller's process exited non-zero
    SAFE_STATE = 'safe state'                # the pump reported its safe state
    BAG_CLOSED = 'bag closed'                # the recorder ended (no recorder: every node)
    DEADLINE = 'deadline'                    # the state's deadline passed
    ABORT = 'abort'                          # the launch's own timeout, or the user's ^C


@dataclass(frozen=True)
class Report:
    """One thing a loop's node reported on the ROS graph (``nodes/monitor.py``).

    ``event``: the loop event it means, or None (a health report: the progress line's,
    and the failure message's "last error"). ``level``: the diagnostic level (0 OK, 1 WARN,
    2 ERROR). ``values``: a step's ``t_min``, ``true_bv_ml``, ``measured_bv_ml``,
    ``dose_ml_min`` [min, mL, mL/min].
    """

    loop: str
    event: Event | None
    node: str
    level: int
    message: str
    values: Mapping[str, float] = field(default_factory=dict)


S, E = State, Event
_LIVE = (S.STARTING, S.CONNECTING, S.RUNNING, S.ENDED)

# (state, event) → next state. A pair not listed changes nothing (e.g. a late step while
# draining); :meth:`LoopMachine.handle` notes it in the history.
TRANSITIONS: dict[tuple[State, Event], State] = {
    (S.STARTING, E.PUMP_ACTIVE): S.CONNECTING,
    (S.STARTING, E.STEP): S.RUNNING,           # the pump's report may come after its first step
    (S.CONNECTING, E.STEP): S.RUNNING,
    (S.RUNNING, E.STEP): S.RUNNING,            # re-arms the step deadline
    (S.RUNNING, E.SESSION_END): S.ENDED,
    (S.ENDED, E.STEP): S.RUNNING,              # several sessions: the next one's first step
    **{(s, E.PATIENT_DONE): S.DRAINING for s in _LIVE},
    **{(s, E.NODE_FAILED): S.FAILING for s in _LIVE},
    **{(s, E.CONTROLLER_FAILED): S.SAFING for s in _LIVE},
    **{(s, E.DEADLINE): S.FAILING for s in _LIVE},
    **{(s, E.ABORT): S.FAILING for s in (*_LIVE, S.SAFING, S.DRAINING)},
    (S.SAFING, E.NODE_FAILED): S.SAFING,       # more failures: still await the safe state
    (S.SAFING, E.SAFE_STATE): S.SAFE,
    (S.SAFE, E.DEADLINE): S.FAILING,           # its report has had time to be recorded
    (S.SAFE, E.ABORT): S.FAILING,
    (S.SAFING, E.DEADLINE): S.FAILING,
    (S.DRAINING, E.BAG_CLOSED): S.DONE,
    (S.FAILING, E.BAG_CLOSED): S.FAILED,
    (S.DRAINING, E.DEADLINE): S.FAILING,       # the stop itself hung
    (S.FAILING, E.DEADLINE): S.FAILED,
}
FAILURES = frozenset({E.NODE_FAILED, E.CONTROLLER_FAILED, E.DEADLINE, E.ABORT})

# Why a deadline failed a loop, by the state it passed in.
DEADLINE_REASONS = {
    S.STARTING: 'the pump never became active',
    S.CONNECTING: 'the loop never started: its nodes did not all match (a node missing, '
                  'e.g. its recorder or controller?)',
    S.RUNNING: 'the loop stopped stepping (a lost response?)',
    S.ENDED: 'the patient did not leave after its session end',
    S.SAFING: "no safe-state report from the pump after its controller's failure",
    S.SAFE: '',              # not a failure: the safe state's report has been recorded
    S.DRAINING: 'the loop did not stop',
    S.FAILING: 'the loop did not stop',
}

# The launcher's margin over a node's own timeout [s]: the node's more precise error comes
# first, the launcher's is the second line of defence (assumed; exec start-up under load).
MARGIN_S = 30.0
SAFE_STATE_WAIT_S = 3.0     # a controller died: its pump's lease 0.5 s + confirmation, margin
SAFE_STATE_RECORD_S = 0.5   # the pump's safe-state report, from its writer into the bag
STOP_WAIT_S = 60.0          # a loop's stop: SIGINT/TERM/KILL and the recorder's drain (15 s)


@dataclass(frozen=True)
class Deadlines:
    """How long each waiting state may last [s] (None: no deadline)."""

    starting_s: float
    connecting_s: float
    step_s: float
    ended_s: float = MARGIN_S
    safing_s: float = SAFE_STATE_WAIT_S
    safe_s: float = SAFE_STATE_RECORD_S
    stopping_s: float = STOP_WAIT_S

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> Deadlines:
        """The deadlines of a launch's parameters: each node's own timeout plus a margin.

        STARTING: ``supervisor.activate_timeout_s``; CONNECTING: ``graph.discovery_timeout_s``;
        RUNNING, between two steps: ``graph.handshake_timeout_s`` (lockstep) or one control
        period's wall time (paced) on top.
        """
        step = p['graph.handshake_timeout_s'] if p['graph.mode'] == 'lockstep' else \
            p['scenario.control_period_min'] * 60.0 / p['graph.real_time_factor']
        return cls(starting_s=p['supervisor.activate_timeout_s'] + MARGIN_S,
                   connecting_s=p['graph.discovery_timeout_s'] + MARGIN_S,
                   step_s=step + MARGIN_S)

    def of(self, state: State) -> float | None:
        """The deadline of ``state`` [s], or None."""
        return {S.STARTING: self.starting_s, S.CONNECTING: self.connecting_s,
                S.RUNNING: self.step_s, S.ENDED: self.ended_s, S.SAFING: self.safing_s,
                S.SAFE: self.safe_s, S.DRAINING: self.stopping_s,
                S.FAILING: self.stopping_s}.get(state)


class LoopMachine:
    """One loop's state (:data:`TRANSITIONS`), driven by :meth:`handle` and :meth:`poll`.

    Parameters
    ----------
    loop : str
        The loop's name (its controller), for messages.
    deadlines : Deadlines
        How long each waiting state may last.
    now : float
        When the loop's processes were started [s, the caller's monotonic clock].
    """

    def __init__(self, loop: str, deadlines: Deadlines, now: float) -> None:
        self.loop, self.deadlines, self.entered_at = loop, deadlines, now
        self.fsm: StateMachine[State, Event] = StateMachine(TRANSITIONS, State.STARTING)
        self.reasons: list[str] = []       # why it failed, in order
        self.steps = 0

    @property
    def state(self) -> State:
        """The current state."""
        return self.fsm.state

    @property
    def history(self) -> list[tuple[State, Event, State]]:
        """Every event handled: (state, event, state after), unlisted pairs included."""
        return self.fsm.history

    @property
    def done(self) -> bool:
        """Whether the machine is in a terminal state (DONE or FAILED)."""
        return self.fsm.terminal

    def handle(self, event: Event, now: float, why: str = '') -> State | None:
        """Apply ``event`` at ``now``; the state entered, or None if nothing changed.

        ``why``: for a failure (:data:`FAILURES`) that the table applies, the reason kept
        (a node's exit status and its errors, say; a deadline's is its state's). A
        self-transition (a step while running) re-arms the deadline and returns None.
        """
        before = self.state
        nxt = self.fsm.fire(event)
        if nxt is None:
            return None
        self.steps += event is Event.STEP
        if event in FAILURES:
            why = why or (DEADLINE_REASONS[before] if event is Event.DEADLINE else event.value)
            if why:
                self.reasons.append(why)
        self.entered_at = now
        return None if nxt is before else nxt

    def poll(self, now: float) -> State | None:
        """Fire the deadline if it passed: the state entered, or None."""
        limit = self.deadlines.of(self.state)
        if limit is not None and now - self.entered_at > limit:
            return self.handle(Event.DEADLINE, now)
        return None
