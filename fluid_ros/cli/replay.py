"""``fluid-ros replay``: republish a bag with its timing and /clock (like ros2 bag play)."""

from __future__ import annotations

import argparse
import os

from fluid_ros.cli.common import bag_dirs, domain_id
from fluid_ros.graph import spawn

HELP = 'republish a bag with /clock'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb."""
    p.add_argument('bag')
    p.add_argument('--rate', type=float, default=1.0, help='time scale (default 1.0)')
    p.add_argument('--topics', nargs='*', default=None, help='only these topics')
    p.add_argument('--namespace', default='/replay',
                   help="prefix for every replayed topic (default /replay; '' = as recorded)")
    p.add_argument('--domain-id', type=domain_id, default=None)


def run(args: argparse.Namespace) -> int:
    """Republish a bag with its timing and /clock (loopback, like ros2 bag play)."""
    from fluid_ros.nodes import replay
    bag = bag_dirs([args.bag])[0]
    env = spawn.ros_env(args.domain_id)
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                                           'FASTDDS_DEFAULT_PROFILES_FILE')})
    ros_args = ['fluid-ros-replay', '--ros-args', '-p', f'replay.bag:={bag}',
                '-p', f'replay.rate:={float(args.rate)}']
    if args.topics:
        ros_args += ['-p', 'replay.topics:=[' + ','.join(f"'{t}'" for t in args.topics) + ']']
    ros_args += ['-p', f"replay.namespace:='{args.namespace}'"]
    print(f"replaying {bag} at {args.rate}x under {args.namespace or '/'} on ROS_DOMAIN_ID="
          f"{env['ROS_DOMAIN_ID']}")
    return replay.main(ros_args)
