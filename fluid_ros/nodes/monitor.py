"""``monitor``: the launcher's eyes on the ROS graph: each loop's health and progress.

``fluid-ros launch`` runs one in its own process (a thread, its own rclpy context): it
reads /diagnostics and each loop's ``patient/step`` and ``patient/session_end`` and turns
them into :class:`graph.startup.Report` items that the launcher's loop machines and its
progress line consume (graph/launcher.py). It only reads: no publisher, no /rosout, no
parameter services, nothing a loop's readiness chain or its recorder would count as a peer
writer. What it decides is the launcher's to act on, never a dose.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import time
from collections import Counter
from typing import Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from fluid_ros import graph
from fluid_ros.graph.startup import Event, Report
from fluid_ros.nodes import common as c
from fluid_ros.nodes import (
    guarded,
    type_supports,  # noqa: F401 - before DDS threads (nodes/process.py)
)
from fluid_ros_interfaces.msg import PatientStep, SessionEnd

# The step records: best effort, so the monitor never holds a writer's history back.
QOS_STEPS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
# The pump's words for its safe state (nodes/pump.py), at WARN or ERROR.
SAFE_STATE_WORDS = ('safe state', 'pump stopped')
ROS_ENV = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION',
           'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_STATIC_PEERS')


def classify(node: str, level: int, message: str) -> Event | None:
    """The loop event a node's status means, if any (the supervisor's, the pump's)."""
    if node == graph.SUPERVISOR and level == 0 and message == 'pump active':
        return Event.PUMP_ACTIVE
    if node == graph.PUMP and level >= 1 and any(w in message for w in SAFE_STATE_WORDS):
        return Event.SAFE_STATE
    return None


class MonitorNode(Node):
    """/diagnostics and each loop's records → :class:`Report` items on ``reports``.

    A report is taken only from the writer that may make it: a status named
    ``<loop>/<node>: …`` from node ``/<loop>/<node>``, a step or session end from
    ``/<loop>/patient``, as the ROS graph names the message's writer (its GID). A stranger
    on the domain cannot end a loop's session or vouch for its pump in the launcher's eyes.
    A message whose writer the graph has not named yet is held ``guarded.HOLD_S`` (naming
    lags matching), then dropped; refused and dropped ones are counted.
    """

    def __init__(self, loops: Sequence[str], context: rclpy.context.Context) -> None:
        super().__init__('launch_monitor', context=context, enable_rosout=False,
                         start_parameter_services=False)
        self.loops = frozenset(loops)
        self.reports: queue.SimpleQueue[Report] = queue.SimpleQueue()
        self.refused: Counter[str] = Counter()     # topic → reports refused (a stranger's)
        self.unnamed = 0                           # dropped: writer never named in time
        # (arrival [s], topic, writer GID, [(the writer it must be, its report), ...])
        self._held: list[tuple[float, str, bytes | None, list[tuple[str, Report]]]] = []
        self._names: dict[bytes, str] = {}
        self.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self.on_diagnostics,
                                 c.QOS_DIAG)
        for loop in loops:
            step, end = f'/{loop}/{graph.STEP}', f'/{loop}/{graph.SESSION_END}'
            patient = f'{loop}/{graph.PATIENT}'
            self.create_subscription(PatientStep, step, lambda m, info, lp=loop, t=step, w=patient:
                                     self.take(t, info, [(w, step_report(lp, m))]), QOS_STEPS)
            self.create_subscription(SessionEnd, end, lambda m, info, lp=loop, t=end, w=patient:
                                     self.take(t, info, [(w, end_report(lp, m))]), c.QOS_DATA)
        self.create_timer(0.1, self.judge, clock=c.STEADY)

    def on_diagnostics(self, msg: DiagnosticArray, info: dict) -> None:
        reports = []
        for st in msg.status:
            loop, _, rest = st.name.partition('/')
            node = rest.split(':', 1)[0]
            if loop in self.loops:
                level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
                reports.append((f'{loop}/{node}', Report(loop, classify(node, level, st.message),
                                                        node, level, st.message)))
        if reports:
            self.take(graph.DIAGNOSTICS, info, reports)

    def take(self, topic: str, info: dict, reports: list[tuple[str, Report]]) -> None:
        """Hold a message's reports until its writer is named (:meth:`judge`).

        Each report comes with the ``loop/node`` that must have written it.
        """
        self._held.append((time.monotonic(), topic, guarded.sender(info)[0],
                           [(f'/{who}', r) for who, r in reports]))
        self.judge()

    def judge(self) -> None:
        """Pass on the reports whose writer is named and is who it must be, in order."""
        now, keep = time.monotonic(), []
        for item in self._held:
            t, topic, gid, reports = item
            name = self._name(topic, gid)
            if name is None:
                if now - t < guarded.HOLD_S:
                    keep.append(item)
                else:
                    self.unnamed += 1
                continue
            for who, r in reports:
                if name == who:
                    self.reports.put(r)
                else:
                    self.refused[topic] += 1
        self._held = keep

    def _name(self, topic: str, gid: bytes | None) -> str | None:
        """The writer's ``/ns/node`` (``guarded.writer_name``, kept once named), or None."""
        if gid is None:
            return None
        if gid not in self._names:
            name = guarded.writer_name(self, topic, gid)
            if name == guarded.UNNAMED:
                return None
            self._names[gid] = name
        return self._names[gid]


def step_report(loop: str, msg: PatientStep) -> Report:
    """A ``patient/step`` record as the loop's ``step`` event (the progress line's values)."""
    return Report(loop, Event.STEP, graph.PATIENT, 0, '', {
        't_min': msg.t_min, 'true_bv_ml': msg.true_bv_ml,
        'measured_bv_ml': msg.measured_bv_ml, 'dose_ml_min': msg.delivered_ml_min})


def end_report(loop: str, msg: SessionEnd) -> Report:
    """A ``patient/session_end`` as the loop's ``session end`` event."""
    return Report(loop, Event.SESSION_END, graph.PATIENT, 0, f'exit code {msg.exit_code}',
                  {'t_min': msg.t_min})


class Monitor:
    """A :class:`MonitorNode` spinning in a thread of the launcher, on the nodes' domain.

    Parameters
    ----------
    loops : sequence of str
        The loops (namespaces) to follow.
    env : mapping
        The nodes' environment (``graph.spawn.ros_env``): its domain, discovery range and
        RMW are this process's too, so the monitor joins the same graph, on loopback only.

    Raises
    ------
    OSError
        rclpy or DDS could not start (the message says which domain).
    """

    def __init__(self, loops: Sequence[str], env: Mapping[str, str]) -> None:
        os.environ.update({k: env[k] for k in ROS_ENV if k in env})
        self._context = rclpy.Context()
        try:
            rclpy.init(context=self._context, domain_id=int(env['ROS_DOMAIN_ID']),
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = MonitorNode(loops, self._context)
        except Exception as exc:  # noqa: BLE001 - rcl/rmw errors have no common base here
            if self._context.ok():
                self._context.shutdown()
            raise OSError(f'the launch monitor cannot join ROS domain '
                          f"{env['ROS_DOMAIN_ID']} ({type(exc).__name__}: {exc})") from None
        self._executor = SingleThreadedExecutor(context=self._context)
        self._closing, self.dropped = False, 0
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name='launch monitor', daemon=True)
        self._thread.start()

    def __enter__(self) -> Monitor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _spin(self) -> None:
        """Spin until closed; a callback that raises costs that message, not the monitor."""
        while not self._closing and self._context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except (ExternalShutdownException, rclpy.executors.ShutdownException):
                return
            except Exception as exc:  # noqa: BLE001 - e.g. a malformed message
                self.dropped += 1
                if self.dropped == 1:
                    print(f'fluid-ros launch: monitor: a message not read ({exc})',
                          file=sys.stderr, flush=True)

    def reports(self) -> list[Report]:
        """What came in since the last call, in order."""
        out = []
        while True:
            try:
                out.append(self.node.reports.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        """Stop spinning; destroy the node and its DDS participant."""
        self._closing = True
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        if self._context.ok():
            self._context.shutdown()
