"""``fluid-ros simulate``: the in-process closed loop (RHC and/or PID)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fluid_ros.cli import common
from fluid_ros.io import run_bag

HELP = 'in-process closed loop (RHC and/or PID)'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    common.scenario_arguments(p)
    common.controllers_argument(p)
    p.add_argument('--out', default='out', help='output directory (default: out)')
    p.add_argument('--seed', type=common.seed, default=None,
                   help='noise seed 0..2^31-1 (default: sensor.seed)')
    p.add_argument('--bag', default=None, metavar='DIR',
                   help='also record each run as DIR/<controller>/bag (same format as launch)')


def run(args: argparse.Namespace) -> int:
    """In-process closed loop; writes summary.json, trajectory.csv, figure.png."""
    from fluid_ros.run import sim
    params = common.load_params(args.scenario, args.set)
    names = common.controllers(args.controllers)
    seed = params['sensor.seed'] if args.seed is None else args.seed
    out = common.out_dir(args.out)
    from tqdm import tqdm
    runs = {}
    # a bar on a terminal only (disable=None): one tick per controller's whole session
    for c in tqdm(names, desc='simulate', unit='controller', disable=None, file=sys.stderr):
        runs[c] = sim.run(params, c, seed=seed)
    if args.bag:
        for c, r in runs.items():
            run_bag.write_run_bag(r, dict(params, **{'sensor.seed': seed}),
                                  Path(args.bag) / c / 'bag', c)
    summary = {'scenario': params['scenario.name'], 'seed': seed,
               **common.truth_and_model(params),
               'controllers': {c: sim.summary(r, params) for c, r in runs.items()}}
    common.write_json(out / 'summary.json', summary)
    common.write_report({c: r.series() for c, r in runs.items()}, params, out)
    common.print_summary(summary)
    print(f'wrote {out}/summary.json, trajectory.csv, figure.png')
    return 0
