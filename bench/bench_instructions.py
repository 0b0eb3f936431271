"""Instructions per RHC step, counted by valgrind: an A/B that the machine's load cannot blur.

Wall-clock A/B runs on a shared 2-core machine resolve differences of 10 % at best (its
speed varies 2× within a session). Instruction counts do not vary with load: callgrind counts
every instruction the process executes, deterministically for the same inputs. They are not
time — a cache miss costs no instruction — so this complements ``bench_core.py``; it does not
replace it.

Measured: the same 60 recorded closed-loop inputs of the paper scenario (measurement, infused
volume, delivered rate per step, from one in-process run) fed to ``Controller.step`` of
``--controllers`` fresh RHC controllers (shrinking horizon, the default). Two processes per
tree: one builds the controllers and steps them, one only builds them; the difference divided
by the number of steps is the whole step's instruction count. The baseline is the code at
``--base`` (a git worktree, made and removed here), counted in the same run.

    python bench/bench_instructions.py [--base REV] [--controllers N]

Needs ``valgrind`` on PATH (about 1–2 min per process; the two of a tree run in parallel).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import sys
from fluid_ros.run import factory, scenarios, sim
n_ctrl, step = int(sys.argv[1]), sys.argv[2] == 'step'
p = scenarios.load('paper')
ref = sim.run(p, 'rhc').steps
inputs = [(s.t_min, s.measured_bv_ml, ref[k - 1].infused_ml if k else 0.0,
           ref[k - 1].delivered_ml_min if k else None) for k, s in enumerate(ref)]
ctrls = [factory.controller('rhc', p) for _ in range(n_ctrl)]
if step:
    for c in ctrls:
        c.keep_plans = False
        for t, z, infused, applied in inputs:
            c.step(t, z, infused, applied_rate_ml_min=applied)
print('steps', len(inputs))
"""


def count(tree: Path, n_ctrl: int, step: bool, tmp: Path) -> tuple[int, int]:
    """(instructions, steps per controller) of one child process under callgrind."""
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONHASHSEED='0', OMP_NUM_THREADS='1',
               OPENBLAS_NUM_THREADS='1')
    out = tmp / f'cg.{os.getpid()}.{id(tree)}.{int(step)}.%p'
    # --trace-children: the ROS wheels' .pth re-executes the interpreter at start-up
    r = subprocess.run(['valgrind', '--tool=callgrind', '--trace-children=yes',
                        f'--callgrind-out-file={out}', sys.executable, '-c', CHILD,
                        str(n_ctrl), 'step' if step else 'build'],
                       cwd=tree, env=env, capture_output=True, text=True, timeout=3600)
    collected = re.findall(r'Collected\s*:\s*(\d+)', r.stderr)
    steps = re.search(r'steps (\d+)', r.stdout)
    if r.returncode != 0 or not collected or steps is None:
        raise SystemExit(f'callgrind run failed in {tree} (exit {r.returncode}):\n'
                         f'{r.stdout[-2000:]}\n{r.stderr[-2000:]}')
    return int(collected[-1]), int(steps.group(1))


def per_step(tree: Path, n_ctrl: int, tmp: Path) -> float:
    with ThreadPoolExecutor(2) as pool:
        stepped, built = pool.map(lambda s: count(tree, n_ctrl, s, tmp), (True, False))
    return (stepped[0] - built[0]) / (n_ctrl * stepped[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--base', default='HEAD~1', help='git revision to compare with')
    ap.add_argument('--controllers', type=int, default=20)
    args = ap.parse_args()
    if shutil.which('valgrind') is None:
        raise SystemExit('bench_instructions: valgrind is not installed (apt install valgrind)')
    if args.controllers < 1:
        raise SystemExit('bench_instructions: --controllers must be at least 1')
    with tempfile.TemporaryDirectory(prefix='bench-instr-') as d:
        tmp = Path(d)
        base = tmp / 'base'
        subprocess.run(['git', 'worktree', 'add', '--detach', '-q', str(base), args.base],
                       cwd=ROOT, check=True)
        try:
            rev = subprocess.run(['git', 'rev-parse', '--short', args.base], cwd=ROOT,
                                 capture_output=True, text=True, check=True).stdout.strip()
            ours = per_step(ROOT, args.controllers, tmp)
            theirs = per_step(base, args.controllers, tmp)
        finally:
            subprocess.run(['git', 'worktree', 'remove', '--force', str(base)], cwd=ROOT,
                           check=False)
    print(f'Whole RHC step (Controller.step, paper, shrinking horizon), instructions per step '
          f'(callgrind), {args.controllers} controllers x 60 recorded steps:')
    print(f'  this tree        {ours:12,.0f}')
    print(f'  base {rev:<11} {theirs:12,.0f}')
    print(f'  ratio this / base {ours / theirs:11.3f}')


if __name__ == '__main__':
    main()
