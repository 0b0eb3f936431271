"""``recorder``: every fluid_ros topic of one loop to a rosbag2 MCAP bag.

Subscribes *raw* (serialized CDR, stored as received — nothing is deserialized
and re-serialized), logs on the node clock (sim time in simulation), takes each
channel's ``offered_qos_profiles`` and ``topic_type_hash`` from the publishers
it discovers. Chunks are closed and flushed every ``recorder.flush_period_s``
(wall) or ``recorder.chunk_bytes``, so a crash loses at most the chunk in
progress; SIGINT/SIGTERM finish the file properly (``last_words``).

With ``recorder.wait_for_loop`` (a loop's recorder) it ends on its own once its patient's
``patient/session_end`` record is in and nothing has arrived on the loop's own topics for
a while: ``DRAIN_COMPLETE_S`` once every per-period record of a lockstep session is in,
``DRAIN_S`` once the patient's are (a paced session, a fault), else ``common.REPAIR_S``,
since a reliable sample lost on its way is repaired only at its writer's next heartbeat
(seen in CI: a bag closed with 50 of 60 step records, the other 10 arriving after it). At
most ``DRAIN_MAX_S`` after the session end, should something keep publishing. A recorder
that is behind (a loaded machine) drains its queue instead of being cut off by the
launcher. ``/diagnostics`` and a stranger's messages do not count: diagnostics is shared by
every loop and each node's 1 Hz heartbeat goes on until the launcher stops it.

Several sessions (``graph.sessions_file``, run/sessions.py): ``recorder.output_dir`` holds a
bag per session, ``session-00000``, ... (each self-describing: the session's parameters, as
a single session's). On the patient's ``session/start`` of the next one the recorder closes
the last one's bag once everything of that session is in (every per-period record and the
pump's report at its end; else the drain's quiet, never cut short: the patient waits for
the answer), opens the next, records the start
there and answers ``recorder/session_ready``. Log times are the loop's sim time: session
n's from its t0 (run/sessions.py).

A loop's recorder files what a stranger writes on the loop's topics apart: a message whose
writer the graph names as anyone but the topic's loop node (``LOOP_WRITERS``; the true BV:
the patient) is recorded on ``/<ns>/foreign/<topic>`` (kept as evidence, never read as the
loop's records) and is an intrusion. A writer the graph has not named yet is taken for the
loop's: the loop's own writers are named before the session starts (the start-up chain),
a stranger's first messages may slip in before the graph names it.
"""
# Over 300 lines: one writer's life: matching, queue, drain, session bags, in order.

from __future__ import annotations

import copy
import time
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.task import Future
from std_msgs.msg import Float64, String

from fluid_ros import graph
from fluid_ros.io import bag, record_schema, run_bag
from fluid_ros.nodes import common as c
from fluid_ros.nodes import guarded, process, type_supports
from fluid_ros.pump.authority import UNKNOWN_NODE
from fluid_ros.run import sessions

_CLASSES = {graph.F64: Float64, graph.STR: String,
            'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray, **type_supports.RECORDS}
TOPICS: tuple[tuple[str, type], ...] = tuple((t.name, _CLASSES[t.type_name])
                                             for t in graph.TOPICS)

# (topic, its writer nodes) of every topic the loop's own nodes write, bar the true BV (the
# recorder subscribes it last: the chain's signal). Each controller writes every controller
# topic (nodes/controller.py), so the loop's one controller, whichever it is, must match.
LOOP_WRITERS: tuple[tuple[str, tuple[str, ...]], ...] = tuple(
    (t.name, graph.CONTROLLER_NODES if set(t.publishers) & set(graph.CONTROLLER_NODES)
     else t.publishers) for t in graph.TOPICS
    if t.name != c.TRUE_BV and t.publishers
    and set(t.publishers) <= {graph.PATIENT, graph.PUMP, *graph.CONTROLLER_NODES})


def loop_writers(params: Mapping[str, Any],
                 controller: str = '') -> tuple[tuple[str, tuple[str, ...]], ...]:
    """LOOP_WRITERS of one loop: its sensor's topics, its controller's.

    Of an outside controller (graph.EXTERNAL_CONTROLLER) only the command, which it must
    write (msg_docs/controller_contract.md); one that never answers a session's start
    fails the patient's handshake, not the recorder's start.
    """
    unused = graph.unused_topics(params)
    if controller == graph.EXTERNAL_CONTROLLER:
        unused |= {t.name for t in graph.TOPICS if t.name != graph.COMMAND
                   and set(t.publishers) & set(graph.CONTROLLER_NODES)}
    return tuple(w for w in LOOP_WRITERS if w[0] not in unused)

TICK_S = 0.05      # the recorder's tick (arming, draining, flushing) [s]
# quiet time on the loop's topics after the session end, then finish (module docstring)
DRAIN_COMPLETE_S = 0.1   # every per-period record is in (complete())
DRAIN_S = 0.5            # the patient's records are in (patient_complete())
DRAIN_MAX_S = 8.0  # or this long after the end, whatever traffic goes on (> REPAIR_S)
_POLICY = {1: 'reliable', 2: 'best_effort'}
_DURABILITY = {1: 'transient_local', 2: 'volatile'}
_HISTORY = {1: 'keep_last', 2: 'keep_all'}


def _type_name(cls: type) -> str:
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def offered_qos(qos: QoSProfile) -> str:
    """rosbag2's YAML for one offered QoS profile."""
    return bag.qos_yaml(_POLICY.get(int(qos.reliability), 'reliable'),
                        _DURABILITY.get(int(qos.durability), 'volatile'), int(qos.depth),
                        _HISTORY.get(int(qos.history), 'keep_last'))


class RecorderNode(guarded.Guarded, Node):
    """Raw subscriptions → bag.BagWriter.

    Guarded (guarded.Guarded): its parameters are sealed while it runs, and with
    ``use_sim_time`` its log times follow the loop's patient only. Alarms go to its log
    (a recorder publishes nothing of its own: what it records is the loop's).
    """

    def __init__(self, context: Context | None = None) -> None:
        super().__init__('recorder', context=context)
        ro = ParameterDescriptor(read_only=True)
        out = self.declare_parameter('recorder.output_dir', '', ro).value
        chunk = self.declare_parameter('recorder.chunk_bytes', 64 * 1024, ro).value
        period = self.declare_parameter('recorder.flush_period_s', 1.0, ro).value
        params_file = self.declare_parameter('recorder.params_file', '', ro).value
        controller = self.declare_parameter('recorder.controller', '', ro).value  # its node
        # True: wait for the loop's patient/controller/pump before subscribing the true BV
        # (the start-up chain); False: everything at once (e.g. recording a replay).
        self.wait_for_loop = bool(self.declare_parameter('recorder.wait_for_loop', True,
                                                         ro).value)
        if not out:
            raise c.ParameterError('recorder.output_dir: must name the bag directory to create')
        from fluid_ros.run import scenarios, schema
        loop_params = scenarios.load_file(params_file) if params_file else schema.validate({})
        self.loop_writers = loop_writers(loop_params, controller)
        self.params = loop_params               # (guarded.Guarded.session_start)
        self.bag_args = (int(chunk), float(period))
        # several sessions: a bag per session in ``out`` (module docstring)
        self.sessions = sessions.load(loop_params['graph.sessions_file'], loop_params) \
            if loop_params['graph.sessions_file'] else None
        self.session_no, self.next_start, self.out = 0, None, out
        first = self.sessions[0].params if self.sessions else loop_params if params_file else None
        self.open_bag(out if self.sessions is None else f'{out}/{sessions.bag_name(0)}', first)
        self.done, self.exit_code = Future(), 0
        self._session_end, self._session_start = (self.resolve_topic_name(t) for t in (
            graph.SESSION_END, graph.SESSION_START))
        self.arrived, self.quiet_ticks = False, 0       # loop messages taken; quiet ticks (tick)
        self._types: dict[str, str] = {}
        self._subs: dict[str, object] = {}
        for rel, cls in TOPICS:
            if rel != c.TRUE_BV or not self.wait_for_loop:
                self.subscribe(rel, cls)
        self.armed = not self.wait_for_loop
        self.ready_due = self.started = False
        if self.sessions is not None:
            self.pub_ready = self.create_publisher(Float64, graph.RECORDER_READY, c.QOS_DATA)
        self.create_timer(TICK_S, self.tick, clock=c.STEADY)
        self.guard(params_file)

    def open_bag(self, path: str, params: Mapping[str, Any] | None) -> None:
        """The bag at ``path``, self-describing with ``params`` (a session's: as a single one)."""
        try:
            self.writer = bag.BagWriter(path, chunk_bytes=self.bag_args[0],
                                        flush_period_s=self.bag_args[1],
                                        defer_flush=True)   # fsync from the timer, not here
        except bag.BagError as exc:
            raise c.ParameterError(f'recorder.output_dir: {exc}') from None
        self.expected_periods: int | None = None    # n periods of a lockstep session
        if params is not None:
            self.writer.add_record('fluid_ros', run_bag.params_record(
                {**params, 'graph.sessions_file': ''}))
            if params['graph.mode'] == 'lockstep':     # one record per period, exactly
                self.expected_periods = round(params['scenario.duration_min']
                                              / params['scenario.control_period_min'])
        self.session_ended, self.session_ended_at = False, 0.0
        self.end_steps: int | None = None         # the patient's step records, by its end
        self.period_min = (params or self.params)['scenario.control_period_min']

    def on_session_start(self, data: bytes, t: int, sent_ns: int | None) -> bool:
        """The patient's start of a session: held for the next bag; True if taken."""
        from rclpy.serialization import deserialize_message
        start = self.session_start(deserialize_message(data, String).data,
                                   self.session_no + 1 if self.started else 0)
        if start is None:
            return False                        # recorded as it is, in the open bag
        if start.session == 0:
            self.started = self.ready_due = True    # into the open bag; ready when armed
            return False
        self.next_start = (start.session, data, t, sent_ns)
        return True

    def rotate(self) -> None:
        """Close the finished session's bag, open the next one's with its start; ready."""
        n, data, t, sent_ns = self.next_start
        self.next_start = None
        try:
            self.writer.close()
            self.session_no = n
            self.open_bag(f'{self.out}/{sessions.bag_name(n)}', self.sessions[n].params)
        except (bag.BagError, c.ParameterError) as exc:   # e.g. disk full: stop, loudly
            self.get_logger().fatal(str(exc))
            self.exit_code = c.EXIT_FAULT
            self.done.set_result(False)
            return
        self.record(self._session_start, data, t, sent_ns)
        self.pub_ready.publish(Float64(data=float(n)))
        self.get_logger().info(f'session {n}: recording in {self.out}/{sessions.bag_name(n)}')

    def guard(self, params_file: str) -> None:
        """Sealed parameters, the patient's clock only, a stranger's messages filed apart.

        A loop's recorder follows the loop's clock from its patient only and files what a
        stranger writes on the loop's topics apart (:meth:`filed_under`). Recording a
        replay (``recorder.wait_for_loop`` false), the replay's /clock is followed, as rclpy
        does, and every writer is recorded as it comes.
        """
        # a loop's topics → the nodes whose messages on them are the loop's
        self._loop_writers: dict[str, set[str]] = {} if not self.wait_for_loop else {
            self.resolve_topic_name(t): set(who)
            for t, who in LOOP_WRITERS + ((c.TRUE_BV, (graph.PATIENT,)),)}
        self._own: set[bytes] = set()
        self._foreign: set[bytes] = set()
        self._foreign_topics: set[str] = set()
        self.add_on_set_parameters_callback(
            lambda changes: self.refuse_parameter_changes(changes) if self._sealed
            else SetParametersResult(successful=True))
        if self.get_parameter('use_sim_time').value and self.wait_for_loop:
            from fluid_ros.run import scenarios, schema
            self.follow_the_patients_clock(scenarios.load_file(params_file) if params_file
                                           else schema.validate({}))

    def diagnose(self, level: bytes, message: str, **values: object) -> None:
        """An alarm: to the log (the recorder publishes no diagnostics of its own)."""
        log = self.get_logger()
        (log.error if level == c.ERROR else log.warning if level == c.WARN else log.info)(
            message + ''.join(f' {k}={v}' for k, v in values.items()))

    def subscribe(self, rel: str, cls: type) -> None:
        name = self.resolve_topic_name(rel)
        self._types[name] = _type_name(cls)
        qos = copy.copy(c.QOS_DIAG if rel == c.DIAGNOSTICS else c.QOS_DATA)
        # KEEP_ALL: a keep-last reader drops the oldest samples when this executor falls
        # more than ``depth`` behind (an fsync, a starved CPU) — seen in CI as lost step
        # records. The middleware thread queues them for us instead, and a full queue
        # holds a reliable writer back rather than losing samples.
        qos.history = HistoryPolicy.KEEP_ALL
        self._subs[rel] = self.create_subscription(
            cls, name, lambda data, info, n=name: self.on_message(
                self.filed_under(n, info), data, info.get('source_timestamp')), qos, raw=True)

    def filed_under(self, topic: str, info: dict) -> str:
        """The topic a message is recorded on: its own, or ``/<ns>/foreign/…`` (a stranger's)."""
        expected = self._loop_writers.get(topic)
        gid, _ = guarded.sender(info)
        if expected is None or gid is None or gid in self._own:
            return topic
        foreign = f"{self.get_namespace().rstrip('/')}/foreign/{topic.split('/', 2)[-1]}"
        if gid not in self._foreign:
            w = next((w for w in guarded.writers(self, topic) if w.gid == gid), None)
            if w is None or w.node_name == UNKNOWN_NODE:
                return topic                  # not named yet: the loop's (module docstring)
            if w.node_name in expected and w.namespace == self.get_namespace():
                self._own.add(gid)
                return topic
            self._foreign.add(gid)
            self._foreign_topics.add(foreign)
            self._types[foreign] = self._types[topic]
            self.intrusion(f"{w.namespace.rstrip('/')}/{w.node_name} writes on {topic}: "
                           f'recorded apart, on {foreign}')
        return foreign

    def arm(self) -> None:
        """Subscribe the true BV once the loop's writers are matched (common.py chain).

        Every topic a loop node writes, not only those the chain's nodes act on: DDS
        discovers each writer on its own, and one matched after the session started has
        lost what it wrote before (seen in CI under a rogue's flood: a bag with the first
        3 of 180 decisions missing).
        """
        if all(c.peer_matched(self, self._subs[t], t, who) for t, who in self.loop_writers) \
                and self._subs[c.DIAGNOSTICS].get_publisher_count() >= 3:
            self.subscribe(c.TRUE_BV, Float64)
            self.armed = True

    def on_message(self, topic: str, data: bytes, sent_ns: int | None = None) -> None:
        """Record one message: log time the loop's sim clock, publish time its send time.

        The send time is the writer's wall clock (the DDS source timestamp), as rosbag2
        records it. The next session's start is held for its own bag (:meth:`rotate`).
        """
        if self.done.done():
            return
        t = self.get_clock().now().nanoseconds
        if self.sessions is not None and self.next_start is None and \
                topic == self._session_start and self.on_session_start(data, t, sent_ns):
            if self.complete(ended=True):
                self.rotate()                   # all of the last session is in already
            return
        self.record(topic, data, t, sent_ns)
        if self.next_start is not None and self.complete(ended=True):
            self.rotate()                       # the last of the last session came in

    def record(self, topic: str, data: bytes, t: int, sent_ns: int | None) -> None:
        """Write one message to the open bag (a write error stops the recorder, loudly)."""
        if topic not in self.writer.topics:
            infos = self.get_publishers_info_by_topic(topic)
            qos = offered_qos(infos[0].qos_profile) if infos else None
            thash = str(getattr(infos[0], 'topic_type_hash', '')) if infos else ''
            self.writer.add_topic(topic, self._types[topic], qos, thash)
        try:
            self.writer.write(topic, data, t, sent_ns or None)
        except bag.BagError as exc:                # e.g. disk full: stop cleanly, loudly
            self.get_logger().fatal(str(exc))
            self.exit_code = c.EXIT_FAULT
            self.done.set_result(False)
            return
        if topic != c.DIAGNOSTICS and topic not in self._foreign_topics:
            self.arrived = True
        if self.wait_for_loop and not self.session_ended and topic == self._session_end:
            self.session_ended, self.session_ended_at = True, time.monotonic()
            self.end_steps = self.steps_at_end(data)

    def tick(self) -> None:
        """Arm when ready; keep the crash-loss bound even when no messages arrive."""
        if not self.armed:
            self.arm()
        now = time.monotonic()
        # quiet = ticks in a row with nothing taken in between: time this executor spent
        # blocked (an fsync in maybe_flush) is not quiet, since nothing could be taken then
        # (wall time since the last message was, and a recorder that came back from a slow
        # fsync finished with the last periods still queued: 49 of 60 step records)
        self.quiet_ticks = 0 if self.arrived else self.quiet_ticks + 1
        self.arrived = False
        quiet = self.quiet_ticks * TICK_S
        if self.ready_due and self.armed:
            self.ready_due = False
            self.pub_ready.publish(Float64(data=0.0))
        drained = self.session_ended and not self.done.done() and quiet > (
            DRAIN_COMPLETE_S if self.complete() else DRAIN_S if self.patient_complete()
            else c.REPAIR_S)
        if self.next_start is not None and (drained or self.complete(ended=True)):
            self.rotate()             # never cut short: the patient waits for the answer
        elif self.next_start is None and (self.sessions is None or
                                          self.session_no + 1 == len(self.sessions)) and (
                drained or self.session_ended and now - self.session_ended_at > DRAIN_MAX_S):
            self.get_logger().info('session end recorded and the queue drained: finishing')
            self.done.set_result(True)
        if not self.done.done():
            try:
                self.writer.maybe_flush()
            except bag.BagError as exc:
                self.get_logger().fatal(str(exc))
                self.exit_code = c.EXIT_FAULT
                self.done.set_result(False)

    def complete(self, ended: bool = False) -> bool:
        """Everything a lockstep session of n periods sends once per period is in.

        The patient's step record and true BV (n + 1: the final one), the controller's
        command and decision, the pump's rate and volume reports; with ``ended``, the
        session end and the pump's report at it too. Only then may the drain be that short;
        a session that lost any (a fault), and every paced session (its pump reports at its
        own rate, so counts prove nothing), waits longer (:meth:`tick`).
        """
        n = self.expected_periods
        if n is None or (ended and not self.session_ended):
            return False
        need = {graph.STEP: n, graph.TRUE_BV: n + 1, graph.COMMAND: n,
                graph.DELIVERED: n + ended, graph.INFUSED: n + ended}
        if graph.DECISION in {t for t, _ in self.loop_writers}:
            need[graph.DECISION] = n          # an outside controller need not decide aloud
        topics = self.writer.topics
        for rel, count in need.items():
            name = self.resolve_topic_name(rel)
            if name not in topics or topics[name].count < count:
                return False
        return True

    def steps_at_end(self, data: bytes) -> int | None:
        """The step records the patient sent, by its session end (t_end / Δ); None: unreadable."""
        from rclpy.serialization import deserialize_message
        try:
            msg = deserialize_message(data, _CLASSES[graph.END_MSG])
            t_end = record_schema.parse_record(msg, record_schema.END_FIELDS)['t_min']
            return round(t_end / self.period_min)
        except (ValueError, KeyError, TypeError):
            return None

    def patient_complete(self) -> bool:
        """The patient's step records of the session are all in (as many as its end says)."""
        step = self.writer.topics.get(self.resolve_topic_name(graph.STEP))
        return self.end_steps is not None and (step.count if step else 0) >= self.end_steps

    def last_words(self) -> None:
        try:
            self.writer.close()
        except bag.BagError as exc:
            self.get_logger().fatal(str(exc))


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros recorder --ros-args -p recorder.output_dir:=DIR``."""
    return process.run(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
