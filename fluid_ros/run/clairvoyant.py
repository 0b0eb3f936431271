"""The clairvoyant reference: what a controller that knew everything could have reached.

Per patient, once: the open-loop dosing that minimises the RHC's own cost (eq. 1 with the
scenario's ``rhc.*`` weights) on the **true** patient — its family, its parameters, the
bleed it will have — seeing the true blood volume, within the pump's rate bounds and the
volume cap. No measurement, no observer, no model error: the paired gap between a
controller and this reference is what the controller's information costs.

Discretised on the control periods (piecewise-constant u_k, as the pump delivers)::

    J = Σ_k Δ·q_track·((V_B(t_k) − V*)/V*)²  +  q_terminal·((V_B(t_n) − V*)/V*)²
        + Σ_k Δ·r_rate·(u_k/u_max)²  +  Σ_k Δ·r_rate_change·((u_k − u_{k−1})/Δ / u_max)²

with u_{−1} = 0 (the pump starts stopped). V_B(t_k) is affine in u for an affine family
(``reachability.bv_affine``), so J is a QP (DAQP, verified); for a family that is not, the
QP is re-solved on the linearisation around its own answer until the simulated and the
predicted volumes agree to 0.5 mL (Gauss–Newton; at most ``MAX_ITERATIONS``). The
schedule is then run through the same loop as every controller (``run.sim``: the pump's
resolution and limits), so its metrics are computed as theirs.
"""

from __future__ import annotations

import functools
import time
from typing import Any, Mapping

import numpy as np

from fluid_ros.control.controller import OK, Controller, Decision
from fluid_ros.control.measurement import GateResult
from fluid_ros.ocp.problem import SolverFailure
from fluid_ros.ocp.qp import VerifiedQp
from fluid_ros.run import factory, reachability

NAME = 'clairvoyant'
MAX_ITERATIONS = 6
AGREE_ML = 0.5
_NO_CAP = 1e30


@functools.lru_cache(maxsize=8)
def _qp(n: int, h: float) -> tuple[VerifiedQp, np.ndarray]:
    """One verified DAQP structure per (n, Δ): the cap row Δ·Σu."""
    a = np.full((1, n), h)
    a.setflags(write=False)
    return VerifiedQp(a, 'daqp'), a


def schedule(params: Mapping[str, Any], affine: tuple[np.ndarray, np.ndarray] | None = None
             ) -> tuple[np.ndarray, dict[str, Any]]:
    """(u [mL/min] per period, info: iterations, predicted final V_B, solver).

    Parameters
    ----------
    params : Mapping[str, Any]
        Validated scenario parameters: the true patient, ``rhc.*`` weights, pump bounds and
        volume cap, ``scenario.target_bv_ml``.
    affine : tuple of np.ndarray or None, optional
        The patient's ``reachability.bv_affine`` around no dose, if computed already (the
        first linearisation); None (the default): computed here.

    Returns
    -------
    u : np.ndarray
        The n per-period rates [mL/min] (n = ``reachability.periods``), within the pump's
        rate bounds.
    info : dict
        ``iterations`` (Gauss–Newton iterations used), ``solver`` (the one that answered),
        ``predicted_final_bv_ml`` (the QP's predicted V_B(t_n) [mL]) and ``mismatch_ml``
        (largest |simulated − predicted| V_B [mL]; above ``AGREE_ML`` if ``MAX_ITERATIONS``
        did not converge).

    Raises
    ------
    SolverFailure
        From the QP (``VerifiedQp.solve``) if no solver gives a verified optimum.
    """
    p = params
    n, h = reachability.periods(p), p['scenario.control_period_min']
    target, u_max = p['scenario.target_bv_ml'], p['pump.u_max_ml_min']
    w = factory.weights(p)
    cap = factory.volume_cap(p)
    wk = np.full(n, w.q_track * h)
    wk[-1] += w.q_terminal
    D = np.eye(n) - np.eye(n, k=-1)              # (u_k − u_{k−1}), u_{−1} = 0
    reg = (w.r_rate * h / u_max**2) * np.eye(n) + (w.r_rate_change / (h * u_max**2)) * D.T @ D
    qp, a = _qp(n, h)
    lo = np.concatenate([np.full(n, p['pump.u_min_ml_min']), [-_NO_CAP]])
    hi = np.concatenate([np.full(n, u_max), [cap if cap is not None else _NO_CAP]])
    u = np.zeros(n)
    info: dict[str, Any] = {'iterations': 0}
    for it in range(1, MAX_ITERATIONS + 1):
        c, G = affine if it == 1 and affine is not None else \
            reachability.bv_affine(p, around=u)
        Gs, r0 = G[1:] / target, (c[1:] - G[1:] @ u - target) / target   # e = Gs u' + r0
        H = 2.0 * (Gs.T @ (wk[:, None] * Gs) + reg)
        f = 2.0 * Gs.T @ (wk * r0)
        u_new, _, solver = qp.solve({'h': H, 'g': f, 'a': a, 'lo': lo, 'hi': hi, 'key': None},
                                    warm_start=False)
        u_new = np.clip(u_new, lo[:n], hi[:n])
        predicted = c + G @ (u_new - u)
        simulated = reachability.simulate_bv(p, u_new)[0]
        info = {'iterations': it, 'solver': solver,
                'predicted_final_bv_ml': float(predicted[-1]),
                'mismatch_ml': float(np.max(np.abs(simulated - predicted)))}
        u = u_new
        if info['mismatch_ml'] <= AGREE_ML:
            break
    return u, info


class ScheduleController(Controller):
    """Plays a precomputed dosing back, one period at a time (no feedback).

    Parameters
    ----------
    rates_ml_min : np.ndarray
        The rate of each control period [mL/min], played in order; after the last period,
        the last rate is repeated.
    params : Mapping[str, Any]
        Validated scenario parameters: the output limits (``factory.bounds``), the gate
        (``factory.gate``) and ``scenario.control_period_min`` [min].
    info : Mapping[str, Any]
        What :meth:`describe` reports with the name (:func:`schedule`'s info).
    """

    name = NAME

    def __init__(self, rates_ml_min: np.ndarray, params: Mapping[str, Any],
                 info: Mapping[str, Any]) -> None:
        super().__init__(factory.bounds(params), factory.gate(params),
                         params['scenario.control_period_min'])
        self.rates, self.info = np.asarray(rates_ml_min, dtype=float), dict(info)
        self.k = 0

    def step(self, t_min: float, measurement_ml: float | None, infused_volume_ml: float,
             stale: bool = False, applied_rate_ml_min: float | None = None) -> Decision:
        """The next rate of the schedule, within the output limits; no measurement gate.

        The reference sees the true patient: a sensor's dropouts or artefacts do not reach
        it (the base class would fall back on them).
        """
        t0 = time.perf_counter()
        dec = self._compute(t_min, GateResult(True, measurement_ml), infused_volume_ml)
        dec.rate_ml_min = self.limit(dec.rate_ml_min, infused_volume_ml, dec.reasons)
        self.last_rate_ml_min = dec.rate_ml_min
        dec.compute_time_s = time.perf_counter() - t0
        return dec

    def _compute(self, t_min: float, g: GateResult, infused_volume_ml: float) -> Decision:
        rate = float(self.rates[min(self.k, self.rates.size - 1)])
        self.k += 1
        return Decision(t_min, rate, OK)

    def describe(self) -> dict[str, Any]:
        return {'name': NAME, **self.info}


def controller(params: Mapping[str, Any],
               affine: tuple[np.ndarray, np.ndarray] | None = None) -> ScheduleController:
    """The clairvoyant reference for these parameters (raises SolverFailure if no QP).

    Parameters
    ----------
    params : Mapping[str, Any]
        Validated scenario parameters.
    affine : tuple of np.ndarray or None, optional
        As :func:`schedule`.

    Returns
    -------
    ScheduleController
        The controller that plays :func:`schedule`'s dosing back.

    Raises
    ------
    SolverFailure
        If the QP has no verified optimum (from :func:`schedule`) or the schedule is not
        finite.
    """
    u, info = schedule(params, affine)
    if not np.all(np.isfinite(u)):
        raise SolverFailure('clairvoyant: non-finite schedule')
    return ScheduleController(u, params, info)
