"""HIL benchmark: command → pump-acknowledged and command → measured-delivery latency.

    python bench/bench_hil.py [--steps N] [--sessions N]

Real time (time scale 1): the serial driver (fluid_ros.pump.serial_backend) talks to the
NE-1000 stand-in on a pty. For each rate step: acknowledged = ``set_rate`` returns
(RAT, RAT read-back, RUN all answered); measured = first poll (every 50 ms, slope over
0.3 s) whose measured rate is within 5 % of the new rate (the stand-in delivers +2 %
with a 0.3 s lag, so this includes the pump's own response).

Session end (``--sessions N`` launches of ``hil-smoke``, paced ×30, stand-in ×30): the wall
time from the patient's ``patient/session_end`` (its send time in the bag) to the stand-in's
STP (its log's ``wall_s``), against the 0.2 s target; and the stand-in's dispensed volume
minus the summary's infused volume [mL], against the 0.5 mL target. The baseline, measured
in the same run: the stand-in's command round trip (acknowledged, above).

Fault detection (``--fault-trials N`` per kind, test_hil's faults: no reply, garbled reply,
alarm, drift ×1.5, disconnect): the wall time from injecting the fault to the driver's first
``ProtocolError``, the driver polled as the pump node polls it (schema defaults: every
``pump.poll_period_s``, reply timeout ``pump.reply_timeout_s``, rate over 3 polls), the
fault at a varied phase of the poll period; against the design bound (reply timeout + one
poll + 1 s; drift: two rate windows + 2 s) and the same baseline. test_hil checks what
follows a fault (the alarm, 0 reported, STP); how soon is measured here.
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

from fluid_ros import blas
from fluid_ros.pump.serial_backend import SerialPumpBackend
from fluid_ros.pump.standin import Ne1000Emulator, PtyStandin


def main() -> None:
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--steps', type=int, default=20)
    ap.add_argument('--sessions', type=int, default=3, help='hil-smoke launches (0: none)')
    ap.add_argument('--fault-trials', type=int, default=3, help='per fault kind (0: none)')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        s = PtyStandin(Ne1000Emulator(accuracy=0.02, lag_s=0.3), Path(td) / 'pump0')
        b = SerialPumpBackend(str(Path(td) / 'pump0'), window_s=0.3, delivery_tolerance=1.0)
        b.open()
        ack, measured = [], []
        rng = np.random.default_rng(0)
        for _ in range(args.steps):
            r = float(rng.uniform(10.0, 58.0))
            t0 = time.perf_counter()
            b.set_rate(r, 0.0)
            ack.append(time.perf_counter() - t0)
            while True:
                time.sleep(0.05)
                if abs(b.poll().rate_ml_min - r) <= 0.05 * r:
                    measured.append(time.perf_counter() - t0)
                    break
                if time.perf_counter() - t0 > 10:
                    measured.append(float('nan'))
                    break
        b.stop()
        s.close()
    a, m = np.array(ack) * 1e3, np.array(measured) * 1e3
    print(f'HIL (NE-1000 protocol over a pty, stand-in, real time), {args.steps} rate steps')
    print(f'  command -> pump-acknowledged (RAT + read-back + RUN): median {np.median(a):.2f} ms, '
          f'p99 {np.percentile(a, 99):.2f} ms')
    print(f'  command -> measured delivery within 5 %: median {np.nanmedian(m):.0f} ms, '
          f'p99 {np.nanpercentile(m, 99):.0f} ms')
    if args.fault_trials:
        print(f'HIL fault detection (driver polled as the pump node does, stand-in real time), '
              f'{args.fault_trials} trials per fault')
        for kind, bound_s in FAULT_BOUND_S.items():
            d = np.array([fault_detection(kind, k / args.fault_trials)
                          for k in range(args.fault_trials)])
            print(f'  {kind:10s} -> ProtocolError: median {np.nanmedian(d) * 1e3:6.0f} ms, max '
                  f'{np.nanmax(d) * 1e3:6.0f} ms (bound {bound_s * 1e3:.0f} ms; '
                  f'{np.nanmedian(d) * 1e3 / np.median(a):.0f}x the command round trip)'
                  + (f'; {int(np.isnan(d).sum())} never detected' if np.isnan(d).any() else ''))
    if args.sessions:
        lat, dv = np.array([session_end(i) for i in range(args.sessions)]).T
        print(f'HIL session end (hil-smoke, paced x30, stand-in x30), {args.sessions} launches')
        ratio = np.median(lat) * 1e3 / np.median(a)
        print(f'  session end -> STP: median {np.median(lat) * 1e3:.1f} ms, max '
              f'{np.max(lat) * 1e3:.1f} ms (target 200 ms; {ratio:.1f}x the command round trip)')
        print(f'  stand-in dispensed - summary infused: median {np.median(dv):+.3f} mL, max |.| '
              f'{np.max(np.abs(dv)):.3f} mL (target 0.5 mL)')


# the design bound of each fault's detection [s] (test_hil's, before it moved here): the
# reply timeout + one poll + 1 s; drift: two rate windows of 3 polls + 2 s
FAULT_BOUND_S = {'noreply': 2.0, 'garble': 2.0, 'alarm': 2.0, 'drift': 5.0, 'disconnect': 2.0}


def fault_detection(kind: str, phase: float) -> float:
    """Inject ``kind`` at ``phase`` of a poll period: seconds to the driver's first fault."""
    from fluid_ros.pump import ne1000 as ne
    from fluid_ros.run import schema
    p = schema.validate({})
    poll_s = p['pump.poll_period_s']
    with tempfile.TemporaryDirectory() as td:
        s = PtyStandin(Ne1000Emulator(), Path(td) / 'pump0')
        b = SerialPumpBackend(str(Path(td) / 'pump0'), reply_timeout_s=p['pump.reply_timeout_s'],
                              window_s=3.0 * poll_s,
                              delivery_tolerance=p['pump.delivery_tolerance'])
        try:
            b.open()
            b.set_rate(30.0, 0.0)
            next_poll = time.monotonic()
            for _ in range(4):                  # a full rate window before the fault
                next_poll += poll_s
                time.sleep(max(0.0, next_poll - time.monotonic()))
                b.poll()
            time.sleep(phase * poll_s)
            t_fault = time.monotonic()
            if kind == 'disconnect':
                s.disconnect(back_after_s=2.0)
            else:
                s.emu.faults[kind] = 1.5 if kind == 'drift' else 1.0
            while time.monotonic() - t_fault < 20.0:
                next_poll += poll_s
                time.sleep(max(0.0, next_poll - time.monotonic()))
                try:
                    b.poll()
                except ne.ProtocolError:
                    return time.monotonic() - t_fault
            return float('nan')
        finally:
            b.close()
            s.close()


def session_end(i: int) -> tuple[float, float]:
    """One hil-smoke launch: (session end -> STP [s, wall], dispensed - summary [mL])."""
    from fluid_ros.graph import domains, spawn
    from fluid_ros.io import bag
    scale = 30.0
    with tempfile.TemporaryDirectory() as td, domains.reserve(1, 101) as dom:
        t0 = time.monotonic()
        emu = Ne1000Emulator(clock=lambda: t0 + (time.monotonic() - t0) * scale,
                             log_path=Path(td) / 'standin.jsonl')
        s = PtyStandin(emu, Path(td) / 'pump0')
        env = spawn.ros_env(dom.domain_id, dict(os.environ))
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            r = subprocess.run([sys.executable, '-m', 'fluid_ros.cli', 'launch', '--scenario',
                                'hil-smoke', '--controllers', 'rhc', '--pump', 'serial',
                                '--port', str(Path(td) / 'pump0'), '--out', f'{td}/run'],
                               env=env, capture_output=True, text=True, timeout=300)
        finally:
            s.close()
        if r.returncode != 0:
            raise SystemExit(f'launch {i} failed:\n{r.stdout}{r.stderr}')
        end = next(bag.read(f'{td}/run/rhc/bag', topics={'/rhc/patient/session_end'}))
        log = [json.loads(x) for x in (Path(td) / 'standin.jsonl').read_text().splitlines()]
        stp = min(e['wall_s'] for e in log if e.get('cmd') == 'STP'
                  and e['wall_s'] * 1e9 >= end.publish_time_ns)
        total = json.loads(Path(f'{td}/run/summary.json').read_text())[
            'controllers']['rhc']['total_volume_ml']
        dispensed = max(e['volume_ml'] for e in log if 'volume_ml' in e)
        return stp - end.publish_time_ns / 1e9, dispensed - total


if __name__ == '__main__':
    main()
