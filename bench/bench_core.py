"""Core benchmark: RHC per-step time vs IPOPT (same transcription) vs do-mpc; whole runs.

All three run the same closed loop in this one process (paper scenario, exact patient,
60 steps, fixed 60-min moving horizon so do-mpc's fixed-horizon MPC is comparable, same
bounds, same tracking and rate-change weights). Prints medians, p99 and ratios against
our default (qpOASES) measured in the same run. Not a test: numbers vary with load.

    python bench/bench_core.py [--reps N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fluid_ros import assembly, blas, scenarios, sim


def closed_loop_step_times(params, solver: str) -> np.ndarray:
    from dataclasses import replace
    p = scenarios.with_overrides(params, [('rhc.horizon_mode', 'moving'),
                                          ('rhc.horizon_min', 60.0)])
    ctrl = assembly.controller('rhc', p, replace(assembly.transcription(p), solver=solver))
    ctrl.keep_plans = False
    run = sim.run(p, 'rhc', controller=ctrl)
    failed = sum(1 for d in run.decisions if d.plan is None)
    if failed:
        print(f'  note: {solver} failed verification on {failed}/{len(run.decisions)} steps')
    return np.array([d.plan.solve_time_s for d in run.decisions if d.plan is not None])


def do_mpc_step_times(params) -> np.ndarray:
    import warnings
    warnings.filterwarnings('ignore', category=UserWarning)     # do-mpc's optional extras
    warnings.filterwarnings('ignore', category=FutureWarning)   # casadi notice inside do-mpc
    import do_mpc
    m = assembly.controller_model(params)
    w = assembly.weights(params)
    target, vb0 = params['scenario.target_bv_ml'], m.V_B0_ml
    u_max = params['pump.u_max_ml_min']
    model = do_mpc.model.Model('continuous')
    x1 = model.set_variable('_x', 'x1')
    x2 = model.set_variable('_x', 'x2')
    u = model.set_variable('_u', 'u')
    beta = m.alpha / (1 + m.alpha)
    model.set_rhs('x1', x2 + u)
    model.set_rhs('x2', -m.K_per_min * x2 - m.K_per_min * beta * u)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = 60
    mpc.settings.t_step = params['scenario.control_period_min']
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
    for _ in range(int(params['scenario.duration_min'])):
        t0 = time.perf_counter()
        uk = float(np.asarray(mpc.make_step(x.reshape(2, 1))).ravel()[0])
        times.append(time.perf_counter() - t0)
        x = m.step(x, uk, 1.0)
    return np.array(times)


def whole_run_times(params, reps: int) -> tuple[np.ndarray, np.ndarray]:
    full, loop_only = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        ctrl = assembly.controller('rhc', params)
        t1 = time.perf_counter()
        sim.run(params, 'rhc', controller=ctrl)
        t2 = time.perf_counter()
        full.append(t2 - t0)
        loop_only.append(t2 - t1)
    return np.array(full), np.array(loop_only)


def fmt(name: str, t: np.ndarray, base: float | None) -> str:
    if t.size == 0:
        return f'  {name:<34} no successful solves'
    med, p99 = np.median(t) * 1e3, np.percentile(t, 99) * 1e3
    ratio = f'{med / base:8.1f}x' if base else '   1.0x (baseline)'
    return f'  {name:<34} median {med:9.3f} ms   p99 {p99:9.3f} ms   {ratio}'


def main() -> None:
    blas.single_thread()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--reps', type=int, default=5, help='repetitions of each measurement')
    args = ap.parse_args()
    params = scenarios.load('paper')
    print('RHC per-step OCP solve time (60 closed-loop steps x reps, 60-min moving horizon)')
    ours = np.concatenate([closed_loop_step_times(params, 'qpoases') for _ in range(args.reps)])
    base = float(np.median(ours)) * 1e3
    print(fmt('RBF-Galerkin + qpOASES (default)', ours, None))
    for solver in ('osqp', 'ipopt'):
        t = np.concatenate([closed_loop_step_times(params, solver) for _ in range(args.reps)])
        print(fmt(f'RBF-Galerkin + {solver}', t, base))
    dm = np.concatenate([do_mpc_step_times(params) for _ in range(max(1, args.reps // 2))])
    print(fmt('do-mpc (collocation + IPOPT)', dm, base))
    print(f'  do-mpc / ours median ratio: {np.median(dm) / np.median(ours):.1f}x '
          '(target >= 10x)')
    full, loop = whole_run_times(params, args.reps)
    print('Whole 60-minute paper run, in-process (shrinking horizon, paper default)')
    print(f'  including controller construction   median {np.median(full):.3f} s')
    print(f'  closed loop only                    median {np.median(loop):.3f} s '
          '(target <= 0.2 s)')


if __name__ == '__main__':
    main()
