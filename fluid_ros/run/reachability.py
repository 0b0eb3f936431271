"""Can the target be reached at all? An oracle on the virtual patient (no controller).

A controller cannot be blamed for physics: with u ≥ u_min no dose removes fluid
(an over-infused patient stays above target), and a bleed above u_max drains BV
whatever the pump does. This module answers, for a scenario, whether *any*
admissible dosing — piecewise constant per control period Δ, u_min ≤ u ≤ u_max,
Σ u·Δ within the volume cap — brings the true patient (``patient.*``, the real
bleed profile) to the target V* at the session end t_end.

Eq. (7) is linear, so V_B(t_end) = c + gᵀu exactly (ZOH, physiology.zoh): the
reachable range [min, max] of V_B(t_end) is two linear programs (scipy linprog;
without a cap they are the box corners). ``target_reachable`` is
V* ∈ [min − tol, max + tol].
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from fluid_ros.run import factory

TOLERANCE_PCT = 0.5      # the offset-free criterion (README): |error| ≤ 0.5 % of V*


def final_bv_affine(params: Mapping[str, Any]) -> tuple[float, np.ndarray]:
    """(c, g) with V_B(t_end) = c + g·u for per-period rates u [mL/min] (true patient)."""
    p = params
    model, bleed = factory.patient_model(p), factory.hemorrhage(p)
    h = p['scenario.control_period_min']
    n = int(round(p['scenario.duration_min'] / h))
    Phi, Gam = model.zoh(h)
    # free response with u = 0 (bleed only), and each period's unit-dose response
    x = model.state_at_rest(p['scenario.initial_bv_ml'])
    phis, gams = [], []
    for k in range(n):
        a, b = k * h, (k + 1) * h
        cuts = [a, *bleed.breakpoints_between(a, b), b]
        P, G = np.eye(2), np.zeros(2)
        for s, e in zip(cuts[:-1], cuts[1:]):
            Ps, Gs = model.zoh(e - s)
            x = Ps @ x - Gs * bleed.rate_ml_min(s)
            P, G = Ps @ P, Ps @ G + Gs         # unit dose held over [a, b]
        phis.append(P)
        gams.append(G)
    c = float(model.blood_volume_ml(x))
    g = np.empty(n)
    for k in range(n):                         # effect of period k's dose at t_end
        v = gams[k]
        for j in range(k + 1, n):
            v = phis[j] @ v
        g[k] = v[0]
    return c, g


def target_reachable(params: Mapping[str, Any]) -> dict[str, Any]:
    """Whether V* can be met at t_end by any admissible dosing, and the reachable range."""
    p = params
    c, g = final_bv_affine(p)
    lo_u, hi_u = p['pump.u_min_ml_min'], p['pump.u_max_ml_min']
    h = p['scenario.control_period_min']
    cap = factory.volume_cap(p)
    if cap is None:                            # a box: min / max of g·u at its corners
        lo = c + float(np.where(g > 0, lo_u, hi_u) @ g)
        hi = c + float(np.where(g > 0, hi_u, lo_u) @ g)
    else:
        # imported here: ~1 s of start-up, and only a cap needs it
        from scipy.optimize import linprog
        bounds = [(lo_u, hi_u)] * g.size
        out = []
        for sign in (1.0, -1.0):               # min, then max of g·u
            res = linprog(sign * g, A_ub=[np.full(g.size, h)], b_ub=[cap], bounds=bounds,
                          method='highs')
            if not res.success:
                return {'target_reachable': False, 'reachable_final_bv_ml': None,
                        'why': f'no admissible dosing ({res.message})'}
            out.append(c + float(g @ res.x))
        lo, hi = out
    target = p['scenario.target_bv_ml']
    tol = TOLERANCE_PCT / 100.0 * target
    ok = lo - tol <= target <= hi + tol
    why = ('' if ok else
           f'even u_max throughout ends at {hi:.0f} mL' if hi + tol < target else
           f'even no infusion ends at {lo:.0f} mL (fluid cannot be removed)')
    return {'target_reachable': bool(ok), 'reachable_final_bv_ml': [lo, hi],
            'why': why}


def describe(params: Mapping[str, Any]) -> dict[str, Any]:
    """For summary.json: the oracle's verdict (finite numbers only)."""
    r = target_reachable(params)
    rng = r['reachable_final_bv_ml']
    if rng is not None:
        r['reachable_final_bv_ml'] = [round(v, 1) if math.isfinite(v) else None for v in rng]
    return r
