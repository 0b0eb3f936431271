#!/usr/bin/env bash
# Main job: install everything, then run the paper scenarios (noiseless and ±250 mL noise),
# RHC vs PID, writing summary.json, trajectory.csv and figure.png under out/.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/setup-venv.sh")
# shellcheck source=scripts/ros-env.sh
. "$root/scripts/ros-env.sh"
out="${1:-$root/out}"
for scenario in paper paper-noise; do
  "$venv/bin/fluid-ros" simulate --scenario "$scenario" --controllers rhc,pid --out "$out/$scenario"
done
