"""The package's one error type for bad input, and the range check that raises it.

Owns: ``ParameterError`` (a model, scenario, controller or node parameter that is
missing, non-finite or out of range: a clear one-line message, never a traceback at the
user) and ``require_range``. Imports nothing of fluid_ros: every layer may use it.
"""

from __future__ import annotations

import math


class ParameterError(ValueError):
    """A model, scenario or controller parameter is missing, non-finite or out of range."""


def require_range(name: str, value: float, lo: float, hi: float,
                  lo_open: bool = False) -> float:
    """Return ``value`` as float if finite and in [lo, hi] (or (lo, hi]), else raise.

    Parameters
    ----------
    name : str
        The parameter's name, quoted at the head of the error message.
    value : float
        The value to check; anything ``float()`` accepts (a number, a numeric string).
    lo, hi : float
        The bounds of the allowed range, in the parameter's own unit.
    lo_open : bool, optional
        If True the lower bound is excluded: the range is (lo, hi] instead of [lo, hi].
        Default False.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    ParameterError
        If ``value`` cannot be converted to float, is not finite, or lies outside the
        range.
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name}: expected a number, got {value!r}') from None
    if not math.isfinite(x):
        raise ParameterError(f'{name}: must be finite, got {x!r}')
    if (x <= lo if lo_open else x < lo) or x > hi:
        bracket = '(' if lo_open else '['
        raise ParameterError(f'{name}: {x!r} is outside {bracket}{lo}, {hi}]')
    return x
