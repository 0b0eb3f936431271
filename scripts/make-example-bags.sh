#!/usr/bin/env bash
# Regenerate bags/: the paper scenarios (noiseless, ±250 mL noise), RHC and PID, recorded by
# the in-process simulator in the graph's bag format, with the summary each run produced.
#   bash scripts/make-example-bags.sh
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv=$("$root/scripts/setup-venv.sh")
for scenario in paper paper-noise; do
  rm -rf "$root/bags/$scenario"
  tmp=$(mktemp -d)
  "$venv/bin/fluid-ros" simulate --scenario "$scenario" --controllers rhc,pid --out "$tmp" \
    --bag "$root/bags/$scenario" >/dev/null
  cp "$tmp/summary.json" "$root/bags/$scenario/summary.json"
  rm -rf "$tmp"
done
du -sh "$root"/bags/*/*/bag
