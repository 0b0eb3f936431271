"""``supervisor``: brings its pump to active and keeps the record of its faults.

It runs in the pump's own process (``ros2 run fluid_ros pump``) and drives the pump's
lifecycle by direct calls (``trigger_configure``, ``trigger_activate``): the pump has no
lifecycle interface on the domain, so nobody else can. At start-up: configure, then
activate, within ``supervisor.activate_timeout_s``. A pump that deactivated itself (a
device fault) is re-activated every second while ``supervisor.resume_after_fault`` — the
pump accepts ``activate`` only when the device is healthy, and doses again only at the
next valid command; a pump stopped on ``pump/stop`` is never re-activated. Exit status: 3
if the pump never became active, left the lifecycle, or faulted at any time during the run
(so ``fluid-ros launch`` fails the run), else 0.
"""

from __future__ import annotations

import time
from typing import Protocol

from lifecycle_msgs.msg import State
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.task import Future

from fluid_ros import graph
from fluid_ros.nodes import common as c
from fluid_ros.nodes.base import FluidNode


class SupervisedPump(Protocol):
    """What the supervisor needs of its pump (``nodes.pump.PumpNode``, a LifecycleNode)."""

    stopped: str | None             # why pump/stop stopped it, or None

    def lifecycle_state(self) -> int: ...

    def trigger_configure(self) -> TransitionCallbackReturn: ...

    def trigger_activate(self) -> TransitionCallbackReturn: ...


RETRY_S = 1.0
TICK_S = 0.1


class SupervisorNode(FluidNode):
    """Drives its pump's lifecycle transitions (in-process)."""

    task = 'pump lifecycle'

    def __init__(self, pump: SupervisedPump) -> None:
        super().__init__(graph.SUPERVISOR, ('supervisor', 'scenario', 'graph'))
        self.pump = pump
        self.done, self.exit_code = Future(), 0
        self.state = 'starting'          # starting → activating → active (→ held / failed)
        self.faults = 0
        self.next_try = 0.0
        self.created = time.monotonic()
        self.steady_timer(TICK_S, self.tick)

    def fail(self, why: str) -> None:
        self.diagnose(c.ERROR, why)
        self.state = 'failed'
        self.exit_code = c.EXIT_FAULT
        if not self.done.done():
            self.done.set_result(False)

    def tick(self) -> None:
        now = time.monotonic()
        pump_state = self.pump.lifecycle_state()
        if self.state == 'starting':
            self.state = 'configuring'
            if self.pump.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                self.fail('pump refused to configure (see its log): not starting')
                return
            self.state = 'activating'
        if self.state == 'activating' and now >= self.next_try:
            if self.pump.stopped is not None:
                self.state = 'held'
            elif self.pump.trigger_activate() == TransitionCallbackReturn.SUCCESS:
                self.state = 'active'
                self.diagnose(c.OK, 'pump active')
                return
            self.next_try = now + RETRY_S
        if self.state == 'active' and pump_state != State.PRIMARY_STATE_ACTIVE:
            if pump_state in (State.PRIMARY_STATE_UNCONFIGURED, State.PRIMARY_STATE_FINALIZED):
                self.fail(f'pump left the lifecycle (state {pump_state}): the loop has no pump')
                return
            self.faults += 1
            self.exit_code = c.EXIT_FAULT           # a fault latched: the run is not clean
            resume = self.params['supervisor.resume_after_fault'] and self.pump.stopped is None
            self.diagnose(c.ERROR, f'pump left active (fault {self.faults}); '
                          + ('re-activating when healthy' if resume else 'holding'))
            self.state = 'activating' if resume else 'held'
            self.next_try = now + RETRY_S
        if self.state in ('configuring', 'activating') and self.faults == 0 and \
                now - self.created > self.params['supervisor.activate_timeout_s']:
            self.fail(f"pump not active after {self.params['supervisor.activate_timeout_s']:g} s")
