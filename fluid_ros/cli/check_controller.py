"""``fluid-ros check-controller``: the conformance battery against any controller node."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from fluid_ros import graph
from fluid_ros.cli import common
from fluid_ros.errors import ParameterError
from fluid_ros.graph import launcher, outcome, processes, spawn
from fluid_ros.io import conformance

HELP = 'run the conformance battery against a controller and print a pass/fail table'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('--controller', action='append', required=True, metavar='NAME=CMD',
                   help='an outside controller (as for launch: NAME=CMD), or rhc / pid for '
                   'ours; repeatable, each checked on its own')
    p.add_argument('--session', action='append', default=None,
                   choices=tuple(conformance.SESSIONS), help='run only this session of the '
                   'battery (repeatable; default: all)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help="a parameter of every session, for a controller that needs it (e.g. "
                   'patient.model=fda-cvs-2024 and sensor.kind=arterial-line for one on '
                   "MAP); the sessions' own overrides come after it (repeatable)")
    p.add_argument('--out', default='out/check', help='output directory (one run per session)')
    p.add_argument('--domain-id', type=common.domain_id, default=None)


def _controllers(items: list[str]) -> dict[str, list[str] | None]:
    """NAME=CMD items and bare built-in names → loop name → command (None: ours)."""
    ours = [i for i in items if '=' not in i]
    bad = [i for i in ours if i not in graph.CONTROLLER_NODE]
    if bad:
        raise ParameterError(f'--controller: {bad[0]!r} is neither NAME=CMD nor one of '
                             f'{", ".join(graph.CONTROLLER_NODE)}')
    external = common.external_controllers([i for i in items if '=' in i])
    if any(cmd is None for cmd in external.values()):
        raise ParameterError('--controller NAME=wait: the check starts the controller itself')
    return {**dict.fromkeys(ours), **external}


def _session(name: str, cmd: list[str] | None, session: str, params: dict[str, Any],
             out: Path, env: dict[str, str]) -> list[conformance.Verdict]:
    """One lockstep session of one controller, judged from its bag and its exit.

    ``next patient``: two sessions of the same processes (conformance.NEXT_PATIENT), each
    judged from its own bag.
    """
    from fluid_ros.io import records
    from fluid_ros.run import sessions
    bags = {session: out / name / 'bag'}
    if session == 'next patient':
        out.mkdir(parents=True, exist_ok=True)
        sessions.write(out / 'sessions.jsonl', [(0, {}), (1, conformance.NEXT_PATIENT)])
        params = {**params, 'graph.sessions_file': str((out / 'sessions.jsonl').resolve())}
        bags = {f'{session} {k + 1}': launcher.bag_dir(out, name, multi=True)
                / sessions.bag_name(k) for k in range(2)}
    from fluid_ros.nodes.monitor import Monitor
    with Monitor([name], env) as monitor:
        g = launcher.start(params, [name], out, env, spawn='exec',
                           external={name: cmd} if cmd is not None else None)
        try:
            launcher.wait_for_loops(g, params, monitor)
        finally:
            processes.stop(g)
    node = graph.controller_node(name)
    exits = [f for f in outcome.failures(g) if f.startswith(f'{name}/{node}:')]
    verdicts = []
    for label, path in bags.items():
        try:
            rec = records.from_bag(path).get(name)
        except (RuntimeError, ValueError, OSError):
            rec = None
        verdicts += conformance.judge(label, rec, params, exits[0].split(' (log:')[0]
                                      if exits else None)
    return verdicts


def run(args: argparse.Namespace) -> int:
    """Run every session of the battery (io/conformance.py) against each controller.

    Prints the table; exit 0 if every check passed, 1 if one failed, 2 on bad arguments.
    """
    ctrls = _controllers(args.controller)
    root = common.out_dir(args.out)
    env = spawn.ros_env(args.domain_id)
    results: dict[str, list[conformance.Verdict]] = {}
    for name, cmd in ctrls.items():
        results[name] = []
        for session, (over, _) in conformance.SESSIONS.items():
            if args.session and session not in args.session:
                continue
            params = common.load_params('paper-noise', list(args.set) + [
                f'{k}={v}' for k, v in {**conformance.SESSION, **over}.items()])
            out = root / name / session.replace(' ', '-')
            results[name] += _session(name, cmd, session, params, out, env)
    print(conformance.table(results))
    failed = sum(not v.passed for vs in results.values() for v in vs)
    print(f'{failed} check(s) failed' if failed else 'every check passed', file=sys.stderr
          if failed else sys.stdout)
    return 1 if failed else 0
