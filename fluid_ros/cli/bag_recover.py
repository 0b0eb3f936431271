"""``fluid-ros bag-recover``: rescue an unfinished recording into a complete bag."""

from __future__ import annotations

import argparse

HELP = 'rescue an unfinished recording'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('bag', help='the damaged bag (directory or .mcap)')
    p.add_argument('out', help='new bag directory to create')


def run(args: argparse.Namespace) -> int:
    """Rescue an unfinished recording (e.g. after SIGKILL) into a complete bag."""
    from fluid_ros.io import bag
    counts = bag.recover(args.bag, args.out)
    print(f'recovered {sum(counts.values())} messages on {len(counts)} topics into {args.out}')
    return 0
