"""The solved RBF-Galerkin OCP as functions of time: û(t), the predicted state, checks.

A plan holds the bases it was solved in (``space.RbfSpace``), the rate bounds and the model
it predicted with. May import ``ocp.problem``, ``patient`` and this package's ``space``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluid_ros.ocp.problem import OcpBounds
from fluid_ros.ocp.rbf_galerkin.space import RbfSpace
from fluid_ros.patient.physiology import BighamianModel

FloatArray = NDArray[np.float64]
FIDELITY_GAUSS_POINTS = 8     # per interval of the plan check's grid (Plan.fidelity_ml)
# The states' unit in the condensed QP, y = X / Y_UNIT_ML: fixed, so that no term depends on
# the patient (V_B0 only normalises eq. 7; V_B = V_B0 + X1 is all the QP needs of it)
Y_UNIT_ML = 1000.0


@dataclass
class Plan:
    """One solved OCP: functions of absolute time t [min] on [t0, t0 + T]."""

    t0_min: float
    horizon_min: float
    x0: tuple[float, float]             # (X1 [mL], X2 [mL/min]) at t0, as solved from
    u_nodes_ml_min: FloatArray
    cost: float
    solve_time_s: float
    solver: str
    _space: RbfSpace = field(repr=False)
    _bounds: OcpBounds = field(repr=False)
    _model: BighamianModel = field(repr=False)     # what the prediction assumed (eq. 7)
    v_hat_ml_min: float = 0.0           # the loss rate v̂ the plan assumed [mL/min]
    relaxed: bool = False               # solved under the urgency rule (rhc.py)
    _fidelity: dict[tuple[float, int], float] = field(default_factory=dict, repr=False)
    # (X, ū, y₂₀, v̂): the state coefficients are X [ū; y₂₀; v̂] (transcription._HorizonTerms),
    # computed when first asked for: a step only needs the control
    _state_map: tuple[FloatArray, FloatArray, float, float] | None = field(default=None,
                                                                           repr=False)
    _state_coeffs: FloatArray | None = field(default=None, repr=False)
    # (t_end − t0, û(t_end) held within the bounds) of the last mean_rate_ml_min: the next
    # step's û(t0 + Δ) (rate_at_ml_min), from the same product
    _rate_end: tuple[float, float] | None = field(default=None, repr=False)

    @property
    def state_coeffs(self) -> FloatArray:
        """State coefficients [c₁; c₂] of the trial expansion, shape (2, N), y = X/Y_UNIT_ML."""
        if self._state_coeffs is None:
            X, ub, y20, v = self._state_map
            self._state_coeffs = (X @ np.concatenate([ub, (y20, v)])).reshape(2, -1)
        return self._state_coeffs

    def tau(self, t_min: ArrayLike) -> FloatArray:
        """Map absolute time to τ (eq. 5)."""
        return 2.0 * (np.asarray(t_min, dtype=float) - self.t0_min) / self.horizon_min - 1.0

    def u_raw_ml_min(self, t_min: ArrayLike) -> FloatArray:
        """The RBF expansion û(t) [mL/min] itself (for verification).

        Bounded at the nodes and check points; between them it can stray slightly
        outside [u_min, u_max].
        """
        return self._space.control_basis(self.tau(t_min)) @ self.u_nodes_ml_min

    def u_ml_min(self, t_min: ArrayLike) -> FloatArray:
        """Planned infusion rate [mL/min]: û(t) held within [u_min, u_max].

        Wherever the plan is evaluated, applied or published; the excursion between
        check points is ≈ 1e-3 mL/min, and ``fine_grid_bound_violation`` measures it on
        the raw expansion.
        """
        return self._clipped(self.u_raw_ml_min(t_min))

    def _clipped(self, u: FloatArray) -> FloatArray:
        """A fresh array of rates, held within [u_min, u_max] in place.

        np.maximum/np.minimum with ``out``: np.clip's wrapper was 5 µs of every RHC step.
        """
        b = self._bounds
        np.maximum(u, b.u_min_ml_min, out=u)
        return np.minimum(u, b.u_max_ml_min, out=u)

    def state(self, t_min: ArrayLike) -> FloatArray:
        """Planned state (X1 [mL], X2 [mL/min]) at t, shape (n, 2)."""
        tau = np.atleast_1d(self.tau(t_min))
        S = self._space.state_basis(tau)
        return np.asarray(self.x0)[None, :] + Y_UNIT_ML * (S @ self.state_coeffs.T)

    def bv_ml(self, t_min: ArrayLike) -> FloatArray:
        """Predicted blood volume V_B(t) [mL]."""
        return self._model.V_B0_ml + self.state(t_min)[:, 0]

    def mean_rate_ml_min(self, t_start_min: float, t_end_min: float) -> float:
        """Mean planned rate over [t_start, t_end] (the dose a ZOH pump gives) [mL/min].

        16-point Gauss–Legendre of û held within the bounds, the basis cached per
        (T, t_start − t0, t_end − t0): every RHC step asks for its first period. The basis
        has one more row, ℓ_j(t_end) (weight 0): û(t_end) comes from the same product and
        is kept for :meth:`rate_at_ml_min` (the next step asks for it).
        """
        b = t_end_min - self.t0_min
        B, w = self._space.gauss_basis(self.horizon_min, t_start_min - self.t0_min, b)
        u = self._clipped(B @ self.u_nodes_ml_min)
        self._rate_end = (b, float(u[-1]))
        return float(w @ u)

    def rate_at_ml_min(self, t_min: float) -> float:
        """û(t) held within the bounds at one instant [mL/min] (cached basis, as above)."""
        t_rel = t_min - self.t0_min
        end = self._rate_end
        if end is not None and end[0] == t_rel:
            return end[1]
        B, _ = self._space.gauss_basis(self.horizon_min, t_rel)
        b = self._bounds              # one value: Python's min/max, no array round trip
        return min(max(float(B[0] @ self.u_nodes_ml_min), b.u_min_ml_min), b.u_max_ml_min)

    def bound_excursion_ml_min(self, n: int = 2001) -> float:
        """The raw expansion's largest excursion outside its own rate bounds [mL/min]."""
        return fine_grid_bound_violation(self, self._bounds, n)

    def fidelity_ml(self, v_ml_min: float | None = None, n_grid: int = 501) -> float:
        """Max |predicted BV − exact BV| [mL] over the horizon, exact = eq. (7) under û − v.

        On n_grid uniform points of the horizon, the exact BV by variation of constants
        with 8-point Gauss quadrature per interval (physiology.response_sampled). v
        defaults to the plan's own v̂. The basis values at those points are the same for
        every horizon in τ (``RbfSpace.check_bases``), so a check is a few
        matrix-vector products. Cached per (v, n_grid): the summary and the bag writer
        both ask for it.
        """
        v_ml_min = self.v_hat_ml_min if v_ml_min is None else v_ml_min
        key = (float(v_ml_min), int(n_grid))
        if key not in self._fidelity:
            model = self._model
            c_q, s_grid = self._space.check_bases(int(n_grid), FIDELITY_GAUSS_POINTS)
            # the raw expansion: the prediction was made under it (transcription fidelity)
            w_q = (c_q @ self.u_nodes_ml_min - v_ml_min).reshape(n_grid - 1, -1)
            exact = model.response_sampled(self.x0, w_q, self.horizon_min / (n_grid - 1))
            predicted = model.V_B0_ml + self.x0[0] + Y_UNIT_ML * (s_grid @ self.state_coeffs[0])
            self._fidelity[key] = float(np.max(np.abs(predicted
                                                      - model.blood_volume_ml(exact))))
        return self._fidelity[key]


def fine_grid_bound_violation(plan: Plan, bounds: OcpBounds, n: int = 2001) -> float:
    """Largest excursion of û outside [u_min, u_max] on a fine grid [mL/min] (0 if none).

    The raw RBF expansion (``Plan.u_raw_ml_min``), not the rate held within the bounds.

    Parameters
    ----------
    plan : Plan
        The solved plan.
    bounds : OcpBounds
        The rate bounds u_min, u_max [mL/min] to check against.
    n : int, optional
        The number of uniform grid points on [t0, t0 + T], end points included.
        Default 2001.

    Returns
    -------
    float
        max(u_min − û, û − u_max, 0) over the grid [mL/min].
    """
    t = np.linspace(plan.t0_min, plan.t0_min + plan.horizon_min, n)
    u = plan.u_raw_ml_min(t)
    return float(max(np.max(bounds.u_min_ml_min - u, initial=0.0),
                     np.max(u - bounds.u_max_ml_min, initial=0.0)))
