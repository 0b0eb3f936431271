"""Safety latency benchmark: SIGKILL of the controller → the pump's safe state (liveliness).

For each real-time factor, N trials: a loop without recorder (pump with its supervisor,
controller, patient) paced at that factor, the controller SIGKILLed once the pump delivers,
at a varied phase; the latency is the pump's own log stamp of "controller liveliness lost"
minus the kill's wall time. Prints min / median / p90 / max, how many trials were within
the 1 s target, and the median as a multiple of the liveliness lease (the floor: no pump
can know sooner). The test suite checks the behaviour only (every kill caught by
liveliness, before the command watchdog: test_adversary); the timing targets live here,
where the machine's load is printed next to them. Not a test.

    python bench/bench_safety.py [--trials 10] [--rates 1,10]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))  # rosutil

from fluid_ros import blas, graph
from fluid_ros.graph import domains, spawn
from fluid_ros.run import scenarios, schema


def _params(tmp: Path, rate: float) -> Path:
    vals = schema.validate({'graph.mode': 'paced', 'graph.real_time_factor': rate,
                               'pump.safe_rate_ml_min': 1.0, 'pump.publish_period_s': 0.1})
    f = tmp / 'params.yaml'
    f.write_text(scenarios.render_yaml(vals), encoding='utf-8')
    return f


def _stamps(log: str, text: str) -> list[float]:
    return [float(line.split('] [', 2)[1]) for line in log.splitlines()
            if text in line and line.startswith('[')]


def trial(rate: float, phase_s: float) -> float | None:
    """One kill; latency [s], or None if the pump never noticed it."""
    from rosutil import ros_context  # the tests' probe (test/rosutil.py)
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    with tempfile.TemporaryDirectory() as d, \
            domains.reserve(10, graph.DOMAIN_ID_RANGE[1]) as reserved:   # this trial's only
        tmp = Path(d)
        params = _params(tmp, rate)
        domain = reserved.domain_id
        env = spawn.ros_env(domain)
        procs = {}
        for _, exe in graph.loop_processes('rhc', record=False):
            log = open(tmp / f'{exe}.log', 'w')
            procs[exe] = subprocess.Popen(spawn.node_command(exe, '/t', params), env=env,
                                          stdout=log, stderr=subprocess.STDOUT,
                                          start_new_session=True)
        try:
            with ros_context(domain, 'bench_probe') as (node, ex):
                seen: list[float] = []
                node.create_subscription(Float64, '/t/pump/infusion_rate',
                                         lambda m: seen.append(m.data), c.QOS_DATA)
                deadline = time.monotonic() + 90
                while time.monotonic() < deadline and not any(v > 5.0 for v in seen):
                    ex.spin_once(timeout_sec=0.05)
                end = time.monotonic() + phase_s
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.01)
                t_kill = time.time()
                procs['controller'].send_signal(signal.SIGKILL)
                end = time.monotonic() + 3.0
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.05)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
            for p in procs.values():
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
        lost = [t for t in _stamps((tmp / 'pump.log').read_text(), 'liveliness lost')
                if t > t_kill]
        return lost[0] - t_kill if lost else None


def main() -> None:
    """Print the latency distribution per real-time factor."""
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--trials', type=int, default=10)
    ap.add_argument('--rates', default='1,10')
    args = ap.parse_args()
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    for rate in (float(r) for r in args.rates.split(',')):
        got = [trial(rate, 0.3 + 0.4 * k / max(1, args.trials - 1))
               for k in range(args.trials)]
        ok = sorted(x for x in got if x is not None)
        missed = len(got) - len(ok)
        if not ok:
            print(f'x{rate:g}: no kill noticed in {len(got)} trials')
            continue
        p90 = ok[min(len(ok) - 1, int(round(0.9 * (len(ok) - 1))))]
        print(f'x{rate:g}: SIGKILL → safe state  min {ok[0]:.3f}  median '
              f'{statistics.median(ok):.3f}  p90 {p90:.3f}  max {ok[-1]:.3f} s; '
              f'{sum(x <= 1.0 for x in ok)}/{len(got)} within 1 s; median '
              f'{statistics.median(ok) / graph.COMMAND_LEASE_S:.2f}x the lease'
              + (f'; {missed} not noticed' if missed else ''))


if __name__ == '__main__':
    main()
