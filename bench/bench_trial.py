"""Trial benchmark: cohort throughput of `fluid-ros trial` (trauma cohort, RHC + PID).

Measures, each repeated --reps times in this run (min / median / max wall):
* N = 1,000 patients with --jobs 2 (target: ≤ 60 s on a 2-core machine);
* per-patient time at N = 10, 100, 1,000 (flat in N: the ratio to N = 10);
* --jobs 1 against --jobs 2 at N = 200 (speed-up; target ≥ 1.7×).
Each measurement is a fresh `fluid-ros trial` process (pool start-up included), in a
temporary directory. Not a test: numbers vary with machine load.

    python bench/bench_trial.py [--reps 3] [--big 1000]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def wall(n: int, jobs: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, '-m', 'fluid_ros.cli', 'trial', '--cohort',
                            'trauma', '--patients', str(n), '--jobs', str(jobs), '--out',
                            str(Path(d) / 'out')], capture_output=True, text=True)
        dt = time.monotonic() - t0
        if r.returncode != 0:
            raise SystemExit(f'trial failed: {r.stderr[-2000:]}')
    return dt


def stats(xs: list[float]) -> str:
    return f'min {min(xs):7.2f}  median {statistics.median(xs):7.2f}  max {max(xs):7.2f} s'


def main() -> None:
    """Print the three measurements."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--reps', type=int, default=3)
    ap.add_argument('--big', type=int, default=1000)
    args = ap.parse_args()
    print(f'trauma cohort, RHC + PID, {args.reps} repetitions each')
    big = [wall(args.big, 2) for _ in range(args.reps)]
    print(f'N = {args.big}, --jobs 2: {stats(big)}  (target ≤ 60 s)')
    per = {}
    for n in (10, 100):
        per[n] = statistics.median([wall(n, 2) / n for _ in range(args.reps)])
    per[args.big] = statistics.median(big) / args.big
    for n, v in per.items():
        print(f'per patient at N = {n:>5}: {1e3 * v:7.1f} ms  ({v / per[10]:.2f}× N = 10)')
    one = [wall(200, 1) for _ in range(args.reps)]
    two = [wall(200, 2) for _ in range(args.reps)]
    print(f'N = 200, --jobs 1: {stats(one)}')
    print(f'N = 200, --jobs 2: {stats(two)}')
    print(f'speed-up 1 → 2 workers: {statistics.median(one) / statistics.median(two):.2f}× '
          '(target ≥ 1.7×)')


if __name__ == '__main__':
    main()
