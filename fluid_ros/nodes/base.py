"""``FluidNode``, the base of every fluid_ros node: schema parameters and health.

Parameters are declared from ``fluid_ros.run.schema.SCHEMA`` (one schema for the
simulator and the graph) with descriptors carrying unit, range and provenance, and
validated together; they are sealed once the node spins (``guarded.Guarded``).
"""

from __future__ import annotations

from typing import Any, Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.nodes.common import (
    DIAGNOSTICS,
    HEALTH_PERIOD_S,
    OK,
    QOS_DIAG,
    STEADY,
    peer_matched,
)
from fluid_ros.nodes.guarded import Guarded
from fluid_ros.run import schema

ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service',
                            'start_parameter_event_publisher'})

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
        if standing != self._standing:     # the node's log: a change of its standing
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
