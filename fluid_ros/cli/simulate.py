"""``fluid-ros simulate``: the in-process closed loop (RHC and/or PID)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fluid_ros.cli.common import (
    controllers,
    controllers_argument,
    load_params,
    out_dir,
    print_summary,
    scenario_arguments,
    seed,
    truth_and_model,
    write_json,
    write_report,
)
from fluid_ros.io import run_bag

HELP = 'in-process closed loop (RHC and/or PID)'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    scenario_arguments(p)
    controllers_argument(p)
    p.add_argument('--out', default='out', help='output directory (default: out)')
    p.add_argument('--seed', type=seed, default=None,
                   help='noise seed 0..2^31-1 (default: sensor.seed)')
    p.add_argument('--bag', default=None, metavar='DIR',
                   help='also record each run as DIR/<controller>/bag (same format as launch)')


def run(args: argparse.Namespace) -> int:
    """In-process closed loop; writes summary.json, trajectory.csv, figure.png."""
    from fluid_ros.run import sim
    params = load_params(args.scenario, args.set)
    names = controllers(args.controllers)
    seed = params['sensor.seed'] if args.seed is None else args.seed
    out = out_dir(args.out)
    from tqdm import tqdm
    runs = {}
    # a bar on a terminal only (disable=None): one tick per controller's whole session
    for c in tqdm(names, desc='simulate', unit='controller', disable=None, file=sys.stderr):
        runs[c] = sim.run(params, c, seed=seed)
    if args.bag:
        for c, r in runs.items():
            run_bag.write_run_bag(r, dict(params, **{'sensor.seed': seed}),
                                  Path(args.bag) / c / 'bag', c)
    summary = {'scenario': params['scenario.name'], 'seed': seed, **truth_and_model(params),
               'controllers': {c: sim.summary(r, params) for c, r in runs.items()}}
    write_json(out / 'summary.json', summary)
    write_report({c: r.series() for c, r in runs.items()}, params, out)
    print_summary(summary)
    print(f'wrote {out}/summary.json, trajectory.csv, figure.png')
    return 0
