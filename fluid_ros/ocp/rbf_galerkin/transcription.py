"""RBF-Galerkin transcription of the fluid-dosing OCP: the condensed, parametric QP.

Follows the RBF-Galerkin direct method used by Grant & Mirinejad (after
Mirinejad et al.): the problem of paper eqs. (1)–(5) on τ ∈ [−1, 1],
t = (t_f − t_0)/2 · τ + (t_f + t_0)/2, is transcribed by expanding states and
control in *global* radial basis functions ρ(|τ − c_j|) (eq. 6) centred on an
arbitrary node set, projecting the dynamics residual

    R(τ) = x̂'(τ) − (t_f − t_0)/2 · f(x̂(τ), û(τ))                  (eq. 2)

onto the RBF test functions, ∫ R(τ) φ_k(τ) dτ = 0 (k = 1..N), by Gauss–Legendre
quadrature, and solving the resulting NLP — for the linear model of eq. (7) with
a quadratic cost, a convex QP.

Choices made here (see msg_docs/ocp.md for the reasoning):

* States use the trial space x̂(τ) = x₀ + Σ_j a_j (φ_j(τ) − φ_j(−1)), so the
  initial condition holds exactly by construction and the Galerkin system is
  square (N unknowns, N test functions per state).
* The control is written in cardinal (nodal) form û(τ) = Σ_j u_j ℓ_j(τ), ℓ the
  RBF cardinal functions, so the rate bounds at the nodes are simple bounds
  on physical unknowns (mL/min); bounds are also imposed at ``bound_points``
  points inside every node interval and checked on a fine grid.
* Trial and test bases are orthonormalised (QR on the quadrature grid): the
  span — hence the Galerkin solution — is unchanged, but the QP sees
  well-scaled unknowns even when the RBF matrices are ill-conditioned.
* The shape parameter ε is the smallest (most accurate, flattest) value whose
  node interpolation matrix has condition number ≤ κ_max: the conditioning guard.
* The condensed QP's horizon-only terms are computed once per horizon T; a
  receding-horizon step only changes the parameters p = (x₀, u_prev, target, v̂, T,
  V_left) and is solved by DAQP's own API (CasADi's qpOASES and IPOPT optional).
"""
# Over 300 lines: the condensed QP follows the paper's derivation in order.

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np
from numpy.polynomial import legendre
from numpy.typing import ArrayLike, NDArray

from fluid_ros.errors import ParameterError, require_range
from fluid_ros.ocp.problem import CostWeights, OcpBounds
from fluid_ros.ocp.qp import SOLVERS, VerifiedQp, WorkspacePool
from fluid_ros.ocp.rbf_galerkin.basis import RBF_NAMES
from fluid_ros.ocp.rbf_galerkin.guard import choose_epsilon, interpolation_condition
from fluid_ros.ocp.rbf_galerkin.node_sets import NODE_FAMILIES, nodes
from fluid_ros.ocp.rbf_galerkin.plan import Y_UNIT_ML, Plan
from fluid_ros.ocp.rbf_galerkin.space import RbfSpace
from fluid_ros.patient.physiology import BighamianModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TranscriptionSettings:
    """How the OCP is discretised and solved."""

    rbf: str = 'gaussian'
    node_family: str = 'lgl'
    n_nodes: int = 24
    epsilon: float | None = None       # None: conditioning guard chooses
    kappa_max: float = 1e8
    bound_points: int | None = None    # bound points inside each node interval; None: ≥ 100 in all
    quad_points: int | None = None     # None: 3·N (Gauss–Legendre)
    solver: str = 'daqp'
    control_continuity: bool = True    # û(t0) = recent control (paper Sec. II)

    def __post_init__(self) -> None:
        if self.rbf not in RBF_NAMES:
            raise ParameterError(f'rbf: unknown {self.rbf!r}; choose one of {RBF_NAMES}')
        if self.node_family not in NODE_FAMILIES:
            raise ParameterError(
                f'node_family: unknown {self.node_family!r}; choose one of {NODE_FAMILIES}')
        if self.solver not in SOLVERS:
            raise ParameterError(f'solver: unknown {self.solver!r}; choose one of {SOLVERS}')
        if not (isinstance(self.n_nodes, int) and 3 <= self.n_nodes <= 200):
            raise ParameterError(f'n_nodes: must be an integer in [3, 200], got {self.n_nodes!r}')
        if self.epsilon is not None:
            require_range('epsilon', self.epsilon, 0.0, 1e4, lo_open=True)
        require_range('kappa_max', self.kappa_max, 1.0, 1e16)
        if self.bound_points is not None and not (
                isinstance(self.bound_points, int) and 0 <= self.bound_points <= 50):
            raise ParameterError('bound_points: must be an integer in [0, 50]')
        if self.quad_points is not None and not (self.n_nodes <= self.quad_points <= 2000):
            raise ParameterError('quad_points: must be in [n_nodes, 2000]')


@dataclass(frozen=True)
class _HorizonTerms:
    """Everything of the condensed QP that depends on the horizon alone (h = T/2).

    The state coefficients are affine in ū and in the two per-step scalars
    y₂₀ = X2(t0)/Y and v̂ (Y = ``Y_UNIT_ML``): [c₁; c₂] = X [ū; y₂₀; v̂] (see ``_build``),
    and the relative tracking error at the quadrature points for ū = 0 is
    e₀ = c₀ + s y₂₀ S_q a₁ + s v̂ S_q b₁ (a₁, b₁ the y₂₀ and v̂ columns of c₁'s map).
    """

    X: FloatArray           # (2N, N+2): [c₁; c₂] from [ū; y₂₀; v̂]
    X_end: FloatArray       # (N+2,): S(τ=1) c₁ from [ū; y₂₀; v̂] (terminal cost)
    H_track: FloatArray     # tracking Hessian / s² (s = Y/V*)
    H_reg: FloatArray       # r_rate and dose-change terms
    H_relaxed: FloatArray   # r_rate term alone (the urgency rule drops the dose change)
    G4: FloatArray          # (4, N): g = [2hq s c₀, 2hq s² y₂₀, 2hq s² v̂, −2h r u_ss] · G4
    gram: FloatArray        # (3, 3): Σ_q w_q φφᵀ, φ = (1, S_q a₁, S_q b₁): Σ w e₀² = zᵀ gram z


HORIZON_CACHE_SIZE = 256    # distinct horizons kept (a shrinking session has one per step)
SHARED_CACHE_SIZE = 8       # distinct structures kept (a cohort's controllers share one)
_SHARED: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()


def _quadratic(C: tuple[tuple[float, ...], ...], z: tuple[float, ...]) -> float:
    """zᵀ C z for 4-vectors on Python floats: numpy's two calls would cost more than the sum."""
    a, b, c, d = z
    (c00, c01, c02, c03), (c10, c11, c12, c13), (c20, c21, c22, c23), (c30, c31, c32, c33) = C
    return (a * (c00 * a + c01 * b + c02 * c + c03 * d)
            + b * (c10 * a + c11 * b + c12 * c + c13 * d)
            + c * (c20 * a + c21 * b + c22 * c + c23 * d)
            + d * (c30 * a + c31 * b + c32 * c + c33 * d))


class RbfGalerkinOcp:
    """Parametric RBF-Galerkin QP for eq. (7), built once, re-solved per RHC step.

    Parameters per solve: initial state x₀ (mL, mL/min), previous dose u_prev
    [mL/min], target BV V* [mL], assumed hemorrhage v̂ [mL/min] (constant over the
    horizon), horizon T = t_f − t_0 [min] and volume still allowed V_left [mL].

    The bases, ε, horizon terms and DAQP workspaces are shared, per process, by every
    transcription of the same settings, K, α, bounds and weights (only V_B0 and the warm
    start are its own).

    Parameters
    ----------
    model : BighamianModel
        The eq. (7) model the controller believes (K, α, V_B0).
    bounds : OcpBounds
        The rate bounds [mL/min] and the optional total-volume cap [mL].
    settings : TranscriptionSettings or None, optional
        How the OCP is discretised and solved. Default None: ``TranscriptionSettings()``.
    weights : CostWeights or None, optional
        The cost weights of eq. (1). Default None: ``CostWeights()``.

    Raises
    ------
    ParameterError
        If a user-given ε makes the interpolation matrix numerically singular or the
        transcription singular (raised while discretising).
    """

    def __init__(self, model: BighamianModel, bounds: OcpBounds,
                 settings: TranscriptionSettings | None = None,
                 weights: CostWeights | None = None) -> None:
        settings = settings or TranscriptionSettings()
        self.model, self.bounds, self.weights = model, bounds, weights or CostWeights()
        # Everything but the model's V_B0 and the warm start is shared (per process) by the
        # transcriptions of the same settings, K, α, bounds and weights: a cohort's RHCs
        # all believe the nominal model, so their bases, horizon terms and DAQP
        # factorisations are computed once, not once per patient (bench/bench_trial.py).
        key = (settings, model.K_per_min, model.alpha, bounds, self.weights)
        shared = _SHARED.get(key)
        if shared is None:
            self._discretise(settings)
            shared = {k: v for k, v in vars(self).items()
                      if k not in ('model', 'bounds', 'weights')}
            _SHARED[key] = shared
            if len(_SHARED) > SHARED_CACHE_SIZE:
                _SHARED.popitem(last=False)
        else:
            _SHARED.move_to_end(key)
            self.__dict__.update(shared)
        self.qp = VerifiedQp(self._A_base, self.settings.solver, self._workspaces)

    def _discretise(self, settings: TranscriptionSettings) -> None:
        """The bases, ε, the quadrature and the condensed QP's pieces (``_build``)."""
        n = settings.n_nodes
        self.tau_nodes = nodes(settings.node_family, n)
        if settings.epsilon is None:
            eps, kappa = choose_epsilon(settings.rbf, self.tau_nodes, settings.kappa_max)
        else:
            eps = settings.epsilon
            kappa = interpolation_condition(settings.rbf, self.tau_nodes, eps)
            if not math.isfinite(kappa) or kappa > 1e15:
                raise ParameterError(
                    f'epsilon={eps}: interpolation matrix is numerically singular '
                    f'(cond={kappa:.3g}); use a larger ε or let the guard choose')
        self.epsilon, self.condition_number = float(eps), float(kappa)
        self.settings = replace(settings, epsilon=self.epsilon)
        m = settings.quad_points or 3 * n
        self.tau_q, self.w_q = legendre.leggauss(m)

        # The bases (space.py). A user-given ε can make them rank-deficient on the quadrature
        # grid (e.g. very narrow Gaussians that no quadrature point sees): refused here,
        # before any solve.
        try:
            self.space = RbfSpace(settings.rbf, self.tau_nodes, self.epsilon, self.tau_q,
                                  self.w_q)
            with np.errstate(over='raise', invalid='raise', divide='raise', under='ignore'):
                self._build()
        except (np.linalg.LinAlgError, FloatingPointError) as exc:
            raise ParameterError(
                f'rhc.epsilon={eps:g}: the RBF-Galerkin transcription is singular with this '
                f'shape parameter ({exc}); use a smaller ε or 0 (the guard chooses)') from None
        for arr in vars(self).values():          # shared between transcriptions: read-only
            if isinstance(arr, np.ndarray):
                arr.setflags(write=False)

    # ----- QP (condensed) -----
    def _build(self) -> None:
        """Precompute the T-affine pieces of the condensed QP and build the solver once.

        With h = T/2, β = α/(1+α), ū = u/u_max the nodal control, the Galerkin
        equations of the two states (test functions ϑ_k, weights w_q) read

            D c₁ − h G c₂ = h (y₂₀ g + (u_max W ū − v̂ g)/Y)
            (D + hK G) c₂ = −hK y₂₀ g − hKβ (u_max W ū − v̂ g)/Y

        with D_kj = Σ w_q ϑ_k ψ̃_j', G_kj = Σ w_q ϑ_k ψ̃_j, g_k = Σ w_q ϑ_k and
        W_kj = Σ w_q ϑ_k ℓ_j. They are square and solved for the state
        coefficients each step (two N×N solves), which leaves a dense QP in
        ū alone: N unknowns, box bounds at the nodes, linear bounds at the
        inner check points, û(−1) = u_prev and the volume integral.
        """
        # Long (49 lines) on purpose: the condensed QP's derivation (msg_docs/ocp.md) in one place:
        # its pieces only make sense together.
        n = self.settings.n_nodes
        self._u_scale = self.bounds.u_max_ml_min
        sp = self.space
        Sq, dSq = sp.state_basis(self.tau_q), sp.state_basis_dtau(self.tau_q)
        Uq, dUq = sp.control_basis(self.tau_q), sp.control_basis_dtau(self.tau_q)
        test_w = sp.test_basis(self.tau_q) * self.w_q[:, None]   # (M, N)
        self._D = test_w.T @ dSq
        self._G = test_w.T @ Sq
        self._gvec = test_w.sum(axis=0)
        self._W = test_w.T @ Uq
        self._Sq, self._Uq = Sq, Uq
        self._S_end = sp.state_basis(np.array([1.0]))[0]
        wq = self.w_q
        self._UWU = Uq.T @ (wq[:, None] * Uq)
        self._dUWdU = dUq.T @ (wq[:, None] * dUq)
        self._vol_row = wq @ Uq                          # ∫ ℓ_j dτ

        s = self.settings
        lo, hi = self.bounds.u_min_ml_min / self._u_scale, self.bounds.u_max_ml_min / self._u_scale
        k = s.bound_points if s.bound_points is not None else max(3, -(-100 // (n - 1)) - 1)
        frac = np.arange(1, k + 1) / (k + 1)
        inner = (self.tau_nodes[:-1, None]
                 + frac[None, :] * np.diff(self.tau_nodes)[:, None]).ravel()
        rows = [sp.control_basis(inner)]
        lba, uba = [np.full(inner.size, lo)], [np.full(inner.size, hi)]
        self._row_cont = self._row_vol = None
        if s.control_continuity:
            self._row_cont = sum(r.shape[0] for r in rows)
            rows.append(sp.control_basis(np.array([-1.0])))
            lba.append(np.zeros(1))
            uba.append(np.zeros(1))
        if self.bounds.volume_cap_ml is not None:
            self._row_vol = sum(r.shape[0] for r in rows)
            rows.append(self._vol_row[None, :])
            lba.append(np.array([-np.inf]))
            uba.append(np.zeros(1))
        self._A_base = np.vstack(rows)
        self._A_base.setflags(write=False)
        self._lba_base, self._uba_base = np.concatenate(lba), np.concatenate(uba)
        self._lbx, self._ubx = np.full(n, lo), np.full(n, hi)
        self._lo_base = np.concatenate([self._lbx, self._lba_base])
        self._hi_base = np.concatenate([self._ubx, self._uba_base])
        self._terms: OrderedDict[float, _HorizonTerms] = OrderedDict()
        self._keyed: OrderedDict[tuple[float, float, bool],
                                 tuple[FloatArray, FloatArray, tuple[tuple[float, ...], ...]]] = \
            OrderedDict()
        self._workspaces = WorkspacePool()
        self._prepared: set[tuple[float, float, float | None]] = set()   # (T, V*, Δ) done

    def parameters(self, x0: ArrayLike, u_prev_ml_min: float, target_bv_ml: float,
                   horizon_min: float, v_hat_ml_min: float = 0.0,
                   volume_left_ml: float = math.inf) -> tuple[float, ...]:
        """Validate and pack the per-step parameters p as Python floats.

        p = (X1 [mL], X2 [mL/min], u_prev [mL/min], V* [mL], v̂ [mL/min], T [min],
        V_left [mL]), the order :meth:`qp_matrices` unpacks. Every step passes the checks
        in one expression; only a failing one pays for the message.
        """
        try:
            x1, x2 = x0
            x1, x2 = float(x1), float(x2)
        except (TypeError, ValueError):
            x1 = x2 = math.nan
        if not (math.isfinite(x1) and math.isfinite(x2)):
            raise ParameterError(f'x0: expected two finite numbers, got {x0!r}')
        try:
            u, target, v, horizon = (float(u_prev_ml_min), float(target_bv_ml),
                                     float(v_hat_ml_min), float(horizon_min))
        except (TypeError, ValueError):
            u = math.nan                        # require_range below says which one
        if not (0.0 <= u <= self.bounds.u_max_ml_min and 500.0 <= target <= 15000.0
                and 0.0 < horizon <= 1e4 and -2000.0 <= v <= 2000.0):
            require_range('u_prev_ml_min', u_prev_ml_min, 0.0, self.bounds.u_max_ml_min)
            require_range('target_bv_ml', target_bv_ml, 500.0, 15000.0)
            require_range('horizon_min', horizon_min, 0.0, 1e4, lo_open=True)
            # v̂: a bleed estimate plus what the observer cannot otherwise explain
            # (offset-free RHC, observer.py), so it may be negative (the patient keeps more
            # than the model)
            require_range('v_hat_ml_min', v_hat_ml_min, -2000.0, 2000.0)
        vleft = 1e9 if not math.isfinite(volume_left_ml) else max(0.0, float(volume_left_ml))
        return x1, x2, u, target, v, horizon, vleft

    def _horizon(self, h: float) -> _HorizonTerms:
        """The horizon-only terms for h = T/2, computed once per distinct h (bounded LRU)."""
        terms = self._terms.get(h)
        if terms is not None:
            self._terms.move_to_end(h)
            return terms
        mdl, w, n = self.model, self.weights, self.settings.n_nodes
        y_unit, K, beta = Y_UNIT_ML, mdl.K_per_min, mdl.alpha / (1.0 + mdl.alpha)
        Wu = self._W * (self._u_scale / y_unit)          # ū → projected w/Y
        gv = self._gvec
        # right-hand sides of the Galerkin equations per unit ū (columns), y₂₀ and v̂
        X2 = np.linalg.solve(self._D + h * K * self._G,
                             -h * K * np.column_stack([beta * Wu, gv, -beta * gv / y_unit]))
        X1 = np.linalg.solve(self._D, h * (self._G @ X2 + np.column_stack([Wu, gv, -gv / y_unit])))
        F1, a1, b1 = X1[:, :n], X1[:, n], X1[:, n + 1]
        SF1, Sa1, Sb1 = self._Sq @ F1, self._Sq @ a1, self._Sq @ b1
        WSF1 = self.w_q[:, None] * SF1
        phi = np.column_stack([np.ones_like(Sa1), Sa1, Sb1])
        sym = lambda m: 0.5 * (m + m.T)                  # noqa: E731 - exact symmetry for the QP
        terms = _HorizonTerms(
            X=np.vstack([X1, X2]), X_end=self._S_end @ X1,
            H_track=sym(2.0 * h * w.q_track * (SF1.T @ WSF1)),
            H_relaxed=sym(2.0 * h * w.r_rate * self._UWU),
            H_reg=sym(2.0 * h * w.r_rate * self._UWU + (2.0 * w.r_rate_change / h) * self._dUWdU),
            G4=np.vstack([WSF1.sum(axis=0), WSF1.T @ Sa1, WSF1.T @ Sb1, self._vol_row]),
            gram=phi.T @ (self.w_q[:, None] * phi))
        for arr in vars(terms).values():
            arr.setflags(write=False)
        self._terms[h] = terms
        if len(self._terms) > HORIZON_CACHE_SIZE:
            self._terms.popitem(last=False)
        return terms

    def qp_matrices(self, p: Sequence[float], relax: bool = False) -> dict[str, Any]:
        """Numeric H, g, A and bounds of the condensed QP for parameters p.

        With s = Y/V*, c₀ = (X1(t0) − (V* − V_B0))/V* and the horizon terms of
        :meth:`_horizon`, the relative tracking error at the quadrature points is
        e(ū) = c₀ + s S_q c₁ = s S_q F₁ ū + e₀: g is linear in θ = (c₀, s y₂₀, s v̂, u_ss)
        through one matrix per (horizon, target, urgency) (:meth:`_key_terms`), so the
        per-step work is one small product and two bound entries.

        ``relax``: the urgency rule (rhc.py) — no dose-change penalty and no continuity
        with u_prev for this solve; bounds, volume cap and dynamics stay.
        """
        # Long (30 lines) on purpose: the per-step QP from the horizon terms, term by term as in
        # the docstring's formula.
        x1, x2, u_prev, target, v, horizon, v_left = p
        vb0 = self.model.V_B0_ml
        h = horizon / 2.0
        T = self._horizon(h)
        s = Y_UNIT_ML / target
        c0 = (x1 - (target - vb0)) / target
        y20 = x2 / Y_UNIT_ML
        key = (h, target, relax)                  # what H depends on (DAQP's workspace key)
        H, g_map, const_terms = self._key_terms(key, T, s)
        # r_rate weighs the dose above the one that holds the target against the loss v̂
        # (u_ss = v̂, clipped to the bounds): penalising u itself would leave an offset
        # wherever holding the target needs a dose (offset-free MPC).
        u_ss = min(max(v, self.bounds.u_min_ml_min), self.bounds.u_max_ml_min) / self._u_scale
        theta = (c0, s * y20, s * v, u_ss)
        g = np.dot(theta, g_map)                 # θᵀ g_map (np.dot takes the tuple as is)
        # bounds of [ū; Aū] in one array each (DAQP's layout and the check's)
        n = self._lbx.size
        lo, hi = self._lo_base.copy(), self._hi_base.copy()
        if self._row_cont is not None:
            r = n + self._row_cont
            if relax:                                   # û(t0) free within the rate bounds
                lo[r], hi[r] = self._lbx[0], self._ubx[0]
            else:
                lo[r] = hi[r] = u_prev / self._u_scale
        if self._row_vol is not None:       # h·u_max·∫ℓ ū dτ ≤ V_left, A kept constant
            hi[n + self._row_vol] = v_left / (h * self._u_scale)
        return {'h': H, 'g': g, 'a': self._A_base, 'lo': lo, 'hi': hi,
                'const': _quadratic(const_terms, theta), 'key': key,
                'states': (T.X, y20, v)}

    def _key_terms(self, key: tuple[float, float, bool], T: _HorizonTerms, s: float
                   ) -> tuple[FloatArray, FloatArray, tuple[tuple[float, ...], ...]]:
        """H, g's map and the cost constant's form of a (h, V*, relax) key (bounded LRU).

        With θ = (c₀, s y₂₀, s v̂, u_ss), k = 2h q s and the terminal error
        e_T = e_end0 + e_endᵀ ū, e_end0 = c₀ + s y₂₀ X_end,y + s v̂ X_end,v:

            H = s² H_track + H_reg (H_relaxed under the urgency rule) + 2 q_T e_end e_endᵀ
            g = θᵀ [k G4₀ + 2q_T e_end; k G4₁ + 2q_T X_end,y e_end;
                    k G4₂ + 2q_T X_end,v e_end; −2h r G4₃]
            constant = θᵀ C θ,  C = h q gram ⊕ 2h r  +  q_T ε εᵀ,  ε = (1, X_end,y, X_end,v, 0)

        The same for every step at the same horizon and target: only its first step pays.
        """
        hit = self._keyed.get(key)
        if hit is not None:
            self._keyed.move_to_end(key)
            return hit
        w, h = self.weights, key[0]
        H = s * s * T.H_track + (T.H_relaxed if key[2] else T.H_reg)
        k = 2.0 * h * w.q_track * s
        g_map = np.vstack([k * T.G4[0], k * T.G4[1], k * T.G4[2],
                           -2.0 * h * w.r_rate * T.G4[3]])
        C = np.zeros((4, 4))
        C[:3, :3] = h * w.q_track * T.gram
        C[3, 3] = 2.0 * h * w.r_rate
        if w.q_terminal > 0.0:
            e_end = s * T.X_end[:-2]
            H = H + 2.0 * w.q_terminal * np.outer(e_end, e_end)
            eps = np.array([1.0, T.X_end[-2], T.X_end[-1], 0.0])
            g_map = g_map + 2.0 * w.q_terminal * np.outer(eps, e_end)
            C = C + w.q_terminal * np.outer(eps, eps)
        for arr in (H, g_map):
            arr.setflags(write=False)
        hit = (H, g_map, tuple(map(tuple, C.tolist())))
        self._keyed[key] = hit
        if len(self._keyed) > HORIZON_CACHE_SIZE:
            self._keyed.popitem(last=False)
        return hit

    def solve(self, t0_min: float, x0: ArrayLike, u_prev_ml_min: float, target_bv_ml: float,
              horizon_min: float, v_hat_ml_min: float = 0.0,
              volume_left_ml: float = math.inf, warm_start: bool = True,
              relax: bool = False) -> Plan:
        """Solve one OCP; raises SolverFailure unless the solution is verified.

        ``relax``: see :meth:`qp_matrices` (the RHC's urgency rule).
        """
        p = self.parameters(x0, u_prev_ml_min, target_bv_ml, horizon_min, v_hat_ml_min,
                            volume_left_ml)
        t_start = time.perf_counter()
        qp = self.qp_matrices(p, relax)
        ub, cost, solver = self.qp.solve(qp, warm_start)
        X, y20, v = qp['states']
        elapsed = time.perf_counter() - t_start
        return Plan(t0_min=float(t0_min), horizon_min=float(horizon_min),
                    x0=p[:2], u_nodes_ml_min=ub * self._u_scale,
                    cost=cost + qp['const'], solve_time_s=elapsed, solver=solver,
                    _space=self.space, _bounds=self.bounds, _model=self.model,
                    v_hat_ml_min=p[4], relaxed=relax, _state_map=(X, ub, y20, v))

    def prepare_horizons(self, horizons_min: ArrayLike, target_bv_ml: float,
                         period_min: float | None = None) -> None:
        """Compute the terms of these horizons T [min] and target V* [mL] now.

        E.g. every step of a shrinking session: the horizon terms, DAQP's factorisation
        and (given the control period Δ) the basis of the first dose and of û(t0 + Δ)
        (Plan.mean_rate_ml_min), so that no step pays for them; other horizons and targets
        stay lazy. Shared (``_SHARED``): a cohort's next controller finds them done.
        """
        for T in np.atleast_1d(np.asarray(horizons_min, dtype=float)):
            done = (float(T), float(target_bv_ml), period_min)
            if T > 0.0 and done not in self._prepared:
                self._prepared.add(done)
                self._horizon(float(T) / 2.0)
                if period_min is not None:
                    self.space.gauss_basis(float(T), 0.0, min(period_min, float(T)))
                p = self.parameters(np.zeros(2), 0.0, target_bv_ml, float(T))
                self.qp.prepare(self.qp_matrices(p))

    def reset_warm_start(self) -> None:
        """Forget the previous solution (e.g. after a fault)."""
        self.qp.reset_warm_start()

    @property
    def solver(self) -> str:
        """The QP solver asked for (``Plan.solver`` names the one that answered)."""
        return self.settings.solver

    def describe(self) -> dict[str, Any]:
        """Transcription settings actually used (for reports and JSON output)."""
        s = self.settings
        return {'rbf': s.rbf, 'node_family': s.node_family, 'n_nodes': s.n_nodes,
                'epsilon': self.epsilon, 'condition_number': self.condition_number,
                'kappa_max': s.kappa_max, 'quad_points': int(self.tau_q.size),
                'solver': s.solver, 'control_continuity': s.control_continuity}
