"""``replay``: republish a bag with its original timing and a /clock, like ``ros2 bag play``.

Messages go out as the serialized bytes that were recorded, on publishers whose QoS
follows the recorded ``offered_qos_profiles``. ``replay.rate`` scales time;
``replay.topics`` (empty = all) selects topics. /clock carries the bag's log time.

Never into a live loop: every topic (and /clock) is published under ``replay.namespace``
(default ``/replay``: ``/rhc/pump/infusion_rate`` → ``/replay/rhc/pump/infusion_rate``),
and the node refuses (exit 2, publishers withdrawn) — before the first message and at any
time while it plays — if a loop node (patient, controller, pump, supervisor) runs in a
namespace its topics land in, or listens on any of them (a recorder alone is not a loop:
it may record the replay). Nothing overrides
that: a replay must never write a live loop's records.
"""

from __future__ import annotations

import importlib
import time

import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from fluid_ros import graph
from fluid_ros.io import bag
from fluid_ros.nodes import common as c
from fluid_ros.nodes import process


def _msg_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``, or ParameterError naming it."""
    pkg, sep, name = type_name.partition('/msg/')
    try:
        if not (sep and pkg.isidentifier() and name.isidentifier()):
            raise ValueError('not a pkg/msg/Name type')
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise c.ParameterError(f'replay.bag: message type {type_name!r} cannot be '
                               f'replayed here ({exc})') from None


def _qos(text: str | None) -> QoSProfile:
    prof = (yaml.safe_load(text) or [{}])[0] if text else {}
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(prof.get('depth', 10) or 10),
        reliability=(ReliabilityPolicy.BEST_EFFORT if prof.get('reliability') == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if prof.get('durability') == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


DISCOVERY_S = 3.0     # time to discover the graph before the live-loop check is trusted
SETTLE_S = 0.5        # after the writers matched, before the first message
LIVE_CHECK_S = 0.5    # while playing, how often the live-loop check is repeated [s]


class ReplayNode(Node):
    """Bag → topics at the recorded pace × rate."""

    def __init__(self) -> None:
        super().__init__('replay')
        ro = ParameterDescriptor(read_only=True)
        path = self.declare_parameter('replay.bag', '', ro).value
        self.rate = float(self.declare_parameter('replay.rate', 1.0, ro).value)
        topics = self.declare_parameter('replay.topics', Parameter.Type.STRING_ARRAY, ro).value
        self.wait_s = float(self.declare_parameter('replay.wait_for_subscribers_s', 5.0,
                                                   ro).value)
        prefix = str(self.declare_parameter('replay.namespace', '/replay', ro).value).rstrip('/')
        if not path:
            raise c.ParameterError('replay.bag: name the bag to play')
        if not (0.0 < self.rate <= 1e6):
            raise c.ParameterError(f'replay.rate: must be in (0, 1e6], got {self.rate}')
        wanted = set(topics or [])
        try:
            qos = {t['topic_metadata']['name']: t['topic_metadata']
                   for t in bag.info(path)['topics_with_message_count']}
            self.messages = [m for m in bag.read(path) if not wanted or m.topic in wanted]
        except bag.BagError as exc:
            raise c.ParameterError(f'replay.bag: {exc}') from None
        if not self.messages:
            raise c.ParameterError(f'replay.bag: {path} has no messages on {sorted(wanted)}')
        # What to publish where; the publishers are created only after the live-loop check,
        # so a refused replay never even appears on a live loop's topics.
        self.targets: dict[str, tuple[str, type, QoSProfile]] = {}
        for m in self.messages:
            if m.topic not in self.targets:
                q = qos.get(m.topic, {}).get('offered_qos_profiles')
                self.targets[m.topic] = (prefix + m.topic, _msg_class(m.type),
                                         _qos(yaml.safe_dump(q) if q else None))
        self.clock_name = prefix + c.CLOCK
        self.pubs: dict[str, object] = {}
        self.t0 = self.messages[0].log_time_ns
        self.i = 0
        self.start: float | None = None
        self.matched_at: float | None = None
        self.created = self.last_check = time.monotonic()
        self.done, self.exit_code = Future(), 0
        self.create_timer(0.002, self.tick, clock=c.STEADY)

    def live_loop(self) -> list[str]:
        """Loop nodes in a namespace this replay writes to, or listening on its topics."""
        loop = {graph.PATIENT, graph.PUMP, graph.SUPERVISOR, *graph.CONTROLLER_NODES}
        spaces = {name.rsplit('/', 1)[0] for name, _, _ in self.targets.values()}
        spaces |= {'/'.join(s.split('/')[:2]) for s in spaces}     # /rhc of /rhc/pump
        found = [f"{ns.rstrip('/')}/{n} runs in {ns}"
                 for n, ns in self.get_node_names_and_namespaces()
                 if n in loop and ns in spaces]
        return found + [f'{i.node_namespace.rstrip("/")}/{i.node_name} listens on {name}'
                        for name, _, _ in self.targets.values()
                        for i in self.get_subscriptions_info_by_topic(name)
                        if i.node_name in loop]

    def refused_live(self) -> bool:
        """Refuse (exit 2, publishers withdrawn) if a live loop is there; nothing overrides."""
        live = self.live_loop()
        if not live:
            return False
        self.get_logger().error(f'refusing to replay into a live loop ({live[0]}); '
                                'replay under another namespace (default /replay)')
        for pub in self.pubs.values():
            self.destroy_publisher(pub)
        if self.pubs:
            self.destroy_publisher(self.clock_pub)
        self.exit_code = c.EXIT_BAD_PARAMETERS
        self.done.set_result(False)
        return True

    def loop_appeared(self, now: float) -> bool:
        """While playing, every LIVE_CHECK_S: a loop may start after the replay did."""
        if now - self.last_check < LIVE_CHECK_S:
            return False
        self.last_check = now
        return self.refused_live()

    def tick(self) -> None:
        if self.done.done():
            return
        now = time.monotonic()
        if not self.pubs:                    # first: discovery, and the live-loop check
            if self.refused_live():
                return
            if now - self.created < DISCOVERY_S:
                return
            for topic, (name, cls, qos) in self.targets.items():
                self.pubs[topic] = self.create_publisher(cls, name, qos)
            self.clock_pub = self.create_publisher(Clock, self.clock_name, c.QOS_CLOCK)
            self.created = now
        if self.start is None:               # give subscribers (and /clock's) a moment to match
            if self.refused_live():          # discovery may have been slow: look again
                return
            matched = all(p.get_subscription_count() > 0
                          for p in [*self.pubs.values(), self.clock_pub])
            if not matched and now - self.created < self.wait_s:
                return
            if self.matched_at is None:      # the readers' side of the match needs a moment
                self.matched_at = now
            if matched and now - self.matched_at < SETTLE_S:
                return
            self.start = now
        if self.loop_appeared(now):
            return
        bag_now = self.t0 + int((now - self.start) * self.rate * 1e9)
        while self.i < len(self.messages) and self.messages[self.i].log_time_ns <= bag_now:
            m = self.messages[self.i]
            self.pubs[m.topic].publish(m.data)
            self.i += 1
        msg = Clock()
        t = min(bag_now, self.messages[-1].log_time_ns)
        msg.clock.sec, msg.clock.nanosec = t // 10**9, t % 10**9
        self.clock_pub.publish(msg)
        if self.i >= len(self.messages) and not self.done.done():
            self.create_timer(0.5, lambda: self.done.done() or self.done.set_result(True),
                              clock=c.STEADY)
            self.i += 1                      # set the stop timer once


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros replay --ros-args -p replay.bag:=BAG``."""
    return process.run(ReplayNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
