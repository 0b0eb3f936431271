"""The radial basis functions ρ(|τ − c|) of eq. (6) and their τ-derivatives.

May import ``errors`` only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fluid_ros.errors import ParameterError

FloatArray = NDArray[np.float64]
RBF_NAMES: tuple[str, ...] = ('gaussian', 'multiquadric', 'inverse_multiquadric')


def rbf(name: str, d: FloatArray, eps: float) -> FloatArray:
    """ρ(|d|) for signed distance d = τ − c and shape parameter ε (eq. 6).

    With r² = (ε d)²: ``gaussian`` exp(−r²), ``multiquadric`` √(1 + r²),
    ``inverse_multiquadric`` 1/√(1 + r²).

    Parameters
    ----------
    name : str
        The RBF, one of ``RBF_NAMES``.
    d : FloatArray
        Signed distances d = τ − c of the points τ from the centres c (any shape).
    eps : float
        The shape parameter ε (in 1/τ units).

    Returns
    -------
    FloatArray
        ρ(|d|), elementwise, of the shape of ``d``.

    Raises
    ------
    ParameterError
        If ``name`` is not one of ``RBF_NAMES``.
    """
    r2 = (eps * d) ** 2
    if name == 'gaussian':
        return np.exp(-r2)
    if name == 'multiquadric':
        return np.sqrt(1.0 + r2)
    if name == 'inverse_multiquadric':
        return 1.0 / np.sqrt(1.0 + r2)
    raise ParameterError(f'rbf: unknown RBF {name!r}; choose one of {RBF_NAMES}')


def rbf_dtau(name: str, d: FloatArray, eps: float) -> FloatArray:
    """dρ/dτ for d = τ − c (all three RBFs are smooth at d = 0).

    Parameters
    ----------
    name : str
        The RBF, one of ``RBF_NAMES``.
    d : FloatArray
        Signed distances d = τ − c of the points τ from the centres c (any shape).
    eps : float
        The shape parameter ε (in 1/τ units).

    Returns
    -------
    FloatArray
        dρ/dτ, elementwise, of the shape of ``d``.

    Raises
    ------
    ParameterError
        If ``name`` is not one of ``RBF_NAMES``.
    """
    e2 = eps * eps
    r2 = e2 * d * d
    if name == 'gaussian':
        return -2.0 * e2 * d * np.exp(-r2)
    if name == 'multiquadric':
        return e2 * d / np.sqrt(1.0 + r2)
    if name == 'inverse_multiquadric':
        return -e2 * d * (1.0 + r2) ** -1.5
    raise ParameterError(f'rbf: unknown RBF {name!r}; choose one of {RBF_NAMES}')
