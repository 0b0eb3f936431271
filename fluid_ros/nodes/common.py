"""What every fluid_ros node shares: QoS profiles, topic names, levels, exit codes, matching.

The rest of a node's common ground has its own module: ``nodes/base.py`` (``FluidNode``:
parameters from the schema, health on /diagnostics), ``nodes/guarded.py`` (inputs that
obey one writer, intrusions, the patient's clock) and ``nodes/process.py`` (``run``: one
process's start, spin and every way out).
"""

from __future__ import annotations

from typing import Any, Iterable

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from fluid_ros import graph
from fluid_ros.errors import ParameterError  # noqa: F401 - the nodes' one error type, here

# Start-up is a readiness chain (msg_docs/architecture.md, "Inside each loop"): no sample is
# published before the reader that must act on it is matched (:func:`peer_matched`).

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

EXIT_BAD_PARAMETERS = 2
STEADY = Clock(clock_type=ClockType.STEADY_TIME)
EXIT_FAULT = 3
EXIT_INTRUSION = 4      # the node refused an intrusion during the run (FluidNode.intrusion)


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



OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
