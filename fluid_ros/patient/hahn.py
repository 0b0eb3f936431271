"""Family ``hahn-volume-kinetics``: the two-volume kinetic model of crystalloid fluid.

Volume kinetics (Svensen & Hahn 1997, Anesthesiology 87:204; Drobin & Hahn 1999,
Anesthesiology 90:81; review Hahn 2010, Anesthesiology 113:470). A central space V1
(the plasma: Hahn 2017, Anesth Analg 124:1824, "Vc, plasma volume") and a peripheral
space V2 expand to v1, v2 under an infusion k_i; elimination is proportional to the
central dilution, distribution to the difference of the two dilutions::

    dv1/dt = k_i − k_b − k_r·max(0, (v1 − V1)/V1) − k_t·[(v1 − V1)/V1 − (v2 − V2)/V2]
    dv2/dt =                                         k_t·[(v1 − V1)/V1 − (v2 − V2)/V2]

k_i, k_b (basal loss), k_r (elimination), k_t (distribution) in mL/min. The renal term
is the urine flow and cannot be negative: a bleed that leaves v1 below V1 stops the
renal elimination (the max), it does not make the kidneys add fluid.

**Elimination falls with the blood withdrawn** (Drobin & Hahn 1999, 10 volunteers, 25 mL/kg
Ringer's acetate): k_r = 133 / 100 / 34 mL/min after 0 / 450 / 900 mL withdrawn. Here
k_r(W) interpolates those three points linearly in the blood withdrawn so far,
W = ``patient.prior_loss_ml`` + the session's bleed, held at 34 mL/min beyond 900 mL (not
extrapolated), and scaled per patient by ``patient.hahn.k_r_scale``. V1 and V2 are the
volumes at the session start (after the prior loss), so dilution starts at 0 as in the
paper's experiments, where the baseline was taken after the withdrawal.

**Blood and red cells.** V_B = plasma + V_RBC, plasma = v1 + C. A bleed removes whole
blood: red cells at H = V_RBC/V_B, plasma from v1 and C in proportion. C is what a colloid
(or the plasma of infused blood) adds: it does not distribute (Hahn 2020, Acta Anaesthesiol
Scand 64:570: colloids show no distribution phase) and leaves with an intravascular
half-life ``patient.hahn.colloid_half_life_min`` (2–3 h, ibid.).

Integrated by classical RK4 in substeps of at most 0.25 min (test_families.py checks it
against scipy's solve_ivp at rtol 1e-10). Outputs: V_B, plasma, V_RBC, H, Hb, the
interstitial (peripheral) volume gained, v2 − V2, and the cumulative urine; no CO or MAP (NaN).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from fluid_ros.errors import ParameterError
from fluid_ros.patient.family import (
    FamilyParam,
    FloatArray,
    PatientFamily,
    SessionStart,
    rk4,
    substeps,
)

# Drobin & Hahn 1999: k_r [mL/min] at the blood withdrawn [mL]
K_R_WITHDRAWN_ML = (0.0, 450.0, 900.0)
K_R_ML_MIN = (133.0, 100.0, 34.0)
MAX_SUBSTEP_MIN = 0.25
V1, V2, COLLOID, RBC, WITHDRAWN, URINE = range(6)


class HahnVolumeKinetics(PatientFamily):
    """Two-volume kinetics with withdrawal-dependent elimination, colloid pool, red cells.

    V1 is the plasma at t = 0, V_B(0)·(1 − H(0)); V2 = ``patient.hahn.total_space_ml`` − V1.

    Parameters
    ----------
    values : Mapping[str, Any]
        Parameter values by full dotted name (``patient.hahn.*``, see ``params``);
        defaults where absent.
    start : SessionStart
        What the patient is started from (V_B(0), H(0), prior loss, the infused fluid).

    Raises
    ------
    ParameterError
        If ``patient.hahn.total_space_ml`` is not larger than the plasma volume V1, or a
        parameter value is not a finite number within its range.
    """

    name = 'hahn-volume-kinetics'
    source = ('Svensen & Hahn 1997 Anesthesiology 87:204; Drobin & Hahn 1999 Anesthesiology '
              '90:81; Hahn 2010 Anesthesiology 113:470; Hahn 2020 Acta Anaesthesiol Scand')
    params = (
        FamilyParam('patient.hahn.k_r_scale', 1.0, '-', 0.05, 10.0,
                    'elimination k_r as a multiple of Drobin & Hahn 1999 (133/100/34 mL/min '
                    'at 0/450/900 mL withdrawn)',
                    'Drobin & Hahn 1999 (group means); inter-subject SD = SEM·√10 ≈ 50-65 % '
                    '(SEM 22/39/7 mL/min, n = 10)'),
        FamilyParam('patient.hahn.k_t_ml_min', 90.0, 'mL/min', 1.0, 1000.0,
                    'distribution constant k_t',
                    'assumed, calibrated: Drobin & Hahn 1999 report no per-group k_t here; '
                    '90 mL/min makes the central dilution at the end of 25 mL/kg in 30 min '
                    '62 % larger than with immediate distribution (Hahn 2010: 50-75 %); '
                    'the other published responses are tests (test_families.py)'),
        FamilyParam('patient.hahn.total_space_ml', 10700.0, 'mL', 3000.0, 30000.0,
                    'V1 + V2, the expandable body fluid space',
                    'Drobin & Hahn 1999 (10.7 L, SEM 0.9 L, n = 10)'),
        FamilyParam('patient.hahn.k_b_ml_min', 0.3, 'mL/min', 0.0, 5.0,
                    'basal fluid loss k_b (insensible + basal diuresis)',
                    'assumed (the small fixed basal loss of the volume-kinetic fits)'),
        FamilyParam('patient.hahn.colloid_half_life_min', 150.0, 'min', 10.0, 2000.0,
                    'intravascular half-life of infused colloid (and of infused plasma)',
                    'Hahn 2020 (colloids: 2-3 h)'),
    )
    state_names = ('v1_ml', 'v2_ml', 'colloid_ml', 'rbc_ml', 'withdrawn_ml', 'urine_ml')

    def __init__(self, values: Mapping[str, Any], start: SessionStart) -> None:
        super().__init__(values, start)
        p = self.p
        bv0 = start.initial_bv_ml
        self.V1 = bv0 * (1.0 - start.hematocrit0)      # the plasma at t = 0
        self.V2 = p['patient.hahn.total_space_ml'] - self.V1
        if self.V2 <= 0.0:
            raise ParameterError(f'patient.hahn.total_space_ml '
                                 f'{p["patient.hahn.total_space_ml"]:g} mL is not larger than '
                                 f'the plasma volume {self.V1:.0f} mL')
        self.k_t = p['patient.hahn.k_t_ml_min']
        self.k_b = p['patient.hahn.k_b_ml_min']
        self.k_col = math.log(2.0) / p['patient.hahn.colloid_half_life_min']
        self._kr = np.array(K_R_ML_MIN) * p['patient.hahn.k_r_scale']
        # what the pump's fluid adds to v1 (crystalloid) and to C (colloid, plasma of blood),
        # per mL; its red cells: start.infused_hct
        self._to_v1 = 1.0 if start.fluid == 'crystalloid' else 0.0
        self._to_c = 0.0 if start.fluid == 'crystalloid' else 1.0 - start.infused_hct

    def k_r_ml_min(self, withdrawn_ml: Any) -> Any:
        """k_r(W) [mL/min]: Drobin & Hahn's three points, linear between, flat beyond."""
        return np.interp(withdrawn_ml, K_R_WITHDRAWN_ML, self._kr)

    def initial_state(self) -> FloatArray:
        """Both spaces at their baseline, no colloid, V_RBC = H(0)·V_B(0)."""
        s = self.start
        return np.array([self.V1, self.V2, 0.0, s.hematocrit0 * s.initial_bv_ml,
                         s.prior_loss_ml, 0.0])

    def _rhs(self, x: FloatArray, u: Any, v: float) -> FloatArray:
        v1, v2, col, rbc = x[..., V1], x[..., V2], x[..., COLLOID], x[..., RBC]
        plasma = v1 + col
        bv = plasma + rbc
        d1, d2 = (v1 - self.V1) / self.V1, (v2 - self.V2) / self.V2
        renal = self.k_r_ml_min(x[..., WITHDRAWN]) * np.maximum(d1, 0.0)
        shift = self.k_t * (d1 - d2)
        bleed_plasma = v * plasma / bv                  # whole blood: plasma share
        dx = np.empty(np.broadcast_shapes(x.shape, np.shape(u) + (6,)))
        dx[..., V1] = u * self._to_v1 - self.k_b - renal - shift - bleed_plasma * v1 / plasma
        dx[..., V2] = shift
        dx[..., COLLOID] = u * self._to_c - self.k_col * col - bleed_plasma * col / plasma
        dx[..., RBC] = self.rbc_rate(rbc, bv, u, v)
        dx[..., WITHDRAWN] = v
        dx[..., URINE] = renal
        return dx

    def step(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
             h_min: float) -> FloatArray:
        u = np.asarray(rate_ml_min, dtype=float)
        return rk4(lambda y: self._rhs(y, u, bleed_ml_min), np.asarray(x, dtype=float), h_min,
                   substeps(h_min, MAX_SUBSTEP_MIN))

    def bolus(self, x: FloatArray, volume_ml: float) -> FloatArray:
        out = np.array(x, dtype=float)
        out[..., V1] += volume_ml * self._to_v1
        out[..., COLLOID] += volume_ml * self._to_c
        out[..., RBC] += volume_ml * self.start.infused_hct
        return out

    def blood_volume_ml(self, x: FloatArray) -> Any:
        return x[..., V1] + x[..., COLLOID] + x[..., RBC]

    def outputs(self, x: FloatArray) -> dict[str, float]:
        out = self.blood_outputs(float(self.blood_volume_ml(x)), float(x[RBC]))
        out.update(interstitial_gain_ml=float(x[V2] - self.V2), urine_ml=float(x[URINE]))
        return out
