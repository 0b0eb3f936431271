"""The RBF-Galerkin spaces on τ ∈ [−1, 1]: trial, test and control bases, and their values.

Built on a node set and a shape parameter ε (eq. 6; the guard chooses ε), with the
Gauss–Legendre quadrature of the Galerkin projection:

* states: x̂(τ) = x₀ + Σ_j a_j ψ̃_j(τ), ψ̃ the RBFs minus their value at τ = −1 (so the initial
  condition holds by construction), orthonormalised on the quadrature grid;
* test functions ϑ_k: the RBFs, orthonormalised likewise;
* control: the cardinal functions ℓ_j(τ) (ℓ_j(τ_i) = δ_ij), û(τ) = Σ_j u_j ℓ_j(τ).

Orthonormalising keeps the spans (so the Galerkin solution) and gives the QP well-scaled
unknowns even where the RBF matrices are ill-conditioned. The transcription (``transcription``)
builds its QP from these bases; a solved plan (``plan``) evaluates them. Both hold the same
object, shared by every transcription of the same settings in a process, so its caches are
read-only values. May import ``errors``, ``patient`` and this package's ``basis``.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluid_ros.ocp.rbf_galerkin.basis import rbf, rbf_dtau
from fluid_ros.patient.physiology import gauss_legendre

FloatArray = NDArray[np.float64]
# points of the Gauss–Legendre rule of a plan's mean rate over one period (the rule is
# cached by physiology.gauss_legendre)
MEAN_RATE_GAUSS_POINTS = 16
CACHE_SIZE = 256            # distinct (T, a, b) kept (a shrinking session has one per step)


class RbfSpace:
    """The bases of one node set, RBF and ε, with the quadrature (τ_q, w_q) they live on.

    Raises numpy's ``LinAlgError`` or ``FloatingPointError`` where ε makes them singular
    (the transcription turns that into a ParameterError naming ε).

    Parameters
    ----------
    rbf_name : str
        The RBF (``basis.RBF_NAMES``).
    tau_nodes : FloatArray
        The node set τ_j on [−1, 1], shape (N,): the RBF centres and the control nodes.
    epsilon : float
        The shape parameter ε.
    tau_q, w_q : FloatArray
        The quadrature points on [−1, 1] and their weights, of the Galerkin projection's
        inner product.

    Raises
    ------
    numpy.linalg.LinAlgError
        If a basis matrix is singular for this ε.
    FloatingPointError
        If forming the bases overflows, divides by zero or is invalid for this ε.
    ParameterError
        If ``rbf_name`` is not one of ``basis.RBF_NAMES`` (from ``basis.rbf``).
    """

    def __init__(self, rbf_name: str, tau_nodes: FloatArray, epsilon: float,
                 tau_q: FloatArray, w_q: FloatArray) -> None:
        self.rbf, self.tau_nodes, self.epsilon = rbf_name, tau_nodes, float(epsilon)
        self.tau_q, self.w_q = tau_q, w_q
        n = tau_nodes.size
        with np.errstate(over='raise', invalid='raise', divide='raise', under='ignore'):
            self._trial_R = self._orthonormaliser(self._phi(tau_q) - self._phi(np.array([-1.0])))
            self._test_R = self._orthonormaliser(self._phi(tau_q))
            self._card = np.linalg.solve(self._phi(tau_nodes), np.eye(n))   # Φ⁻¹
        for arr in (self.tau_nodes, self.tau_q, self.w_q, self._trial_R, self._test_R,
                    self._card):
            arr.setflags(write=False)
        self._gauss: OrderedDict[tuple[float, float, float | None],
                                 tuple[FloatArray, FloatArray]] = OrderedDict()
        self._check: dict[tuple[int, int], tuple[FloatArray, FloatArray]] = {}

    def _phi(self, tau: FloatArray) -> FloatArray:
        return rbf(self.rbf, tau[:, None] - self.tau_nodes[None, :], self.epsilon)

    def _dphi(self, tau: FloatArray) -> FloatArray:
        return rbf_dtau(self.rbf, tau[:, None] - self.tau_nodes[None, :], self.epsilon)

    def _orthonormaliser(self, values_q: FloatArray) -> FloatArray:
        """R⁻¹ with values·R⁻¹ orthonormal in the quadrature inner product."""
        _, r = np.linalg.qr(np.sqrt(self.w_q)[:, None] * values_q)
        return np.linalg.solve(r, np.eye(r.shape[0]))

    def state_basis(self, tau: FloatArray) -> FloatArray:
        """Orthonormal state trial functions ψ̃_j(τ) (vanish at τ = −1)."""
        return (self._phi(tau) - self._phi(np.array([-1.0]))) @ self._trial_R

    def state_basis_dtau(self, tau: FloatArray) -> FloatArray:
        """dψ̃_j/dτ."""
        return self._dphi(tau) @ self._trial_R

    def test_basis(self, tau: FloatArray) -> FloatArray:
        """Orthonormal test functions ϑ_k(τ)."""
        return self._phi(tau) @ self._test_R

    def control_basis(self, tau: ArrayLike) -> FloatArray:
        """Cardinal functions ℓ_j(τ): û(τ) = Σ_j u_j ℓ_j(τ)."""
        return self._phi(np.atleast_1d(np.asarray(tau, dtype=float))) @ self._card

    def control_basis_dtau(self, tau: FloatArray) -> FloatArray:
        """dℓ_j/dτ."""
        return self._dphi(tau) @ self._card

    def gauss_basis(self, horizon_min: float, a_min: float,
                    b_min: float | None = None) -> tuple[FloatArray, FloatArray]:
        """ℓ_j at the 16 Gauss–Legendre points of [t0 + a, t0 + b] of a horizon T, and at b.

        With the weights of the mean over that interval (0 for t0 + b, the last row);
        without b, ℓ_j at t0 + a alone (weight 1). Cached, LRU-bounded: every RHC step asks
        for the same few.
        """
        key = (horizon_min, a_min, b_min)
        hit = self._gauss.get(key)
        if hit is None:
            if b_min is None:
                t_rel, w = np.array([a_min]), np.ones(1)
            else:
                s, w = gauss_legendre(MEAN_RATE_GAUSS_POINTS)
                t_rel = np.append(0.5 * (b_min - a_min) * (s + 1.0) + a_min, b_min)
                w = np.append(0.5 * w, 0.0)
            hit = (self.control_basis(2.0 * t_rel / horizon_min - 1.0), w)
            for arr in hit:
                arr.setflags(write=False)
            self._gauss[key] = hit
            if len(self._gauss) > CACHE_SIZE:
                self._gauss.popitem(last=False)
        return hit

    def check_bases(self, n_grid: int, gauss_points: int) -> tuple[FloatArray, FloatArray]:
        """Basis values for the plan check (``Plan.fidelity_ml``), the same for every T.

        ℓ_j at the Gauss points of each interval of a uniform n_grid-point τ grid on
        [−1, 1], row-major ((n_grid − 1)·G, N), and ψ̃_j on that grid (n_grid, N).
        Cached per (n_grid, G), read-only.
        """
        key = (n_grid, gauss_points)
        hit = self._check.get(key)
        if hit is None:
            if n_grid < 2:
                raise ValueError(f'the plan check needs a grid of ≥ 2 points, got {n_grid}')
            tau = np.linspace(-1.0, 1.0, n_grid)
            s, _ = gauss_legendre(gauss_points)
            tau_q = tau[:-1, None] + 0.5 * (tau[1] - tau[0]) * (s[None, :] + 1.0)
            hit = (self.control_basis(tau_q.ravel()), self.state_basis(tau))
            for arr in hit:
                arr.setflags(write=False)
            self._check[key] = hit
        return hit
