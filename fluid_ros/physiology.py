"""Blood-volume response to fluid infusion and hemorrhage (Bighamian et al. 2016).

Paper eq. (7) (Grant & Mirinejad, after Bighamian, Reisner & Hahn 2016)::

    ÿ + K ẏ = (u̇ − v̇) / V_B0 + K (u − v) / (V_B0 (1 + α)),   y = ΔV_B / V_B0

with u the infusion rate and v the hemorrhage rate [mL/min], K the fluid-shift
rate [1/min], α the target volume ratio [-] and V_B0 the initial blood volume [mL].

State-space realisation without input derivatives (w = u − v), here in mL so
that the numbers are readable (X1 = V_B0·x1, X2 = V_B0·x2)::

    X1 = ΔV_B                       [mL]
    X2 = dΔV_B/dt − w               [mL/min]  (minus the fluid-shift rate)
    Ẋ1 = X2 + w
    Ẋ2 = −K X2 − K α w / (1 + α)

The model is linear time-invariant, so zero-order-hold stepping with the matrix
exponential is exact for piecewise-constant rates; it is the ground truth every
integrator and transcription in this package is tested against.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class ParameterError(ValueError):
    """A model, scenario or controller parameter is missing, non-finite or out of range."""


def require_range(name: str, value: float, lo: float, hi: float,
                  lo_open: bool = False) -> float:
    """Return ``value`` as float if finite and in [lo, hi] (or (lo, hi]), else raise."""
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


@functools.lru_cache(maxsize=1024)
def _zoh(model: 'BighamianModel', h_min: float) -> tuple[FloatArray, FloatArray]:
    """Matrix exponential of [[A h, B h], [0, 0]] (a frozen model is hashable)."""
    from scipy.linalg import expm  # here: most node processes never need scipy
    M = np.zeros((3, 3))
    M[:2, :2] = model.A * h_min
    M[:2, 2] = model.B * h_min
    E = expm(M)
    Phi, Gam = E[:2, :2].copy(), E[:2, 2].copy()
    Phi.flags.writeable = Gam.flags.writeable = False
    return Phi, Gam


@dataclass(frozen=True)
class BighamianModel:
    """Paper eq. (7) with parameters K [1/min], α [-], V_B0 [mL].

    Ranges are physiological plausibility guards, not fitted bounds:
    K in (0, 5] 1/min (fluid shift time constant ≥ 12 s), α in [0, 20],
    V_B0 in [500, 12000] mL (paediatric to large adult).
    """

    K_per_min: float
    alpha: float
    V_B0_ml: float

    def __post_init__(self) -> None:
        object.__setattr__(self, 'K_per_min',
                           require_range('K_per_min', self.K_per_min, 0.0, 5.0, lo_open=True))
        object.__setattr__(self, 'alpha', require_range('alpha', self.alpha, 0.0, 20.0))
        object.__setattr__(self, 'V_B0_ml',
                           require_range('V_B0_ml', self.V_B0_ml, 500.0, 12000.0))

    @property
    def A(self) -> FloatArray:
        """State matrix of (X1, X2) [1/min]."""
        return np.array([[0.0, 1.0], [0.0, -self.K_per_min]])

    @property
    def B(self) -> FloatArray:
        """Input matrix for w = u − v [mL/min]."""
        return np.array([1.0, -self.K_per_min * self.alpha / (1.0 + self.alpha)])

    def f(self, x: ArrayLike, w: float) -> FloatArray:
        """Right-hand side ẋ = A x + B w (x in mL, mL/min; w in mL/min)."""
        return self.A @ np.asarray(x, dtype=float) + self.B * w

    def blood_volume_ml(self, x: ArrayLike) -> FloatArray:
        """V_B = V_B0 + X1 [mL]."""
        return self.V_B0_ml + np.asarray(x, dtype=float)[..., 0]

    def state_at_rest(self, blood_volume_ml: float) -> FloatArray:
        """Equilibrium state (no net flow, no ongoing fluid shift) at a given BV [mL]."""
        return np.array([blood_volume_ml - self.V_B0_ml, 0.0])

    def zoh(self, h_min: float) -> tuple[FloatArray, FloatArray]:
        """Exact discretisation over h [min]: x⁺ = Φ x + Γ w for constant w.

        Cached per (K, α, h) — a run asks for the same few steps hundreds of times, and
        ``expm`` is the costly part; the arrays returned are read-only.
        """
        if not (math.isfinite(h_min) and h_min >= 0.0):
            raise ParameterError(f'step length must be finite and ≥ 0 min, got {h_min!r}')
        return _zoh(self, float(h_min))

    def step(self, x: ArrayLike, w_ml_min: float, h_min: float) -> FloatArray:
        """Advance the state exactly by h [min] under a constant net rate w [mL/min]."""
        Phi, Gam = self.zoh(h_min)
        return Phi @ np.asarray(x, dtype=float) + Gam * float(w_ml_min)

    def response(self, x0: ArrayLike, w_of_t: Callable[[FloatArray], FloatArray],
                 t_grid_min: Sequence[float], gauss_points: int = 8) -> FloatArray:
        """States on a uniform grid under a smooth input w(t) [mL/min].

        Variation of constants on each grid interval,
        x(t+h) = e^{Ah} x(t) + ∫₀ʰ e^{A(h−s)} B w(t+s) ds,
        with the integral by Gauss–Legendre quadrature (error O(h^{2·gauss_points})),
        so for smooth w this is exact to rounding. Used to check transcriptions.
        """
        t = np.asarray(t_grid_min, dtype=float)
        h = np.diff(t)
        if t.ndim != 1 or t.size < 2 or not np.allclose(h, h[0], rtol=1e-9, atol=1e-12):
            raise ValueError('response() needs a uniform time grid with ≥ 2 points')
        h0 = float(h[0])
        s, wq = np.polynomial.legendre.leggauss(gauss_points)
        s = 0.5 * h0 * (s + 1.0)
        wq = 0.5 * h0 * wq
        w = np.asarray(w_of_t((t[:-1, None] + s[None, :]).ravel()), dtype=float)
        w = w.reshape(t.size - 1, gauss_points) * wq                      # (n-1, G)
        x0 = np.asarray(x0, dtype=float)
        from scipy.linalg import expm
        from scipy.signal import lfilter  # 0.6 s to import: only where it is used
        if self.K_per_min > 1e-3:      # W is ill-conditioned as K → 0 (error ~ eps/K)
            # A = W diag(μ) W⁻¹ with μ = (0, −K): in the modal coordinates z = W⁻¹x the
            # recursion z⁺ = e^{μh} z + Σ_q w_q e^{μ(h−s_q)} (W⁻¹B) w(t+s_q) decouples, and
            # each mode is a first-order recursion (scipy.signal.lfilter, not a Python loop).
            mu = np.array([0.0, -self.K_per_min])
            W = np.array([[1.0, 1.0], [0.0, -self.K_per_min]])
            Wi_B = np.linalg.solve(W, self.B)
            g = (w @ np.exp(np.outer(h0 - s, mu))) * Wi_B                  # (n-1, 2)
            z0 = np.linalg.solve(W, x0)
            z = np.column_stack([lfilter([1.0], [1.0, -np.exp(m * h0)], np.r_[z0[j], g[:, j]])
                                 for j, m in enumerate(mu)])
            return z @ W.T
        Phi = expm(self.A * h0)                 # K → 0: A is not diagonalisable (loop)
        kern = np.stack([expm(self.A * (h0 - si)) @ self.B for si in s])  # (G, 2)
        forcing = w @ kern                                                 # (n-1, 2)
        out = np.empty((t.size, 2))
        out[0] = x0
        for i in range(t.size - 1):
            out[i + 1] = Phi @ out[i] + forcing[i]
        return out


@dataclass(frozen=True)
class HemorrhageProfile:
    """Piecewise-constant hemorrhage rate v(t) [mL/min].

    ``breakpoints_min[i]`` is where ``rates_ml_min[i]`` starts; before the first
    breakpoint the rate is 0. The paper's scenario has no active bleed (v ≡ 0).
    """

    breakpoints_min: tuple[float, ...] = ()
    rates_ml_min: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.breakpoints_min) != len(self.rates_ml_min):
            raise ParameterError('hemorrhage: breakpoints_min and rates_ml_min differ in length')
        prev = -math.inf
        for i, (tb, r) in enumerate(zip(self.breakpoints_min, self.rates_ml_min)):
            tb = require_range(f'hemorrhage.breakpoints_min[{i}]', tb, 0.0, 1e6)
            require_range(f'hemorrhage.rates_ml_min[{i}]', r, 0.0, 2000.0)
            if tb <= prev:
                raise ParameterError('hemorrhage.breakpoints_min must be strictly increasing')
            prev = tb

    def rate_ml_min(self, t_min: float) -> float:
        """v(t) [mL/min], right-continuous."""
        r = 0.0
        for tb, rate in zip(self.breakpoints_min, self.rates_ml_min):
            if t_min >= tb:
                r = float(rate)
        return r

    def breakpoints_between(self, t0_min: float, t1_min: float) -> list[float]:
        """Breakpoints strictly inside (t0, t1), where exact stepping must split."""
        return [float(tb) for tb in self.breakpoints_min if t0_min < tb < t1_min]
