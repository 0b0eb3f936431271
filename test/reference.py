"""Independent references for the tests (no CasADi, no RBFs).

``fine_grid_ocp`` solves the same tracking problem as the RBF-Galerkin OCP with a
piecewise-linear control on a uniform fine grid, states propagated exactly
(first-order hold through the matrix exponential), integrals by the trapezoidal
rule, and scipy's bounded least squares (``lsq_linear``) as the solver.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm
from scipy.optimize import lsq_linear

from fluid_ros.patient.physiology import BighamianModel


def foh(model: BighamianModel, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x⁺ = Φ x + Γ₀ u_i + Γ₁ u_{i+1} for u linear on [0, h]."""
    M = np.zeros((4, 4))
    M[:2, :2] = model.A * h
    M[:2, 2] = model.B * h
    M[2, 3] = 1.0
    E = expm(M)
    Phi, G_a, G_b = E[:2, :2], E[:2, 2], E[:2, 3]
    # u(s) = u_i + (u_{i+1} − u_i) s/h: Γ₀ = G_a − G_b, Γ₁ = G_b
    return Phi, G_a - G_b, G_b


def fine_grid_ocp(model: BighamianModel, x0: np.ndarray, target: float, T: float,
                  u_max: float, q_track: float, r_rate: float, r_rate_change: float,
                  u0_fixed: float | None = 0.0, n: int = 600) -> dict[str, np.ndarray]:
    """Fine-grid solution: t, u (mL/min), bv (mL) and the cost on the same scale."""
    h = T / n
    Phi, G0, G1 = foh(model, h)
    # States as affine functions of u: X = S u + s0
    S = np.zeros((n + 1, 2, n + 1))
    s0 = np.zeros((n + 1, 2))
    s0[0] = x0
    for i in range(n):
        s0[i + 1] = Phi @ s0[i]
        S[i + 1] = Phi @ S[i]
        S[i + 1][:, i] += G0
        S[i + 1][:, i + 1] += G1
    vb0 = model.V_B0_ml
    w = np.full(n + 1, h)
    w[[0, -1]] = h / 2
    E = S[:, 0, :] / target
    e0 = (s0[:, 0] - (target - vb0)) / target
    D = (np.eye(n + 1, k=1) - np.eye(n + 1))[:-1] / h / u_max
    A = np.vstack([np.sqrt(q_track * w)[:, None] * E,
                   np.sqrt(r_rate * w)[:, None] * np.eye(n + 1) / u_max,
                   np.sqrt(r_rate_change * h) * D])
    b = np.concatenate([-np.sqrt(q_track * w) * e0, np.zeros(n + 1), np.zeros(n)])
    lo, hi = np.zeros(n + 1), np.full(n + 1, u_max)
    if u0_fixed is not None:
        lo[0], hi[0] = u0_fixed, u0_fixed + 1e-9
    res = lsq_linear(A, b, bounds=(lo, hi), tol=1e-12, lsmr_tol='auto', max_iter=5000)
    u = res.x
    bv = vb0 + S[:, 0, :] @ u + s0[:, 0]
    return {'t': np.linspace(0.0, T, n + 1), 'u': u, 'bv': bv,
            'cost': float(np.sum((A @ u - b) ** 2)), 'status': res.status}
