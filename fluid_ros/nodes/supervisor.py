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
from fluid_ros.pump.supervision import Outcome, Supervision


class SupervisedPump(Protocol):
    """What the supervisor needs of its pump (``nodes.pump.PumpNode``, a LifecycleNode)."""

    stopped: str | None             # why pump/stop stopped it, or None

    def lifecycle_state(self) -> int: ...

    def trigger_configure(self) -> TransitionCallbackReturn: ...

    def trigger_activate(self) -> TransitionCallbackReturn: ...


class PumpLifecycle:
    """A LifecycleNode pump as ``pump.supervision.Lifecycle`` sees it."""

    def __init__(self, pump: SupervisedPump) -> None:
        self.pump = pump

    @property
    def stopped(self) -> str | None:
        return self.pump.stopped

    def is_active(self) -> bool:
        return self.pump.lifecycle_state() == State.PRIMARY_STATE_ACTIVE

    def left_lifecycle(self) -> bool:
        return self.pump.lifecycle_state() in (State.PRIMARY_STATE_UNCONFIGURED,
                                               State.PRIMARY_STATE_FINALIZED)

    def configure(self) -> bool:
        return self.pump.trigger_configure() == TransitionCallbackReturn.SUCCESS

    def activate(self) -> bool:
        return self.pump.trigger_activate() == TransitionCallbackReturn.SUCCESS


TICK_S = 0.1
FAILS = (Outcome.CONFIGURE_REFUSED, Outcome.LEFT_LIFECYCLE, Outcome.TIMEOUT)
QUIET = (Outcome.CONFIGURED, Outcome.ACTIVATE_REFUSED, Outcome.STOPPED)   # logged only


class SupervisorNode(FluidNode):
    """Drives its pump's lifecycle transitions (in-process): ``pump.supervision``'s table."""

    task = 'pump lifecycle'

    def __init__(self, pump: SupervisedPump) -> None:
        super().__init__(graph.SUPERVISOR, ('supervisor', 'scenario', 'graph'))
        self.pump = PumpLifecycle(pump)
        self.done, self.exit_code = Future(), 0
        self.supervision = Supervision(self.params['supervisor.activate_timeout_s'],
                                       self.params['supervisor.resume_after_fault'],
                                       time.monotonic())
        self.steady_timer(TICK_S, self.tick)

    def tick(self) -> None:
        happened = self.supervision.tick(self.pump, time.monotonic())
        if happened is None:
            return
        outcome, message = happened
        if outcome in QUIET:
            self.get_logger().debug(message)
        elif outcome is Outcome.ACTIVATED:
            self.diagnose(c.OK, message)
        else:
            self.diagnose(c.ERROR, message)
            self.exit_code = c.EXIT_FAULT      # a fault latched: the run is not clean
            if outcome in FAILS and not self.done.done():
                self.done.set_result(False)
