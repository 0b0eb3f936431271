"""Kalman filter for the state of eq. (7) — and what the model cannot explain.

Only V_B = V_B0 + X1 is measured; the shift state X2 (see physiology) never is,
and the paper's "measured" state needs it. The filter uses the exact ZOH model
of one control period Δ with the applied (piecewise-constant) net rate w::

    x⁺ = Φ(Δ) x + Γ(Δ) (w − d) + process noise,   z = V_B0 + [1 0] x + e

with process covariance Q = diag(σ₁², σ₂²) and measurement variance R = σ_z².
Rejected or missing measurements skip the update (prediction only).

**Multi-rate, delayed samples** (``MultiRateFilter``): a sample taken j periods ago (a lab
result back after its turnaround) is fused at its own time: the filter returns to its
prior at that time, updates, and re-predicts to now under the rates that were applied
(re-filtering; exact for the linear filter, the optimal smoother-free answer). Every
period's prior, its updates and its rate are kept for ``HISTORY_PERIODS`` periods.

**Offset-free** (``sigma_d_ml_min`` > 0): the state is augmented with d [mL/min],
an unmeasured net loss rate entering where the bleed does (w = u − v̂_ff − d) and
modelled as a random walk, d⁺ = d + η, η ~ N(0, σ_d²). It absorbs an unknown
bleed *and* the controller's model error (a patient that keeps more or less of
the infused fluid than the nominal K, α predict looks like a negative or positive
loss). With d̂ held constant over the horizon the RHC predicts what the patient
will actually do, and at any steady state the innovation is zero, so the
measured BV equals the model's: no offset (Pannocchia & Rawlings 2003;
Maeder, Borrelli & Morari 2009). The augmented pair is detectable: with
C = [1 0], det [A  B_d; C  0] = −K/(1+α) ≠ 0.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluid_ros.errors import require_range
from fluid_ros.patient.physiology import BighamianModel

FloatArray = NDArray[np.float64]
HISTORY_PERIODS = 240


class MultiRateFilter:
    """Fuses each sample at the time it was taken (module docstring: re-filtering).

    A subclass provides ``predict(w)``, ``_update(value)`` and its state as an immutable
    ``_state`` (restored by assignment): this class keeps, per period, the prior, the
    values fused in it and the rate applied after it.
    """

    _state: object

    def _start_history(self) -> None:
        # per period: [prior state, values fused at it, rate w applied after it]
        self._hist: deque[list] = deque([[self._state, [], None]], maxlen=HISTORY_PERIODS)

    def _record_predict(self, w_ml_min: float) -> None:
        self._hist[-1][2] = w_ml_min
        self._hist.append([None, [], None])

    def _record_prior(self) -> None:
        self._hist[-1][0] = self._state

    def update(self, value: float) -> float:
        """Fuse a sample taken now; returns the innovation."""
        self._hist[-1][1].append(value)
        return self._update(value)

    def fuse(self, value: float, periods_ago: int = 0) -> bool:
        """Fuse a sample taken ``periods_ago`` control periods ago; False if too old to keep."""
        if periods_ago <= 0:
            self.update(value)
            return True
        if periods_ago >= len(self._hist):
            return False
        entries = list(self._hist)[-1 - periods_ago:]
        entries[0][1].append(value)
        self._state = entries[0][0]
        for i, entry in enumerate(entries):
            if i:
                entry[0] = self._state
            for v in entry[1]:
                self._update(v)
            if entry[2] is not None:
                self._predict(entry[2])
        return True

    def predict(self, w_ml_min: float) -> None:
        """Propagate one period under the net rate w [mL/min] (the subclass's model)."""
        self._predict(w_ml_min)
        self._record_predict(w_ml_min)
        self._record_prior()

    def _predict(self, w_ml_min: float) -> None:
        raise NotImplementedError

    def _update(self, value: float) -> float:
        raise NotImplementedError


class BloodVolumeObserver(MultiRateFilter):
    """Discrete Kalman filter on (X1 [mL], X2 [mL/min]), optionally with d [mL/min].

    ``F``, ``G``, ``Q``, ``H``, ``R`` are the model of the module docstring (numpy, n × n
    with n = 2, or 3 offset-free). The recursion itself runs on Python floats over three
    states: numpy's per-call cost is most of a 3 × 3 product's time, and the filter runs in
    every control period. Without the disturbance the third state is held at exactly 0
    (no process noise, no prior variance, no coupling), so the same three-state code is
    the two-state filter.

    Parameters
    ----------
    model : BighamianModel
        The eq. (7) model the controller believes (K, α, V_B0).
    period_min : float
        The control period Δ [min], in (0, 60].
    x0 : array_like
        The initial estimate (X1 [mL], X2 [mL/min]), shape (2,).
    sigma_x1_ml : float
        Process noise σ₁ of X1 per period [mL], in [0, 1e4].
    sigma_x2_ml_min : float
        Process noise σ₂ of X2 per period [mL/min], in [0, 1e4].
    sigma_meas_ml : float
        Measurement noise σ_z [mL], in [0, 1e4]; R = max(σ_z, 0.1)² (the floor keeps the
        gain finite in the noiseless case).
    p0_diag : tuple of float or None, optional
        The prior variances, one per state (2, or 3 offset-free). Default None:
        (``initial_bv_sigma_ml``² or R, 1, ``d0_sigma_ml_min``²).
    sigma_d_ml_min : float, optional
        σ_d of the random walk of d per period [mL/min], in [0, 1e3]; > 0 makes the filter
        offset-free (three states). Default 0.
    d0_sigma_ml_min : float, optional
        Prior σ of d [mL/min], in [0, 1e3]. Default 20.
    initial_bv_sigma_ml : float, optional
        The prior σ of the initial BV [mL] (0, the default: the measurement's σ).

    Raises
    ------
    ValueError
        If ``p0_diag`` does not give one variance per state, or ``x0`` is not of shape
        (2,).
    ParameterError
        If ``period_min``, ``sigma_x1_ml``, ``sigma_x2_ml_min``, ``sigma_meas_ml``,
        ``sigma_d_ml_min`` or ``d0_sigma_ml_min`` is not a finite number in its range
        (``require_range``).
    """

    def __init__(self, model: BighamianModel, period_min: float, x0: ArrayLike,
                 sigma_x1_ml: float, sigma_x2_ml_min: float, sigma_meas_ml: float,
                 p0_diag: tuple[float, ...] | None = None, sigma_d_ml_min: float = 0.0,
                 d0_sigma_ml_min: float = 20.0, initial_bv_sigma_ml: float = 0.0) -> None:
        self.model = model
        self.period_min = require_range('period_min', period_min, 0.0, 60.0, lo_open=True)
        Phi, Gam = model.zoh(self.period_min)
        sd = require_range('observer.disturbance_sigma_ml_min', sigma_d_ml_min, 0, 1e3)
        self.offset_free = sd > 0.0
        n = self.n = 3 if self.offset_free else 2
        self.F, self.G = np.eye(n), np.zeros(n)
        self.F[:2, :2], self.G[:2] = Phi, Gam
        if self.offset_free:
            self.F[:2, 2] = -Gam                 # d is lost like a bleed: w − d
        q = [require_range('observer.process_sigma_x1_ml', sigma_x1_ml, 0, 1e4) ** 2,
             require_range('observer.process_sigma_x2_ml_min', sigma_x2_ml_min, 0, 1e4) ** 2]
        self.Q = np.diag(q + [sd ** 2] * (n - 2))
        # A floor on R keeps the gain finite in the noiseless case.
        sigma = require_range('observer.measurement_sigma_ml', sigma_meas_ml, 0, 1e4)
        self.R = max(sigma, 0.1) ** 2
        self.H = np.zeros((1, n))
        self.H[0, 0] = 1.0
        d0 = require_range('observer.disturbance_prior_sigma_ml_min', d0_sigma_ml_min, 0, 1e3)
        default_p0 = [initial_bv_sigma_ml ** 2 or self.R, 1.0] + [d0 ** 2] * (n - 2)
        P0 = np.diag(p0_diag if p0_diag is not None else default_p0)
        if P0.shape != (n, n):
            raise ValueError(f'p0_diag: expected {n} variances, got {len(p0_diag or ())}')
        # the recursion's copies on Python floats, three states: F's top two rows (its
        # third is d⁺ = d), G, Q's diagonal, and P's upper triangle (P is symmetric)
        # (.tolist(): Python floats; numpy scalars would make every operation below a
        # numpy call, and their results numpy scalars all the way into the OCP)
        F3, self._G = _padded(self.F).tolist(), _padded(self.G).tolist()
        self._F = (tuple(F3[0]), tuple(F3[1]))
        self._q = tuple(np.diag(_padded(self.Q)).tolist())
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2,):
            raise ValueError(f'x0: expected (X1, X2), got shape {x0.shape}')
        self._z = _padded(x0).tolist()
        self._P = tuple(_padded(P0)[np.triu_indices(3)].tolist())
        self._start_history()

    @property
    def _state(self) -> tuple[list[float], tuple[float, ...]]:
        return self._z, self._P

    @_state.setter
    def _state(self, s: tuple[list[float], tuple[float, ...]]) -> None:
        self._z, self._P = s

    @property
    def z(self) -> FloatArray:
        """The filter's state (X1 [mL], X2 [mL/min][, d [mL/min]]), a copy."""
        return np.array(self._z[:self.n])

    @property
    def P(self) -> FloatArray:
        """The state's covariance (n × n), a copy."""
        p00, p01, p02, p11, p12, p22 = self._P
        return np.array([[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]])[:self.n, :self.n]

    @property
    def x(self) -> tuple[float, float]:
        """Estimated model state (X1 [mL], X2 [mL/min]), as the OCP takes it (floats)."""
        return self._z[0], self._z[1]

    @property
    def x2_ml_min(self) -> float:
        """Estimated shift state X2 [mL/min]."""
        return self._z[1]

    @property
    def d_ml_min(self) -> float:
        """Estimated unexplained net loss rate d̂ [mL/min] (0 unless offset-free)."""
        return self._z[2]

    @property
    def bv_ml(self) -> float:
        """Estimated blood volume [mL]."""
        return self.model.V_B0_ml + self._z[0]

    @property
    def bv_sigma_ml(self) -> float:
        """Standard deviation of the BV estimate [mL]."""
        return math.sqrt(self._P[0])

    def _predict(self, w_ml_min: float) -> None:
        """Propagate one period under the known net rate w = u − v̂_ff [mL/min].

        z⁺ = F z + G w,  P⁺ = F P Fᵀ + Q, written out for F's third row (0, 0, 1) (d⁺ = d)
        and a diagonal Q: six entries of the symmetric P⁺.
        """
        w = float(w_ml_min)
        z0, z1, z2 = self._z
        (f00, f01, f02), (f10, f11, f12) = self._F
        g0, g1, g2 = self._G
        self._z = [f00 * z0 + f01 * z1 + f02 * z2 + g0 * w,
                   f10 * z0 + f11 * z1 + f12 * z2 + g1 * w, z2 + g2 * w]
        p00, p01, p02, p11, p12, p22 = self._P
        q0, q1, q2 = self._q
        r00, r01, r02 = (f00 * p00 + f01 * p01 + f02 * p02, f00 * p01 + f01 * p11 + f02 * p12,
                         f00 * p02 + f01 * p12 + f02 * p22)         # row 0 of F P
        r10, r11, r12 = (f10 * p00 + f11 * p01 + f12 * p02, f10 * p01 + f11 * p11 + f12 * p12,
                         f10 * p02 + f11 * p12 + f12 * p22)         # row 1 of F P
        self._P = (r00 * f00 + r01 * f01 + r02 * f02 + q0, r00 * f10 + r01 * f11 + r02 * f12,
                   r02, r10 * f10 + r11 * f11 + r12 * f12 + q1, r12, p22 + q2)

    def _update(self, z_ml: float) -> float:
        """Fuse one measured BV [mL]; returns the innovation [mL].

        K = P Hᵀ / S, S = H P Hᵀ + R, and the Joseph form P⁺ = (I − K H) P (I − K H)ᵀ + R K Kᵀ
        (valid for any gain K, not only the optimal one). With H = [1 0 0] and p the first
        row of P it is P⁺ = P − K pᵀ − p Kᵀ + S K Kᵀ: symmetric entry by entry.
        """
        z0, z1, z2 = self._z
        p00, p01, p02, p11, p12, p22 = self._P
        innov = float(z_ml) - self.model.V_B0_ml - z0
        S = p00 + self.R
        k0, k1, k2 = p00 / S, p01 / S, p02 / S
        self._z = [z0 + k0 * innov, z1 + k1 * innov, z2 + k2 * innov]
        self._P = (p00 - 2.0 * k0 * p00 + S * k0 * k0, p01 - k0 * p01 - k1 * p00 + S * k0 * k1,
                   p02 - k0 * p02 - k2 * p00 + S * k0 * k2, p11 - 2.0 * k1 * p01 + S * k1 * k1,
                   p12 - k1 * p02 - k2 * p01 + S * k1 * k2, p22 - 2.0 * k2 * p02 + S * k2 * k2)
        return innov


def _padded(a: FloatArray) -> FloatArray:
    """A vector or square matrix of the filter, zero-padded to three states.

    Zeros for d keep it at exactly 0: no process noise, no prior variance, no coupling.
    """
    if a.ndim == 1:
        return np.concatenate([a, np.zeros(3 - a.size)])
    out = np.zeros((3, 3))
    out[:a.shape[0], :a.shape[1]] = a
    return out
