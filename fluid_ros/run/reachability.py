"""Can the target be reached at all? An oracle on the virtual patient (no controller).

A controller cannot be blamed for physics: with u ≥ u_min no dose removes fluid
(an over-infused patient stays above target), and a bleed above u_max drains BV
whatever the pump does. This module answers, for a scenario, whether *any*
admissible dosing — piecewise constant per control period Δ, u_min ≤ u ≤ u_max,
Σ u·Δ within the volume cap — brings the true patient (``patient.*``, the real
bleed profile, whatever its family) to the target V* at the session end t_end.

For a family affine in the dose (given the bleed), V_B(t_end) = c + gᵀu exactly
(``bv_affine``): the reachable range [min, max] of V_B(t_end) is two linear programs
(scipy linprog; without a cap they are the box corners), whose dosings are simulated on
the true family. Every family here is also monotone in the dose (more fluid never leaves
less blood), so without a cap the corners are exact for the non-affine one too.
``target_reachable`` is
V* ∈ [min − tol, max + tol].
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from fluid_ros.run import factory

TOLERANCE_PCT = 0.5      # the offset-free criterion (README): |error| ≤ 0.5 % of V*


def simulate_bv(params: Mapping[str, Any], doses: np.ndarray) -> np.ndarray:
    """V_B(t_k), k = 0 … n [mL], of the true patient under each row of per-period rates.

    The m dosings are stepped at once (the families step batches), V_B alone
    (``PatientFamily.step_volume``).

    Parameters
    ----------
    params : Mapping[str, Any]
        Scenario parameters (dotted names, as ``schema.validate`` returns them); the true
        patient is :func:`factory.patient` of them, stepped by ``scenario.control_period_min``.
    doses : np.ndarray
        (m, n) per-period infusion rates [mL/min], one dosing per row; a 1-D array is one
        dosing.

    Returns
    -------
    np.ndarray
        (m, n + 1) blood volumes V_B(t_k) [mL], one row per dosing; column 0 is t = 0.
    """
    p = params
    h = p['scenario.control_period_min']
    doses = np.atleast_2d(np.asarray(doses, dtype=float))
    pat = factory.patient(p)
    pat.x = np.repeat(pat.x[None, :], doses.shape[0], axis=0)
    bv = np.empty((doses.shape[0], doses.shape[1] + 1))
    bv[:, 0] = pat.family.blood_volume_ml(pat.x)
    for k in range(doses.shape[1]):
        pat.advance(doses[:, k], h, volume_only=True)
        bv[:, k + 1] = pat.family.blood_volume_ml(pat.x)
    return bv


def periods(params: Mapping[str, Any]) -> int:
    """Control periods in the session.

    Parameters
    ----------
    params : Mapping[str, Any]
        Scenario parameters (``scenario.duration_min``, ``scenario.control_period_min``).

    Returns
    -------
    int
        ``scenario.duration_min / scenario.control_period_min``, rounded to an integer.
    """
    return int(round(params['scenario.duration_min'] / params['scenario.control_period_min']))


def bv_affine(params: Mapping[str, Any], around: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """(c, G): V_B(t_k) ≈ c_k + (G (u − around))_k, k = 0 … n, for per-period rates u.

    From n + 1 dosings stepped at once: ``around`` (default none) and a unit rate more in
    each period alone. Exact for a family whose blood volume is affine in the dose for a
    given bleed (eq. 7, the FDA model; test_families.py); the linearisation otherwise
    (volume kinetics, whose urine stops below baseline).

    Parameters
    ----------
    params : Mapping[str, Any]
        Scenario parameters; the true patient and its bleed are taken from them, n is
        :func:`periods`.
    around : np.ndarray or None, optional
        The n per-period rates [mL/min] to linearise around; None (the default): no dose.

    Returns
    -------
    c : np.ndarray
        (n + 1,) V_B(t_k) [mL] under ``around``.
    G : np.ndarray
        (n + 1, n) sensitivities [mL per mL/min]: column j is the change of V_B(t_k) for
        1 mL/min more in period j alone.
    """
    n = periods(params)
    base = np.zeros(n) if around is None else np.asarray(around, dtype=float)
    bv = simulate_bv(params, np.vstack([base, base + np.eye(n)]))
    c = bv[0]
    return c, (bv[1:] - c).T


def target_reachable(params: Mapping[str, Any],
                     affine: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:
    """Whether V* can be met at t_end by any admissible dosing, and the reachable range.

    The extreme dosings come from the linear map (the box corners by the sign of g, or the
    cap's LPs); their final V_B is then *simulated* on the true family, so the range's ends
    are attained by an admissible dosing whatever the family.

    Parameters
    ----------
    params : Mapping[str, Any]
        Scenario parameters: the true patient, ``pump.u_min_ml_min``, ``pump.u_max_ml_min``,
        the volume cap, ``scenario.target_bv_ml``.
    affine : tuple of np.ndarray or None, optional
        The patient's :func:`bv_affine` if already computed (a trial shares it with the
        clairvoyant); None (the default): computed here.

    Returns
    -------
    dict
        ``target_reachable`` (bool): V* ∈ [min − tol, max + tol], tol = ``TOLERANCE_PCT`` %
        of V*; ``reachable_final_bv_ml``: [min, max] of V_B(t_end) [mL], or None if the cap's
        LP finds no admissible dosing (then ``target_reachable`` is False); ``why`` (str):
        empty if reachable, else the reason.
    """
    p = params
    g = (affine or bv_affine(p))[1][-1]
    lo_u, hi_u = p['pump.u_min_ml_min'], p['pump.u_max_ml_min']
    h = p['scenario.control_period_min']
    cap = factory.volume_cap(p)
    if cap is None:                            # a box: min / max of g·u at its corners
        extremes = [np.where(g > 0, lo_u, hi_u), np.where(g > 0, hi_u, lo_u)]
    else:
        # imported here: ~1 s of start-up, and only a cap needs it
        from scipy.optimize import linprog
        bounds = [(lo_u, hi_u)] * g.size
        extremes = []
        for sign in (1.0, -1.0):               # min, then max of g·u
            res = linprog(sign * g, A_ub=[np.full(g.size, h)], b_ub=[cap], bounds=bounds,
                          method='highs')
            if not res.success:
                return {'target_reachable': False, 'reachable_final_bv_ml': None,
                        'why': f'no admissible dosing ({res.message})'}
            extremes.append(np.clip(res.x, lo_u, hi_u))
    lo, hi = (float(v) for v in simulate_bv(p, np.vstack(extremes))[:, -1])
    target = p['scenario.target_bv_ml']
    tol = TOLERANCE_PCT / 100.0 * target
    ok = lo - tol <= target <= hi + tol
    why = ('' if ok else
           (f'even u_max throughout ends at {hi:.0f} mL' if cap is None else
            f'even the best dosing within the {cap:.0f} mL cap ends at {hi:.0f} mL')
           if hi + tol < target else
           f'even no infusion ends at {lo:.0f} mL (fluid cannot be removed)')
    return {'target_reachable': bool(ok), 'reachable_final_bv_ml': [lo, hi],
            'why': why}


def describe(params: Mapping[str, Any]) -> dict[str, Any]:
    """For summary.json: the oracle's verdict (finite numbers only).

    Parameters
    ----------
    params : Mapping[str, Any]
        Scenario parameters, as for :func:`target_reachable`.

    Returns
    -------
    dict
        :func:`target_reachable`'s answer, the range's ends rounded to 0.1 mL and a
        non-finite end replaced by None.
    """
    r = target_reachable(params)
    rng = r['reachable_final_bv_ml']
    if rng is not None:
        r['reachable_final_bv_ml'] = [round(v, 1) if math.isfinite(v) else None for v in rng]
    return r
