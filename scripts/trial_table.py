"""The README's in-silico trial tables (issue 9): python scripts/trial_table.py [--seeds 10].

For every named trial scenario (config/, 180 min, bleed and patient unknown to the
controllers): a noiseless run, then ±250 mL uniform noise over seeds 1..N, for the RHC,
the paper's PID (measured feedback) and the PID on the RHC's Kalman estimate.
Prints Markdown; every number is computed here, in-process (sim.py).
"""

from __future__ import annotations

import argparse

from fluid_ros import blas
from fluid_ros.run import schema

blas.set_env()

import numpy as np  # noqa: E402

from fluid_ros.run import reachability, scenarios, sim  # noqa: E402

TRIALS = ('paper', 'bleed-constant', 'bleed-onset', 'bleed-multi', 'bleed-overwhelming',
          'mismatch-fast-leak', 'mismatch-slow-leak')
CONTROLLERS = ('rhc', 'pid', 'pid_estimate')


def main() -> None:
    """Print both tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, default=10)
    args = ap.parse_args()
    blas.single_thread()
    print('Noiseless (paper: 60 min; trials: 180 min). Final error = V_B(t_end) − V* [%].\n')
    print('| scenario | target reachable | RHC | PID | PID on estimate | RHC volume / PID [%] '
          '| failed QP solves (IPOPT backups) |')
    print('|---|---|---|---|---|---|---|')
    for name in TRIALS:
        p = scenarios.load(name)
        reach = reachability.target_reachable(p)
        runs = {c: sim.run(p, c) for c in CONTROLLERS}
        s = {c: sim.summary(r, p, verify_plans=False) for c, r in runs.items()}
        fails = sum(1 for d in runs['rhc'].decisions if d.status != 'ok')
        backups = sum(1 for d in runs['rhc'].decisions if any('solved by' in r for r in d.reasons))
        ratio = 100 * s['rhc']['total_volume_ml'] / s['pid']['total_volume_ml']
        print(f"| {name} | {'yes' if reach['target_reachable'] else 'no: ' + reach['why']} | "
              + ' | '.join(f"{s[c]['final_error_pct']:+.2f}" for c in CONTROLLERS)
              + f' | {ratio:.1f} | {fails} ({backups}) |')
    print(f'\n±250 mL uniform noise, seeds 1–{args.seeds}: final error mean [min, max] %, '
          'overshoot %, MDAPE %, total volume mL (means), seeds within ±2 %.\n')
    print('| scenario | controller | final error % | overshoot % | MDAPE % | volume mL '
          '| within ±2 % | failed QP solves (IPOPT backups) |')
    print('|---|---|---|---|---|---|---|---|')
    for name in TRIALS:
        p = schema.validate({**scenarios.load(name), 'sensor.noise': 'uniform'})
        for c in CONTROLLERS:
            rows, fails, backups = [], 0, 0
            for seed in range(1, args.seeds + 1):
                r = sim.run(p, c, seed=seed)
                fails += sum(1 for d in r.decisions if d.status != 'ok')
                backups += sum(1 for d in r.decisions
                               if any('solved by' in x for x in d.reasons))
                rows.append(sim.summary(r, p, verify_plans=False))
            err = np.array([m['final_error_pct'] for m in rows])
            mean = {k: np.mean([m[k] for m in rows])
                    for k in ('overshoot_pct', 'mdape_pct', 'total_volume_ml')}
            print(f'| {name} | {c} | {err.mean():+.2f} [{err.min():+.2f}, {err.max():+.2f}] | '
                  f"{mean['overshoot_pct']:.2f} | {mean['mdape_pct']:.2f} | "
                  f"{mean['total_volume_ml']:.0f} | {int(np.sum(np.abs(err) <= 2.0))}/"
                  f'{args.seeds} | {f"{fails} ({backups})" if c == "rhc" else "-"} |')


if __name__ == '__main__':
    main()
