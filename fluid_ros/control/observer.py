"""Kalman filter for the state of eq. (7) — and what the model cannot explain.

Only V_B = V_B0 + X1 is measured; the shift state X2 (see physiology) never is,
and the paper's "measured" state needs it. The filter uses the exact ZOH model
of one control period Δ with the applied (piecewise-constant) net rate w::

    x⁺ = Φ(Δ) x + Γ(Δ) (w − d) + process noise,   z = V_B0 + [1 0] x + e

with process covariance Q = diag(σ₁², σ₂²) and measurement variance R = σ_z².
Rejected or missing measurements skip the update (prediction only).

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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluid_ros.errors import require_range
from fluid_ros.patient.physiology import BighamianModel

FloatArray = NDArray[np.float64]


class BloodVolumeObserver:
    """Discrete Kalman filter on (X1 [mL], X2 [mL/min]), optionally with d [mL/min]."""

    def __init__(self, model: BighamianModel, period_min: float, x0: ArrayLike,
                 sigma_x1_ml: float, sigma_x2_ml_min: float, sigma_meas_ml: float,
                 p0_diag: tuple[float, ...] | None = None, sigma_d_ml_min: float = 0.0,
                 d0_sigma_ml_min: float = 20.0) -> None:
        self.model = model
        self.period_min = require_range('period_min', period_min, 0.0, 60.0, lo_open=True)
        Phi, Gam = model.zoh(self.period_min)
        sd = require_range('observer.disturbance_sigma_ml_min', sigma_d_ml_min, 0, 1e3)
        self.offset_free = sd > 0.0
        n = 3 if self.offset_free else 2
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
        self._F_T, self._I = self.F.T.copy(), np.eye(n)     # per-step constants
        self.z = np.zeros(n)
        self.z[:2] = np.asarray(x0, dtype=float)
        d0 = require_range('observer.disturbance_prior_sigma_ml_min', d0_sigma_ml_min, 0, 1e3)
        default_p0 = [self.R, 1.0] + [d0 ** 2] * (n - 2)
        self.P = np.diag(p0_diag if p0_diag is not None else default_p0)
        if self.P.shape != (n, n):
            raise ValueError(f'p0_diag: expected {n} variances, got {len(p0_diag or ())}')

    @property
    def x(self) -> FloatArray:
        """Estimated model state (X1 [mL], X2 [mL/min])."""
        return self.z[:2].copy()

    @property
    def d_ml_min(self) -> float:
        """Estimated unexplained net loss rate d̂ [mL/min] (0 unless offset-free)."""
        return float(self.z[2]) if self.offset_free else 0.0

    @property
    def bv_ml(self) -> float:
        """Estimated blood volume [mL]."""
        return float(self.model.V_B0_ml + self.z[0])

    @property
    def bv_sigma_ml(self) -> float:
        """Standard deviation of the BV estimate [mL]."""
        return float(np.sqrt(self.P[0, 0]))

    def predict(self, w_ml_min: float) -> None:
        """Propagate one period under the known net rate w = u − v̂_ff [mL/min]."""
        self.z = self.F @ self.z + self.G * float(w_ml_min)
        self.P = self.F @ self.P @ self._F_T + self.Q

    def update(self, z_ml: float) -> float:
        """Fuse one measured BV [mL]; returns the innovation [mL]."""
        innov = float(z_ml - self.model.V_B0_ml - self.z[0])
        S = float(self.P[0, 0] + self.R)
        K = self.P[:, 0] / S
        self.z = self.z + K * innov
        # Joseph form: stays symmetric positive semidefinite. H = [1 0 …], so K Hᵀ only
        # has its first column: I − K H is the identity less K in column 0.
        IKH = self._I.copy()
        IKH[:, 0] -= K
        self.P = IKH @ self.P @ IKH.T + self.R * (K[:, None] * K[None, :])
        return innov
