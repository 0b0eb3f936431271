"""Kalman filter for the state of eq. (7) from blood-volume measurements.

Only V_B = V_B0 + X1 is measured; the shift state X2 (see physiology) never is,
and the paper's "measured" state needs it. The filter uses the exact ZOH model
of one control period Δ with the applied (piecewise-constant) net rate w::

    x⁺ = Φ(Δ) x + Γ(Δ) w + process noise,   z = V_B0 + [1 0] x + e

with process covariance Q = diag(σ₁², σ₂²) and measurement variance R = σ_z².
Rejected or missing measurements skip the update (prediction only).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluid_ros.physiology import BighamianModel, require_range

FloatArray = NDArray[np.float64]


class BloodVolumeObserver:
    """Discrete Kalman filter on (X1 [mL], X2 [mL/min])."""

    H = np.array([[1.0, 0.0]])

    def __init__(self, model: BighamianModel, period_min: float, x0: ArrayLike,
                 sigma_x1_ml: float, sigma_x2_ml_min: float, sigma_meas_ml: float,
                 p0_diag: tuple[float, float] | None = None) -> None:
        self.model = model
        self.period_min = require_range('period_min', period_min, 0.0, 60.0, lo_open=True)
        self.Phi, self.Gam = model.zoh(self.period_min)
        self.Q = np.diag([require_range('observer.process_sigma_x1_ml', sigma_x1_ml, 0, 1e4) ** 2,
                          require_range('observer.process_sigma_x2_ml_min', sigma_x2_ml_min,
                                        0, 1e4) ** 2])
        # A floor on R keeps the gain finite in the noiseless case.
        sigma = require_range('observer.measurement_sigma_ml', sigma_meas_ml, 0, 1e4)
        self.R = max(sigma, 0.1) ** 2
        self.x = np.asarray(x0, dtype=float).copy()
        self.P = np.diag(p0_diag) if p0_diag is not None else np.diag([self.R, 1.0])

    @property
    def bv_ml(self) -> float:
        """Estimated blood volume [mL]."""
        return float(self.model.V_B0_ml + self.x[0])

    def predict(self, w_ml_min: float) -> None:
        """Propagate one period under the applied net rate w = u − v̂ [mL/min]."""
        self.x = self.Phi @ self.x + self.Gam * float(w_ml_min)
        self.P = self.Phi @ self.P @ self.Phi.T + self.Q

    def update(self, z_ml: float) -> float:
        """Fuse one measured BV [mL]; returns the innovation [mL]."""
        innov = float(z_ml - self.model.V_B0_ml - self.x[0])
        S = float(self.P[0, 0] + self.R)
        K = self.P[:, 0] / S
        self.x = self.x + K * innov
        # Joseph form: stays symmetric positive semidefinite.
        IKH = np.eye(2) - np.outer(K, self.H[0])
        self.P = IKH @ self.P @ IKH.T + self.R * np.outer(K, K)
        return innov
