"""``fluid-ros``: the package's own command line (works without a ROS 2 install).

One module per verb, each with ``HELP``, ``add_arguments(parser)`` and ``run(args)``:
``simulate`` (in-process closed loop), ``ocp`` (one open-loop RBF-Galerkin solve, or a
convergence study), ``launch`` (the ROS 2 node graph), ``report`` (metrics and figure
from bags), ``compare`` (two bags), ``redrive`` (a controller open loop on a recorded
session), ``replay`` (republish a bag), ``bag-recover`` (rescue an unfinished recording)
and ``trial`` (a virtual-patient cohort). Bad input gives a one-line error on stderr and
exit status 2, never a traceback. The top layer: it may import any other.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from fluid_ros.cli.common import EXIT_USAGE
from fluid_ros.errors import ParameterError
from fluid_ros.io.bag import BagError

# verb → module under fluid_ros.cli (imported when the parser is built: each is small)
VERBS: dict[str, str] = {'simulate': 'simulate', 'ocp': 'ocp', 'launch': 'launch',
                         'report': 'report', 'compare': 'compare', 'redrive': 'redrive',
                         'replay': 'replay', 'bag-recover': 'bag_recover', 'trial': 'trial'}


def build_parser() -> argparse.ArgumentParser:
    """The argparse tree (also used by the docs test)."""
    ap = argparse.ArgumentParser(prog='fluid-ros', description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest='verb', required=True, metavar='VERB')
    for verb, module in VERBS.items():
        mod = importlib.import_module(f'fluid_ros.cli.{module}')
        p = sub.add_parser(verb, help=mod.HELP, description=mod.run.__doc__)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fluid-ros`` console script."""
    from fluid_ros import blas
    blas.single_thread()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ParameterError, BagError) as exc:
        print(f'fluid-ros {args.verb}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:            # e.g. ENOSPC while writing summary.json or figure.png
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'fluid-ros {args.verb}: error: {where}{exc.strerror or exc} (nothing more '
              'was written)', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
