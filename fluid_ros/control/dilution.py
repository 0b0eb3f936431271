"""Extended Kalman filter on eq. (7) from a concentration sensor (hemoglobin, hematocrit).

A hemoglobin or hematocrit reading is an indicator's concentration, z = m / V_B (+ noise):
m is the indicator's content of the blood (Hb mass [g/dL · mL] or red-cell volume [mL]),
V_B = V_B0 + X1. Infused crystalloid or colloid carries none of it, so the dilution under a
known infusion tells the blood volume — the indicator-dilution principle volume kinetics
rests on (Hahn, Anesthesiology 2010, 113:470). A bleed of whole blood takes m at the
blood's own concentration: dm/dt = −v · z, which leaves z unchanged (d ln z/dt depends only
on the cell-free volume gained). The state is (X1 [mL], X2 [mL/min], d [mL/min], m, n):

    X⁺ = Φ X + Γ (w − d)                      eq. (7) with the offset-free d (observer.py)
    m⁺ = m · exp(−v̂_ff Δ / V_B)               cells leave with the assumed bleed
    n⁺ = φ n + √(1 − φ²) σ_n ε                the sensor's AR(1) noise (sensor.py), as a state
    z  = m / V_B + n + e,  e ~ N(0, R)

An EKF (linearised at the estimate every period) rather than an explicit transform
V̂_B = V_B0 · z₀ / z: the transform needs the indicator content m, which is unknown at
t = 0 (the baseline reading carries the sensor's bias and noise) and falls with any bleed;
a single noisy baseline would put one draw's error into every later estimate, which an
independent-noise Kalman update cannot represent. Here m is a state, initialised from the
first usable sample with its full covariance (m = (z − n) · V_B), and the correlated noise
is a state too, so the filter knows a slow SpHb error from a change of volume.

Here d is a loss of cell-free volume (the fluid the model does not expect to leave: into
the tissue, as urine), which the dilution shows: the model's error in how much of the
infusion stays, which is what d absorbs for a blood-volume sensor too. What no filter can do
from z alone is see a bleed of whole blood: it takes m and volume in proportion and leaves
z unchanged. With a concentration sensor an unknown bleed is invisible; only the
feed-forward v̂_ff (``rhc.hemorrhage_estimate_ml_min``) accounts for one.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fluid_ros.control.observer import MultiRateFilter
from fluid_ros.errors import require_range
from fluid_ros.patient.physiology import BighamianModel

FloatArray = NDArray[np.float64]
# random walk of the indicator content per period, relative (the model's error in the red
# cells' balance: cells sequestered or released, an unmodelled loss) — assumed
M_SIGMA_RELATIVE = 0.0005


class DilutionObserver(MultiRateFilter):
    """EKF on (X1, X2, d, m, n) from concentration samples (module docstring).

    The indicator content m starts unknown (NaN) and is initialised from the first sample
    fused; d starts at 0 and n at 0.

    Parameters
    ----------
    model : BighamianModel
        The eq. (7) model the controller believes (K, α, V_B0).
    period_min : float
        The control period Δ [min], in (0, 60].
    x0 : tuple of float
        The initial estimate (X1 [mL], X2 [mL/min]).
    sigma_x1_ml : float
        Process noise σ of X1 per period [mL].
    sigma_x2_ml_min : float
        Process noise σ of X2 per period [mL/min].
    sigma_white : float
        The sensor's white-noise σ, in the sensor's unit (g/dL or -), in [0, 1e4]; floored
        at 1e-4 for the measurement variance R.
    initial_bv_sigma_ml : float
        Prior σ of the initial blood volume (of X1) [mL].
    sigma_d_ml_min : float, optional
        σ_d of the random walk of d per period [mL/min], in [0, 1e3]; 0 (default) turns the
        offset-free state off (d stays 0).
    d0_sigma_ml_min : float, optional
        Prior σ of d [mL/min], used only when offset-free. Default 20.
    ar_sd : float, optional
        Stationary σ_n of the sensor's AR(1) noise n, in the sensor's unit; 0 (default)
        leaves n out of the measurement.
    ar_phi : float, optional
        The AR(1) coefficient φ of n, in [0, 1]. Default 0.
    feedforward_ml_min : float, optional
        The assumed bleed v̂_ff [mL/min] with which m leaves (negative counts as 0).
        Default 0.

    Raises
    ------
    ParameterError
        If ``period_min``, ``sigma_d_ml_min``, ``ar_phi`` or ``sigma_white`` is not a finite
        number in its range (``require_range``).
    """

    def __init__(self, model: BighamianModel, period_min: float, x0: tuple[float, float],
                 sigma_x1_ml: float, sigma_x2_ml_min: float, sigma_white: float,
                 initial_bv_sigma_ml: float, sigma_d_ml_min: float = 0.0,
                 d0_sigma_ml_min: float = 20.0, ar_sd: float = 0.0, ar_phi: float = 0.0,
                 feedforward_ml_min: float = 0.0) -> None:
        self.model = model
        h = self.period_min = require_range('period_min', period_min, 0.0, 60.0, lo_open=True)
        Phi, Gam = model.zoh(h)
        sd = require_range('observer.disturbance_sigma_ml_min', sigma_d_ml_min, 0, 1e3)
        self.offset_free = sd > 0.0
        F = np.eye(5)
        F[:2, :2] = Phi
        if self.offset_free:
            F[:2, 2] = -Gam
        F[4, 4] = self.phi = require_range('sensor AR(1) φ', ar_phi, 0.0, 1.0)
        self._ar = 1.0 if ar_sd > 0.0 else 0.0
        self._F, self._G = F, np.concatenate([Gam, np.zeros(3)])
        self._q = np.array([sigma_x1_ml ** 2, sigma_x2_ml_min ** 2, sd ** 2, 0.0,
                            (1.0 - ar_phi ** 2) * ar_sd ** 2])
        self.R = max(require_range('observer.measurement_sigma', sigma_white, 0, 1e4),
                     1e-4) ** 2          # a floor keeps the gain finite for a perfect sensor
        self.v_ff = float(feedforward_ml_min)
        s0 = np.array([x0[0], x0[1], 0.0, math.nan, 0.0])
        d0 = d0_sigma_ml_min if self.offset_free else 0.0
        P0 = np.diag([initial_bv_sigma_ml ** 2, 1.0, d0 ** 2, 0.0, ar_sd ** 2])
        self._state = (s0, P0)
        self._start_history()

    # ----- what the controllers read (as BloodVolumeObserver) -----
    @property
    def z(self) -> FloatArray:
        """The filter's state (X1 [mL], X2 [mL/min], d [mL/min], m, n), a copy."""
        return self._state[0].copy()

    @property
    def P(self) -> FloatArray:
        """The state's covariance (5 × 5), a copy."""
        return self._state[1].copy()

    @property
    def x(self) -> tuple[float, float]:
        """Estimated model state (X1 [mL], X2 [mL/min]), as the OCP takes it (floats)."""
        s = self._state[0]
        return float(s[0]), float(s[1])

    @property
    def x2_ml_min(self) -> float:
        """Estimated shift state X2 [mL/min]."""
        return float(self._state[0][1])

    @property
    def d_ml_min(self) -> float:
        """Estimated unexplained net loss rate d̂ [mL/min]."""
        return float(self._state[0][2])

    @property
    def bv_ml(self) -> float:
        """Estimated blood volume [mL]."""
        return self.model.V_B0_ml + float(self._state[0][0])

    @property
    def bv_sigma_ml(self) -> float:
        """Standard deviation of the BV estimate [mL]."""
        return math.sqrt(self._state[1][0, 0])

    # ----- the filter -----
    def _predict(self, w_ml_min: float) -> None:
        s, P = self._state
        F = self._F.copy()
        new = F @ np.where(np.isnan(s), 0.0, s) + self._G * float(w_ml_min)
        m, q = s[3], self._q.copy()
        if math.isfinite(m):
            bv, h = self.model.V_B0_ml + s[0], self.period_min
            loss = max(0.0, self.v_ff)          # cells leave with the assumed bleed only
            e = math.exp(-loss * h / bv)
            new[3] = m * e
            F[3, :] = 0.0
            F[3, 0], F[3, 3] = m * e * loss * h / bv ** 2, e
            q[3] = (M_SIGMA_RELATIVE * m) ** 2
        else:
            new[3] = math.nan
        self._state = (new, F @ P @ F.T + np.diag(q))

    def _update(self, value: float) -> float:
        s, P = self._state
        bv = self.model.V_B0_ml + s[0]
        if not math.isfinite(s[3]):
            self._initialise(float(value), s, P, bv)
            return 0.0
        H = np.array([-s[3] / bv ** 2, 0.0, 0.0, 1.0 / bv, self._ar])
        innov = float(value) - (s[3] / bv + s[4])
        PH = P @ H
        S = float(H @ PH) + self.R
        K = PH / S
        IKH = np.eye(5) - np.outer(K, H)
        self._state = (s + K * innov, IKH @ P @ IKH.T + self.R * np.outer(K, K))
        return innov

    def _initialise(self, z: float, s: FloatArray, P: FloatArray, bv: float) -> None:
        """M = (z − n) · V_B from the first usable sample, with its covariance."""
        J = np.array([z - s[4], 0.0, 0.0, 0.0, -bv])
        s = s.copy()
        s[3] = (z - s[4]) * bv
        P = P.copy()
        cross = J @ P
        P[3, :], P[:, 3] = cross, cross
        P[3, 3] = float(J @ P @ J) + bv ** 2 * self.R
        self._state = (s, P)
