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
from numpy.polynomial import legendre  # imported now: a node paid 20 ms at first use
from numpy.typing import ArrayLike, NDArray

from fluid_ros.errors import ParameterError, require_range

FloatArray = NDArray[np.float64]


@functools.lru_cache(maxsize=1024)
def _zoh(model: 'BighamianModel', h_min: float) -> tuple[FloatArray, FloatArray]:
    """Φ = e^{Ah} and Γ = ∫₀ʰ e^{As} B ds of eq. (7), in closed form (a frozen model hashes).

    With A = [[0, 1], [0, −K]], B = [1, −Kβ], β = α/(1 + α) and f = (1 − e^{−Kh})/K
    (by expm1: exact to rounding as Kh → 0)::

        Φ = [[1, f], [0, e^{−Kh}]],   Γ = [h − β(h − f), −βK f]

    No scipy: ``scipy.linalg.expm`` of a 2 × 2 matrix cost every process a 0.6 s import
    (test_physiology checks this against it).
    """
    K, h = model.K_per_min, h_min
    beta = model.alpha / (1.0 + model.alpha)
    f = -math.expm1(-K * h) / K
    Phi = np.array([[1.0, f], [0.0, math.exp(-K * h)]])
    Gam = np.array([h - beta * (h - f), -beta * K * f])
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

        Closed form (``_zoh``), cached per (K, α, h): a run asks for the same few steps
        hundreds of times; the arrays returned are read-only.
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
        s, _ = gauss_legendre(gauss_points)
        w = np.asarray(w_of_t((t[:-1, None] + 0.5 * h0 * (s[None, :] + 1.0)).ravel()),
                       dtype=float)
        return self.response_sampled(x0, w.reshape(t.size - 1, gauss_points), h0)

    def response_sampled(self, x0: ArrayLike, w_q: FloatArray, h_min: float) -> FloatArray:
        """:meth:`response` from the input's values at the Gauss points of each interval.

        ``w_q[i, q]`` = w(t_i + h(s_q + 1)/2) [mL/min] for the G-point Gauss–Legendre nodes
        s_q (``gauss_legendre(G)``) of each of the n − 1 intervals of length h [min];
        returns the (n, 2) states at t_0 … t_{n−1}. A caller that evaluates w from fixed
        basis functions (the RHC's plan check) keeps their values instead of recomputing
        them.
        """
        # Long (37 lines) on purpose: one variation-of-constants solve, two branches (modal; K → 0)
        # kept side by side.
        n_int, g_pts = w_q.shape
        s, wq = gauss_legendre(g_pts)
        s = 0.5 * h_min * (s + 1.0)
        w = w_q * (0.5 * h_min * wq)                                       # (n-1, G)
        x0 = np.asarray(x0, dtype=float)
        if self.K_per_min > 1e-3:      # W is ill-conditioned as K → 0 (error ~ eps/K)
            # A = W diag(μ) W⁻¹ with μ = (0, −K): in the modal coordinates z = W⁻¹x the
            # recursion z⁺ = e^{μh} z + Σ_q w_q e^{μ(h−s_q)} (W⁻¹B) w(t+s_q) decouples into
            # z_{i+1} = a z_i + g_i, a = e^{μh} ≤ 1, solved in closed form:
            # z_i = a^i z_0 + Σ_{j<i} a^{i−1−j} g_j, a causal convolution with the decaying
            # kernel a^k (cumsum for μ = 0). numpy only: scipy.signal.lfilter would cost a
            # 2 s import for this one call.
            mu = np.array([0.0, -self.K_per_min])
            W = np.array([[1.0, 1.0], [0.0, -self.K_per_min]])
            Wi_B = np.linalg.solve(W, self.B)
            g = (w @ np.exp(np.outer(h_min - s, mu))) * Wi_B               # (n-1, 2)
            z0 = np.linalg.solve(W, x0)
            z = np.empty((n_int + 1, 2))
            z[0, 0] = z0[0]
            z[1:, 0] = z0[0] + np.cumsum(g[:, 0])
            powers = np.exp(mu[1] * h_min) ** np.arange(n_int + 1)
            z[:, 1] = z0[1] * powers
            z[1:, 1] += np.convolve(g[:, 1], powers[:-1])[:n_int]
            return z @ W.T
        # K → 0: A is not diagonalisable; step by Φ(h) with the kernel e^{A(h−s_q)} B =
        # [1 − β(1 − e^{−Kτ}), −Kβ e^{−Kτ}] at τ = h − s_q (a loop: only this corner)
        Phi, _ = self.zoh(h_min)
        K, beta = self.K_per_min, self.alpha / (1.0 + self.alpha)
        decay = np.exp(-K * (h_min - s))
        kern = np.column_stack([1.0 - beta * (1.0 - decay), -K * beta * decay])   # (G, 2)
        forcing = w @ kern                                                         # (n-1, 2)
        out = np.empty((n_int + 1, 2))
        out[0] = x0
        for i in range(n_int):
            out[i + 1] = Phi @ out[i] + forcing[i]
        return out


@functools.lru_cache(maxsize=16)
def gauss_legendre(n: int) -> tuple[FloatArray, FloatArray]:
    """n-point Gauss–Legendre nodes and weights on [−1, 1] (cached, read-only).

    Parameters
    ----------
    n : int
        The number of points.

    Returns
    -------
    s, w : FloatArray
        The n nodes and the n weights (``numpy.polynomial.legendre.leggauss``), both
        read-only.
    """
    s, w = legendre.leggauss(n)
    s.setflags(write=False)
    w.setflags(write=False)
    return s, w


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
