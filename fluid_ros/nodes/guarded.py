"""Inputs that obey one writer, and what every node does against strangers on the domain.

An *intrusion* (:meth:`Guarded.intrusion`) is anything from outside the loop that tried
to change it (a parameter, a lifecycle transition, a foreign command, clock or report
writer): refused, an ERROR alarm naming what was attempted, and the process then exits
with ``common.EXIT_INTRUSION``, so a launch that saw an attack never reports success.
Every parameter, rclpy's own included (``use_sim_time``), is read-only once the node
spins (:meth:`Guarded.seal`); the target BV changes at run time only through
``controller/target_request`` from the configured clinician writer.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from fluid_ros import graph
from fluid_ros.nodes.common import CLOCK, ERROR, QOS_DATA, STEADY, WARN
from fluid_ros.pump.authority import UNKNOWN_NODE, CommandAuthority, Verdict, Writer
from fluid_ros.pump.sim_clock import ClockGuard


def sender(info: dict[str, Any]) -> tuple[bytes | None, int | None]:
    """(writer GID, DDS publication sequence number) of a message, from rclpy's MessageInfo."""
    gid = info.get('publisher_gid')
    return (bytes(gid['data']) if gid else None), info.get('publication_sequence_number')


def writers(node: Node, topic: str) -> list[Writer]:
    """The publishers on ``topic`` as the command authority sees them (name, ns, GID)."""
    return [Writer(i.node_name, i.node_namespace, bytes(i.endpoint_gid))
            for i in node.get_publishers_info_by_topic(node.resolve_topic_name(topic))]


UNNAMED = 'not discovered yet'      # writer_name's answer for a writer the graph has not named


def writer_name(node: Node, topic: str, gid: bytes | None) -> str:
    """The graph's name (``/ns/node``) for writer ``gid`` on ``topic``, if it has one yet."""
    for w in writers(node, topic):
        if w.gid == gid and w.node_name != UNKNOWN_NODE:
            return f"{w.namespace.rstrip('/')}/{w.node_name}"
    return UNNAMED


# How long a message from a writer the graph has not named yet is held for its verdict
# (authority.py) [s, steady clock]: naming lags DDS matching by ~0.1 s, by 1 s and more on
# a loaded 2-core machine.
HOLD_S = 2.0
HELD_MAX = 100             # held messages per input (the newest kept)
OBSERVE_S = 0.25           # GuardedInput.tick: how often the graph is looked at when idle [s]


class GuardedInput:
    """A subscription that obeys one writer only: ``source`` of the node's namespace.

    The writer is locked and every message judged by ``authority.CommandAuthority`` (one
    locked DDS writer, rising sequence numbers). A message whose writer the graph has not
    named yet is held (at most ``hold_s``, in arrival order) and judged again on
    :meth:`tick` and before the next message, so none is lost to that race and none is
    delivered out of order. A refused message never reaches ``callback`` (``on_refused``
    hears of every one, with the reason); each violation
    is reported once per writer and kind: an intrusion (:meth:`Guarded.intrusion`), except a
    writer still unnamed when no source is locked yet (start-up under load: an ERROR).
    """

    def __init__(self, node: Guarded, msg_type: Any, topic: str, source: str,
                 callback: Callable[[Any, bytes | None], None], qos: QoSProfile,
                 label: str, hold_s: float = HOLD_S,
                 on_refused: Callable[[Any, str], None] | None = None, **options: Any) -> None:
        self.node, self.topic, self.label, self.hold_s = node, topic, label, hold_s
        self.callback, self.on_refused = callback, on_refused
        self.authority = CommandAuthority(source, node.get_namespace())
        self.held: list[tuple[Any, bytes | None, int | None, float]] = []
        self._observed_at = -float('inf')
        self.sub = node.create_subscription(msg_type, topic, self._on_message, qos, **options)

    def _on_message(self, msg: Any, info: dict[str, Any]) -> None:
        if self.authority.locked is None or self.held:
            self.observe()
            self.judge_held()
        gid, seq = sender(info)
        self.judge(msg, gid, seq, time.monotonic())

    def observe(self) -> None:
        """Show the topic's writers to the authority (lock; an intrusion per stranger)."""
        self._observed_at = time.monotonic()
        for alarm in self.authority.observe(writers(self.node, self.topic)):
            self.node.intrusion(f'{self.label}: {alarm}')

    def judge(self, msg: Any, gid: bytes | None, seq: int | None, t_arrived: float) -> bool:
        """The verdict on one message: delivered (True), held, or refused."""
        verdict = self.authority.check(gid, seq)
        if verdict.pending:
            if time.monotonic() - t_arrived < self.hold_s:
                self.held.append((msg, gid, seq, t_arrived))
                del self.held[:-HELD_MAX]
                return False
            verdict = self.authority.give_up(gid, self.hold_s)
        if not verdict.accepted:
            self.refused(verdict, gid, msg)
            return False
        self.callback(msg, gid)
        return True

    def refused(self, verdict: Verdict, gid: bytes | None, msg: Any) -> None:
        if self.on_refused is not None:
            self.on_refused(msg, verdict.reason)
        if not verdict.alarm:
            return
        text = f'{self.label}: {verdict.reason} (writer {self.writer_name(gid)}); ignored'
        data = getattr(msg, 'data', None)
        values = {'ignored': self.authority.ignored}
        if isinstance(data, float):
            values['data'] = repr(data)
        if self.authority.locked is None and gid not in self.authority.named:
            self.node.diagnose(ERROR, text, **values)     # start-up race, not attributable
        else:
            self.node.intrusion(text, **values)

    def judge_held(self) -> None:
        held, self.held = self.held, []
        for msg, gid, seq, t in held:
            self.judge(msg, gid, seq, t)

    def tick(self) -> None:
        """Judge what is held, the writers looked at again (call it from a timer).

        Without held messages the graph is looked at every OBSERVE_S only: a stranger that
        sends is refused by its message anyway; this finds one that never does (e.g. an
        incompatible QoS that DDS never matches).
        """
        now = time.monotonic()
        if self.held or now - self._observed_at >= OBSERVE_S:
            self.observe()
            self.judge_held()

    def writer_name(self, gid: bytes | None) -> str:
        """The graph's name for a writer of this input (:func:`writer_name`)."""
        return writer_name(self.node, self.topic, gid)

    def release(self) -> None:
        """Forget the lock and what is held (e.g. the pump was deactivated)."""
        self.authority.release()
        self.held.clear()


class Guarded:
    """What every fluid_ros node does against strangers on the domain (mixed into a Node).

    Its parameters are sealed once it spins (:meth:`seal`: every change refused as an
    intrusion); with ``use_sim_time`` it follows the loop's clock from the patient only
    (:meth:`follow_the_patients_clock`); :meth:`intrusion` raises the alarm. The node
    provides ``diagnose(level, message, **values)``.
    """

    intrusions = 0
    _sealed = False
    clock_input: 'GuardedInput | None' = None
    clock_readings = 0                           # followed sim-clock readings (health)

    def seal(self) -> None:
        """From now on every parameter change is refused (process.run: before spinning)."""
        self._sealed = True
        heartbeat = getattr(self, '_heartbeat', None)
        if heartbeat is not None:
            heartbeat()        # the first status at once: a node may live less than a period

    def refuse_parameter_changes(self, changes: list[Parameter]) -> SetParametersResult:
        what = ', '.join(f'{p.name}={p.value!r}' for p in changes)
        self.intrusion(f'parameter change {what} (parameters are fixed while running)')
        return SetParametersResult(successful=False, reason='fluid_ros: parameters are '
                                   'read-only while running (refused, alarm raised)')

    def intrusion(self, message: str, **values: Any) -> None:
        """Something outside the loop tried to change it: refused; ERROR; the run fails."""
        self.intrusions += 1
        self.diagnose(ERROR, f'intrusion refused: {message}', intrusions=self.intrusions,
                      **values)

    def follow_the_patients_clock(self, params: dict[str, Any]) -> None:
        """use_sim_time: follow ``/clock`` (the loop's, remapped) from the patient only.

        rclpy's TimeSource follows any writer of /clock: its subscription is replaced by a
        :class:`GuardedInput` locked to the loop's patient, whose readings also pass the
        progression checks of ``sim_clock.ClockGuard`` (``graph.mode``, the control period,
        ``graph.real_time_factor`` of ``params``) before they reach the node's clock
        (TimeSource.clock_callback, which sets every clock attached to it).
        """
        from rosgraph_msgs.msg import Clock as ClockMsg
        self._clock_guard = ClockGuard(params['graph.mode'],
                                       params['scenario.control_period_min'] * 60.0,
                                       params['graph.real_time_factor'])
        self._time_source.detach_node()          # rclpy's unguarded /clock subscription
        self.clock_input = GuardedInput(self, ClockMsg, CLOCK, graph.PATIENT, self._on_clock,
                                        QOS_DATA, 'clock authority')
        self.create_timer(0.05, self.clock_input.tick, clock=STEADY)

    def clock_ready(self) -> bool:
        """Whether the patient's clock writer is named and matched (True without sim time).

        A link of the start-up chain (pump, controller): a clock reading from a writer the
        graph has not named yet is held, so a node that started before would act on no
        sim time at first.
        """
        if self.clock_input is None:
            return True
        ns = self.get_namespace()
        return self.clock_input.sub.get_publisher_count() > 0 and any(
            w.node_name == graph.PATIENT and w.namespace == ns for w in writers(self, CLOCK))

    def _on_clock(self, msg: Any, gid: bytes | None) -> None:
        t_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        why = self._clock_guard.admit(t_s, time.monotonic())
        if why is None:
            self._time_source.clock_callback(msg)
            self.clock_readings += 1
        else:
            self.clock_refused(why)

    def session_start(self, text: str, expected: int) -> Any:
        """A ``session/start`` (run/sessions.py) for session ``expected``, or None (reported)."""
        from fluid_ros.run import sessions
        try:
            start = sessions.parse_start(text, self.params)
        except ValueError as exc:
            self.diagnose(ERROR, f'unusable session start ({exc}): ignored')
            return None
        if start.session != expected:
            self.diagnose(WARN, f'session start {start.session} out of order (expected '
                          f'{expected}): ignored')
            return None
        return start

    def clock_refused(self, why: str) -> None:
        """The patient's reading failed the progression checks (ClockGuard): not followed."""
        self.diagnose(ERROR, f'clock authority: {why}; reading refused, sim time held')
