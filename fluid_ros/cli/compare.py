"""``fluid-ros compare``: per-topic and per-record-field differences of two bags."""

from __future__ import annotations

import argparse
import json

from fluid_ros.cli.common import jsonable

HELP = 'differences between two bags'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('bag_a')
    p.add_argument('bag_b')
    p.add_argument('--tol', type=float, default=1e-9, help='divergence threshold')
    p.add_argument('--json', action='store_true')


def run(args: argparse.Namespace) -> int:
    """Per-topic differences between two bags (max, RMS, first divergence)."""
    from fluid_ros.io.compare import compare
    rep = compare(args.bag_a, args.bag_b, args.tol)
    if args.json:
        print(json.dumps(jsonable(rep)))
        return 0
    w = max([len(t) for t in rep] + [26]) + 2
    print(f"{'topic':<{w}}{'n_a':>6}{'n_b':>6}{'max |diff|':>14}{'rms':>12}"
          f"{'diverges at min':>17}")
    for topic, r in rep.items():
        mx, rms, first = r.get('max_abs_diff'), r.get('rms_diff'), r.get('first_divergence_min')
        print(f"{topic:<{w}}{r['count_a']:>6}{r['count_b']:>6}"
              f"{'' if mx is None else f'{mx:.3e}':>14}{'' if rms is None else f'{rms:.3e}':>12}"
              f"{'' if first is None else f'{first:g}':>17}")
    return 0
