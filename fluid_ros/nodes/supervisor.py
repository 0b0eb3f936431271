"""``supervisor``: brings the loop's managed pump to active and keeps the record of its faults.

In the style of nav2's lifecycle manager: at start-up ``configure`` then ``activate`` the
``pump`` of its namespace (``pump/change_state``), within
``supervisor.activate_timeout_s``, each step as soon as the last one is answered; a request
left without an answer for 0.5 s is settled by asking the pump's state (``pump/get_state``).
It watches ``pump/transition_event``; a pump that deactivated itself (a device fault) is
re-activated every second while ``supervisor.resume_after_fault`` — the pump accepts
``activate`` only when the device is healthy, and doses again only at the next valid
command. Exit status: 3 if the pump never became active, left the lifecycle (unconfigured /
finalized), or faulted at any time during the run (so ``fluid-ros launch`` fails the run),
else 0.
"""

from __future__ import annotations

import time

from lifecycle_msgs.msg import State, Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.task import Future

from fluid_ros import graph
from fluid_ros.nodes import common as c

RETRY_S = 1.0
# A request with neither a response nor the pump's transition event after this long is
# checked against the pump's own state (get_state). Seen under load: the pump's response
# was lost ("failed to send response (timeout)": the reply path not yet matched) *and* its
# transition event was missed, and the loop never started. Asking is idempotent, so the
# wait is short: a lost answer costs the loop's start-up no more than this.
RESPONSE_TIMEOUT_S = 0.5


class SupervisorNode(c.FluidNode):
    """Drives the pump's lifecycle transitions."""

    task = 'pump lifecycle'

    def __init__(self) -> None:
        super().__init__(graph.SUPERVISOR, ('supervisor',))
        self.client = self.create_client(ChangeState, f'{graph.PUMP}/change_state')
        self.state_client = self.create_client(GetState, f'{graph.PUMP}/get_state')
        self.query: Future | None = None
        self.asked_at = 0.0
        self.create_subscription(TransitionEvent, f'{graph.PUMP}/transition_event',
                                 self.on_transition, 10)
        self.done, self.exit_code = Future(), 0
        self.state = 'starting'          # starting → configuring → activating → active
        self.faults = 0
        self.pending: Future | None = None
        self.next_try = 0.0
        self.created = time.monotonic()
        self.steady_timer(0.1, self.tick)

    def request(self, transition: int) -> None:
        self.pending = self.client.call_async(ChangeState.Request(
            transition=Transition(id=transition)))
        self.pending.add_done_callback(self._answered)
        self.asked_at = time.monotonic()

    def _answered(self, _future: Future) -> None:
        """An answer (or the pump's event) moves the start-up on now, not at the next tick."""
        self.tick()

    def ask_state(self) -> None:
        """No answer in time: ask the pump where it is (idempotent, so safe to repeat)."""
        self.pending = None
        self.query = self.state_client.call_async(GetState.Request())
        self.query.add_done_callback(self._answered)
        self.asked_at = time.monotonic()

    def on_state(self, state_id: int) -> None:
        """The pump's state from get_state: continue the start-up chain from there."""
        if state_id == State.PRIMARY_STATE_ACTIVE and self.state in ('configuring',
                                                                     'activating'):
            self.state = 'active'
            self.diagnose(c.OK, 'pump active')
        elif state_id == State.PRIMARY_STATE_INACTIVE and self.state == 'configuring':
            self.state = 'activating'                       # configure went through
        elif state_id == State.PRIMARY_STATE_UNCONFIGURED and self.state == 'configuring':
            self.request(Transition.TRANSITION_CONFIGURE)   # it never arrived: again

    def fail(self, why: str) -> None:
        self.diagnose(c.ERROR, why)
        self.exit_code = c.EXIT_FAULT
        if not self.done.done():
            self.done.set_result(False)

    def on_transition(self, ev: TransitionEvent) -> None:
        goal = ev.goal_state.id
        # The pump's own transition event says what happened even when the service response
        # is lost (seen under load: "failed to send response (timeout)"), which would leave
        # the request pending for ever.
        if self.state == 'configuring' and goal == State.PRIMARY_STATE_INACTIVE:
            self.pending, self.state = None, 'activating'
            self.tick()
            return
        if self.state == 'activating' and goal == State.PRIMARY_STATE_ACTIVE:
            self.pending, self.state = None, 'active'
            self.diagnose(c.OK, 'pump active')
            return
        # Only a deactivation leaves active: the configure step's own event (configuring →
        # inactive) can arrive after the service responses already brought the pump up.
        if self.state == 'active' and goal == State.PRIMARY_STATE_INACTIVE \
                and ev.start_state.id == State.TRANSITION_STATE_DEACTIVATING:
            self.faults += 1
            self.exit_code = c.EXIT_FAULT           # a fault latched: the run is not clean
            self.diagnose(c.ERROR, f'pump left active (fault {self.faults}); '
                          + ('re-activating when healthy'
                             if self.params['supervisor.resume_after_fault'] else 'holding'))
            self.state = 'activating' if self.params['supervisor.resume_after_fault'] \
                else 'held'
            self.next_try = time.monotonic() + RETRY_S
        elif goal in (State.PRIMARY_STATE_UNCONFIGURED, State.PRIMARY_STATE_FINALIZED) \
                and self.state in ('active', 'held'):
            self.fail(f'pump went to {ev.goal_state.label}: the loop has no pump')

    def tick(self) -> None:
        now = time.monotonic()
        if self.query is not None:
            if self.query.done():
                result, self.query = self.query.result(), None
                if result is None:
                    self.ask_state()
                else:
                    self.on_state(result.current_state.id)
            elif now - self.asked_at > RESPONSE_TIMEOUT_S:
                self.ask_state()                            # that answer was lost too
            if self.query is not None or self.pending is not None:
                return
        if self.pending is not None:
            if not self.pending.done():
                if (now - self.asked_at > RESPONSE_TIMEOUT_S
                        and self.state_client.service_is_ready()):
                    self.ask_state()
                return
            ok = bool(self.pending.result() and self.pending.result().success)
            self.pending = None
            if self.state == 'configuring':
                if not ok:
                    self.fail('pump refused to configure (see its log): not starting')
                    return
                self.state = 'activating'
            elif self.state == 'activating':
                if ok:
                    self.state = 'active'
                    self.diagnose(c.OK, 'pump active')
                    return
                self.next_try = now + RETRY_S
        if self.state == 'starting' and self.client.service_is_ready():
            self.state = 'configuring'
            self.request(Transition.TRANSITION_CONFIGURE)
        elif self.state == 'activating' and now >= self.next_try:
            self.request(Transition.TRANSITION_ACTIVATE)
        if self.state in ('starting', 'configuring', 'activating') and self.faults == 0 and \
                now - self.created > self.params['supervisor.activate_timeout_s']:
            self.fail(f"pump not active after {self.params['supervisor.activate_timeout_s']:g} s")


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros supervisor`` (in the pump's namespace)."""
    return c.run(SupervisorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
