"""Recorder benchmark: sustained messages/s without loss on loopback; bag size per sim hour.

    python bench/bench_recorder.py [--seconds S] [--rates R1,R2,...]

For each offered rate a fresh recorder records one Float64 topic published from this
process (reliable, keep-last 100, as the data topics) for S seconds; loss = published −
recorded. The bag size per simulated hour is measured on an in-process paper run
recorded in the same invocation (RHC and PID loops).

SIGKILL loss (``--kills N``): a paced loop (×120) with its recorder at the default flush
period, the recorder SIGKILLed at a varied phase of it; lost = wall seconds from the oldest
BV sample a probe saw before the kill that the rescued bag lacks, to the kill. Against the
documented bound (one flush period + its 50 ms timer), as a ratio to the flush period.
test_bags checks that a kill loses only a tail (the rescued bag is the samples in order).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))  # rosutil

from fluid_ros import blas, graph
from fluid_ros.graph import domains, spawn
from fluid_ros.io import bag, run_bag
from fluid_ros.run import scenarios, schema, sim

FLUSH_S = 1.0        # the recorder's default flush period (recorder.flush_period_s) [s]


def one_rate(tmp: Path, rate: float, seconds: float) -> tuple[int, int, float]:
    from rosutil import ros_context  # the tests' probe (test/rosutil.py)
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    d = graph.random_domain_id()
    env = spawn.ros_env(d)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'    # benchmarks never leave loopback
    out = tmp / f'rec{int(rate)}_{d}'
    rec = subprocess.Popen([sys.executable, '-m', 'fluid_ros.nodes', 'recorder', '--ros-args',
                            '-r', '__ns:=/b', '-p', f'recorder.output_dir:={out}',
                            '-p', 'recorder.wait_for_loop:=false'], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    with ros_context(d, 'bench_pub') as (node, ex):
        pub = node.create_publisher(Float64, '/b/patient/blood_volume', c.QOS_DATA)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        sent, t0 = 0, time.monotonic()
        period = 1.0 / rate
        while (now := time.monotonic()) - t0 < seconds:
            due = int((now - t0) / period) + 1
            while sent < due:
                pub.publish(Float64(data=float(sent)))
                sent += 1
            time.sleep(min(period, 0.001))
        achieved = sent / (time.monotonic() - t0)
        time.sleep(1.0)                              # let the recorder drain
    rec.send_signal(signal.SIGINT)
    rec.wait(30)
    got = sum(1 for _ in bag.read(out))
    return sent, got, achieved


def kill_loss(tmp: Path, phase: float, rate: float = 120.0) -> float:
    """One recorder SIGKILL ``phase`` of a flush period into a chunk: wall seconds lost."""
    from rosutil import ros_context, spin_until, timed  # the tests' probe (test/rosutil.py)
    vals = schema.validate({'graph.mode': 'paced', 'graph.real_time_factor': rate,
                            'graph.expect_recorder': True})
    params = tmp / 'params.yaml'
    params.write_text(scenarios.render_yaml(vals), encoding='utf-8')
    out = tmp / 'bag'
    procs = []
    with domains.reserve(10, graph.DOMAIN_ID_RANGE[1]) as dom:
        env = spawn.ros_env(dom.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        rec_args = ('-p', f'recorder.output_dir:={out}',
                    '-p', f'recorder.flush_period_s:={FLUSH_S}')
        for exe, extra in [('recorder', rec_args)] + [
                (e, ()) for _, e in graph.loop_processes('rhc', record=False)]:
            procs.append(subprocess.Popen(spawn.node_command(exe, '/t', params, extra),
                                          env=env, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.STDOUT, start_new_session=True))
        try:
            with ros_context(dom.domain_id, 'bench_probe') as (node, ex):
                seen = timed(node, '/t/patient/blood_volume')
                if not spin_until(ex, lambda: len(seen) >= 6, 90):
                    raise SystemExit('kill loss: the loop never ran')
                spin_until(ex, lambda: False, phase * FLUSH_S)      # into a chunk
                t_kill = time.monotonic()
                procs[0].send_signal(signal.SIGKILL)
                procs[0].wait(10)
        finally:
            for pr in procs[1:]:
                pr.send_signal(signal.SIGINT)
            for pr in procs[1:]:
                try:
                    pr.wait(10)
                except subprocess.TimeoutExpired:
                    pr.kill()
    r = subprocess.run([sys.executable, '-m', 'fluid_ros.cli', 'bag-recover', str(out),
                        str(tmp / 'rescued')], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise SystemExit(f'bag-recover failed: {r.stderr}')
    got = [m.msg.data for m in bag.read(tmp / 'rescued', {'/t/patient/blood_volume'})]
    values = [v for _, v in seen]
    # the rescued bag is a prefix of the session; the probe may have joined a little later:
    # align on the first place the two agree (test_bags checks the prefix itself)
    start = next((i for i in range(len(got)) if got[i:i + 3] == values[:len(got[i:i + 3])]),
                 len(got))
    kept = len(got) - start
    before_kill = [t for t, _ in seen if t <= t_kill]
    return t_kill - before_kill[kept] if kept < len(before_kill) else 0.0


def main() -> None:
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--rates', default='200,1000,2000,5000')
    ap.add_argument('--kills', type=int, default=5, help='recorder SIGKILLs (0: none)')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        print(f'Recorder throughput (one Float64 topic, {args.seconds:g} s per rate, loopback)')
        best = 0.0
        for r in map(float, args.rates.split(',')):
            sent, got, achieved = one_rate(tmp, r, args.seconds)
            lost = sent - got
            print(f'  offered {r:7.0f}/s (achieved {achieved:7.0f}/s): sent {sent:6d}, '
                  f'recorded {got:6d}, lost {lost:5d}')
            if lost == 0:
                best = max(best, achieved)
        print(f'  highest rate sustained without loss: {best:.0f} msg/s '
              '(the loop itself publishes ~10 msg per control period)')
        p = scenarios.load('paper')
        for c in ('rhc', 'pid'):
            b = run_bag.write_run_bag(sim.run(p, c), p, tmp / f'size_{c}', c)
            size = bag.mcap_file(b).stat().st_size
            hours = p['scenario.duration_min'] / 60.0
            print(f'Bag size, {c} loop: {size / hours / 1024:.1f} KiB per simulated hour '
                  '(1-min control period, zstd chunks)')
        if args.kills:
            flush_s = FLUSH_S
            lost = []
            for k in range(args.kills):
                (tmp / f'kill{k}').mkdir()
                lost.append(kill_loss(tmp / f'kill{k}', 0.1 + 0.8 * k / max(1, args.kills - 1)))
            print(f'Recorder SIGKILL (paced x120, flush period {flush_s:g} s), {args.kills} kills:'
                  f' lost median {np.median(lost):.3f} s, max {max(lost):.3f} s = '
                  f'{max(lost) / flush_s:.2f}x the flush period (bound {flush_s + 0.05:g} s)')


if __name__ == '__main__':
    main()
