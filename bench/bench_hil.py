"""HIL benchmark: command → pump-acknowledged and command → measured-delivery latency.

    python bench/bench_hil.py [--steps N]

Real time (time scale 1): the serial driver (fluid_ros.pump.serial_backend) talks to the
NE-1000 stand-in on a pty. For each rate step: acknowledged = ``set_rate`` returns
(RAT, RAT read-back, RUN all answered); measured = first poll (every 50 ms, slope over
0.3 s) whose measured rate is within 5 % of the new rate (the stand-in delivers +2 %
with a 0.3 s lag, so this includes the pump's own response).
"""

from __future__ import annotations

import argparse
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


if __name__ == '__main__':
    main()
