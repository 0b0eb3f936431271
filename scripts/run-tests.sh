#!/usr/bin/env bash
# Install everything, then run the whole test suite (lint included). Extra args go to pytest.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/setup-venv.sh")
# shellcheck source=scripts/ros-env.sh
. "$root/scripts/ros-env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # tests never leave loopback
cd "$root"
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider "$@"
