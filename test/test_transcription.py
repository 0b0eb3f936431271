"""The transcription interface: another direct method plugs into the RHC untouched.

A multiple-shooting baseline with piecewise-constant doses (one per control period,
exact ZOH of eq. 7 between them, the cost of eq. 1 on the period ends, solved as a
bounded least-squares problem by scipy's ``lsq_linear``) is written here against
``ocp.transcription`` only. ``control.rhc`` runs the paper scenario with it as it does with
RBF-Galerkin, and both reach the target with similar volumes: the RHC depends on the
interface, not on the method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from fluid_ros.control.rhc import RecedingHorizonController
from fluid_ros.ocp.problem import CostWeights, OcpBounds, SolverFailure
from fluid_ros.ocp.transcription import Plan, Transcription
from fluid_ros.patient.physiology import BighamianModel
from fluid_ros.run import factory, scenarios, sim


@dataclass
class StepPlan:
    """Piecewise-constant doses u_k on [t0 + kΔ, t0 + (k+1)Δ) and the ZOH states."""

    t0_min: float
    horizon_min: float
    period_min: float
    u: np.ndarray
    bv_ends: np.ndarray            # V_B at t0 + kΔ, k = 0..n
    cost: float
    solve_time_s: float = 0.0
    solver: str = 'lsq_linear'
    v_hat_ml_min: float = 0.0
    relaxed: bool = False

    def _k(self, t_min: np.ndarray) -> np.ndarray:
        k = np.floor((np.asarray(t_min, dtype=float) - self.t0_min) / self.period_min + 1e-9)
        return np.clip(k.astype(int), 0, self.u.size - 1)

    def u_ml_min(self, t_min):
        return self.u[self._k(t_min)]

    def bv_ml(self, t_min):
        t = np.asarray(t_min, dtype=float)          # linear between period ends (a sketch)
        return np.interp(t, self.t0_min + self.period_min * np.arange(self.bv_ends.size),
                         self.bv_ends)

    def mean_rate_ml_min(self, t_start_min, t_end_min):
        return float(self.u[self._k(t_start_min)])   # the RHC asks for one whole period

    def rate_at_ml_min(self, t_min):
        return float(self.u[self._k(t_min)])

    def fidelity_ml(self):
        return 0.0                                  # an exact discretisation

    def bound_excursion_ml_min(self):
        return 0.0                                  # piecewise constant: bounded by construction


class ZohShooting:
    """Multiple shooting with exact ZOH: the states are eliminated (condensed)."""

    def __init__(self, model: BighamianModel, bounds: OcpBounds, weights: CostWeights,
                 period_min: float) -> None:
        self.model, self.bounds, self.weights, self.period_min = model, bounds, weights, period_min

    @property
    def solver(self) -> str:
        return 'lsq_linear'

    def solve(self, t0_min, x0, u_prev_ml_min, target_bv_ml, horizon_min, v_hat_ml_min=0.0,
              volume_left_ml=math.inf, warm_start=True, relax=False) -> StepPlan:
        h, w, b = self.period_min, self.weights, self.bounds
        n = max(1, int(round(horizon_min / h)))
        phi, gam = self.model.zoh(h)
        # X1 at the period ends, affine in the doses: X1_k = c_k + G_k u (w = u − v̂)
        c, g = np.zeros(n + 1), np.zeros((n + 1, n))
        x, dx = np.asarray(x0, dtype=float), np.zeros((2, n))
        c[0] = x[0]
        for k in range(n):
            x = phi @ x - gam * v_hat_ml_min
            dx = phi @ dx
            dx[:, k] += gam
            c[k + 1], g[k + 1] = x[0], dx[0]
        vb0, u_max = self.model.V_B0_ml, b.u_max_ml_min
        rows = [np.sqrt(w.q_track * h) * g[1:] / target_bv_ml,
                np.sqrt(w.r_rate * h) * np.eye(n) / u_max]
        rhs = [-np.sqrt(w.q_track * h) * (vb0 + c[1:] - target_bv_ml) / target_bv_ml,
               np.sqrt(w.r_rate * h) * np.full(n, min(max(v_hat_ml_min, 0.0), u_max)) / u_max]
        if not relax:                               # dose changes, u_prev first
            d = (np.eye(n) - np.eye(n, k=-1)) / u_max * np.sqrt(w.r_rate_change / h)
            e0 = np.zeros(n)
            e0[0] = u_prev_ml_min / u_max * np.sqrt(w.r_rate_change / h)
            rows.append(d)
            rhs.append(e0)
        res = lsq_linear(np.vstack(rows), np.concatenate(rhs),
                         bounds=(b.u_min_ml_min, b.u_max_ml_min))
        if not res.success or not np.isfinite(res.x).all():
            raise SolverFailure(f'lsq_linear: {res.message}')
        return StepPlan(float(t0_min), float(horizon_min), h, res.x, vb0 + c + g @ res.x,
                        float(res.cost), v_hat_ml_min=float(v_hat_ml_min), relaxed=relax)

    def prepare_horizons(self, horizons_min, target_bv_ml, period_min=None) -> None:
        pass                                        # nothing to precompute

    def reset_warm_start(self) -> None:
        pass

    def describe(self):
        return {'method': 'ZOH multiple shooting (test baseline)', 'period_min': self.period_min}


def _rhc(p, transcription: Transcription) -> RecedingHorizonController:
    return RecedingHorizonController(
        transcription, factory.gate(p), factory.observer(p), p['scenario.target_bv_ml'],
        p['scenario.duration_min'], p['scenario.control_period_min'], p['rhc.horizon_mode'],
        p['rhc.horizon_min'], p['rhc.hemorrhage_estimate_ml_min'],
        p['rhc.fallback_rate_ml_min'], p['rhc.urgency_deficit_ml'])


def test_the_step_plan_satisfies_the_plan_protocol():
    """The protocols name what the RHC uses; the baseline provides every member."""
    for proto, cls in ((Plan, StepPlan), (Transcription, ZohShooting)):
        members = {n for n in vars(proto) if not n.startswith('_')} | \
            set(getattr(proto, '__annotations__', {}))
        missing = {n for n in members if not hasattr(cls, n)
                   and n not in getattr(cls, '__dataclass_fields__', {})
                   and n not in ('model', 'bounds', 'weights')}
        assert not missing, (cls.__name__, missing)


@pytest.mark.parametrize('name', ['paper', 'paper-noise'])
def test_another_direct_method_runs_the_rhc_to_target(name):
    p = scenarios.load(name)
    base = factory.controller('rhc', p)
    zoh = ZohShooting(base.model, base.bounds, base.ocp.weights,
                      p['scenario.control_period_min'])
    ctrl = _rhc(p, zoh)
    assert ctrl.ocp is zoh
    run = sim.run(p, 'rhc', controller=ctrl)
    ref = sim.run(p, 'rhc')
    got, want = sim.summary(run, p, verify_plans=False), sim.summary(ref, p)
    assert all(d.status == 'ok' and d.plan is not None for d in run.decisions)
    assert all(d.plan.solver == 'lsq_linear' for d in run.decisions)
    assert got['bound_violations'] == 0
    assert abs(got['final_error_pct']) < 1.0
    # the same problem, another discretisation: comparable doses, not identical ones
    assert got['total_volume_ml'] == pytest.approx(want['total_volume_ml'], rel=0.05)
    assert got['settling_time_min'] == pytest.approx(want['settling_time_min'], abs=5.0)
