"""The node graph in one table: nodes, executables, topics, QoS, controller → node (no rclpy).

Every place that needs a name of the graph — the nodes (``fluid_ros.nodes``), the bag
records, the launcher and ``launch/testbed.launch.py`` — reads it from here, so they
cannot drift apart. msg_docs/topics.md documents the same table for people.
"""

from __future__ import annotations

import importlib
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

# ----- nodes -----
CONTROLLER_NODE: dict[str, str] = {'rhc': 'controller', 'pid': 'pid_controller'}
# An outside controller (fluid-ros launch --controller NAME=CMD, msg_docs/controller_contract.md)
# runs in the loop /NAME under this node name (the launcher remaps its own name to it).
EXTERNAL_CONTROLLER = 'external_controller'
CONTROLLER_NODES: tuple[str, ...] = (*CONTROLLER_NODE.values(), EXTERNAL_CONTROLLER)
PATIENT, PUMP, RECORDER, SUPERVISOR, REPLAY = 'patient', 'pump', 'recorder', 'supervisor', 'replay'
LIVE = 'live'         # the Foxglove live view of every loop (nodes/live.py), outside the loops

# Executable (``ros2 run fluid_ros EXE``) → entry point. Each runs the node of its name, except
# PUMP, which runs two: the pump and the supervisor that alone drives its lifecycle.
EXECUTABLES: dict[str, str] = {
    PATIENT: 'fluid_ros.nodes.patient:main',
    CONTROLLER_NODE['rhc']: 'fluid_ros.nodes.controller:main_rhc',
    CONTROLLER_NODE['pid']: 'fluid_ros.nodes.controller:main_pid',
    PUMP: 'fluid_ros.nodes.pump:main',
    RECORDER: 'fluid_ros.nodes.recorder:main',
    REPLAY: 'fluid_ros.nodes.replay:main',
    LIVE: 'fluid_ros.nodes.live:main',
    'pump_standin': 'fluid_ros.pump.standin:main',
}
# What a fork server imports besides the node modules, once there instead of once per node:
# the ROS type supports, and the MCAP writer a recorder imports when it opens its bag
# (0.14 s of each recorder's start-up); and graph.orphans, whose import makes the server end
# with its launcher
PRELOAD_MODULES: tuple[str, ...] = ('fluid_ros.graph.orphans', 'fluid_ros.nodes.type_supports',
                                    'mcap.writer')


# A node that finished cleanly (status 0, last words said) but whose DDS teardown then hung
# ends itself by this signal (nodes/process.run): the launcher reports it, not as a failure.
TEARDOWN_HUNG_SIGNAL = signal.SIGALRM


def entry_point(exe: str) -> Callable[[], int]:
    """Import the ``main()`` of one executable (``EXECUTABLES``), e.g. for a forked node.

    Parameters
    ----------
    exe : str
        The executable's name, a key of ``EXECUTABLES`` (a ``KeyError`` if it is not one).

    Returns
    -------
    Callable[[], int]
        The entry point's function (``module:func`` of ``EXECUTABLES``), its module imported.
    """
    module, _, func = EXECUTABLES[exe].partition(':')
    return getattr(importlib.import_module(module), func)


def controller_node(loop: str) -> str:
    """The controller node of a loop: ours by name (``rhc``, ``pid``), else an outside one.

    Parameters
    ----------
    loop : str
        The loop's name (its controller's): ``rhc``, ``pid`` or an outside controller's.

    Returns
    -------
    str
        The node name: ``CONTROLLER_NODE[loop]``, else ``EXTERNAL_CONTROLLER``.
    """
    return CONTROLLER_NODE.get(loop, EXTERNAL_CONTROLLER)


def loop_nodes(controller: str, record: bool = True) -> tuple[str, ...]:
    """The nodes of one loop in start order (the readiness chain's order, common.py).

    Parameters
    ----------
    controller : str
        The loop's controller (:func:`controller_node`).
    record : bool, optional
        Whether the loop has a recorder, first in the order. Default True.

    Returns
    -------
    tuple of str
        The node names: the recorder if ``record``, then the pump, the supervisor, the
        controller and the patient.
    """
    nodes = (PUMP, SUPERVISOR, controller_node(controller), PATIENT)
    return ((RECORDER,) + nodes) if record else nodes


def loop_processes(controller: str, record: bool = True) -> tuple[tuple[str, str], ...]:
    """The processes a launch starts for one loop, in start order: (name, executable).

    The nodes of :func:`loop_nodes`, each in its own process, except that the pump and its
    supervisor share one (``PUMP``): a supervisor exists only for its pump, drives its
    lifecycle by direct calls (the pump has no lifecycle interface on the domain), and a
    DDS participant fewer per loop is less discovery work for every other one (measured:
    bench/bench_graph.py). The controller, the patient and the
    recorder stay apart: the pump must outlive a controller that dies (its liveliness
    watchdog), and the bag must outlive any node that crashes.

    Parameters
    ----------
    controller : str
        The loop's controller (:func:`controller_node`).
    record : bool, optional
        Whether the loop has a recorder. Default True.

    Returns
    -------
    tuple of (str, str)
        One ``(name, executable)`` pair per process, in start order (the name and the
        executable are the same).
    """
    hosted = {n for nodes in COMPOSED.values() for n in nodes[1:]}
    return tuple((n, n) for n in loop_nodes(controller, record) if n not in hosted)


# A loop's processes that run more than the node they are named for (:func:`loop_processes`).
COMPOSED = {PUMP: (PUMP, SUPERVISOR)}


def process_nodes(process: str) -> tuple[str, ...]:
    """The nodes a loop's process runs: the pump's also runs its supervisor.

    Parameters
    ----------
    process : str
        The process's name in its loop (:func:`loop_processes`).

    Returns
    -------
    tuple of str
        Its nodes, the one it is named for first.
    """
    return COMPOSED.get(process, (process,))


@dataclass(frozen=True)
class NodeLaunch:
    """One node process as every launch path starts it.

    ``fluid-ros launch`` and ``launch/testbed.launch.py`` both build theirs from
    :func:`loop_launch`, so they cannot start different graphs. ``parameters`` are set on
    top of the effective parameter file (``use_sim_time`` included).
    """

    name: str                                   # the node's role (PATIENT, PUMP, ...)
    executable: str
    namespace: str                              # '/rhc'; '' for a node outside the loops
    remappings: tuple[tuple[str, str], ...] = ()
    parameters: tuple[tuple[str, object], ...] = ()


def follows_the_clock(exe: str) -> bool:
    """Whether a node of this executable runs on sim time: all but the patient, which owns it.

    Parameters
    ----------
    exe : str
        The node's executable.

    Returns
    -------
    bool
        False for the patient's executable, True for every other.
    """
    return exe != PATIENT


def loop_node(name: str, exe: str, namespace: str,
              parameters: tuple[tuple[str, object], ...] = ()) -> NodeLaunch:
    """A node of the loop in ``namespace``, on the loop's clock; ``parameters`` first.

    Every node but the patient, who owns that clock, runs on sim time.

    Parameters
    ----------
    name : str
        The node's role (``PATIENT``, ``PUMP``, ...).
    exe : str
        Its executable.
    namespace : str
        The loop's namespace, e.g. ``'/rhc'``; ``/clock`` is remapped into it.
    parameters : tuple of (str, object), optional
        Parameters set on the node, before ``use_sim_time`` (added for all but the
        patient). Default none.

    Returns
    -------
    NodeLaunch
        The node process, its ``/clock`` remapped to ``{namespace}/clock``.
    """
    return NodeLaunch(name, exe, namespace, ((CLOCK, f'{namespace}{CLOCK}'),),
                      parameters + ((('use_sim_time', True),) if follows_the_clock(exe)
                                    else ()))


def loop_launch(controller: str, record: bool, bag_dir: str,
                params_file: str) -> tuple[NodeLaunch, ...]:
    """The processes of one loop, in start order, with their remappings and parameters.

    Every node of a loop waits for its recorder when there is one (``graph.expect_recorder``:
    a node that did not lost the session's first decision to the race with the recorder's
    subscriptions); the pump obeys the loop's controller only; the recorder writes to
    ``bag_dir`` and keeps ``params_file`` in the bag.

    Parameters
    ----------
    controller : str
        The loop's controller; the loop's namespace is ``/{controller}``.
    record : bool
        Whether the loop has a recorder (and its nodes wait for it).
    bag_dir : str
        The recorder's output directory.
    params_file : str
        The parameter file the recorder keeps in the bag.

    Returns
    -------
    tuple of NodeLaunch
        The loop's processes, in start order (:func:`loop_processes`).
    """
    ns, node = f'/{controller}', controller_node(controller)
    expect = (('graph.expect_recorder', record),)
    extra: dict[str, tuple[tuple[str, object], ...]] = {
        RECORDER: (('recorder.output_dir', bag_dir), ('recorder.params_file', params_file),
                   ('recorder.controller', node)),
        PUMP: (('pump.command_source', node),) + expect, node: expect,
        PATIENT: (('pump.command_source', node),) + expect}
    return tuple(loop_node(name, exe, ns, extra.get(name, ()))
                 for name, exe in loop_processes(controller, record))


def live_launch(loops: tuple[str, ...], host: str, port: int) -> NodeLaunch:
    """The Foxglove live view of ``loops`` (outside every loop: wall time, no namespace).

    Parameters
    ----------
    loops : tuple of str
        The loops it shows.
    host : str
        The address its Foxglove server listens on.
    port : int
        Its port.

    Returns
    -------
    NodeLaunch
        The ``LIVE`` node, with ``live.loops``, ``live.host`` and ``live.port`` set.
    """
    return NodeLaunch(LIVE, LIVE, '', (), (('live.loops', list(loops)), ('live.host', host),
                                          ('live.port', int(port))))


# ----- QoS (plain data; nodes/common.py builds rclpy profiles from it) -----
@dataclass(frozen=True)
class Qos:
    """One QoS profile, in rosbag2's vocabulary."""

    reliability: str = 'reliable'
    durability: str = 'volatile'
    # keep-last depth. A reliable writer can resend only what its history still holds, and a
    # sample lost in transit (a receive buffer full while the machine is starved) is asked
    # for again at its next heartbeat, every 3 s (Fast DDS's default, kept:
    # loopback.fastdds.xml): 1000 samples last 10 s at the fastest lockstep loop (~100
    # periods/s); 100 lasted 1 s, and a 600-period run lost one period's records for good.
    depth: int = 1000
    # Liveliness lease [s] the writer promises (None: infinite). The pump's command reader
    # asks for it, so a dead controller process is noticed within the lease.
    lease_s: float | None = None


# data: a lost sample is a fault (the recorder reads keep-all: nodes/recorder.py),
# a late joiner must not act on old values.
QOS_DATA = Qos()
# the pump command: as data, plus a liveliness lease (ros-safety/software_watchdogs style).
COMMAND_LEASE_S = 0.5
QOS_COMMAND = Qos(lease_s=COMMAND_LEASE_S)
QOS_CLOCK = Qos(depth=1)
# /diagnostics: a late monitor or recorder still gets the last 100 statuses of every node.
QOS_DIAG = Qos(durability='transient_local', depth=100)


# ----- topics (relative names: a loop lives in a namespace) -----
@dataclass(frozen=True)
class Topic:
    """One topic of a loop."""

    name: str
    type_name: str              # ROS type, e.g. std_msgs/msg/Float64
    unit: str
    publishers: tuple[str, ...]
    qos: Qos = QOS_DATA


MEASURED_BV = 'patient/blood_volume'
SAMPLE = 'patient/sample'             # any sensor's sample with its time (record_schema)
TRUE_BV = 'patient/blood_volume_true'
HEMORRHAGE = 'patient/hemorrhage_rate'
COMMAND = 'infusion_rate/command'
TARGET = 'controller/target_request'
TARGET_ACK = 'controller/target_ack'  # every target request's verdict (std_msgs/String)
DELIVERED = 'pump/infusion_rate'
INFUSED = 'pump/infused_volume'
PUMP_STOP = 'pump/stop'               # anyone may stop the pump (std_msgs/String: the reason)
PLAN = 'controller/plan'
ESTIMATE = 'controller/estimate'
STEP = 'patient/step'                 # the run's records (io/record_schema.py)
SESSION_END = 'patient/session_end'
# a multi-session loop (run/sessions.py): the patient's start of each session (std_msgs/String,
# JSON), and each peer's answer that it is ready for it (std_msgs/Float64: its number), on a
# topic of its own (an input obeys one writer: guarded.GuardedInput)
SESSION_START = 'session/start'
PUMP_READY = 'pump/session_ready'
CONTROLLER_READY = 'controller/session_ready'
RECORDER_READY = 'recorder/session_ready'
DECISION = 'controller/decision'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'

F64, F64A, STR = 'std_msgs/msg/Float64', 'std_msgs/msg/Float64MultiArray', 'std_msgs/msg/String'
# the records' types: our message package (fluid_ros_interfaces/msg/*.msg); F64A only in
# bags recorded before it
INTERFACES = 'fluid_ros_interfaces'
INTERFACE_TYPES = tuple(f'{INTERFACES}/msg/{n}' for n in (
    'PatientStep', 'SessionEnd', 'SensorSample', 'ControllerDecision', 'ControllerEstimate',
    'ControllerPlan'))
STEP_MSG, END_MSG, SAMPLE_MSG, DECISION_MSG, ESTIMATE_MSG, PLAN_MSG = INTERFACE_TYPES
TOPICS: tuple[Topic, ...] = (
    Topic(MEASURED_BV, F64, 'mL (measured)', (PATIENT,)),
    Topic(SAMPLE, SAMPLE_MSG, "min, the sensor's unit (msg_docs/topics.md)", (PATIENT,)),
    Topic(TRUE_BV, F64, 'mL (true)', (PATIENT,)),
    Topic(HEMORRHAGE, F64, 'mL/min', (PATIENT,)),
    Topic(COMMAND, F64, 'mL/min (requested)', CONTROLLER_NODES, QOS_COMMAND),
    Topic(TARGET, F64, 'mL (requested target BV)', ('graph.target_source',)),
    Topic(TARGET_ACK, STR, "'accepted V mL' / 'refused V mL: reason'", CONTROLLER_NODES),
    Topic(DELIVERED, F64, 'mL/min (delivered)', (PUMP,)),
    Topic(INFUSED, F64, 'mL (cumulative delivered)', (PUMP,)),
    Topic(PUMP_STOP, STR, 'the reason (a stop request)', ('anyone',)),
    Topic(PLAN, PLAN_MSG, 'see msg_docs/topics.md', (CONTROLLER_NODE['rhc'],)),
    Topic(ESTIMATE, ESTIMATE_MSG, 'min, mL, mL/min (msg_docs/topics.md)', CONTROLLER_NODES),
    Topic(STEP, STEP_MSG, 'min, mL, mL/min (msg_docs/topics.md)', (PATIENT,)),
    Topic(SESSION_END, END_MSG, 'min, mL, s (msg_docs/topics.md)', (PATIENT,)),
    Topic(DECISION, DECISION_MSG, 'min, mL/min, ms, mL (msg_docs/topics.md)', CONTROLLER_NODES),
    Topic(SESSION_START, STR, 'JSON: session, sessions, t0_min [min], parameters', (PATIENT,)),
    Topic(PUMP_READY, F64, 'the session number (-)', (PUMP,)),
    Topic(CONTROLLER_READY, F64, 'the session number (-)', CONTROLLER_NODES),
    Topic(RECORDER_READY, F64, 'the session number (-)', (RECORDER,)),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', '-', (), QOS_DIAG),
)
TOPIC_BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}


def measurement_topic(params: Mapping[str, Any]) -> str:
    """Where the controllers take their measurement from.

    The paper's sensor (blood volume, every period, at once): ``patient/blood_volume``, plain
    std_msgs/Float64 any tool can read. Any other sensor: ``patient/sample``, whose records
    carry the time each sample was taken.

    Parameters
    ----------
    params : Mapping[str, Any]
        The loop's effective parameters (``sensor.kind`` and the sensor's timing).

    Returns
    -------
    str
        ``MEASURED_BV`` for a blood-volume sensor sampled every control period and
        delivered at once (the paper's), else ``SAMPLE``.
    """
    from fluid_ros.run import factory
    plain = params['sensor.kind'] == 'blood-volume' and factory.schedule(params).plain
    return MEASURED_BV if plain else SAMPLE


def unused_sensor_topics(params: Mapping[str, Any]) -> set[str]:
    """The patient's sensor topics a loop with these parameters never writes.

    ``patient/blood_volume`` carries a blood-volume sensor only; ``patient/sample`` every
    sensor but the paper's (:func:`measurement_topic`).

    Parameters
    ----------
    params : Mapping[str, Any]
        The loop's effective parameters.

    Returns
    -------
    set of str
        The unwritten topics among ``MEASURED_BV`` and ``SAMPLE`` (relative names).
    """
    unused = set() if params['sensor.kind'] == 'blood-volume' else {MEASURED_BV}
    return unused | ({SAMPLE} if measurement_topic(params) != SAMPLE else set())


def unused_topics(params: Mapping[str, Any]) -> set[str]:
    """The loop topics nobody writes with these parameters.

    The unused sensor topics, and the session handshake's unless the loop runs several
    sessions (``graph.sessions_file``).

    Parameters
    ----------
    params : Mapping[str, Any]
        The loop's effective parameters.

    Returns
    -------
    set of str
        The unwritten topics (relative names).
    """
    sessions = set() if params['graph.sessions_file'] else {
        SESSION_START, PUMP_READY, CONTROLLER_READY, RECORDER_READY}
    return unused_sensor_topics(params) | sessions

RECORDED: tuple[str, ...] = tuple(t.name for t in TOPICS)

# Run-time target changes (controller/target_request) are accepted only from the node named
# by graph.target_source (none by default) and only within this range: 50–90 mL/kg at the
# assumed 70 kg (normal adult blood volume is about 70 mL/kg), never a dangerous
# over-resuscitation. fluid-ros launch --clinician NAME configures one.
TARGET_RANGE_ML = (3500.0, 6300.0)

# Fast DDS profile used unless the user names one (FASTDDS_DEFAULT_PROFILES_FILE): UDPv4 on
# 127.0.0.1 only, no shared memory (see the file: why, and when rmw_fastrtps overrides it).
FASTDDS_PROFILE = Path(__file__).with_name('loopback.fastdds.xml')

# ROS domain ids usable with Fast DDS's default port mapping on one host.
DOMAIN_ID_RANGE = (0, 101)


_RESERVED_DOMAINS: list = []    # random_domain_id's reservations, held until the process ends


def random_domain_id(lo: int = 10) -> int:
    """A random ROS domain id in [lo, 101], reserved on this host for the life of the process.

    Per-run isolation: no other fluid_ros run or test suite on the host gets it meanwhile
    (graph/domains.py; scripts pick the same range). Waits for a free id if all are taken.

    Parameters
    ----------
    lo : int, optional
        The lowest id to pick. Default 10.

    Returns
    -------
    int
        The reserved domain id.

    Raises
    ------
    NoFreeDomain
        From :func:`fluid_ros.graph.domains.reserve`, when every id stayed held by other
        runs for its whole timeout (``domains.DEFAULT_TIMEOUT_S`` [s]).
    ParameterError
        From the same, when ``lo`` is above 101 (no id to reserve).
    """
    from fluid_ros.graph import domains
    r = domains.reserve(lo, DOMAIN_ID_RANGE[1])
    _RESERVED_DOMAINS.append(r)
    return r.domain_id


def check_domain_id(value: int | str) -> int:
    """A valid ROS_DOMAIN_ID, or ValueError naming the range.

    Parameters
    ----------
    value : int or str
        The domain id to check, as given (e.g. an environment variable's text).

    Returns
    -------
    int
        The id, as an integer.

    Raises
    ------
    ValueError
        When ``value`` is not an integer, or lies outside ``DOMAIN_ID_RANGE``.
    """
    try:
        d = int(value)
    except (TypeError, ValueError):
        raise ValueError(f'ROS domain id {value!r} is not an integer') from None
    lo, hi = DOMAIN_ID_RANGE
    if not lo <= d <= hi:
        raise ValueError(f'ROS domain id {d} is outside [{lo}, {hi}]')
    return d
