"""Trial benchmark: `fluid-ros trial` throughput, memory and per-phase CPU (trauma, RHC + PID).

Measures, each repeated --reps times, the current tree and (``--baseline REV``) another
commit interleaved run by run, each run a fresh `fluid-ros trial` process in a temporary
directory (pool start-up included):

* N = --big patients with --jobs 2: wall time (min / median / max) and peak RSS of the
  trial's whole process tree (client + workers, summed; /proc sampled every 0.1 s);
* whether patients.csv is byte-identical between the trees (same seed), and if not, how many
  rows differ and by how much;
* --jobs 1 against --jobs 2 at N = --scaling (the speed-up);
* the per-phase CPU per patient (mean and median ms over the N = --big patients, as each
  worker measured it: the journal's ``cpu_ms``): the draw, the reachability oracle, and per
  controller its construction, its closed loop and its metrics; and the client's own CPU per
  patient (the trial process alone, /proc);
* the client's ceiling: ``trial.run`` with patients that cost nothing (a real journal line,
  renumbered) on a local pool and on a Dask LocalCluster of two workers: the patients/s
  beyond which more workers stop helping, and so how many workers of this patient cost the
  design keeps busy (the question of a 64-worker cluster, answered without one).

Not a test: numbers vary with machine load, hence the interleaving and the ratios.

    python bench/bench_trial.py [--reps 3] [--big 10000] [--scaling 1000] [--baseline REV]
"""

from __future__ import annotations

import argparse
import csv
import functools
import hashlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = os.sysconf('SC_PAGE_SIZE')
TICK = os.sysconf('SC_CLK_TCK')

def tree_of(rev: str, tmp: Path) -> Path:
    """A checkout of ``rev`` (git worktree) under ``tmp``."""
    path = tmp / f'tree-{rev}'
    subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', '-f', str(path), rev],
                   check=True, capture_output=True)
    return path


def env_for(tree: Path) -> dict[str, str]:
    return {**os.environ, 'PYTHONPATH': str(tree), 'OPENBLAS_NUM_THREADS': '1'}


def tree_rss_and_cpu(pid: int) -> tuple[int, float]:
    """RSS [bytes] of ``pid`` and its descendants, summed; CPU [s] of ``pid`` alone."""
    kids: dict[int, list[int]] = {}
    cpu = 0.0
    for d in os.listdir('/proc'):
        if d.isdigit():
            try:
                fields = Path(f'/proc/{d}/stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            kids.setdefault(int(fields[1]), []).append(int(d))
            if int(d) == pid:
                cpu = (int(fields[11]) + int(fields[12])) / TICK
    rss, todo = 0, [pid]
    while todo:
        p = todo.pop()
        todo += kids.get(p, [])
        try:
            rss += int(Path(f'/proc/{p}/statm').read_text().split()[1]) * PAGE
        except OSError:
            pass
    return rss, cpu


def phases(journal: Path) -> dict[str, list[float]]:
    """Each phase's CPU [ms] per patient, from the workers' own laps (``cpu_ms``)."""
    out: dict[str, list[float]] = {}
    with journal.open(encoding='utf-8') as fh:
        for line in fh:
            for k, v in json.loads(line).get('cpu_ms', {}).items():
                out.setdefault(k, []).append(v)
    return out


def trial(tree: Path, n: int, jobs: int, keep: Path | None = None
          ) -> tuple[float, int, float, dict[str, list[float]], float]:
    """One trial run: (wall, peak tree RSS, client CPU, phases, the patients' wall).

    In s, bytes, s, ms per patient and phase, s; the patients' wall is trial.json's (without
    start-up, aggregation and report). The csv is kept in ``keep``.
    """
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / 'out'
        t0 = time.monotonic()
        proc = subprocess.Popen([sys.executable, '-m', 'fluid_ros.cli', 'trial', '--cohort',
                                 'trauma', '--patients', str(n), '--jobs', str(jobs), '--out',
                                 str(out)], env=env_for(tree), cwd=tree,   # -m: cwd first
                                stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        peak, cpu = 0, 0.0
        while proc.poll() is None:
            rss, c = tree_rss_and_cpu(proc.pid)
            peak, cpu = max(peak, rss), max(cpu, c)
            time.sleep(0.1)
        wall = time.monotonic() - t0
        if proc.returncode != 0:
            raise SystemExit(f'trial failed ({tree}): {proc.stderr.read()[-2000:]}')
        if keep is not None:
            keep.write_bytes((out / 'patients.csv').read_bytes())
        laps = phases(out / 'patients.jsonl')
        patients_s = json.loads((out / 'trial.json').read_text())['wall_s']
    return wall, peak, cpu, laps, patients_s


def csv_difference(a: Path, b: Path) -> str:
    """How two patients.csv differ: rows, and the largest |Δ| per numeric column."""
    ra, rb = (list(csv.reader(p.open(encoding='utf-8'))) for p in (a, b))
    if ra[0] != rb[0] or len(ra) != len(rb):
        return 'different columns or row counts'
    worst: dict[str, float] = {}
    rows = 0
    for x, y in zip(ra[1:], rb[1:]):
        rows += x != y
        for name, u, v in zip(ra[0], x, y):
            if u != v:
                try:
                    worst[name] = max(worst.get(name, 0.0), abs(float(u) - float(v)))
                except ValueError:
                    worst[name] = math.inf
    return (f'{rows} of {len(ra) - 1} rows differ; max |Δ|: '
            + ', '.join(f'{k} {v:.3g}' for k, v in sorted(worst.items())))


@functools.lru_cache(maxsize=1)
def _template(seed: int, controllers: tuple[str, ...]) -> tuple[str, str]:
    """Patient 0's journal line, split around its number (computed once per worker)."""
    from fluid_ros.run import cohort, trial
    line = trial.journal_line(cohort.load('trauma', {}), seed, 0, controllers)
    head, _, tail = line.partition('"patient":0')
    return head, tail


def free_patient(co: object, seed: int, index: int, controllers: tuple[str, ...]) -> str:
    """A patient that costs nothing: patient 0's real line, renumbered (trial.run's task)."""
    head, tail = _template(seed, tuple(controllers))
    return f'{head}"patient":{index}{tail}'


def client_ceiling(n: int, dask: bool, per_task: int = 1) -> tuple[float, float]:
    """(patients/s, client CPU per patient [ms]) of trial.run on two workers, free patients.

    What the client (and Dask's scheduler) can take at most: the throughput at which more
    workers stop helping. Timed after a warm-up that starts the workers.
    """
    from fluid_ros.run import cohort, trial
    co = cohort.load('trauma', {})
    cluster = client = None
    if dask:
        from distributed import LocalCluster
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None)
        executor, client = trial.dask_executor(cluster.scheduler_address)
    else:
        executor = trial.local_executor(2)
    try:
        with tempfile.TemporaryDirectory() as d:
            trial.run(co, range(16), ['rhc', 'pid'], 0, Path(d), executor, task=free_patient)
            t, cpu = time.monotonic(), time.process_time()
            trial.run(co, range(16, 16 + n), ['rhc', 'pid'], 0, Path(d), executor,
                      task=free_patient, patients_per_task=per_task,
                      max_in_flight=max(64, 8 * per_task))
            wall, cpu = time.monotonic() - t, time.process_time() - cpu
    finally:
        executor.shutdown(wait=True)
        if client is not None:
            client.close()
            cluster.close()
    return n / wall, 1e3 * cpu / n


def stats(xs: list[float], unit: str = 's') -> str:
    return (f'min {min(xs):8.2f}  median {statistics.median(xs):8.2f}  '
            f'max {max(xs):8.2f} {unit}')


def main() -> None:
    """Print the measurements (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--reps', type=int, default=3)
    ap.add_argument('--big', type=int, default=10000)
    ap.add_argument('--scaling', type=int, default=1000)
    ap.add_argument('--baseline', default=None, metavar='REV')
    ap.add_argument('--client-patients', type=int, default=20000,
                    help='free patients for the client ceiling (0: skip)')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        trees = {'current': ROOT}
        if args.baseline:
            trees[f'baseline {args.baseline}'] = tree_of(args.baseline, tmp)
        big: dict[str, list[tuple[float, int, float, dict[str, list[float]], float]]] = \
            {k: [] for k in trees}
        scale: dict[str, dict[int, list[tuple[float, float]]]] = \
            {k: {1: [], 2: []} for k in trees}
        for rep in range(args.reps):                    # interleaved, tree by tree
            for name, tree in trees.items():
                big[name].append(trial(tree, args.big, 2, tmp / f'{name}-{rep}.csv'))
                for jobs in (1, 2):
                    r = trial(tree, args.scaling, jobs)
                    scale[name][jobs].append((r[0], r[4]))
        print(f'trauma cohort, RHC + PID, seed 0, {args.reps} runs per tree, interleaved')
        for name in trees:
            walls = [w for w, *_ in big[name]]
            print(f'{name}: N = {args.big}, --jobs 2: {stats(walls)}')
            print(f'{name}:   of which the patients (trial.json wall_s): '
                  f'{stats([r[4] for r in big[name]])}')
            print(f'{name}:   peak RSS (client + workers): '
                  f'{stats([r / 2**20 for _, r, *_ in big[name]], "MB")}')
            print(f'{name}:   client CPU per patient: '
                  f'{1e3 * statistics.median(r[2] for r in big[name]) / args.big:.2f} ms')
            for i, what in ((0, 'whole run'), (1, 'patients alone')):
                one, two = (statistics.median(w[i] for w in scale[name][j]) for j in (1, 2))
                print(f'{name}: N = {args.scaling}, {what}: --jobs 1 {one:.2f} s, --jobs 2 '
                      f'{two:.2f} s: 1 → 2 workers {one / two:.2f}×')
        csvs = sorted(tmp.glob('*.csv'))
        digests = {hashlib.sha256(p.read_bytes()).hexdigest()[:16] for p in csvs}
        print(f'patients.csv: {len(digests)} distinct digest(s) over every run and tree '
              f'({"identical" if len(digests) == 1 else "DIFFERENT"})')
        if len(digests) > 1:
            print(f'  {csvs[0].name} vs {csvs[-1].name}: {csv_difference(csvs[0], csvs[-1])}')
        if len(trees) > 1:
            cur, base = (statistics.median(w for w, *_ in big[k]) for k in trees)
            print(f'current / baseline wall at N = {args.big}: {cur / base:.2f}')
        print(f'per-phase CPU per patient, mean (median) over N = {args.big}, first run (ms):')
        for name in trees:
            laps = big[name][0][3]
            if not laps:
                print(f'  {name}: not recorded (this tree writes no cpu_ms)')
                continue
            total = sum(statistics.fmean(v) for v in laps.values())
            print(f'  {name}: ' + ', '.join(f'{k} {statistics.fmean(v):.2f} '
                                             f'({statistics.median(v):.2f})'
                                             for k, v in laps.items())
                  + f'; sum of means {total:.1f}')
        if args.client_patients:
            mean_ms = sum(statistics.fmean(v) for v in big['current'][0][3].values())
            print(f'client ceiling (free patients, 2 workers, N = {args.client_patients}); a '
                  f'patient here costs {mean_ms:.1f} ms of worker CPU:')
            for dask, per_task in ((False, 1), (True, 1), (True, 8), (True, 32)):
                rate, cpu = client_ceiling(args.client_patients, dask, per_task)
                print(f'  {"Dask LocalCluster" if dask else "local process pool"}, '
                      f'--patients-per-task {per_task}: {rate:.0f} patients/s, client CPU '
                      f'{cpu:.2f} ms per patient; enough for {rate * mean_ms / 1e3:.0f} workers')
        for tree in trees.values():
            if tree != ROOT:
                subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force',
                                str(tree)], capture_output=True)


if __name__ == '__main__':
    main()
