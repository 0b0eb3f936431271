"""What every fluid_ros node shares: QoS, topic names, parameters, diagnostics, main().

Parameters are declared from ``fluid_ros.run.schema.SCHEMA`` (one schema for the
simulator and the graph) with descriptors carrying unit, range and provenance.
Every parameter, rclpy's own included (``use_sim_time``), is read-only once the node
spins (:meth:`FluidNode.seal`): the core objects are built from them at start-up, and a
remote ``set_parameters`` is refused as an intrusion. The target BV changes at run time
only through ``controller/target_request`` from the configured clinician writer.

An *intrusion* (:meth:`FluidNode.intrusion`) is anything from outside the loop that tried
to change it (a parameter, a lifecycle transition, a foreign command, clock or report
writer): refused, an ERROR alarm naming what was attempted, and the process then exits
with ``EXIT_INTRUSION``, so a launch that saw an attack never reports success.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Iterable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.pump.authority import UNKNOWN_NODE, CommandAuthority, Verdict, Writer
from fluid_ros.pump.sim_clock import ClockGuard
from fluid_ros.run import schema

# Start-up is a readiness chain, so no sample is published before the reader that must act
# on it is matched (see ``FluidNode.peer_matched``): the patient subscribes
# pump/infusion_rate → the pump, once the patient is matched, subscribes the command → the
# controller, once the pump is matched on its command, subscribes the measurement → the
# patient, once the controller (and, with a recorder, the recorder) is matched, starts.
# The recorder subscribes the true BV last, once it has matched every writer of the loop's
# nodes (each topic's own: DDS discovers each writer on its own, nodes/recorder.py); and
# with a recorder, each link waits until its own writers have matched the recorder's
# readers too (``FluidNode.recorder_matched``: the two ends of a match are separate).
# With sim time, the pump and the controller also wait until the patient's clock writer is
# named and matched (``Guarded.clock_ready``): its readings are followed from that one
# writer only, and one from a writer not yet named is held; and the patient starts only
# once its own clock and session-end writers have matched those readers (the two ends of a
# match are separate, and a volatile reading sent before is never delivered).

# Topic contract (msg_docs/topics.md), from the one table in fluid_ros.graph.
MEASURED_BV, TRUE_BV, HEMORRHAGE = graph.MEASURED_BV, graph.TRUE_BV, graph.HEMORRHAGE
COMMAND, TARGET, DELIVERED, INFUSED = graph.COMMAND, graph.TARGET, graph.DELIVERED, graph.INFUSED
PLAN, ESTIMATE, DIAGNOSTICS, CLOCK = graph.PLAN, graph.ESTIMATE, graph.DIAGNOSTICS, graph.CLOCK
STEP, SESSION_END, DECISION = graph.STEP, graph.SESSION_END, graph.DECISION
# A reliable sample lost on its way (a datagram dropped while the machine is starved) is
# repaired only at its writer's next heartbeat, every 3 s in Fast DDS (the profile keeps the
# default: graph/loopback.fastdds.xml): the longest a loop waits for what may still come [s]
REPAIR_S = 3.5
HEALTH_PERIOD_S = 1.0      # /diagnostics heartbeat (diagnostic_updater's default period)


def qos_profile(q: graph.Qos) -> QoSProfile:
    """The rclpy profile of one of graph.py's QoS rows."""
    prof = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=q.depth,
                      reliability=(ReliabilityPolicy.RELIABLE if q.reliability == 'reliable'
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL
                                  if q.durability == 'transient_local'
                                  else DurabilityPolicy.VOLATILE))
    if q.lease_s is not None:
        prof.liveliness = LivelinessPolicy.AUTOMATIC
        prof.liveliness_lease_duration = Duration(nanoseconds=int(q.lease_s * 1e9))
    return prof


QOS_DATA = qos_profile(graph.QOS_DATA)
QOS_COMMAND = qos_profile(graph.QOS_COMMAND)
QOS_CLOCK = qos_profile(graph.QOS_CLOCK)
QOS_DIAG = qos_profile(graph.QOS_DIAG)

ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service',
                            'start_parameter_event_publisher'})
EXIT_BAD_PARAMETERS = 2
STEADY = Clock(clock_type=ClockType.STEADY_TIME)
EXIT_FAULT = 3
EXIT_INTRUSION = 4      # the node refused an intrusion during the run (FluidNode.intrusion)


def _descriptor(spec: schema.ParamSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(
        name=spec.name,
        description=f'{spec.description} [{spec.unit}] ({spec.provenance})',
        read_only=spec.read_only)
    if spec.kind is float and spec.lo is not None and spec.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    elif spec.kind is int and spec.lo is not None and spec.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return d


def peer_matched(node: Node, endpoint: Any, topic: str, peers: Iterable[str]) -> bool:
    """Whether a named peer is on ``topic`` and every endpoint there is matched.

    True when a node named in ``peers`` (this namespace) has an endpoint on ``topic``
    and every endpoint discovered there is matched with ``endpoint`` (a publisher or
    subscription of ``node``).

    Discovery (graph) and matching (DDS) are separate; requiring both makes sure the
    one reader that has to act on the first sample will get it.
    """
    full = node.resolve_topic_name(topic)
    if hasattr(endpoint, 'get_subscription_count'):
        infos, matched = node.get_subscriptions_info_by_topic(full), \
            endpoint.get_subscription_count()
    else:
        infos, matched = node.get_publishers_info_by_topic(full), \
            endpoint.get_publisher_count()
    ns = node.get_namespace()
    return matched >= len(infos) and any(
        i.node_name in set(peers) and i.node_namespace == ns for i in infos)



def sender(info: dict[str, Any]) -> tuple[bytes | None, int | None]:
    """(writer GID, DDS publication sequence number) of a message, from rclpy's MessageInfo."""
    gid = info.get('publisher_gid')
    return (bytes(gid['data']) if gid else None), info.get('publication_sequence_number')


def writers(node: Node, topic: str) -> list[Writer]:
    """The publishers on ``topic`` as the command authority sees them (name, ns, GID)."""
    return [Writer(i.node_name, i.node_namespace, bytes(i.endpoint_gid))
            for i in node.get_publishers_info_by_topic(node.resolve_topic_name(topic))]


def writer_name(node: Node, topic: str, gid: bytes | None) -> str:
    """The graph's name (``/ns/node``) for writer ``gid`` on ``topic``, if it has one yet."""
    for w in writers(node, topic):
        if w.gid == gid and w.node_name != UNKNOWN_NODE:
            return f"{w.namespace.rstrip('/')}/{w.node_name}"
    return 'not discovered yet'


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
    is reported once per writer and kind: an intrusion (``FluidNode.intrusion``), except a
    writer still unnamed when no source is locked yet (start-up under load: an ERROR).
    """

    def __init__(self, node: 'FluidNode', msg_type: Any, topic: str, source: str,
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
        """From now on every parameter change is refused (common.run: before spinning)."""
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


class FluidNode(Guarded, Node):
    """Base node: schema parameters, validation on set, diagnostics.

    /diagnostics in the diagnostic_updater style: one status per node task, named
    ``"<loop>/<node>: <task>"``, published at ``HEALTH_PERIOD_S`` with the worst event of
    the period (or the node's :meth:`health`), and at once when something goes wrong
    (its ``force_update``). Run data (records) never travel here: see records.py.
    """

    task = 'node'

    def __init__(self, name: str, groups: Iterable[str],
                 extra_names: Iterable[str] = (), **node_options: Any) -> None:
        super().__init__(name, **node_options)
        groups = tuple(groups)
        self.specs = [s for s in schema.SCHEMA if s.name.split('.')[0] in groups]
        values: dict[str, Any] = {}
        for spec in self.specs:
            try:
                if spec.kind is list:
                    p = self.declare_parameter(spec.name, Parameter.Type.DOUBLE_ARRAY,
                                               _descriptor(spec))
                else:
                    p = self.declare_parameter(spec.name, spec.default, _descriptor(spec))
            except (InvalidParameterValueException, InvalidParameterTypeException,
                    ParameterException) as exc:
                raise ParameterError(f'{spec.name}: {exc}') from None
            v = p.value
            if spec.kind is list:
                v = [] if v is None else list(v)
            values[spec.name] = v
        self._check_overrides(extra_names)
        self.params = schema.validate(values)     # cross-field rules, clear errors
        self.add_on_set_parameters_callback(self._on_set)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, QOS_DIAG)
        self._diag_name = f'{self.get_namespace().rstrip("/")}/{name}'.lstrip('/') + \
            f': {self.task}'
        self.hardware_id = self.get_fully_qualified_name()
        # what this loop's recorder records (all but the shared /diagnostics), resolved once
        self._recorded = frozenset(self.resolve_topic_name(t.name) for t in graph.TOPICS
                                   if t.name != DIAGNOSTICS)
        self._worst: tuple[bytes, str] | None = None        # worst event since the heartbeat
        self._events = 0
        self._standing: tuple[bytes, str] | None = None
        self.steady_timer(HEALTH_PERIOD_S, self._heartbeat)
        if self.get_parameter('use_sim_time').value and name != graph.PATIENT:
            self.follow_the_patients_clock(self.params)

    def _check_overrides(self, extra_names: Iterable[str]) -> None:
        """Every value the parameter file gives must be known and valid, even for other nodes.

        rclpy silently ignores overrides for undeclared names, which would hide a typo
        in a scenario file; the overrides are read from rclpy's node internals.
        """
        declared = {s.name for s in self.specs} | set(extra_names)
        for name, param in getattr(self, '_parameter_overrides', {}).items():
            if name.startswith('qos_overrides.'):
                # refused rather than silently ignored: the QoS of every topic is part of the
                # safety contract (msg_docs/topics.md; e.g. the command's liveliness lease)
                raise ParameterError(f'{name}: QoS overrides are not supported by fluid_ros '
                                     'nodes (the QoS is fixed by fluid_ros.graph)')
            if name in declared or name in ROS_PARAMETERS:
                continue
            spec = schema.SPEC_BY_NAME.get(name)
            if spec is None:
                raise ParameterError(f'{name}: unknown parameter')
            spec.validate(param.value if spec.kind is not list or param.value is not None
                          else [])

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse every change once sealed; before, the read-only descriptors' second check.

        Registered after rclpy's TimeSource callback, so it runs first (rclpy inserts each
        new callback at the front) and a refused ``use_sim_time`` never reaches the clock.
        """
        if self._sealed:
            return self.refuse_parameter_changes(changes)
        for p in changes:
            spec = schema.SPEC_BY_NAME.get(p.name)
            if spec is not None and spec.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} is read-only while running')
        return SetParametersResult(successful=True)

    def recorder_matched(self) -> bool:
        """Every recorded topic this node writes has its loop's recorder matched, if one is due.

        The writer's own view (its matched readers), not the recorder's: DDS matches the two
        ends separately, and a writer that has not yet matched the recorder's reader sends it
        nothing (volatile), however ready the recorder believes itself (seen in CI under a
        rogue's flood: a paced bag without its first decision).
        """
        if not self.params['graph.expect_recorder']:
            return True
        return all(peer_matched(self, pub, pub.topic_name, (graph.RECORDER,))
                   for pub in self.publishers if pub.topic_name in self._recorded)

    def steady_timer(self, period_s: float, callback: Callable[[], None]):
        """A timer on the steady clock: runs whatever sim time does (watchdogs, start-up)."""
        return self.create_timer(period_s, callback, clock=STEADY)

    def health(self) -> tuple[bytes, str, dict[str, Any]]:
        """The node's standing status for the heartbeat (override: e.g. the pump's state)."""
        return OK, 'running', {}

    def _heartbeat(self) -> None:
        level, message, values = self.health()
        if self._worst is not None and self._worst[0] > level:
            level, message = self._worst
        self._publish_status(level, message, {**values, 'events': self._events})
        self._worst, self._events = None, 0
        standing = (level, message.split(':')[0])
        if standing != self._standing:     # stdout: the launcher's progress line (launcher.py)
            self._standing = standing
            print(f'health {self.get_name()} {int(level[0])} {message}', flush=True)

    def _publish_status(self, level: bytes, message: str, values: dict[str, Any]) -> None:
        st = DiagnosticStatus(level=level, name=self._diag_name, message=message[:500],
                              hardware_id=self.hardware_id)
        st.values = [KeyValue(key=k, value=f'{v}') for k, v in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    def diagnose(self, level: bytes, message: str, **values: Any) -> None:
        """A health event: published at once, kept for the heartbeat, mirrored to the log."""
        self._publish_status(level, message, values)
        self._events += 1
        if self._worst is None or level > self._worst[0]:
            self._worst = (level, message)
        if level == DiagnosticStatus.ERROR:
            self.get_logger().error(message)
        elif level == DiagnosticStatus.WARN:
            self.get_logger().warning(message)


OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


MAX_TAKE_ERRORS = 10      # in a row: then the middleware is broken, not one message


def _spin(nodes: Sequence[Node]) -> int:
    """Spin until one node is ``done`` (or forever), surviving a failed take inside rclpy.

    rclpy can raise RuntimeError while *taking* a message (seen: a pybind11 conversion
    error under a 100 Hz flood): one lost message is what the watchdogs are for, while a
    dead pump driver ends the therapy. Repeated errors end the process: returns 3 then,
    else 0.
    """
    context = nodes[0].context
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
        if isinstance(node, Guarded):
            node.seal()
    done = [d for d in (getattr(n, 'done', None) for n in nodes) if d is not None]
    errors = 0
    try:
        while rclpy.ok(context=context) and not any(d.done() for d in done):
            try:
                executor.spin_once(timeout_sec=0.1)
                errors = 0
            except RuntimeError as exc:
                errors += 1
                nodes[0].get_logger().error(f'rclpy failed to deliver a message ({exc}); '
                                            f'{errors} in a row')
                if errors >= MAX_TAKE_ERRORS:
                    return EXIT_FAULT
    finally:
        executor.shutdown()
    return 0


def _exit_code(nodes: Sequence[Node]) -> int:
    """The process's status: the worst (highest) of its nodes' ``exit_code``.

    ``EXIT_INTRUSION`` if a node refused an intrusion and nothing worse happened.
    """
    return max((max(int(getattr(n, 'exit_code', 0)),
                    EXIT_INTRUSION if getattr(n, 'intrusions', 0) else 0) for n in nodes),
               default=0)


SHUTDOWN_TIMEOUT_S = 3.0    # for rclpy's own shutdown, once the node's last words are said


def _last_words(node: Node | None) -> None:
    """The node's ``last_words()``, once: :func:`run` calls this on every exit path."""
    hook = getattr(node, 'last_words', None)
    if hook is None or getattr(node, '_last_words_said', False):
        return
    node._last_words_said = True
    try:
        hook()
    except Exception as exc:  # noqa: BLE001 - last words must not mask the exit
        print(f'fluid_ros: shutdown hook failed: {exc}', file=sys.stderr)


def run(factory: Callable[[], Node] | Sequence[Callable[[], Node]],
        args: list[str] | None = None) -> int:
    """Spin a node until it finishes, SIGINT or SIGTERM; clean shutdown; exit status.

    ``factory``: one node's, or several, built in that order and composed in this process
    (one executor, one context: one DDS participant), in the manner of ros2/examples'
    ``composed.py``; the process ends when any of them is done, its status the worst of
    theirs, and each says its last words in the order given.
    A node may set ``node.done`` (an rclpy Future) to end on its own, with
    ``node.exit_code``. ``node.last_words()`` runs once on every exit path, before the
    context's shutdown where it can: for a recorder's bag, a pump's stop. It must not need
    ROS (a signal may have shut the context down already). Then rclpy shuts down, and the
    nodes and the context (the DDS participant) are destroyed: if that has not returned
    within ``SHUTDOWN_TIMEOUT_S`` (destroying a node can hang inside the middleware: seen in
    ``destroy_publisher`` and ``destroy_node``), every thread's stack goes to the log and the
    process ends, its last words said: by ``graph.TEARDOWN_HUNG_SIGNAL`` after a clean run
    (the launcher reports it as a warning: the node's work is done), with status 1 after a
    failed one. Parameter errors print one line and return 2; a node stopped while it is
    being built returns 0. The process then exits through the
    interpreter's teardown: an ``os._exit`` here was tried and left Fast DDS's shared-memory
    port locks held (its threads still run until the teardown), which blocked another
    process's publish for good.
    """
    # Long (93 lines) on purpose: every exit path of a node in one place, with the order
    # that keeps its output safe.
    import faulthandler
    import gc
    import signal

    from rclpy.impl.implementation_singleton import rclpy_implementation

    # type_supports: the type supports (and, with the first, rosidl_generator_py, lark and
    # hashlib) load now, before rclpy starts DDS threads: loaded beside them, a node
    # segfaulted in hashlib's OpenSSL import (2 of 30 exec-spawned launches here; the ROS
    # wheels bring their own OpenSSL 1.1). Forked nodes have them from the fork server.
    from fluid_ros import blas
    from fluid_ros.graph import orphans
    from fluid_ros.nodes import type_supports  # noqa: F401
    orphans.die_with_launcher()   # started by a launcher: end with it (SIGKILL included)
    faulthandler.enable()      # a native crash leaves the Python stacks in the node's log
    # and a hang too: the launcher sends SIGUSR1 before it escalates past SIGINT
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    blas.single_thread()
    factories = [factory] if callable(factory) else list(factory)
    nodes: list[Node] = []
    code = 0
    try:
        ctx = rclpy.init(args=args if args is not None else sys.argv)
    except Exception as exc:  # noqa: BLE001 - rcl reports bad --ros-args / params files so
        print(f'fluid_ros: cannot start: {exc}', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    try:
        with ctx:
            try:
                try:
                    for make in factories:
                        nodes.append(make())
                except ParameterError as exc:
                    print(f'fluid_ros: parameter error: {exc}', file=sys.stderr)
                    return EXIT_BAD_PARAMETERS
                except rclpy_implementation.RCLError as exc:
                    if ctx.context.ok():
                        raise
                    # stopped while starting (e.g. the launcher ends a failed loop)
                    print(f'fluid_ros: stopped while starting ({exc})', file=sys.stderr)
                    return 0
                code = max(_spin(nodes), _exit_code(nodes))
            except (KeyboardInterrupt, ExternalShutdownException):
                code = _exit_code(nodes)
            finally:
                for node in nodes:
                    _last_words(node)
                sys.stdout.flush()
                sys.stderr.flush()
                _teardown_deadline(code)
                # The nodes go here, before rclpy's shutdown, as rclpy's own shutdown would
                # destroy them, but on every path: rclpy does so only while the context is
                # still up, not after a SIGINT. A node left alive defers the context's
                # destruction, and a forked node ends in os._exit without any teardown: its
                # participant's shared-memory segment stayed in /dev/shm (6 of 10 per launch).
                for node in reversed(nodes):
                    node.destroy_node()
        # The DDS participant goes now, under that timer, not in the interpreter's teardown:
        # its garbage collection is where nodes hung after a clean shutdown (stack:
        # "Garbage-collecting", then SIGTERM from the launcher).
        ctx.context.destroy()
        gc.collect()
    except (KeyboardInterrupt, ExternalShutdownException):
        code = _exit_code(nodes)
    finally:
        faulthandler.cancel_dump_traceback_later()
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        for node in nodes:
            _last_words(node)
    return code


def _teardown_deadline(code: int) -> None:
    """Bound the DDS teardown to come: stacks at ``SHUTDOWN_TIMEOUT_S``, then the end.

    Both act from outside the interpreter (faulthandler's own thread, the kernel's timer):
    a hang inside a middleware call need not give the GIL back. After a clean run the
    process ends by ``graph.TEARDOWN_HUNG_SIGNAL`` (default action), after a failed one
    with faulthandler's status 1, so the failure is not hidden behind the hang.
    """
    import faulthandler
    import signal
    faulthandler.dump_traceback_later(SHUTDOWN_TIMEOUT_S, exit=code != 0)
    if code == 0:
        signal.signal(graph.TEARDOWN_HUNG_SIGNAL, signal.SIG_DFL)
        signal.setitimer(signal.ITIMER_REAL, SHUTDOWN_TIMEOUT_S + 0.2)
