"""Core benchmark: the whole RHC step against do-mpc's whole step, interleaved; whole runs.

Like for like: the same closed loop (paper scenario, exact patient, 60 one-minute steps),
the same bounds and weights, the same 60-min moving horizon (do-mpc's MPC has a fixed
horizon); ours also in its shipped shrinking mode. Timed per step, wall clock:

* ours: ``Controller.step`` whole (observer, QP set-up, solve, verification, plan);
* do-mpc: ``MPC.make_step`` whole, with orthogonal collocation on the continuous model
  and with its discrete model (our exact ZOH of eq. 7).

Every repetition runs each contender once, in turn (interleaved), so load drifts hit all
of them alike. Prints min / median / max over the repetitions of each one's median step,
its p99 over all steps, the ratios of medians, and the machine's load average next to
the numbers. Then whole runs: an in-process 60-min paper run (controller construction
and closed loop), PID tuning, and ``fluid-ros simulate --scenario paper`` end to end
(process start included); last, the DAQP iterations a run takes warm-started and cold
(counts: they do not vary with load). Not a test: the times vary with load.

    python bench/bench_core.py [--reps N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Callable

import numpy as np

from fluid_ros import blas
from fluid_ros.run import factory, scenarios, sim


def ours_step_times(params, horizon_mode: str, solver: str = 'daqp') -> np.ndarray:
    """Whole ``Controller.step`` wall times [s] of one closed-loop run."""
    from dataclasses import replace
    p = scenarios.with_overrides(params, [('rhc.horizon_mode', horizon_mode),
                                          ('rhc.horizon_min', 60.0)])
    ctrl = factory.controller('rhc', p, replace(factory.transcription(p), solver=solver))
    ctrl.keep_plans = False
    run = sim.run(p, 'rhc', controller=ctrl)
    failed = sum(1 for d in run.decisions if d.plan is None)
    if failed:
        print(f'  note: {solver} failed verification on {failed}/{len(run.decisions)} steps')
    return np.array([d.compute_time_s for d in run.decisions])


def do_mpc_step_times(params, discrete: bool) -> np.ndarray:
    """Whole ``make_step`` wall times [s] of one do-mpc closed-loop run."""
    import warnings
    warnings.filterwarnings('ignore', category=UserWarning)     # do-mpc's optional extras
    warnings.filterwarnings('ignore', category=FutureWarning)   # casadi notice inside do-mpc
    import do_mpc
    m = factory.controller_model(params)
    w = factory.weights(params)
    target, vb0 = params['scenario.target_bv_ml'], m.V_B0_ml
    u_max = params['pump.u_max_ml_min']
    dt = params['scenario.control_period_min']
    model = do_mpc.model.Model('discrete' if discrete else 'continuous')
    x1 = model.set_variable('_x', 'x1')
    x2 = model.set_variable('_x', 'x2')
    u = model.set_variable('_u', 'u')
    if discrete:                            # exact ZOH of eq. (7): x⁺ = Φ x + Γ u
        Phi, Gam = m.zoh(dt)
        model.set_rhs('x1', Phi[0, 0] * x1 + Phi[0, 1] * x2 + Gam[0] * u)
        model.set_rhs('x2', Phi[1, 0] * x1 + Phi[1, 1] * x2 + Gam[1] * u)
    else:
        beta = m.alpha / (1 + m.alpha)
        model.set_rhs('x1', x2 + u)
        model.set_rhs('x2', -m.K_per_min * x2 - m.K_per_min * beta * u)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = int(round(60.0 / dt))
    mpc.settings.t_step = dt
    mpc.settings.store_full_solution = False
    mpc.settings.supress_ipopt_output()
    err = (vb0 + x1 - target) / target
    mpc.set_objective(lterm=w.q_track * err ** 2, mterm=w.q_terminal * err ** 2)
    # Δu penalty per step ≈ ∫ r (u̇/u_max)² dt with u̇ ≈ Δu/Δt, Δt = 1 min
    mpc.set_rterm(u=w.r_rate_change / u_max ** 2)
    mpc.bounds['lower', '_u', 'u'] = 0.0
    mpc.bounds['upper', '_u', 'u'] = u_max
    mpc.setup()
    x = np.zeros(2)
    mpc.x0 = x
    mpc.set_initial_guess()
    times = []
    for _ in range(int(params['scenario.duration_min'] / dt)):
        t0 = time.perf_counter()
        uk = float(np.asarray(mpc.make_step(x.reshape(2, 1))).ravel()[0])
        times.append(time.perf_counter() - t0)
        x = m.step(x, uk, dt)
    return np.array(times)


def load() -> str:
    return 'load average %.2f %.2f %.2f' % os.getloadavg()


def yardstick_s() -> float:
    """Seconds for 2 M iterations of a pure-Python loop: this machine's speed right now.

    The whole-run rows have no contender to be interleaved with; compared between runs, this
    tells a slow phase of a shared machine from a slower program.
    """
    t0 = time.perf_counter()
    s = 0
    for i in range(2_000_000):
        s += i
    return time.perf_counter() - t0


def report(name: str, per_rep: list[np.ndarray], base_ms: float | None) -> float:
    """One line: min/median/max of the per-repetition medians, p99 of all, ratio."""
    meds = np.array([np.median(t) for t in per_rep]) * 1e3
    p99 = np.percentile(np.concatenate(per_rep), 99) * 1e3
    med = float(np.median(meds))
    ratio = f'{med / base_ms:7.1f}x' if base_ms else '   1.0x (baseline)'
    print(f'  {name:<40} {meds.min():8.3f} / {med:8.3f} / {meds.max():8.3f} ms'
          f'   p99 {p99:8.3f} ms   {ratio}')
    return med


def whole_runs(params, reps: int) -> None:
    from fluid_ros.ocp.rbf_galerkin import transcription
    build, again, loop = [], [], []
    for _ in range(reps):
        transcription._SHARED.clear()      # cold: the first controller of a process
        t0 = time.perf_counter()
        ctrl = factory.controller('rhc', params)
        t1 = time.perf_counter()
        sim.run(params, 'rhc', controller=ctrl)
        t2 = time.perf_counter()
        factory.controller('rhc', params)  # another of the same structure (a cohort's next)
        build.append(t1 - t0)
        loop.append(t2 - t1)
        again.append(time.perf_counter() - t2)
    print('Whole 60-minute paper run, in-process (shrinking horizon, paper default); '
          f'Python yardstick {yardstick_s():.2f} s (2 M-iteration loop)')
    b_ms, l_ms = np.median(build) * 1e3, np.median(loop) * 1e3
    print(f'  controller construction (horizons prepared)  median {b_ms:7.1f} ms; another '
          f'of the same structure {np.median(again) * 1e3:.2f} ms')
    print(f'  closed loop (controller + simulation)        median {l_ms:7.1f} ms'
          '   (target <= 20 ms)')
    from fluid_ros.control import pid
    model, h = factory.controller_model(params), params['scenario.control_period_min']
    tune = []
    for _ in range(reps):
        pid._margin_grid.cache_clear()          # cold: nothing of a previous design reused
        t0 = time.perf_counter()
        pid.tune(model, h)
        tune.append(time.perf_counter() - t0)
    print(f'  PID tuning (loop shaping, cold)              median {np.median(tune) * 1e3:7.1f} ms'
          '   (target <= 20 ms)')
    exe = shutil.which('fluid-ros') or os.path.join(os.path.dirname(sys.executable), 'fluid-ros')
    wall = []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            r = subprocess.run([exe, 'simulate', '--scenario', 'paper', '--out', tmp],
                               capture_output=True, text=True)
            wall.append(time.perf_counter() - t0)
            if r.returncode != 0:
                print(f'  fluid-ros simulate failed: {r.stderr.strip()[-300:]}')
                return
    print(f'  fluid-ros simulate --scenario paper, end to end  median {np.median(wall):.2f} s '
          f'(min {min(wall):.2f}, max {max(wall):.2f}; process start, report and figure included)')


def daqp_iterations(scenario: str) -> tuple[int, int]:
    """Total DAQP iterations of one closed-loop RHC run (shrinking): warm-started, cold.

    Warm is the shipped controller (the previous solve's active set); cold solves every
    step from no active set (``RbfGalerkinOcp.solve(warm_start=False)``).
    """
    totals = []
    for warm in (True, False):
        p = scenarios.load(scenario)
        ctrl = factory.controller('rhc', p)
        ctrl.keep_plans = False
        ocp, count = ctrl.ocp, [0]
        solve = ocp.solve

        def counted(*a, warm=warm, solve=solve, count=count, ocp=ocp, **k):
            plan = solve(*a, **dict(k, warm_start=warm))
            count[0] += ocp.qp._fn.stats()['iter_count']
            return plan
        ocp.solve = counted
        sim.run(p, 'rhc', controller=ctrl)
        totals.append(count[0])
    return totals[0], totals[1]


def main() -> None:
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--reps', type=int, default=10, help='repetitions (interleaved)')
    args = ap.parse_args()
    params = scenarios.load('paper')
    contenders: dict[str, Callable[[], np.ndarray]] = {
        'ours, moving 60 min (DAQP)': lambda: ours_step_times(params, 'moving'),
        'ours, shrinking (shipped default)': lambda: ours_step_times(params, 'shrinking'),
        'ours, moving, CasADi qpOASES': lambda: ours_step_times(params, 'moving', 'qpoases'),
        'do-mpc, discrete exact model': lambda: do_mpc_step_times(params, True),
        'do-mpc, collocation': lambda: do_mpc_step_times(params, False),
    }
    print(f'Whole RHC step, {args.reps} interleaved repetitions x 60 steps; {load()}')
    times: dict[str, list[np.ndarray]] = {k: [] for k in contenders}
    for _ in range(args.reps):
        for name, fn in contenders.items():
            times[name].append(fn())
    print(f'  {"":<40} min / median / max of per-run medians   ({load()})')
    base = None
    for name in contenders:
        med = report(name, times[name], base)
        base = base or med
    whole_runs(params, args.reps)
    print('DAQP iterations of one closed-loop run (shrinking horizon), warm-started / cold:')
    for sc in ('paper', 'mismatch-fast-leak'):
        warm, cold = daqp_iterations(sc)
        print(f'  {sc:<22} {warm:6d} / {cold:6d}   ({cold / warm:.1f}x as many cold)')


if __name__ == '__main__':
    main()
