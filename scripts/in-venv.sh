#!/usr/bin/env bash
# The one prologue of the test and benchmark commands: install everything
# (scripts/setup-venv.sh), keep DDS on loopback in a fresh domain (scripts/ros-env.sh), then
# run "$@" from the checkout with the venv first on PATH.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/setup-venv.sh")
# shellcheck source=scripts/ros-env.sh
. "$root/scripts/ros-env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # tests and benchmarks never leave loopback
export PATH="$venv/bin:$PATH"
cd "$root"
exec "$@"
