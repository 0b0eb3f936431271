"""Node sets on [−1, 1]: the "arbitrary discretisation" of the RBF-Galerkin method.

May import ``errors`` only.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre
from numpy.typing import NDArray

from fluid_ros.errors import ParameterError

FloatArray = NDArray[np.float64]
NODE_FAMILIES: tuple[str, ...] = ('lgl', 'lg', 'cgl', 'equispaced')


def nodes(family: str, n: int) -> FloatArray:
    """Node set on [−1, 1]: the 'arbitrary discretisation' of the method.

    Parameters
    ----------
    family : str
        One of ``NODE_FAMILIES``: ``'lgl'`` Legendre–Gauss–Lobatto (±1 and the roots of
        P'_{n−1}), ``'lg'`` Legendre–Gauss (the roots of P_n, no end points), ``'cgl'``
        Chebyshev–Gauss–Lobatto (−cos(πk/(n − 1)), k = 0 … n − 1) or ``'equispaced'``.
    n : int
        The number of nodes N, at least 3.

    Returns
    -------
    FloatArray
        The n nodes τ, increasing, shape (n,).

    Raises
    ------
    ParameterError
        If ``n`` < 3 or ``family`` is not one of ``NODE_FAMILIES``.
    """
    if n < 3:
        raise ParameterError(f'nodes: need at least 3 nodes, got {n}')
    if family == 'lgl':
        # ±1 and the roots of P'_{n−1}
        interior = legendre.Legendre.basis(n - 1).deriv().roots()
        return np.concatenate(([-1.0], np.sort(interior.real), [1.0]))
    if family == 'lg':
        return legendre.leggauss(n)[0]
    if family == 'cgl':
        return -np.cos(np.pi * np.arange(n) / (n - 1))
    if family == 'equispaced':
        return np.linspace(-1.0, 1.0, n)
    raise ParameterError(f'node_family: unknown {family!r}; choose one of {NODE_FAMILIES}')
