"""``fluid-ros``: the package's own command line (works without a ROS 2 install).

One module per verb, each with ``HELP``, ``add_arguments(parser)`` and ``run(args)``:
``simulate`` (in-process closed loop), ``ocp`` (one open-loop RBF-Galerkin solve, or a
convergence study), ``launch`` (the ROS 2 node graph), ``report`` (metrics and figure
from bags), ``compare`` (two bags), ``redrive`` (a controller open loop on a recorded
session), ``replay`` (republish a bag), ``bag-recover`` (rescue an unfinished recording),
``trial`` (a virtual-patient cohort), ``target`` (a clinician's target request to a
running loop) and ``check-controller`` (the conformance battery against any
controller). Bad input gives a one-line error on stderr and exit status 2, never a
traceback. The top layer: it may import any other.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Sequence

from fluid_ros.errors import ParameterError

# verb → module under fluid_ros.cli (imported when the parser is built: each is small)
VERBS: dict[str, str] = {'simulate': 'simulate', 'ocp': 'ocp', 'launch': 'launch',
                         'report': 'report', 'compare': 'compare', 'redrive': 'redrive',
                         'replay': 'replay', 'bag-recover': 'bag_recover', 'trial': 'trial',
                         'target': 'target', 'check-controller': 'check_controller'}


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


def _launch_head_start(argv: Sequence[str]) -> None:
    """``launch``: the node fork server starts now, its imports alongside this process's.

    Every loop's nodes come from the same modules whichever the controllers; the live view
    only with ``--live``. Anything else here is decided later, by ``launch`` itself.
    """
    from fluid_ros.graph import spawn
    given = {a.partition('=')[0] for a in argv}
    if {'--spawn', '-h', '--help'} & given or spawn.DEFAULT_SPAWN != 'fork':
        return                              # left to the parsed arguments
    try:
        env = spawn.ros_env()
    except ParameterError:
        return                              # e.g. a bad ROS_DOMAIN_ID: launch reports it
    spawn.start_fork_server(spawn.executables(('rhc', 'pid'), live='--live' in argv), env)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fluid-ros`` console script."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    if args_in[:1] == ['launch']:
        _launch_head_start(args_in[1:])
    from fluid_ros import blas
    blas.single_thread()
    args = build_parser().parse_args(args_in)
    code = _run(args)
    if argv is None and args.verb == 'launch':
        # a command-line launch has written and closed everything (its nodes are gone):
        # skip the interpreter's teardown of numpy, CasADi and matplotlib (0.3 s here)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _run(args: argparse.Namespace) -> int:
    """The verb, with bad input as a one-line error and exit status 2."""
    from fluid_ros.cli.common import EXIT_USAGE
    from fluid_ros.io.bag import BagError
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
