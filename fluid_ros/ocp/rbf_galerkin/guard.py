"""The conditioning guard: the shape parameter ε from the node interpolation matrix.

May import the RBFs (``basis``) only.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fluid_ros.ocp.rbf_galerkin.basis import rbf

FloatArray = NDArray[np.float64]


def interpolation_condition(name: str, tau: FloatArray, eps: float) -> float:
    """2-norm condition number of the node interpolation matrix Φ_ij = ρ(|τ_i − τ_j|)."""
    return float(np.linalg.cond(rbf(name, tau[:, None] - tau[None, :], eps)))


def choose_epsilon(name: str, tau: FloatArray, kappa_max: float) -> tuple[float, float]:
    """Conditioning guard: the smallest ε on a geometric grid with cond(Φ) ≤ κ_max.

    Smaller ε means flatter, more accurate global RBFs and a worse-conditioned Φ
    (the flat-limit trade-off); the guard keeps the cardinal functions accurate
    in float64. Returns (ε, cond(Φ)).
    """
    spacing = float(np.min(np.diff(np.sort(tau))))
    eps = 8.0 / spacing          # nearly disjoint bumps: cond(Φ) ≈ 1
    best = (eps, interpolation_condition(name, tau, eps))
    while eps > 1e-3:
        eps *= 0.9
        kappa = interpolation_condition(name, tau, eps)
        if not math.isfinite(kappa) or kappa > kappa_max:
            break
        best = (eps, kappa)
    return best
