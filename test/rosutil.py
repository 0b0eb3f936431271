"""Helpers for tests that start DDS: loopback only, one isolated domain per test."""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from rclpy.executors import SingleThreadedExecutor

from fluid_ros import graph
from fluid_ros.graph import launcher
from fluid_ros.run import scenarios, schema

_used: dict[int, None] = {}      # the domains this run gave out, oldest first


def fresh_domain() -> int:
    """A domain id no other test of this run used (and unlikely for a parallel run).

    Once every id of graph.DOMAIN_ID_RANGE (1 on) has been given out, the one given out
    longest ago, whose test has long ended: the suite starts more than 101 graphs, and
    waiting for an unused id then looped for ever (seen: a clean-clone run hung).
    """
    free = [d for d in range(1, graph.DOMAIN_ID_RANGE[1] + 1) if d not in _used]
    d = random.SystemRandom().choice(free) if free else next(iter(_used))
    _used.pop(d, None)
    _used[d] = None
    return d


def env_for(domain: int) -> dict[str, str]:
    env = launcher.ros_env(domain, dict(os.environ))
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
        p = subprocess.Popen(launcher.node_command(exe, ns, params, extra), env=self.env,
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


def peer(node: Any, ex: SingleThreadedExecutor, name: str, namespace: str = '/t') -> Any:
    """Another probe node in ``node``'s context, e.g. to play a second role of the loop.

    Every loop input is obeyed from its one writer only (common.GuardedInput): the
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
