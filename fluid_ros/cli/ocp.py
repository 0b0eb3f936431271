"""``fluid-ros ocp``: one open-loop RBF-Galerkin solve, or a convergence study over N."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from fluid_ros.cli.common import jsonable, load_params, scenario_arguments
from fluid_ros.run import factory, schema

HELP = 'one open-loop RBF-Galerkin solve, or --convergence'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of this verb (the transcription's choices are the schema's)."""
    scenario_arguments(p)
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--convergence', action='store_true', help='fidelity and cost versus N')
    p.add_argument('--nodes', type=int, default=None, help='number of nodes N')
    spec = schema.SPEC_BY_NAME
    p.add_argument('--rbf', choices=spec['rhc.rbf'].choices)
    p.add_argument('--node-family', dest='node_family', choices=spec['rhc.node_family'].choices)
    p.add_argument('--epsilon', type=float, default=None, help='shape parameter (default: guard)')
    p.add_argument('--solver', choices=spec['rhc.solver'].choices,
                   help='daqp (default, QP), qpoases (QP, CasADi) or ipopt (same '
                   'transcription as an NLP)')


def _ocp_for(params: dict[str, Any], args: argparse.Namespace, n_nodes: int | None = None):
    from dataclasses import replace

    from fluid_ros.ocp.rbf_galerkin import RbfGalerkinOcp
    s = factory.transcription(params)
    over: dict[str, Any] = {}
    if n_nodes is not None or args.nodes is not None:
        over['n_nodes'] = n_nodes if n_nodes is not None else args.nodes
    for name in ('rbf', 'node_family', 'solver', 'epsilon'):
        if getattr(args, name) is not None:
            over[name] = getattr(args, name)
    s = replace(s, **over)
    return RbfGalerkinOcp(factory.controller_model(params), factory.bounds(params), s,
                          factory.weights(params))


def _solve_open_loop(ocp: Any, params: dict[str, Any]):
    m = factory.controller_model(params)
    x0 = m.state_at_rest(params['scenario.initial_bv_ml'])
    return ocp.solve(0.0, x0, 0.0, params['scenario.target_bv_ml'],
                     params['scenario.duration_min'], params['rhc.hemorrhage_estimate_ml_min'],
                     factory.volume_cap(params) or math.inf)


def _convergence(params: dict[str, Any], args: argparse.Namespace, v_hat: float) -> None:
    """Cost, fidelity and solve time of the open-loop solve for N = 4, 6, …, 40."""
    rows = []
    for n in range(4, 41, 2):
        ocp = _ocp_for(params, args, n_nodes=n)
        plan = _solve_open_loop(ocp, params)
        rows.append({'n_nodes': n, 'epsilon': ocp.epsilon,
                     'condition_number': ocp.condition_number, 'cost': plan.cost,
                     'fidelity_ml': plan.fidelity_ml(v_hat),
                     'solve_time_ms': plan.solve_time_s * 1e3})
    if args.json:
        print(json.dumps(jsonable({'scenario': params['scenario.name'], 'rows': rows})))
        return
    print(f"{'N':>4} {'epsilon':>9} {'cond(Phi)':>10} {'cost':>12} {'fidelity_mL':>12} "
          f"{'solve_ms':>9}")
    for r in rows:
        print(f"{r['n_nodes']:>4} {r['epsilon']:>9.4f} {r['condition_number']:>10.2e} "
              f"{r['cost']:>12.7f} {r['fidelity_ml']:>12.3e} {r['solve_time_ms']:>9.3f}")


def _single(params: dict[str, Any], args: argparse.Namespace, v_hat: float) -> None:
    """One open-loop solve: the plan on a 601-point grid, its checks and settings."""
    from fluid_ros.ocp.rbf_galerkin import fine_grid_bound_violation
    ocp = _ocp_for(params, args)
    plan = _solve_open_loop(ocp, params)
    m = ocp.model
    t = np.linspace(0.0, params['scenario.duration_min'], 601)
    out = {'scenario': params['scenario.name'], 't_min': t, 'u_ml_min': plan.u_ml_min(t),
           'bv_pred_ml': plan.bv_ml(t), 'cost': plan.cost,
           'model': {'K_per_min': m.K_per_min, 'alpha': m.alpha, 'V_B0_ml': m.V_B0_ml,
                     'initial_state': plan.x0},
           'bounds': {'u_min_ml_min': ocp.bounds.u_min_ml_min,
                      'u_max_ml_min': ocp.bounds.u_max_ml_min,
                      'volume_cap_ml': ocp.bounds.volume_cap_ml},
           'transcription': ocp.describe(), 'fidelity_ml': plan.fidelity_ml(v_hat),
           'fine_grid_bound_excursion_ml_min': fine_grid_bound_violation(plan, ocp.bounds),
           'solve_time_ms': plan.solve_time_s * 1e3}
    if args.json:
        print(json.dumps(jsonable(out)))
        return
    d = out['transcription']
    volume = plan.mean_rate_ml_min(0.0, t[-1]) * t[-1]
    print(f"cost {plan.cost:.6f}  fidelity {out['fidelity_ml']:.3e} mL  "
          f"BV(T) {out['bv_pred_ml'][-1]:.1f} mL  volume {volume:.0f} mL")
    print(f"rbf {d['rbf']}  nodes {d['node_family']} N={d['n_nodes']}  "
          f"eps {d['epsilon']:.4f}  cond {d['condition_number']:.2e}  solver {d['solver']}")


def run(args: argparse.Namespace) -> int:
    """One open-loop solve from the initial state, or a convergence study over N."""
    params = load_params(args.scenario, args.set)
    v_hat = params['rhc.hemorrhage_estimate_ml_min']
    (_convergence if args.convergence else _single)(params, args, v_hat)
    return 0
