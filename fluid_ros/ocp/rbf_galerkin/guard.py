"""The conditioning guard: the shape parameter ε from the node interpolation matrix.

May import the RBFs (``basis``) and ``errors`` only.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fluid_ros.errors import ParameterError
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
    κ_max or is not finite. (The multiquadric's cond(Φ) is not ≈ 1 there: it grows with
    the distance, e.g. about 1.2e3 on 20 LGL nodes.)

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
        cond(Φ) at that ε, at most κ_max.

    Raises
    ------
    ParameterError
        If even the starting ε has cond(Φ) above κ_max (no ε of the grid meets it).
    """
    spacing = float(np.min(np.diff(np.sort(tau))))
    eps = 8.0 / spacing          # nearly disjoint bumps: cond(Φ) ≈ 1 (not the multiquadric)
    best = (eps, interpolation_condition(name, tau, eps))
    if not best[1] <= kappa_max:
        raise ParameterError(f'rhc.kappa_max={kappa_max:g}: no shape parameter of the guard '
                             f'meets it for the {name} RBF on these nodes (cond(Φ) = '
                             f'{best[1]:.3g} already at ε = {eps:.3g}); raise it, or give '
                             'rhc.epsilon')
    while eps > 1e-3:
        eps *= 0.9
        kappa = interpolation_condition(name, tau, eps)
        if not math.isfinite(kappa) or kappa > kappa_max:
            break
        best = (eps, kappa)
    return best
