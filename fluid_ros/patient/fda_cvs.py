"""Family ``fda-cvs-2024``: the FDA's lumped cardiovascular model (BV → SV, HR, CO → MAP).

The model of the FDA regulatory science tool RST24IP02.01 (Chalumuri, Arabidarrehdor,
Tivay, Sampson, Khan, Kinsky, Kramer, Hahn, Scully, Bighamian, IEEE Access 2024;12:62511;
public domain, github.com/dbp-osel/Credible-mathematical-model-of-the-cardiovascular-
system-response-to-fluid-perturbation, ``CVS_Model.mdl``), the descendant of Bighamian et
al. 2018 (Control Eng Pract 73:149): blood volume (Bighamian et al., PLoS One 2021;
16:e0251001), stroke volume and cardiac output, blood pressure through a regulated
peripheral resistance, and heart rate (Kanal et al., Sci Rep 2022;12:21463). Calibrated
on sheep; 26 calibrated subjects ship in ``data/fda_cvs_calibrated.csv``.

In the model's units (min, L, L/min; u infusion, v hemorrhage, u_o urine)::

    blood volume     r = x1 + x2,  ẋ1 = A1 x1 + u/B_Gain,  ẋ2 = A2 x2 − (v + u_o)/B_Loss
                     q = Kp (ΔV_B − r),   dΔV_B/dt = u − v − u_o − q,   dΔISF/dt = q
    red cells        dV_RBC/dt = −H v (+ H_in u for blood)
    heart rate       ż1 = 1000 G1 spow(u, pow1),  ż3 = 1000 G3 spow(v + u_o, pow2)
                     ż2 = −1e−10 z2 + 1000 G2 (v + u_o) − [Kp4 (z2 − z3) + Ki4 ∫(z2 − z3)]
                     HR = HR0 + z2 − z1                    (spow(x, p) = sign(x)|x|^p)
    stroke volume    ẋsv = A3 xsv + Gsv1 dΔV_B/dt + Gsv2 dHR/dt − Kp2 (SV − SV_Tar),
                     SV = SV0 + xsv,   CO = SV · HR
    pressure         ẋtpr = A4 xtpr − Kp3 (MAP − BP_Tar),
                     TPR = sat_[0, 4000](TPR0 + xtpr),   MAP = TPR · CO

What the testbed adds (assumed, each stated where it is used):

* **Scale.** The blood-volume sub-model is linear in volume, so it holds in mL for any
  V_B0. The hemodynamic sub-models were calibrated on sheep (the example sheep:
  V_B0 = 2.338 L): they are driven by the flows scaled by s = 2.338 L / V_B0 (the same
  relative perturbation) and CO is reported scaled back by 1/s; MAP and HR as computed.
* **Urine** is a measured input of the FDA model; here a constant
  ``patient.fda.urine_ml_min`` (the example sheep's 0.101 L over 180 min).
* **Fluid.** Calibrated on crystalloid; a colloid is refused (nothing published here says
  how this model moves it). Blood goes through the same volume dynamics and adds red cells.
* **Subjects.** ``patient.fda.{bv,sv,bp,hr}_subject`` pick each sub-model's parameters from
  one of the 26 calibrated sheep (0–25; a cohort drawing each uniformly builds the FDA's
  own "mixing" virtual subjects, Cohort_Generation.m). HR0, SV0, TPR0 are baselines
  (the example sheep's by default), not the calibrated rows' values, as in the FDA code.

Integrated by classical RK4 in substeps of at most 0.25 min (test_families.py: against
scipy's solve_ivp, and against the example sheep's published measurements).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros.errors import ParameterError
from fluid_ros.patient import family
from fluid_ros.patient.family import FamilyParam, FloatArray, PatientFamily, SessionStart

DATA = Path(__file__).with_name('data') / 'fda_cvs_calibrated.csv'
COLUMNS = ('A1', 'A2', 'B_Gain', 'B_Loss', 'Kp', 'Gsv1', 'Gsv2', 'A3', 'SV_Tar', 'Kp2', 'Kp3',
           'A4', 'TPR0', 'BP_Tar', 'G1', 'G2', 'pow1', 'pow2', 'G3', 'Kp4', 'Ki4', 'HR0')
# the FDA's sub-model blocks of a calibrated row (Cohort_Generation.m's mixing)
BLOCKS = {'bv': COLUMNS[0:5], 'sv': COLUMNS[5:10], 'bp': COLUMNS[10:14], 'hr': COLUMNS[14:22]}
REFERENCE_BV0_L = 2.338          # the example sheep (Example_Data.mat)
MAX_SUBSTEP_MIN = 0.25
(X1, X2, DBV, ISF, RBC, Z1, Z2, Z3, ZI, XSV, XTPR, URINE) = range(12)
SRC = 'FDA RST24IP02.01 (Chalumuri et al. 2024)'
# A "physiological simulation" of FDA's Cohort_Generation.m: every sample within these
# (hematocrit as a fraction; the FDA's 0-50 %). Mixed sub-models can leave them (an SV that
# falls through zero within minutes, a MAP of -300 mmHg): such a patient is no patient.
LIMITS = {'hematocrit': (0.0, 0.5), 'sv_L': (0.0, 0.1), 'hr_bpm': (0.0, 300.0),
          'map_mmhg': (0.0, 150.0)}


@functools.lru_cache(maxsize=1)
def calibrated() -> FloatArray:
    """The 26 × 22 calibrated parameter matrix (rows: sheep; columns: ``COLUMNS``).

    Read once from ``DATA`` (lines starting with ``#`` skipped) and cached.

    Returns
    -------
    FloatArray
        The matrix, read-only: one row per calibrated sheep, in the model's units.

    Raises
    ------
    ParameterError
        If the file's header row is not ``COLUMNS``.
    """
    rows = [line for line in DATA.read_text(encoding='utf-8').splitlines()
            if line and not line.startswith('#')]
    if tuple(rows[0].split(',')) != COLUMNS:
        raise ParameterError(f'{DATA}: header {rows[0]!r} is not {",".join(COLUMNS)}')
    table = np.array([[float(v) for v in r.split(',')] for r in rows[1:]])
    table.setflags(write=False)
    return table


def _spow(x: Any, p: float) -> Any:
    return np.sign(x) * np.abs(x) ** p


class FdaCardiovascular(PatientFamily):
    """The FDA CVS model (BV, Hct, HR, SV, CO, MAP) with the testbed's scale and urine.

    Parameters
    ----------
    values : Mapping[str, Any]
        Parameter values by full dotted name (``patient.fda.*``, see ``params``);
        defaults where absent. A ``patient.fda.{bv,sv,bp,hr}_subject`` value picks, by its
        integer part, the calibrated row of that sub-model's parameters.
    start : SessionStart
        What the patient is started from; V_B(0) sets the scale s = 2.338 L / V_B0.

    Raises
    ------
    ParameterError
        If the infused fluid is a colloid, a parameter value is not a finite number within
        its range, or the calibrated data file's header is wrong (``calibrated``).
    """

    name = 'fda-cvs-2024'
    source = SRC + ', after Bighamian et al. 2018 (Control Eng Pract 73:149)'
    params = (
        *(FamilyParam(f'patient.fda.{b}_subject', 3.0, '-', 0.0, 25.999,
                      f'calibrated sheep (0-25, integer part) whose {b.upper()} sub-model '
                      'parameters this patient has',
                      SRC + ' (26 calibrated sheep; 3 = the best fit of the example sheep)')
          for b in BLOCKS),
        FamilyParam('patient.fda.HR0_bpm', 59.0, 'bpm', 20.0, 250.0, 'baseline heart rate',
                    SRC + ' (example sheep, first sample)'),
        FamilyParam('patient.fda.SV0_ml', 55.93, 'mL', 5.0, 200.0,
                    'baseline stroke volume (sheep scale)', SRC + ' (example sheep)'),
        FamilyParam('patient.fda.TPR0_mmHg_min_L', 81.0 / 3.3, 'mmHg·min/L', 1.0, 4000.0,
                    'baseline total peripheral resistance (sheep scale)',
                    SRC + ' (example sheep: MAP0/CO0 = 81/3.3)'),
        FamilyParam('patient.fda.urine_ml_min', 0.101e3 / 180.0, 'mL/min', 0.0, 20.0,
                    "urine flow (the FDA model's measured input, here constant)",
                    SRC + ' (example sheep: 0.101 L in 180 min)'),
    )
    state_names = ('x1_L', 'x2_L', 'dBV_L', 'dISF_L', 'rbc_L', 'z1_bpm', 'z2_bpm', 'z3_bpm',
                   'zi_bpm_min', 'xsv_L', 'xtpr', 'urine_L')

    def __init__(self, values: Mapping[str, Any], start: SessionStart) -> None:
        super().__init__(values, start)
        if start.fluid == 'colloid':
            raise ParameterError('infusion.fluid: colloid: fda-cvs-2024 was calibrated on '
                                 'crystalloid and says nothing of colloids')
        table, p = calibrated(), self.p
        c: dict[str, float] = {}
        for block, cols in BLOCKS.items():
            row = table[int(p[f'patient.fda.{block}_subject'])]
            c.update({k: float(row[COLUMNS.index(k)]) for k in cols})
        self.c = c
        self.bv0_L = start.initial_bv_ml / 1000.0
        self.scale = REFERENCE_BV0_L / self.bv0_L
        self.HR0, self.SV0 = p['patient.fda.HR0_bpm'], p['patient.fda.SV0_ml'] / 1000.0
        self.TPR0 = p['patient.fda.TPR0_mmHg_min_L']
        self.urine_L_min = p['patient.fda.urine_ml_min'] / 1000.0

    def initial_state(self) -> FloatArray:
        """Every deviation 0 (the FDA model's start), V_RBC = H(0)·V_B(0)."""
        x = np.zeros(12)
        x[RBC] = self.start.hematocrit0 * self.bv0_L
        return x

    def _rhs(self, x: FloatArray, u: Any, v: float) -> FloatArray:
        c, s, uo = self.c, self.scale, self.urine_L_min
        loss = v + uo
        dbv = x[..., DBV]
        q = c['Kp'] * (dbv - (x[..., X1] + x[..., X2]))
        d_dbv = u - loss - q
        bv = self.bv0_L + dbv
        # heart rate and stroke volume see the sheep-scale flows (module docstring)
        us, ls = u * s, loss * s
        e = x[..., Z2] - x[..., Z3]
        dz1 = 1000.0 * c['G1'] * _spow(us, c['pow1'])
        dz2 = -1e-10 * x[..., Z2] + 1000.0 * c['G2'] * ls - (c['Kp4'] * e + c['Ki4'] * x[..., ZI])
        hr = self.HR0 + x[..., Z2] - x[..., Z1]
        sv = self.SV0 + x[..., XSV]
        tpr = np.clip(self.TPR0 + x[..., XTPR], 0.0, 4000.0)
        dx = np.empty(np.broadcast_shapes(x.shape, np.shape(u) + (12,)))
        dx[..., X1] = c['A1'] * x[..., X1] + u / c['B_Gain']
        dx[..., X2] = c['A2'] * x[..., X2] - loss / c['B_Loss']
        dx[..., DBV] = d_dbv
        dx[..., ISF] = q
        dx[..., RBC] = self.rbc_rate(x[..., RBC], bv, u, v)
        dx[..., Z1] = dz1
        dx[..., Z2] = dz2
        dx[..., Z3] = 1000.0 * c['G3'] * _spow(ls, c['pow2'])
        dx[..., ZI] = e
        dx[..., XSV] = (c['A3'] * x[..., XSV] + c['Gsv1'] * d_dbv * s + c['Gsv2'] * (dz2 - dz1)
                        - c['Kp2'] * (sv - c['SV_Tar']))
        dx[..., XTPR] = c['A4'] * x[..., XTPR] - c['Kp3'] * (tpr * sv * hr - c['BP_Tar'])
        dx[..., URINE] = uo
        return dx

    def step(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
             h_min: float) -> FloatArray:
        u = np.asarray(rate_ml_min, dtype=float) / 1000.0
        return family.rk4(lambda y: self._rhs(y, u, bleed_ml_min / 1000.0),
                          np.asarray(x, dtype=float), h_min,
                          family.substeps(h_min, MAX_SUBSTEP_MIN))

    def bolus(self, x: FloatArray, volume_ml: float) -> FloatArray:
        """The integral of an impulse: ΔV_B, x1 (÷ B_Gain), SV (Gsv1·s), cells at H_in."""
        vol, out = volume_ml / 1000.0, np.array(x, dtype=float)
        out[..., DBV] += vol
        out[..., X1] += vol / self.c['B_Gain']
        out[..., XSV] += self.c['Gsv1'] * vol * self.scale
        out[..., RBC] += vol * self.start.infused_hct
        return out

    def blood_volume_ml(self, x: FloatArray) -> Any:
        return 1000.0 * (self.bv0_L + x[..., DBV])

    def hemodynamics(self, x: FloatArray) -> dict[str, Any]:
        """HR [bpm], SV [L] and CO [L/min] on the sheep scale, TPR, MAP [mmHg]."""
        hr = self.HR0 + x[..., Z2] - x[..., Z1]
        sv = self.SV0 + x[..., XSV]
        tpr = np.clip(self.TPR0 + x[..., XTPR], 0.0, 4000.0)
        return {'hr_bpm': hr, 'sv_L': sv, 'co_L_min': sv * hr, 'tpr': tpr,
                'map_mmhg': tpr * sv * hr}

    def unphysiological(self, x: FloatArray) -> list[str]:
        """FDA's limits (``LIMITS``) that states ``x`` leave: 'map_mmhg -35.7' (the worst)."""
        hd = self.hemodynamics(x)
        hd['hematocrit'] = x[..., RBC] / (self.bv0_L + x[..., DBV])
        out = []
        for name, (lo, hi) in LIMITS.items():
            v = np.asarray(hd[name], dtype=float)
            bad = v[~((v > lo) & (v < hi))]
            if bad.size:
                worst = bad[np.argmax(np.maximum(lo - bad, bad - hi))]
                out.append(f'{name} {worst:.4g}')
        return out

    def outputs(self, x: FloatArray) -> dict[str, float]:
        out = self.blood_outputs(float(self.blood_volume_ml(x)), 1000.0 * float(x[RBC]))
        hd = self.hemodynamics(x)
        out.update(interstitial_gain_ml=1000.0 * float(x[ISF]), urine_ml=1000.0 * float(x[URINE]),
                   cardiac_output_l_min=float(hd['co_L_min']) / self.scale,
                   map_mmhg=float(hd['map_mmhg']))
        return out
