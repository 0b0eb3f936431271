"""Graph benchmark: lockstep wall time vs in-process, and paced measurement→command latency.

    python bench/bench_graph.py [--reps N]

Everything runs on loopback in a fresh ROS_DOMAIN_ID per run. Printed: medians over
the repetitions, and the ratio graph / in-process measured in the same invocation. Paced,
also the start latency: the wall time the first period lacks delivery (before the first
command reaches the pump: 1 − delivered/commanded of period 0, from the patient's record),
against the measurement → command latency of the same runs (test_adversary checks only
that it is a part of the first period).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))  # rosutil

from fluid_ros import blas, graph
from fluid_ros.graph import spawn
from fluid_ros.io import records
from fluid_ros.run import scenarios, sim

HERE = Path(__file__).resolve().parent


def fluid_ros(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'fluid_ros.cli', *args], env=env,
                          capture_output=True, text=True, timeout=900)


def in_process_s(params) -> float:
    t0 = time.perf_counter()
    for c in ('rhc', 'pid'):
        sim.run(params, c)
    return time.perf_counter() - t0


def lockstep_once(tmp: Path, mode: str) -> tuple[float, float, dict[str, float]]:
    """One ``fluid-ros launch`` of both loops: (process wall [s], spawn-to-stop [s], sessions)."""
    d = graph.random_domain_id()
    out = Path(tempfile.mkdtemp(prefix=f'lock-{mode}-', dir=tmp)) / 'run'   # never reused
    t0 = time.perf_counter()
    r = fluid_ros(['launch', '--scenario', 'paper', '--controllers', 'rhc,pid',
                   '--mode', 'lockstep', '--out', str(out), '--domain-id', str(d),
                   '--spawn', mode],
                  dict(spawn.ros_env(d), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    whole = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f'launch failed:\n{r.stdout}\n{r.stderr}')
    wall = json.loads((out / 'summary.json').read_text())['wall_time_s']
    session = {c: float(records.from_bag(out / c / 'bag')[c].end.get('session_wall_s', 0.0))
               for c in ('rhc', 'pid')}
    return whole, wall, session


def watch_everything(port: int, seconds: float) -> int:
    """A Foxglove client subscribed to every channel of the live view; messages received.

    Run in its own process (``--watch PORT``): in the probe's process its Python work
    would delay the probe's own time stamps and be counted as loop latency.
    """
    import asyncio

    import websockets

    async def run() -> int:
        count, t_end = 0, time.monotonic() + seconds
        for _ in range(300):
            try:
                ws = await websockets.connect(f'ws://127.0.0.1:{port}',
                                              subprotocols=['foxglove.sdk.v1'], max_size=None)
                break
            except OSError:
                await asyncio.sleep(0.1)
        else:
            return 0
        async with ws:
            while time.monotonic() < t_end:
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    break
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op['op'] == 'advertise':
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': ch['id'], 'channelId': ch['id']} for ch in op['channels']]}))
                else:
                    count += 1
        return count
    return asyncio.run(run())


def paced_latency(tmp: Path, rate: float, minutes: float, live: bool = False,
                  client: bool = True) -> tuple[np.ndarray, float]:
    """Measurement → command latencies [s] of one paced run, and its start latency [s]."""
    from rosutil import ros_context  # the tests' probe (test/rosutil.py)
    from std_msgs.msg import Float64

    from fluid_ros.nodes import common as c
    d = graph.random_domain_id()
    env = spawn.ros_env(d)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'    # benchmarks never leave loopback
    meas, cmd = [], []
    with ros_context(d, 'bench_probe') as (node, ex):
        node.create_subscription(Float64, '/rhc/patient/blood_volume',
                                 lambda m: meas.append(time.perf_counter()), c.QOS_DATA)
        node.create_subscription(Float64, '/rhc/infusion_rate/command',
                                 lambda m: cmd.append(time.perf_counter()), c.QOS_DATA)
        port = 20000 + d
        out = tmp / f'paced{d}_{time.monotonic_ns()}'
        proc = subprocess.Popen([sys.executable, '-m', 'fluid_ros.cli', 'launch',
                                 '--controllers', 'rhc', '--mode', 'paced', '--rate', str(rate),
                                 '--out', str(out),
                                 '--domain-id', str(d),
                                 '--set', f'scenario.duration_min={minutes}']
                                + (['--live', '--live-port', str(port)] if live else []),
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        watcher = subprocess.Popen([sys.executable, __file__, '--watch', str(port),
                                    '--watch-s', str(minutes * 60.0 / rate + 60.0)],
                                   stdout=subprocess.PIPE, text=True) if live and client else None
        while proc.poll() is None:
            ex.spin_once(timeout_sec=0.005)
        if watcher is not None:
            received = watcher.communicate(timeout=120)[0].strip()
            if not received.isdigit() or int(received) == 0:
                raise SystemExit(f'--live: the Foxglove client received nothing ({received!r})')
    if proc.returncode != 0:
        raise SystemExit(f'paced launch failed:\n{proc.stdout.read()}')
    # Pair each command with the latest measurement before it, unless another command came
    # in between (then the probe missed this period's command: its two subscriptions may
    # match at different moments at start-up).
    lat = []
    m = np.array(meas)
    for tc in cmd:
        before = m[m <= tc]
        if before.size and not any(before[-1] <= t2 < tc for t2 in cmd):
            lat.append(tc - before[-1])
    rec = records.from_bag(out / 'rhc' / 'bag')['rhc']
    cmd0, got0 = rec.decisions[0]['command_ml_min'], rec.steps[0]['delivered_ml_min']
    period_wall_s = scenarios.load('paper')['scenario.control_period_min'] * 60.0 / rate
    return np.array(lat), period_wall_s * (1.0 - got0 / cmd0)


def main() -> None:
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--reps', type=int, default=3)
    ap.add_argument('--paced-rate', type=float, default=60.0, help='real-time factor')
    ap.add_argument('--paced-minutes', type=float, default=20.0, help='sim minutes')
    ap.add_argument('--paced-only', action='store_true', help='skip the lockstep runs')
    ap.add_argument('--no-client', action='store_true',
                    help='live view on, but no Foxglove client connected')
    ap.add_argument('--watch', type=int, default=None, help=argparse.SUPPRESS)   # the client
    ap.add_argument('--watch-s', type=float, default=60.0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.watch is not None:
        print(watch_everything(args.watch, args.watch_s))
        return
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        if not args.paced_only:
            lockstep_table(tmp, args.reps)
        paced_table(tmp, args)


def lockstep_table(tmp: Path, reps: int) -> None:
    """Both loops, lockstep: in-process, then the graph with each spawn mode, interleaved."""
    params = scenarios.load('paper')
    inproc = [in_process_s(params) for _ in range(reps)]
    runs: dict[str, list] = {m: [] for m in spawn.SPAWN_MODES}
    for _ in range(reps):
        for mode in spawn.SPAWN_MODES:
            runs[mode].append(lockstep_once(tmp, mode))
    print(f'60-minute paper scenario, RHC and PID loops, lockstep, {reps} reps interleaved '
          f'(load average {" ".join(f"{x:.2f}" for x in os.getloadavg())})')
    print(f'  in-process (sim.run, both controllers)  median {np.median(inproc):7.3f} s')
    for mode, rs in runs.items():
        whole, wall, sess = (np.array([r[0] for r in rs]), np.array([r[1] for r in rs]),
                             np.array([max(r[2].values()) for r in rs]))
        print(f'  graph, --spawn {mode}:')
        print(f'    fluid-ros launch, process start to exit  min/median/max '
              f'{whole.min():6.2f} / {np.median(whole):6.2f} / {whole.max():6.2f} s '
              '(target <= 5 s)')
        print(f'    spawn to stop (summary wall_time_s)      median {np.median(wall):6.2f} s')
        print(f'    session (first sample to end, slower loop) median {np.median(sess):6.2f} s'
              f'   ratio to in-process {np.median(sess) / np.median(inproc):5.1f}x')
    ratio = (np.median([r[0] for r in runs['fork']]) / np.median([r[0] for r in runs['exec']]))
    print(f'  process wall fork / exec: {ratio:.2f}x')


def paced_table(tmp: Path, args: argparse.Namespace) -> None:
    """Measurement → command latency with the live view off and on, interleaved per rep."""
    print(f'Paced mode (rate {args.paced_rate:g}, {args.paced_minutes:g} sim-min, RHC loop), '
          'measurement -> command latency; live view off / on (a Foxglove client subscribed '
          'to every channel), interleaved')
    lat: dict[bool, list[np.ndarray]] = {False: [], True: []}
    start_ms: list[float] = []
    for _ in range(args.reps):
        for on in (False, True):
            one, start_s = paced_latency(tmp, args.paced_rate, args.paced_minutes, on,
                                         not args.no_client)
            lat[on].append(one * 1e3)
            start_ms.append(start_s * 1e3)
    for on in (False, True):
        a = np.concatenate(lat[on])
        print(f"  live {'on ' if on else 'off'}  n={a.size}: median {np.median(a):.2f} ms, "
              f'p99 {np.percentile(a, 99):.2f} ms, max {a.max():.2f} ms; per-run medians '
              + ' '.join(f'{np.median(x):.2f}' for x in lat[on]))
    ratio = np.median(np.concatenate(lat[True])) / np.median(np.concatenate(lat[False]))
    print(f'  median latency on / off: {ratio:.3f} (target <= 1.10)')
    base = np.median(np.concatenate(lat[False]))
    print(f'  start latency (first period without delivery): median {np.median(start_ms):.1f} '
          f'ms, max {max(start_ms):.1f} ms; {np.median(start_ms) / base:.1f}x the median '
          'measurement -> command latency')


if __name__ == '__main__':
    main()
