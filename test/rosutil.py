"""Helpers for tests that start DDS: loopback only, one isolated domain per test."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from rclpy.executors import SingleThreadedExecutor

from fluid_ros import graph
from fluid_ros.graph import domains, spawn
from fluid_ros.run import scenarios, schema

# The domains this run reserved (fluid_ros/graph/domains.py), oldest first: conftest's
# autouse fixture releases a test's own at its end; a session or module fixture's (reserved
# before the test's fixture starts) stay held until the run ends.
HELD: list[domains.Reservation] = []
FRESH_TIMEOUT_S = 300.0     # every id held by other suites: wait this long for one [s]


def fresh_domain() -> int:
    """A ROS domain id reserved on this host until the end of the test that asked for it.

    No other test, suite or launch on the host holds it meanwhile (an exclusive lock per id,
    graph/domains.py); if all are taken, waits until one is free. The old scheme handed out
    ids least recently used, so two suites on one host could share one.
    """
    r = domains.reserve(1, graph.DOMAIN_ID_RANGE[1], timeout_s=FRESH_TIMEOUT_S)
    HELD.append(r)
    return r.domain_id


def release_since(mark: int) -> None:
    """Release the reservations made since ``len(HELD)`` was ``mark`` (newest first)."""
    while len(HELD) > mark:
        HELD.pop().release()


def env_for(domain: int) -> dict[str, str]:
    env = spawn.ros_env(domain, dict(os.environ))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def params_file(tmp: Path, name: str = 'params.yaml', **overrides: Any) -> Path:
    """A complete effective parameter file from the paper scenario plus overrides."""
    vals = schema.validate({k.replace('__', '.'): v for k, v in overrides.items()})
    f = tmp / name
    f.write_text(scenarios.render_yaml(vals))
    return f


class Nodes:
    """Node processes started for one test; all stopped at the end."""

    def __init__(self, tmp: Path, domain: int) -> None:
        self.tmp, self.env, self.procs = tmp, env_for(domain), {}

    def start(self, exe: str, params: Path, ns: str = '/t', extra: tuple[str, ...] = ()):
        log = open(self.tmp / f'{exe}.log', 'w')
        p = subprocess.Popen(spawn.node_command(exe, ns, params, extra), env=self.env,
                             stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.procs[exe] = p
        return p

    def start_loop(self, params: Path, controller: str = 'rhc') -> None:
        """A loop without recorder: pump (with its supervisor), controller, patient."""
        for _, exe in graph.loop_processes(controller, record=False):
            self.start(exe, params)

    def start_pump(self, params: Path, source: str = 'controller') -> None:
        """The pump, with the supervisor that alone drives its lifecycle (one process)."""
        self.start('pump', params, extra=('-p', f'pump.command_source:={source}'))

    def log(self, exe: str) -> str:
        return (self.tmp / f'{exe}.log').read_text()

    def stop_all(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10
        for p in self.procs.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@contextlib.contextmanager
def ros_context(domain: int, name: str = 'test_probe', namespace: str | None = None
                ) -> Iterator[tuple[Any, SingleThreadedExecutor]]:
    """A private rclpy context + node on ``domain`` (loopback only): tests, benchmarks.

    ``name``/``namespace`` let it play a peer's part in the start-up chain (e.g. ``pump``
    in ``/t`` when a controller is tested alone).
    """
    import rclpy
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('FASTDDS_DEFAULT_PROFILES_FILE', str(graph.FASTDDS_PROFILE))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, namespace=namespace, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        yield node, ex
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def timed(node: Any, topic: str) -> list[tuple[float, float]]:
    """Record (steady time, value) of every Float64 on ``topic`` (data QoS)."""
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    out: list[tuple[float, float]] = []
    node.create_subscription(Float64, topic, lambda m: out.append((time.monotonic(), m.data)),
                             c.QOS_DATA)
    return out


def watch(node: Any) -> tuple[list, list]:
    """Record (steady time, rate) of /t/pump/infusion_rate and (time, msg) of /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray

    from fluid_ros.nodes import common as c
    delivered = timed(node, '/t/pump/infusion_rate')
    diags: list = []
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: diags.append((time.monotonic(), m)), c.QOS_DIAG)
    return delivered, diags


def spin_until(ex: SingleThreadedExecutor, cond: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
        if cond():
            return True
    return cond()


def handshake(ex: SingleThreadedExecutor, pub: Any, msg: Any, answered: Callable[[], bool],
              timeout_s: float = 30.0, every_s: float = 0.2) -> bool:
    """Publish ``msg`` every ``every_s`` until ``answered()``: the peer acts on this writer.

    A node obeys a writer only once its ROS graph has named it (guarded.GuardedInput), which
    no other event shows; an answer to a harmless first message does.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        pub.publish(msg)
        if spin_until(ex, answered, every_s):
            return True
    return answered()


def heartbeats(node: Any, status: str) -> list[int]:
    """Publication stamps [ns, system clock] of a node's heartbeats, e.g. 't/controller: control'.

    The heartbeat is the 1 Hz status with an ``events`` count (nodes/common.py), published by
    the node's own executor: N of them stamped after an instant prove its executor ran for
    N − 1 heartbeat periods since, every other timer of it (its start-up checks) included,
    however loaded the machine. The writer's stamp, not the arrival: /diagnostics is
    transient-local, and old statuses can arrive late.
    """
    from diagnostic_msgs.msg import DiagnosticArray

    from fluid_ros.nodes import common as c
    out: list[int] = []

    def on_diag(msg: Any, info: Any) -> None:
        if any(st.name == status and any(kv.key == 'events' for kv in st.values)
               for st in msg.status):
            out.append(info['source_timestamp'])
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, c.QOS_DIAG)
    return out


def wait_for_heartbeats(ex: SingleThreadedExecutor, beats: list[int], n: int,
                        timeout_s: float = 60.0) -> bool:
    """Spin until ``n`` heartbeats (of :func:`heartbeats`) were published after this call."""
    since_ns = time.time_ns()
    return spin_until(ex, lambda: sum(t > since_ns for t in beats) >= n, timeout_s)


def call(ex: SingleThreadedExecutor, client: Any, request: Any, attempts: int = 3,
         timeout_s: float = 20.0) -> Any:
    """A service's answer to ``request``, sent again if none came within ``timeout_s``.

    ``service_is_ready`` covers the request path only: a reply sent before the server's
    response writer matched this client is lost, so a silent call is repeated (for the
    idempotent, refused requests the tests send) instead of waiting a guessed settle time
    before the first.
    """
    for _ in range(attempts):
        fut = client.call_async(request)
        if spin_until(ex, fut.done, timeout_s):
            return fut.result()
    raise AssertionError(f'no answer from {client.srv_name} in {attempts} calls')


def peer(node: Any, ex: SingleThreadedExecutor, name: str, namespace: str = '/t') -> Any:
    """Another probe node in ``node``'s context, e.g. to play a second role of the loop.

    Every loop input is obeyed from its one writer only (guarded.GuardedInput): the
    measurement and the clock from ``patient``, the pump's reports from ``pump``, the
    command from the controller.
    """
    import rclpy
    other = rclpy.create_node(name, namespace=namespace, context=node.context)
    ex.add_node(other)
    return other


def clock_writer(patient: Any, namespace: str = '/t') -> Any:
    """The patient's clock writer, for a probe playing the patient.

    The pump and the controller start only once the patient's clock writer is named and
    matched (``Guarded.clock_ready``); no reading need be sent (sim time then stays 0).
    """
    from rosgraph_msgs.msg import Clock

    from fluid_ros.nodes import common as c
    return patient.create_publisher(Clock, f'{namespace}/clock', c.QOS_CLOCK)


def commander(node: Any, ex: SingleThreadedExecutor, name: str = 'controller',
              namespace: str = '/t', qos: Any = None):
    """A second probe node (in ``node``'s context) publishing pump commands as ``name``.

    With ``name='controller'`` it is the pump's authorised source; anything else is a rogue.
    Uses the command QoS (liveliness lease) unless told otherwise, so it matches the pump.
    It reads the pump's reports, as a controller does: the pump starts only once its report
    writers have matched its controller's readers (``PumpNode.reports_matched``).
    """
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    other = peer(node, ex, name, namespace)
    for report in ('pump/infusion_rate', 'pump/infused_volume'):   # a controller reads them
        other.create_subscription(Float64, f'{namespace}/{report}', lambda m: None, c.QOS_DATA)
    return other.create_publisher(Float64, f'{namespace}/infusion_rate/command',
                                  c.QOS_COMMAND if qos is None else qos)
