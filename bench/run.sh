#!/usr/bin/env bash
# Run every benchmark (one command): bash bench/run.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/setup-venv.sh")
# shellcheck source=scripts/ros-env.sh
. "$root/scripts/ros-env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   # benchmarks never leave loopback
cd "$root"
"$venv/bin/python" bench/bench_core.py "$@"
"$venv/bin/python" bench/bench_graph.py
"$venv/bin/python" bench/bench_recorder.py
"$venv/bin/python" bench/bench_hil.py
"$venv/bin/python" bench/bench_trial.py
"$venv/bin/python" bench/bench_safety.py
