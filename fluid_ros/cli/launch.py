"""``fluid-ros launch``: the ROS 2 node graph, one loop per controller, then its summary.

Nodes are separate processes (``graph.launcher``, rclpy-free); this process follows them
on the ROS graph through its monitor (``nodes/monitor.py``) and each loop's state machine
(``graph.startup``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from fluid_ros import graph
from fluid_ros.cli import common
from fluid_ros.errors import ParameterError
from fluid_ros.graph import launcher, outcome, processes, spawn
from fluid_ros.graph.progress import Progress
from fluid_ros.graph.startup import State
from fluid_ros.run import factory, schema

HELP = 'the ROS 2 node graph, one loop per controller'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb (mode and pump choices are the schema's)."""
    spec = schema.SPEC_BY_NAME
    common.scenario_arguments(p)
    p.add_argument('--controllers', default=None,
                   help=f"comma list of {','.join(graph.CONTROLLER_NODE)} (default: rhc,pid; "
                   'none if --controller is given)')
    p.add_argument('--controller', action='append', default=[], metavar='NAME=CMD',
                   help='an outside controller node as the loop NAME: CMD is started with the '
                   "loop's --ros-args appended; NAME=wait waits for one you start "
                   '(msg_docs/controller_contract.md; repeatable)')
    common.loop_set_argument(p)
    p.add_argument('--mode', choices=spec['graph.mode'].choices, default=None,
                   help='lockstep (deterministic, default) or paced at --rate')
    p.add_argument('--rate', type=float, default=None, help='paced: real-time factor')
    p.add_argument('--out', default='out/launch', help='output directory')
    p.add_argument('--domain-id', type=common.domain_id, default=None,
                   help='ROS_DOMAIN_ID 0-101 (default: $ROS_DOMAIN_ID or a fresh one)')
    p.add_argument('--pump', choices=spec['pump.backend'].choices, default=None,
                   help="pump backend (default: the scenario's pump.backend)")
    p.add_argument('--port', default=None, help='serial device for --pump serial')
    p.add_argument('--spawn', choices=spawn.SPAWN_MODES, default=spawn.DEFAULT_SPAWN,
                   help='node start-up: fork them from one fork server that imported the '
                   'node modules once, or exec a fresh interpreter each (default '
                   f'{spawn.DEFAULT_SPAWN})')
    p.add_argument('--live', action='store_true',
                   help='serve the running graph to Foxglove (WebSocket; msg_docs/live.md)')
    p.add_argument('--live-port', type=int, default=8765, help='--live: TCP port (8765)')
    p.add_argument('--live-host', default='127.0.0.1',
                   help='--live: address to bind (127.0.0.1: this machine only)')


def _params(args: argparse.Namespace) -> tuple[dict[str, Any], list[str]]:
    """The effective parameters and loops; every refusal before anything starts.

    Sets ``args.external`` (loop → an outside controller's command line, or None: wait)
    and ``args.loop_params`` (loop → its own sensor parameters, ``--loop-set``).
    """
    over = list(args.set)
    if args.mode:
        over.append(f'graph.mode={args.mode}')
    if args.rate is not None:
        over.append(f'graph.real_time_factor={args.rate}')
    if args.pump == 'serial':
        over += ['pump.backend=serial', f'pump.port={args.port or ""}']
    params = common.load_params(args.scenario, over)
    if params['graph.sessions_file']:
        raise ParameterError('graph.sessions_file: launch runs one session; a cohort runs '
                             'through the graph with fluid-ros trial --through-graph')
    args.external = common.external_controllers(args.controller)
    ours = args.controllers or ('' if args.external else 'rhc,pid')
    names = (common.controllers(ours) if ours else []) + list(args.external)
    variants = [c for c in names if c not in graph.CONTROLLER_NODE and c not in args.external]
    if variants:
        raise ParameterError(f'--controllers: {", ".join(variants)} run in-process only; in the '
                             'graph use the base controller with --set (e.g. pid.feedback='
                             'estimate)')
    args.loop_params = common.loop_sets(args.loop_set, names)
    launcher.checked_params(params, args.loop_params)   # each loop's set, before any output
    if args.pump == 'serial' and len(names) != 1:
        raise ParameterError('--pump serial drives one physical pump: name one controller')
    if args.live and not 0 < args.live_port <= 65535:
        raise ParameterError(f'--live-port: {args.live_port} is not a TCP port')
    if args.live:
        from fluid_ros.io import live
        live.require_foxglove('--live')          # before any node starts
    return params, names


def _run_graph(args: argparse.Namespace, params: dict[str, Any], names: list[str],
               out: Path) -> tuple[processes.Graph, float, list[str]]:
    """Start the graph and follow every loop's machine: (graph, wall [s], failed loops).

    On return every bag is closed; the nodes of loops that finished may still be stopping,
    in the background, while the caller reads the bags.
    """
    env = spawn.ros_env(args.domain_id)
    # the fork server's imports run in its own process while the pre-flight runs here
    spawner = spawn.Spawner(args.spawn, spawn.executables(names, live=args.live), env)
    for c in names:      # pre-flight: a controller that cannot be built fails here, not in a node
        if c not in args.external:
            factory.controller(c, {**params, **args.loop_params.get(c, {})})
    print(f"launching {', '.join(names)} ({params['graph.mode']}) on ROS_DOMAIN_ID="
          f"{env['ROS_DOMAIN_ID']}, discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    live = (args.live_host, args.live_port) if args.live else None
    from fluid_ros.nodes.monitor import Monitor
    with Monitor(names, env) as monitor:      # on the graph before its first node
        g = launcher.start(params, names, out, env, live=live, spawn=spawner,
                           external=args.external, loop_params=args.loop_params)
        if live is not None:
            print(f'live view: ws://{live[0]}:{live[1]} (Foxglove: Open connection → '
                  'Foxglove WebSocket; layout foxglove/fluid_ros.json)')
        t0 = time.monotonic()
        from fluid_ros.io import report
        report.preload_in_background()          # the figure's import, while the graph runs
        try:
            machines = launcher.wait_for_loops(g, params, monitor,
                                               Progress(g.loops(), params))
            failed = [f'{m.loop}: the loop failed in its start-up or run: '
                      + '; '.join(m.reasons or ["see its nodes' logs"])
                      for m in machines.values() if m.state is not State.DONE]
        except KeyboardInterrupt:
            failed = ['interrupted: the session did not finish']
        if failed:
            processes.stop(g)      # an unfinished loop's bag is closed by stopping its recorder
    return g, time.monotonic() - t0, failed


def _summarise(params: dict[str, Any], names: list[str], out: Path, wall: float,
               bad: list[str]) -> dict[str, Any]:
    """summary.json, trajectory.csv and figure.png from the loops' bags; adds to ``bad``."""
    from fluid_ros.io import records
    summary: dict[str, Any] = {'scenario': params['scenario.name'],
                               'seed': params['sensor.seed'], 'mode': params['graph.mode'],
                               'wall_time_s': wall, **common.truth_and_model(params),
                               'controllers': {}}
    series = {}
    n_steps = round(params['scenario.duration_min'] / params['scenario.control_period_min'])
    for c in names:
        try:
            rec = records.from_bag(out / c / 'bag')[c]
            summary['controllers'][c] = records.summary(rec, params)
            series[c] = rec.series()
        except (KeyError, RuntimeError, ValueError) as exc:
            bad.append(f'{c}: no usable recording ({exc})')
            continue
        if not rec.complete or len(rec.steps) != n_steps:
            bad.append(f'{c}: incomplete recording ({len(rec.steps)} of {n_steps} step records'
                       f'{"" if rec.complete else ", no session end"})')
    common.write_json(out / 'summary.json', summary)
    if series:
        common.write_report(series, params, out)
    return summary


def run(args: argparse.Namespace) -> int:
    """Run the node graph (one loop per controller), wait for the session, summarise."""
    params, names = _params(args)
    out = common.out_dir(args.out)
    g, wall, failed = _run_graph(args, params, names, out)
    bad: list[str] = []
    try:
        summary = _summarise(params, names, out, wall, bad)    # while the nodes tear down
    finally:
        processes.stop(g)
    for w in outcome.warnings(g):
        print(f'fluid-ros launch: WARNING {w}', file=sys.stderr)
    bad[:0] = outcome.failures(g) + failed
    if summary['controllers']:
        common.print_summary(summary)
    print(f'wall time {wall:.2f} s; wrote {out}/summary.json, trajectory.csv, figure.png; '
          f'bags in {out}/<controller>/bag')
    for b in bad:
        print(f'fluid-ros launch: FAILED {b}', file=sys.stderr)
    return 1 if bad else 0
