"""PID comparator (paper Sec. III: "PID gains tuned using MATLAB PID Tuner").

Discrete PID (Åström & Hägglund 2006, *Advanced PID Control*, ch. 3 and 13):
proportional and integral on the error e = V* − z, derivative on the
measurement with a first-order filter (Td/N), output saturated to the rate
bounds, back-calculation anti-windup with tracking time Tt = √(Ti·Td)
(Ti when Td = 0).

Tuning from the model (:func:`tune`), in the spirit of the PID Tuner's
frequency-domain design: with the ZOH discretisation G(z) of eq. (7) from
infusion rate [mL/min] to BV [mL] and a fixed Ti/Td ratio, for each candidate
crossover ω_c solve Ti for the design phase margin (default 60°, the Tuner's
default) and Kp for |L(e^{jω_c h})| = 1; keep the fastest design whose maximum
sensitivity Ms ≤ 1.6 (Åström & Hägglund's robust range 1.2–2.0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fluid_ros.control.controller import DEGRADED, OK, Controller, Decision
from fluid_ros.control.dilution import DilutionObserver
from fluid_ros.control.measurement import DilutionTransform, GateResult, MeasurementGate
from fluid_ros.control.observer import BloodVolumeObserver
from fluid_ros.errors import ParameterError, require_range
from fluid_ros.ocp.problem import OcpBounds
from fluid_ros.patient.physiology import BighamianModel


@dataclass(frozen=True)
class PidGains:
    """Parallel-form gains: u = Kp e + Ki ∫e dt + Kd de/dt (rates in mL/min, BV in mL)."""

    kp: float          # (mL/min)/mL
    ki: float          # (mL/min)/(mL·min)
    kd: float          # (mL/min)·min/mL
    n_filter: float = 10.0

    def __post_init__(self) -> None:
        require_range('pid.kp', self.kp, 0.0, 100.0)
        require_range('pid.ki', self.ki, 0.0, 100.0)
        require_range('pid.kd', self.kd, 0.0, 1000.0)
        require_range('pid.derivative_filter_n', self.n_filter, 1.0, 100.0)
        if self.kp == 0.0 and self.ki == 0.0:
            raise ParameterError('pid: kp and ki cannot both be 0')


def _plant_response(model: BighamianModel, h: float, omega: np.ndarray) -> np.ndarray:
    """G(e^{jωh}) = [1 0] (zI − Φ)⁻¹ Γ of the ZOH-discretised eq. (7), rate [mL/min] → BV [mL].

    Closed form of the 2×2 inverse (adjugate over determinant): a batched complex solve was
    most of a cold design's frequency grid.
    """
    Phi, Gam = model.zoh(h)
    (p11, p12), (p21, p22) = Phi
    g1, g2 = Gam
    z = np.exp(1j * np.asarray(omega, dtype=float) * h)
    zp22 = z - p22
    return (zp22 * g1 + p12 * g2) / ((z - p11) * zp22 - p12 * p21)


def _pid_response(kp: float, ki: float, kd: float, n_filter: float, h: float,
                  omega: np.ndarray, zi: np.ndarray | None = None) -> np.ndarray:
    """C(e^{jωh}) of the discrete law in :class:`PidController`.

    The loop transfer is the same whether the derivative acts on the error or,
    as in the controller, on the measurement (that only changes the set-point path).
    The integral is the controller's: updated after the output (forward Euler), so the
    rate at t_k holds the errors before t_k only, ki·h·z⁻¹/(1 − z⁻¹).
    ``zi`` = e^{−jωh} if the caller has it already (a fixed frequency grid).
    """
    zi = np.exp(-1j * omega * h) if zi is None else zi
    c = kp + ki * h * zi / (1.0 - zi)
    if np.any(np.asarray(kd) > 0.0):        # scalars, or one candidate per ω (tune)
        td = kd / kp
        a = td / (td + n_filter * h)
        b = kd * n_filter / (td + n_filter * h)
        c = c + b * (1.0 - zi) / (1.0 - a * zi)
    return c


@functools.lru_cache(maxsize=64)
def _margin_grid(model: BighamianModel, h: float) -> tuple[np.ndarray, ...]:
    """6,000 frequencies ω up to Nyquist, e^{−jωh} and G(e^{jωh}) on them.

    The same for every gain candidate of a design (a frozen model is hashable); read-only.
    """
    w = np.logspace(-5, math.log10(math.pi / h * 0.999), 6000)
    out = (w, np.exp(-1j * w * h), _plant_response(model, h, w))
    for a in out:
        a.setflags(write=False)
    return out


def _loop(model: BighamianModel, gains: PidGains, h: float) -> tuple[np.ndarray, ...]:
    """ω, the loop transfer L = C·G on the margin grid, |L|, Ms and (ω_c, phase margin)."""
    w, zi, G = _margin_grid(model, h)
    L = _pid_response(gains.kp, gains.ki, gains.kd, gains.n_filter, h, w, zi) * G
    mag = np.abs(L)
    ms = float(np.max(1.0 / np.abs(1.0 + L)))
    cross = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    pm = wc = float('nan')
    if cross.size:
        i = cross[0]
        wc = float(np.interp(0.0, [-np.log(mag[i]), -np.log(mag[i + 1])], [w[i], w[i + 1]]))
        l_c = np.interp(wc, w, L.real) + 1j * np.interp(wc, w, L.imag)
        pm = float(180.0 + np.degrees(np.angle(l_c)))
    return w, L, mag, ms, wc, pm


def margins(model: BighamianModel, gains: PidGains, h: float) -> dict[str, float]:
    """Phase margin [deg], gain margin [dB], Ms and crossover ω_c [rad/min] of the loop.

    Evaluated on 6,000 log-spaced frequencies up to the Nyquist frequency π/h, for the
    loop L = C·G of the discrete PID law and the ZOH discretisation of eq. (7).

    Parameters
    ----------
    model : BighamianModel
        The eq. (7) plant (K, α, V_B0).
    gains : PidGains
        The PID gains.
    h : float
        The sampling (control) period [min].

    Returns
    -------
    dict of str to float
        ``phase_margin_deg`` and ``crossover_rad_min`` (NaN if |L| never crosses 1 from
        above), ``gain_margin_db`` (inf if the phase never crosses −180°) and ``ms``, the
        maximum sensitivity max 1/|1 + L|.
    """
    _, L, mag, ms, wc, pm = _loop(model, gains, h)
    ph = np.unwrap(np.angle(L))
    pc = np.nonzero((ph[:-1] > -np.pi) & (ph[1:] <= -np.pi))[0]
    gm = float(-20 * np.log10(mag[pc[0]])) if pc.size else float('inf')
    return {'phase_margin_deg': pm, 'gain_margin_db': gm, 'ms': ms, 'crossover_rad_min': wc}


def tune(model: BighamianModel, h: float, phase_margin_deg: float = 60.0,
         ti_td_ratio: float = 4.0, n_filter: float = 10.0,
         ms_max: float = 1.6) -> tuple[PidGains, dict[str, float]]:
    """Loop-shaping PID design; returns gains and the achieved margins.

    For 120 candidate crossovers ω_c (log-spaced up to 0.8 π/h), Ti is solved for the
    design phase margin (with Td = Ti / ``ti_td_ratio``) and Kp for |L(e^{jω_c h})| = 1;
    the fastest candidate with 0 < Kp < 100, Kd ≤ 1000, Ms ≤ ``ms_max`` and a phase
    margin within 1° of the target is kept.

    Parameters
    ----------
    model : BighamianModel
        The eq. (7) plant the design is for (K, α, V_B0).
    h : float
        The control period [min].
    phase_margin_deg : float, optional
        The design phase margin [deg]. Default 60 (the PID Tuner's default).
    ti_td_ratio : float, optional
        The fixed ratio Ti/Td. Default 4.
    n_filter : float, optional
        The derivative filter's N (Td/N). Default 10.
    ms_max : float, optional
        The largest maximum sensitivity Ms allowed. Default 1.6.

    Returns
    -------
    gains : PidGains
        The design's gains.
    margins : dict of str to float
        Its :func:`margins`.

    Raises
    ------
    ParameterError
        If no candidate meets the phase margin and Ms targets (``PidGains`` also refuses
        an ``n_filter`` outside [1, 100]).
    """
    # Long (43 lines) on purpose: one derivation (the loop's phase margin, then the gains), kept
    # together to read like its equations.
    best: PidGains | None = None
    target = math.radians(phase_margin_deg) - math.pi
    wcs = np.logspace(-3, math.log10(0.8 * math.pi / h), 120)     # crossover candidates
    gps = _plant_response(model, h, wcs)

    def phase_err(log_ti: np.ndarray) -> np.ndarray:
        """Loop phase at each ω_c minus the target, wrapped to (−π, π], per candidate."""
        ti = np.exp(log_ti)
        c = _pid_response(1.0, 1.0 / ti, ti / ti_td_ratio, n_filter, h, wcs)
        return np.angle(np.exp(1j * (np.angle(c * gps) - target)))

    # T_i for every candidate at once: bisection of the bracket [h, 1e4 h] to 1e-13 in
    # log T_i (the earlier per-candidate brentq asked for 1e-10). A sign change that is
    # the phase wrap at ±π, not a root, is dropped.
    lo, hi = np.full(wcs.size, math.log(h)), np.full(wcs.size, math.log(1e4 * h))
    f_lo = phase_err(lo)
    bracketed = f_lo * phase_err(hi) <= 0.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        f_mid = phase_err(mid)
        left = f_lo * f_mid <= 0.0
        hi, lo = np.where(left, mid, hi), np.where(left, lo, mid)
        f_lo = np.where(left, f_lo, f_mid)
    log_ti = 0.5 * (lo + hi)
    is_root = bracketed & (np.abs(phase_err(log_ti)) < 1e-6)
    # the fastest design that meets both targets: from the highest ω_c down, the first pass
    for wc, gp, lt in zip(wcs[is_root][::-1], gps[is_root][::-1], log_ti[is_root][::-1]):
        ti = math.exp(lt)
        c = _pid_response(1.0, 1.0 / ti, ti / ti_td_ratio, n_filter, h, np.array([wc]))[0]
        kp = 1.0 / abs(c * gp)
        if not (0 < kp < 100 and kp * ti / ti_td_ratio <= 1000):
            continue
        gains = PidGains(kp, kp / ti, kp * ti / ti_td_ratio, n_filter)
        _, _, _, ms, _, pm = _loop(model, gains, h)      # the gain margin only for the pick
        if ms <= ms_max and abs(pm - phase_margin_deg) < 1.0:
            best = gains
            break
    if best is None:
        raise ParameterError('pid: no design meets the phase margin and Ms targets')
    return best, margins(model, best, h)


class PidController(Controller):
    """PID on BV with saturation, anti-windup and derivative filtering.

    Feedback is the measured BV (the paper's PID) or, given an ``observer``, the same
    Kalman estimate the RHC uses (``pid.feedback: estimate``): run both to tell how much
    of the RHC's advantage under noise is the filter and how much the optimiser. Between
    an intermittent sensor's samples the measured BV is held (a zero-order hold); from a
    concentration sensor it is the dilution transform (``measurement.DilutionTransform``).

    Parameters
    ----------
    gains : PidGains
        The PID gains (e.g. from :func:`tune`).
    bounds : OcpBounds
        The rate bounds [mL/min] (the output's saturation) and optional volume cap [mL].
    gate : MeasurementGate
        The gate every period's measurement passes first.
    target_bv_ml : float
        The target blood volume V* [mL].
    period_min : float
        The control period h [min].
    fallback_rate_ml_min : float, optional
        The rate [mL/min] held when measurements are lost. Default 0.
    tuning : dict of str to float or None, optional
        The design's margins (:func:`tune`), reported by :meth:`describe`. Default None:
        none.
    observer : BloodVolumeObserver or DilutionObserver or None, optional
        The Kalman estimate fed back instead of the measured BV. Default None: the
        measured BV.
    baseline_bv_ml : float, optional
        V_B0 [mL] of the dilution transform, used only with a concentration sensor.
        Default 0.

    Raises
    ------
    ParameterError
        If ``fallback_rate_ml_min`` is outside the rate bounds (:class:`Controller`).
    """

    name = 'pid'

    def __init__(self, gains: PidGains, bounds: OcpBounds, gate: MeasurementGate,
                 target_bv_ml: float, period_min: float, fallback_rate_ml_min: float = 0.0,
                 tuning: dict[str, float] | None = None,
                 observer: BloodVolumeObserver | DilutionObserver | None = None,
                 baseline_bv_ml: float = 0.0) -> None:
        super().__init__(bounds, gate, period_min, fallback_rate_ml_min)
        self.observer = observer
        self._started = False
        self.gains, self.tuning = gains, tuning or {}
        self.target_bv_ml = float(target_bv_ml)
        self.integral = 0.0
        self.deriv = 0.0
        self._y_prev: float | None = None
        self.transform = DilutionTransform(baseline_bv_ml)
        self._y_held: float | None = None       # the last measured BV, between samples

    def _compute(self, t_min: float, g: GateResult, infused_volume_ml: float) -> Decision:
        obs, est = self.observer, {}
        if obs is not None:
            if self._started:
                obs.predict(self.applied_rate_ml_min)
            if g.accepted:
                self.fuse(obs, g, t_min)
            est = {'estimate_bv_ml': obs.bv_ml, 'estimate_loss_ml_min': obs.d_ml_min}
        self._started = True
        if g.accepted:
            self._y_held = self.transform.bv_ml(g.sample) if g.sample is not None \
                else g.value_ml
        if g.new and not g.accepted or self._y_held is None:
            # hold: no integration on a bad sample, or before the first one (an intermittent
            # sensor's first delivery: waiting is normal, not degraded)
            waiting = not g.new and self._y_held is None
            return Decision(t_min, self.last_rate_ml_min, OK if waiting else DEGRADED,
                            ['no sample yet: holding the last rate' if waiting
                             else 'holding last rate'], **est)
        y = obs.bv_ml if obs is not None else self._y_held
        k, h = self.gains, self.period_min
        e = self.target_bv_ml - y
        if k.kd > 0.0 and self._y_prev is not None:
            td = k.kd / k.kp
            a = td / (td + k.n_filter * h)
            b = k.kd * k.n_filter / (td + k.n_filter * h)
            self.deriv = a * self.deriv - b * (y - self._y_prev)
        self._y_prev = y
        v = k.kp * e + self.integral + self.deriv
        u = min(max(v, self.bounds.u_min_ml_min), self.bounds.u_max_ml_min)
        ti = k.kp / k.ki if k.ki > 0 else math.inf
        tt = math.sqrt(ti * k.kd / k.kp) if k.kd > 0 and math.isfinite(ti) else ti
        self.integral += k.ki * h * e + (h / tt * (u - v) if math.isfinite(tt) else 0.0)
        return Decision(t_min, u, OK, [], **est)

    def describe(self) -> dict[str, Any]:
        """Gains and margins for reports."""
        return {'name': self.name, 'feedback': 'measured' if self.observer is None else 'estimate',
                'kp': self.gains.kp, 'ki': self.gains.ki,
                'kd': self.gains.kd, 'n_filter': self.gains.n_filter, **self.tuning}
