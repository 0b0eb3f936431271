"""``clinician``: sends target-BV requests to a loop's controller, each awaiting its verdict.

The controller obeys ``controller/target_request`` only from the node the launch named by
``graph.target_source`` — its first writer, locked for the run: a second process of the
same name is a stranger — and answers every request on ``controller/target_ack``
(``accepted V mL`` / ``refused V mL: reason``). This node is that writer's side: it waits
until a controller's reader has matched its writer and its own answer reader has matched
the controller's answer writer (an answer sent before that match is lost: the topic is
volatile), sends each request once, and waits for its answer before the next, so a request
is never lost silently — no answer within the timeout is a failure too. Exit status: 0 if
every request was accepted, else 1.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64, String

from fluid_ros import graph
from fluid_ros.nodes import common as c
from fluid_ros.nodes import process

MATCH_TIMEOUT_S = 15.0     # for a controller's reader to match the request writer [s]
SETTLE_S = 0.5             # then, for the controller's side of both matches [s]
ACK_TIMEOUT_S = 5.0        # for the answer, once the request is sent [s]


class ClinicianNode(Node):
    """Target requests in turn, each answer awaited."""

    def __init__(self, name: str, targets_ml: list[float]) -> None:
        super().__init__(name)
        self.todo = [float(v) for v in targets_ml]
        self.answers: list[str] = []
        self.pub = self.create_publisher(Float64, graph.TARGET, c.QOS_DATA)
        self.ack = self.create_subscription(String, graph.TARGET_ACK, self.on_ack, c.QOS_DATA)
        self.done, self.exit_code = Future(), 0
        self.created, self.matched_at, self.sent_at = time.monotonic(), None, None
        self.create_timer(0.05, self.tick, clock=c.STEADY)

    def finish(self, answer: str, ok: bool) -> None:
        print(answer, flush=True)
        self.answers.append(answer)
        self.exit_code = max(self.exit_code, 0 if ok else 1)
        self.sent_at = None
        if not ok and not answer.startswith('refused') or not self.todo:
            self.done.set_result(self.exit_code)      # unanswered: nothing more is sent

    def on_ack(self, msg: String) -> None:
        if self.sent_at is not None and not self.done.done():
            self.finish(msg.data, msg.data.startswith('accepted'))

    def tick(self) -> None:
        now = time.monotonic()
        if self.done.done():
            return
        if self.sent_at is None:
            if self.pub.get_subscription_count() == 0 or self.ack.get_publisher_count() == 0:
                if now - self.created > MATCH_TIMEOUT_S:
                    self.finish(f'no controller matched within {MATCH_TIMEOUT_S:g} s', False)
                return
            self.matched_at = self.matched_at or now
            if now - self.matched_at >= SETTLE_S:
                self.pub.publish(Float64(data=self.todo.pop(0)))
                self.sent_at = now
        elif now - self.sent_at > ACK_TIMEOUT_S:
            self.finish(f'no answer within {ACK_TIMEOUT_S:g} s: the request may not have '
                        'arrived', False)


def main(args: list[str] | None, name: str, targets_ml: list[float]) -> int:
    """Run the requests (``fluid-ros target``); prints each answer as it comes."""
    return process.run(lambda: ClinicianNode(name, targets_ml), args)
