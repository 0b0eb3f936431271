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
    """2-norm condition number of the node interpolation matrix Φ_ij = ρ(|τ_i − τ_j|).

    Parameters
    ----------
    name : str
        The RBF (``basis.RBF_NAMES``).
    tau : FloatArray
        The nodes τ_i on [−1, 1], shape (N,).
    eps : float
        The shape parameter ε.

    Returns
    -------
    float
        cond₂(Φ) (``numpy.linalg.cond``; huge or inf where Φ is numerically singular).
    """
    return float(np.linalg.cond(rbf(name, tau[:, None] - tau[None, :], eps)))


def choose_epsilon(name: str, tau: FloatArray, kappa_max: float) -> tuple[float, float]:
    """Conditioning guard: the smallest ε on a geometric grid with cond(Φ) ≤ κ_max.

    Smaller ε means flatter, more accurate global RBFs and a worse-conditioned Φ
    (the flat-limit trade-off); the guard keeps the cardinal functions accurate
    in float64. Returns (ε, cond(Φ)).

    The grid starts at ε = 8 / (the smallest node spacing), where cond(Φ) ≈ 1, and
    shrinks by a factor 0.9 while ε > 1e-3, stopping at the first ε whose cond(Φ) exceeds
    κ_max or is not finite. The starting ε is returned even if its own cond(Φ) exceeds
    κ_max.

    Parameters
    ----------
    name : str
        The RBF (``basis.RBF_NAMES``).
    tau : FloatArray
        The nodes τ_i on [−1, 1], shape (N,), at least two distinct.
    kappa_max : float
        The largest condition number κ_max accepted.

    Returns
    -------
    eps : float
        The chosen shape parameter ε.
    cond : float
        cond(Φ) at that ε.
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
