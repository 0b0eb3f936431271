"""``fluid-ros target``: ask a running loop's controller for a new target BV (as its clinician)."""

from __future__ import annotations

import argparse
import os

from fluid_ros.cli.common import domain_id
from fluid_ros.graph import spawn

HELP = "request a new target BV from a loop's controller and print its answer"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('--loop', default='rhc', help='the loop (its namespace), default rhc')
    p.add_argument('--bv', type=float, nargs='+', required=True,
                   help='target blood volume(s) [mL], requested in turn (the controller locks '
                        'the first writer: one process per run)')
    p.add_argument('--as', dest='name', default='clinician',
                   help="this node's name: the loop's graph.target_source (default clinician)")
    p.add_argument('--domain-id', type=domain_id, default=None)


def run(args: argparse.Namespace) -> int:
    """Send target requests to /LOOP/controller/target_request, each awaiting its answer.

    Exit 0 if the controller accepted every one, 1 if it refused one or did not answer (the
    answers come on controller/target_ack; the controller obeys only the node the launch
    named by graph.target_source), 2 on bad arguments.
    """
    from fluid_ros.nodes import clinician
    env = spawn.ros_env(args.domain_id)
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                           'FASTDDS_DEFAULT_PROFILES_FILE')})
    ros_args = ['fluid-ros-target', '--ros-args', '-r', f"__ns:=/{args.loop.strip('/')}"]
    return clinician.main(ros_args, args.name, args.bv)
