"""``fluid-ros report``: metrics, trajectory.csv and the figure from recorded bags."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from fluid_ros.cli import common
from fluid_ros.io.bag import BagError

HELP = 'metrics and figure from bags'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('bags', nargs='+', help='bag directories, or a run directory')
    p.add_argument('--out', default='out/report', help='output directory')
    p.add_argument('--params', default=None, help="parameter file (default: the bag's own)")


def run(args: argparse.Namespace) -> int:
    """Summary metrics, trajectory.csv and the figure from recorded bags (graph or in-process)."""
    from fluid_ros.io import records
    bags = common.bag_dirs(args.bags)
    out = common.out_dir(args.out)
    params = common.params_for(bags[0], args.params)
    summary: dict[str, Any] = {'scenario': params['scenario.name'], 'seed': params['sensor.seed'],
                               'bags': [str(b) for b in bags], **common.truth_and_model(params),
                               'controllers': {}}
    series = {}
    for b in bags:
        for ns, rec in records.from_bag(b).items():
            if len(rec.steps) < 2:
                raise BagError(f'{b}: {len(rec.steps)} step records for {ns}: nothing to report')
            summary['controllers'][ns] = records.summary(rec, params)
            series[ns] = rec.series()
            if not rec.complete:
                print(f'fluid-ros report: WARNING {b}: incomplete recording ({ns}: no session '
                      f'end); metrics over the {len(rec.steps) - 1} periods recorded',
                      file=sys.stderr)
    common.write_json(out / 'summary.json', summary)
    common.write_report(series, params, out)
    common.print_summary(summary)
    print(f'wrote {out}/summary.json, trajectory.csv, figure.png')
    return 0
