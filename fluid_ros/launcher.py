"""``fluid-ros launch``: the node graph as separate OS processes (no rclpy here).

For each controller a complete loop — patient, controller, pump (managed; its
``supervisor`` configures and activates it), recorder — runs
in its own namespace (``/rhc``, ``/pid``) with its own sim clock
(``/clock`` remapped to ``/<ns>/clock``), all from one effective parameter file
written to ``OUT/params.yaml``. When a loop's patient ends its session the
launcher stops the rest of that loop at once (its pump first; SIGINT, then
SIGTERM, then SIGKILL) — a loop that finished early must not run on, unfed,
while another is still going — and it exits non-zero if any node failed. DDS stays on this machine:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set, a fresh ``ROS_DOMAIN_ID``
unless given.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from fluid_ros import graph, scenarios


@dataclass
class Proc:
    """One node process."""

    name: str
    popen: subprocess.Popen
    log: Path
    stopped_by_us: bool = False

    @property
    def loop(self) -> str:
        """The loop (controller name) this node belongs to."""
        return self.name.split('/', 1)[0]


@dataclass
class Graph:
    """A running graph."""

    out: Path
    procs: list[Proc] = field(default_factory=list)

    def alive(self, names: Sequence[str] | None = None) -> list[Proc]:
        return [p for p in self.procs if p.popen.poll() is None
                and (names is None or p.name in names)]

    def loops(self) -> list[str]:
        return list(dict.fromkeys(p.loop for p in self.procs))


def ros_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for the nodes: loopback-only discovery and an isolated domain."""
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(graph.check_domain_id(domain_id))
    elif 'ROS_DOMAIN_ID' not in env:
        env['ROS_DOMAIN_ID'] = str(graph.random_domain_id())
    else:
        try:
            graph.check_domain_id(env['ROS_DOMAIN_ID'])
        except ValueError as exc:
            raise scenarios.ParameterError(f'ROS_DOMAIN_ID: {exc}') from None
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.setdefault('FASTDDS_DEFAULT_PROFILES_FILE', str(graph.FASTDDS_PROFILE))
    from fluid_ros import blas
    blas.set_env(env)                      # one BLAS thread per node (fluid_ros/blas.py)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def node_command(exe: str, namespace: str, params_file: Path,
                 extra: Sequence[str] = ()) -> list[str]:
    """Command line of one node, the way ``ros2 run`` would pass --ros-args."""
    cmd = [sys.executable, '-m', 'fluid_ros.nodes', exe, '--ros-args',
           '-r', f'__ns:={namespace}', '-r', f'/clock:={namespace}/clock',
           '--params-file', str(params_file)]
    if exe != graph.PATIENT:           # the patient owns time; everyone else follows it
        cmd += ['-p', 'use_sim_time:=true']
    return cmd + list(extra)


def start(params: Mapping[str, Any], controllers: Sequence[str], out: Path,
          env: Mapping[str, str], record: bool = True) -> Graph:
    """Write OUT/params.yaml and start every node of every loop."""
    out.mkdir(parents=True, exist_ok=True)
    (out / 'logs').mkdir(exist_ok=True)
    params_file = out / 'params.yaml'
    params_file.write_text(scenarios.render_yaml(
        scenarios.validate(dict(params)), header='Effective parameters of this launch.'),
        encoding='utf-8')
    g = Graph(out)
    for ctrl in controllers:
        ns = f'/{ctrl}'
        extras = {graph.RECORDER: ['-p', f'recorder.output_dir:={out / ctrl / "bag"}',
                                   '-p', f'recorder.params_file:={params_file}'],
                  graph.PUMP: ['-p', f'pump.command_source:={graph.CONTROLLER_NODE[ctrl]}'],
                  graph.PATIENT: ['-p', f'graph.expect_recorder:={str(record).lower()}']}
        for exe in graph.loop_nodes(ctrl, record):
            extra = extras.get(exe, [])
            log = out / 'logs' / f'{ctrl}_{exe}.log'
            fh = open(log, 'w')
            popen = subprocess.Popen(node_command(exe, ns, params_file, extra), env=dict(env),
                                     stdout=fh, stderr=subprocess.STDOUT,
                                     start_new_session=True)
            g.procs.append(Proc(f'{ctrl}/{exe}', popen, log))
    return g


RECORDER_DRAIN_TIMEOUT_S = 15.0


def stop(g: Graph, grace_s: float = 5.0, loop: str | None = None,
         drain: bool = False) -> None:
    """SIGINT, then SIGTERM, then SIGKILL whatever still runs (of ``loop``); the pumps first.

    The actuator stops first (its last words are STP), so nothing after the session —
    e.g. the pump's safe state when its controller exits — is dosed or recorded. The
    recorders go last; with ``drain`` (the session ended) each is first given time to
    finish on its own, once its queue is drained.
    """
    mine = [p for p in g.procs if loop is None or p.loop == loop]
    pumps = [p.name for p in mine if p.name.endswith('/' + graph.PUMP)]
    recorders = [p.name for p in mine if p.name.endswith('/' + graph.RECORDER)]
    others = [p.name for p in mine if p.name not in pumps and p.name not in recorders]
    _stop(g, pumps, grace_s)
    _stop(g, others, grace_s)
    # a recorder ends itself once the session end is in and its queue is drained
    # (nodes/recorder.py); only one that does not is stopped
    deadline = time.monotonic() + (RECORDER_DRAIN_TIMEOUT_S if drain else 0.0)
    while g.alive(recorders) and time.monotonic() < deadline:
        time.sleep(0.05)
    _stop(g, recorders, grace_s)


def _stop(g: Graph, names: Sequence[str] | None, grace_s: float) -> None:
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)):
        live = g.alive(names)
        if not live:
            return
        for p in live:
            p.stopped_by_us = True
            try:
                p.popen.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while g.alive(names) and time.monotonic() < deadline:
            time.sleep(0.05)


def wait_for_patients(g: Graph, timeout_s: float) -> bool:
    """True if every patient ended the session before the timeout.

    Each loop is stopped as soon as its own patient has ended: its controller would
    otherwise miss the samples that no longer come and command its fallback, and
    the recorder would keep that post-session traffic.
    """
    pending = g.loops()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for loop in list(pending):
            if not g.alive([f'{loop}/{graph.PATIENT}']):
                stop(g, loop=loop, drain=True)
                pending.remove(loop)
        if not pending:
            return True
        # a failed node of the loop ends the wait (the loop cannot go on); a failed recorder
        # does not: the patient is kept safe by its loop, the launch reports the failure
        others_dead = [p for p in g.procs if p.popen.poll() not in (None, 0)
                       and p.loop in pending and not p.name.endswith('/' + graph.RECORDER)]
        if others_dead:
            return False
        time.sleep(0.05)
    return False


def failures(g: Graph) -> list[str]:
    """Nodes that failed: non-zero exit, or needed more than SIGINT to stop."""
    bad = []
    for p in g.procs:
        rc = p.popen.returncode
        if rc is None:
            bad.append(f'{p.name}: still running')
        elif rc not in (0, -signal.SIGINT) and not (p.stopped_by_us and rc == 0):
            bad.append(f'{p.name}: exit status {rc} (log: {p.log})')
    return bad


def session_timeout_s(params: Mapping[str, Any]) -> float:
    """Wall time a run may take before the launcher gives up on it."""
    if params['graph.mode'] == 'paced':
        return params['scenario.duration_min'] * 60.0 / params['graph.real_time_factor'] + 60.0
    return 600.0
