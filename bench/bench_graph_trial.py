"""Through-the-graph trial benchmark: patients per minute of `fluid-ros trial --through-graph`.

    python bench/bench_graph_trial.py [--reps 2] [--patients 100]

Each repetition is a fresh `fluid-ros trial --through-graph --cohort mismatch --controllers
rhc,pid` (graph start-up included) on loopback in a fresh ROS_DOMAIN_ID, against the
in-process trial of the same patients (`--jobs 2`) measured in the same run. Printed: the
median wall time and patients per minute of each, their ratio, and where a graph session's
wall time goes (the patient's `session_wall_s`, median over sessions, and the handshake
between sessions: the rest of the wall time per patient). Not a test: numbers vary with load.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fluid_ros import graph
from fluid_ros.graph import spawn


def trial(n: int, through_graph: bool) -> tuple[float, list[float]]:
    """One trial process: (wall [s], each RHC session's session_wall_s [s])."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / 'out'
        args = ['trial', '--cohort', 'mismatch', '--patients', str(n), '--controllers',
                'rhc,pid', '--out', str(out)]
        env = None
        if through_graph:
            dom = graph.random_domain_id()
            args += ['--through-graph', '--domain-id', str(dom)]
            env = dict(spawn.ros_env(dom), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        else:
            args += ['--jobs', '2']
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, '-m', 'fluid_ros.cli', *args], env=env,
                           capture_output=True, text=True)
        dt = time.monotonic() - t0
        if r.returncode != 0:
            raise SystemExit(f'trial failed:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}')
        sessions: list[float] = []
        if through_graph:
            from fluid_ros.io import records
            for bag_dir in sorted((out / 'graph' / 'rhc' / 'sessions').iterdir()):
                rec = records.from_bag(bag_dir)['rhc']
                sessions.append(float(rec.end['session_wall_s']))
        json.loads((out / 'trial.json').read_text())         # the trial finished whole
    return dt, sessions


def main() -> None:
    """Run the repetitions and print medians and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--reps', type=int, default=2)
    ap.add_argument('--patients', type=int, default=100)
    a = ap.parse_args()
    n = a.patients
    graph_walls, ref_walls, session_walls = [], [], []
    for _ in range(a.reps):
        w, s = trial(n, True)
        graph_walls.append(w)
        session_walls += s
        ref_walls.append(trial(n, False)[0])
    g, r = statistics.median(graph_walls), statistics.median(ref_walls)
    s = statistics.median(session_walls)
    print(f'mismatch cohort, {n} patients x (RHC + PID), {a.reps} repetitions, medians:')
    print(f'  through the graph  {g:7.1f} s  {60.0 * n / g:6.1f} patients/min')
    print(f'  in-process --jobs 2 {r:6.1f} s  {60.0 * n / r:6.1f} patients/min')
    print(f'  ratio graph / in-process: {g / r:.1f}x')
    print(f'  RHC session (60 periods) {s:.3f} s = {1e3 * s / 60:.1f} ms per period; '
          f'handshake and start-up per patient {g / n - s:.3f} s')
    print('  goal: >= 100 patients/min through the graph')


if __name__ == '__main__':
    main()
