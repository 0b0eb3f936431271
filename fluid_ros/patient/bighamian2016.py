"""Family ``bighamian2016``: the paper's eq. (7) as a virtual patient, plus its red cells.

Blood volume follows eq. (7) (Bighamian, Reisner & Hahn 2016; ``physiology.BighamianModel``)
stepped exactly (closed-form ZOH), so this family reproduces every number of the paper
scenario bit for bit. What the paper's model leaves open, and this family adds:

* **Fluid.** Eq. (7)'s α is the crystalloid's target ratio of extra- to intravascular
  volume. A colloid or blood stays in the vessels (Hahn 2020: colloids show "almost no
  distribution"), so it enters with α = 0: X2's input is −Kβ·u_crystalloid only, with the
  bleed still drawing the refill of eq. (7) (the transcapillary refill does not depend on
  what is infused).
* **Red cells.** dV_RBC/dt = u·H_in − v·V_RBC/V_B (``family.PatientFamily.rbc_rate``),
  integrated by 10 RK4 substeps per period with V_B(s) from eq. (7)'s exact ZOH at each
  substep time; unchanged when there is no bleed and no blood infused.

Outputs: V_B, plasma, V_RBC, H, Hb; no interstitial volume, urine, CO or MAP (NaN).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from fluid_ros.patient.family import FamilyParam, FloatArray, PatientFamily, SessionStart
from fluid_ros.patient.physiology import BighamianModel

_RBC_SUBSTEPS = 10
ASSUMED = 'assumed'


class Bighamian2016(PatientFamily):
    """Eq. (7) with (K, α, V_B0) and the red-cell balance.

    Parameters
    ----------
    values : Mapping[str, Any]
        Parameter values by full dotted name: ``patient.K_per_min`` K [1/min],
        ``patient.alpha`` α [-], ``patient.V_B0_ml`` V_B0 [mL]; defaults where absent.
    start : SessionStart
        What the patient is started from (V_B(0), H(0), the infused fluid).

    Raises
    ------
    ParameterError
        If a parameter value is not a finite number within its range.
    """

    name = 'bighamian2016'
    source = ('Bighamian R, Reisner AT, Hahn JO. Front Physiol 2016;7:390 (eq. 7 of '
              'Grant & Mirinejad)')
    params = (
        FamilyParam('patient.K_per_min', 0.05, '1/min', 1e-4, 5.0,
                    'fluid-shift rate K (eq. 7)',
                    ASSUMED + ' (Bighamian 2016 fitted values not available here; '
                    'msg_docs/parameters.md)'),
        FamilyParam('patient.alpha', 1.5, '-', 0.0, 20.0, 'target volume ratio α (eq. 7)',
                    ASSUMED + ' (msg_docs/parameters.md); long-run 1/(1+α) of infused volume '
                    'stays intravascular'),
        FamilyParam('patient.V_B0_ml', 3940.0, 'mL', 500.0, 12000.0,
                    'V_B0 of eq. (7): only normalises it (V_B = V_B0 + X1); no trajectory '
                    'depends on it', 'Grant & Mirinejad, Sec. III (baseline BV)'),
    )
    state_names = ('X1_ml', 'X2_ml_min', 'rbc_ml')

    def __init__(self, values: Mapping[str, Any], start: SessionStart) -> None:
        super().__init__(values, start)
        p = self.p
        self.model = BighamianModel(p['patient.K_per_min'], p['patient.alpha'],
                                    p['patient.V_B0_ml'])
        # what a colloid or blood does: the same K, no distribution (α = 0)
        self.retained = BighamianModel(self.model.K_per_min, 0.0, self.model.V_B0_ml)
        self._crystalloid = start.fluid == 'crystalloid'
        self._rows: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}
        self._zoh_floats: dict[float, tuple[float, ...]] = {}

    def initial_state(self) -> FloatArray:
        """At rest at V_B(0), with V_RBC = H(0)·V_B(0)."""
        bv0 = self.start.initial_bv_ml
        return np.array([*self.model.state_at_rest(bv0), self.start.hematocrit0 * bv0])

    def _volume(self, x: FloatArray, u: Any, v: float, h: float) -> FloatArray:
        """(X1, X2) after h: exactly ``BighamianModel.step`` for an unbatched crystalloid."""
        x12 = x[..., :2]
        if self._crystalloid:
            if x12.ndim == 1:
                return self.model.step(x12, float(u) - v, h)
            Phi, Gam = self.model.zoh(h)
            return x12 @ Phi.T + np.multiply.outer(np.asarray(u, float) - v, Gam)
        Phi, Gam = self.model.zoh(h)
        _, Gam0 = self.retained.zoh(h)
        return x12 @ Phi.T - v * Gam + np.multiply.outer(np.asarray(u, float), Gam0)

    def step(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
             h_min: float) -> FloatArray:
        return self._step(x, rate_ml_min, bleed_ml_min, h_min, cells=True)

    def step_volume(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
                    h_min: float) -> FloatArray:
        """(X1, X2) stepped exactly, the red cells left as they were (eq. 7 does not see them)."""
        return self._step(x, rate_ml_min, bleed_ml_min, h_min, cells=False)

    def _step(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float, h_min: float,
              cells: bool) -> FloatArray:
        if np.ndim(rate_ml_min) == 0 and np.ndim(x) == 1:
            return self._step_one(x, float(rate_ml_min), bleed_ml_min, h_min, cells)
        x = np.asarray(x, dtype=float)
        out = np.empty(np.broadcast_shapes(x.shape, np.shape(rate_ml_min) + (3,)))
        out[..., :2] = self._volume(x, rate_ml_min, bleed_ml_min, h_min)
        rbc: Any = np.broadcast_to(x[..., 2], out.shape[:-1])
        if cells and (bleed_ml_min > 0.0 or self.start.infused_hct > 0.0):
            bv = self._substep_bv(x, rate_ml_min, bleed_ml_min, h_min)
            rbc = self._cells(rbc, list(np.moveaxis(bv, -1, 0)), rate_ml_min, bleed_ml_min,
                              h_min)
        out[..., 2] = rbc
        return out

    def _step_one(self, x: FloatArray, u: float, v: float, h: float,
                  cells: bool) -> FloatArray:
        """One patient's step on Python floats, for a tenth of numpy's per-call cost.

        The products and sums of ``_volume`` in its order, so bit for bit its result.
        """
        x1, x2, rbc = (float(e) for e in x)
        p00, p01, p10, p11, g0, g1, r0, r1 = self._floats(h)
        if self._crystalloid:
            w = u - v
            y1, y2 = (p00 * x1 + p01 * x2) + g0 * w, (p10 * x1 + p11 * x2) + g1 * w
        else:
            y1 = ((x1 * p00 + x2 * p01) - v * g0) + u * r0
            y2 = ((x1 * p10 + x2 * p11) - v * g1) + u * r1
        if cells and (v > 0.0 or self.start.infused_hct > 0.0):
            bv = self._substep_bv(np.array([x1, x2]), u, v, h).tolist()
            rbc = self._cells(rbc, bv, u, v, h)
        return np.array([y1, y2, rbc])

    def _floats(self, h: float) -> tuple[float, ...]:
        """Φ (row-major), Γ and the retained fluid's Γ of a step h, as floats (cached per h)."""
        hit = self._zoh_floats.get(h)
        if hit is None:
            (Phi, Gam), (_, Gam0) = self.model.zoh(h), self.retained.zoh(h)
            hit = self._zoh_floats[h] = (*Phi.ravel().tolist(), *Gam.tolist(), *Gam0.tolist())
        return hit

    def _cells(self, rbc: Any, bv: list[Any], rate: Any, bleed_ml_min: float,
               h_min: float) -> Any:
        """V_RBC after h by RK4, with V_B(s) given at the half substeps.

        No feedback of V_RBC into V_B: eq. 7 does not see red cells.
        """
        dt = h_min / _RBC_SUBSTEPS
        f = self.rbc_rate
        for j in range(_RBC_SUBSTEPS):
            b0, bm, b1 = bv[2 * j], bv[2 * j + 1], bv[2 * j + 2]
            k1 = f(rbc, b0, rate, bleed_ml_min)
            k2 = f(rbc + 0.5 * dt * k1, bm, rate, bleed_ml_min)
            k3 = f(rbc + 0.5 * dt * k2, bm, rate, bleed_ml_min)
            k4 = f(rbc + dt * k3, b1, rate, bleed_ml_min)
            rbc = rbc + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return rbc

    def _substep_bv(self, x: FloatArray, rate_ml_min: Any, bleed_ml_min: float,
                    h_min: float) -> FloatArray:
        """V_B [mL] at s = j·h/(2·substeps), j = 0 … 2·substeps, by eq. (7)'s exact ZOH.

        (..., 2·substeps + 1): one product with the first rows of Φ(s) and Γ(s), cached per h.
        """
        rows = self._rows.get(h_min)
        if rows is None:
            dt = h_min / _RBC_SUBSTEPS
            zoh = [(self.model.zoh(0.5 * j * dt), self.retained.zoh(0.5 * j * dt))
                   for j in range(2 * _RBC_SUBSTEPS + 1)]
            rows = self._rows[h_min] = (np.array([m[0][0] for m, _ in zoh]),
                                        np.array([m[1][0] for m, _ in zoh]),
                                        np.array([r[1][0] for _, r in zoh]))
        phi0, gam0, gam0_retained = rows
        u = np.asarray(rate_ml_min, dtype=float)[..., None]
        bv = self.model.V_B0_ml + x[..., :2] @ phi0.T
        if self._crystalloid:
            return bv + (u - bleed_ml_min) * gam0
        return bv - bleed_ml_min * gam0 + u * gam0_retained

    def bolus(self, x: FloatArray, volume_ml: float) -> FloatArray:
        """x12 += B·ΔV (eq. 7's input; B of α = 0 for a colloid or blood), cells at H_in."""
        B = (self.model if self._crystalloid else self.retained).B
        out = np.array(x, dtype=float)
        out[..., :2] = out[..., :2] + B * volume_ml
        out[..., 2] = out[..., 2] + volume_ml * self.start.infused_hct
        return out

    def blood_volume_ml(self, x: FloatArray) -> Any:
        return self.model.blood_volume_ml(x)

    def outputs(self, x: FloatArray) -> dict[str, float]:
        return self.blood_outputs(float(self.blood_volume_ml(x)), float(x[2]))
