#!/usr/bin/env bash
# Main job: install everything, then run the paper scenarios (noiseless and ±250 mL noise)
# through the ROS 2 node graph (patient, RHC / PID controller, pump, recorder as separate
# processes, lockstep), RHC vs PID. Each run leaves out/<scenario>/ with summary.json,
# trajectory.csv, figure.png, params.yaml, logs/ and one MCAP bag per loop (<ctrl>/bag).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/setup-venv.sh")
# shellcheck source=scripts/ros-env.sh
. "$root/scripts/ros-env.sh"
out="${1:-$root/out}"
for scenario in paper paper-noise; do
  rm -rf "${out:?}/$scenario"
  "$venv/bin/fluid-ros" launch --scenario "$scenario" --controllers rhc,pid --mode lockstep \
    --out "$out/$scenario"
done
