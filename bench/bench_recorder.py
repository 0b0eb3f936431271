"""Recorder benchmark: sustained messages/s without loss on loopback; bag size per sim hour.

    python bench/bench_recorder.py [--seconds S] [--rates R1,R2,...]

For each offered rate a fresh recorder records one Float64 topic published from this
process (reliable, keep-last 100, as the data topics) for S seconds; loss = published −
recorded. The bag size per simulated hour is measured on an in-process paper run
recorded in the same invocation (RHC and PID loops).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))  # rosutil

from fluid_ros import blas, graph
from fluid_ros.graph import launcher
from fluid_ros.io import bag, run_bag
from fluid_ros.run import scenarios, sim


def one_rate(tmp: Path, rate: float, seconds: float) -> tuple[int, int, float]:
    from rosutil import ros_context  # the tests' probe (test/rosutil.py)
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    d = graph.random_domain_id()
    env = launcher.ros_env(d)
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


def main() -> None:
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--rates', default='200,1000,2000,5000')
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


if __name__ == '__main__':
    main()
