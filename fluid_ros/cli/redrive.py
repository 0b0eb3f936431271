"""``fluid-ros redrive``: a controller, open loop, on a recorded session."""

from __future__ import annotations

import argparse

from fluid_ros import graph
from fluid_ros.cli.common import bag_dirs, out_dir, params_for, write_json
from fluid_ros.io.bag import BagError

HELP = 'open-loop controller on a recorded session'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('bag')
    p.add_argument('--controller', choices=tuple(graph.CONTROLLER_NODE), required=True)
    p.add_argument('--params', default=None, help="parameter file (default: the bag's own)")
    p.add_argument('--out', default='out/redrive')


def run(args: argparse.Namespace) -> int:
    """Feed a bag's measurements to a controller (open loop); record its commands."""
    from fluid_ros.io.redrive import redrive
    src = bag_dirs([args.bag])
    if len(src) != 1:
        raise BagError(f'{args.bag}: name one bag (found {len(src)})')
    params = params_for(src[0], args.params)
    out = out_dir(args.out)
    res = redrive(src[0], args.controller, params, out / 'bag')
    write_json(out / 'redrive.json', res)
    print(f"redrive {args.controller}: {res['steps']} steps; command vs recorded: max |diff| "
          f"{res['max_abs_diff']:.3e} mL/min, RMS {res['rms_diff']:.3e}, first divergence "
          f"{res['first_divergence_min']} min; wrote {out}/bag, {out}/redrive.json")
    return 0
