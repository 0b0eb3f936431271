"""Blood-volume measurement models (what the patient's sensor reports).

The paper's noise case adds white noise of at most ±250 mL to the blood volume
(Sec. III-B, "up to 5 %" of BV). ``uniform`` draws e ~ U[−a, a] (bounded, so
|e| ≤ a holds by construction); ``gaussian`` draws e ~ N(0, a²); ``none`` is the
noiseless case. Draws come from a seeded numpy Generator, one per sample, so a
run is reproducible from (scenario, seed).
"""

from __future__ import annotations

import math

import numpy as np

from fluid_ros.errors import ParameterError, require_range

NOISE_MODELS = ('none', 'uniform', 'gaussian')


class BloodVolumeSensor:
    """Adds seeded measurement noise to the true blood volume [mL]."""

    def __init__(self, noise: str = 'none', amplitude_ml: float = 0.0, seed: int = 0) -> None:
        if noise not in NOISE_MODELS:
            raise ParameterError(f'sensor.noise: {noise!r} is not one of {list(NOISE_MODELS)}')
        self.noise = noise
        self.amplitude_ml = require_range('sensor.noise_amplitude_ml', amplitude_ml, 0.0, 5000.0)
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)

    @property
    def sigma_ml(self) -> float:
        """Standard deviation of the noise [mL] (uniform: a/√3)."""
        if self.noise == 'uniform':
            return self.amplitude_ml / math.sqrt(3.0)
        if self.noise == 'gaussian':
            return self.amplitude_ml
        return 0.0

    def measure(self, true_bv_ml: float) -> float:
        """One measurement of the true BV [mL]."""
        if self.noise == 'uniform':
            return float(true_bv_ml + self._rng.uniform(-self.amplitude_ml, self.amplitude_ml))
        if self.noise == 'gaussian':
            return float(true_bv_ml + self._rng.normal(0.0, self.amplitude_ml))
        return float(true_bv_ml)
