"""Closed-loop performance metrics, computed on the *true* blood volume.

Samples are the control instants t_k = kΔ plus the final state at the end of
the session (what a bag or a trajectory file holds), so a report from a
recording reproduces the simulator's numbers.

* final error, overshoot and the ±2 % settling time (first time after which BV
  stays in the band to the end; ``None`` if it never does);
* IAE = ∫|V_B − V*| dt [mL·min] (trapezoidal on the samples);
* Varvel et al. (1992) performance errors PE = 100 (V_B − V*)/V* [%]:
  MDPE = median PE, MDAPE = median |PE|, wobble = median |PE − MDPE|,
  divergence = least-squares slope of |PE| against time [%/h];
* total volume, peak rate, first dose, bound violations (delivered rate outside
  [u_min, u_max] beyond 1e-9 mL/min, cumulative volume above the cap);
* controller compute time per step: median, p99, max [ms];
* the FDA's closed-loop set (Chalumuri et al., Ann Biomed Eng 2026;54:857; the FDA's
  public ``evaluate_CL_metrics``, here on the session's samples instead of 100 Hz):
  time within 10 / 20 / 30 % of target (% of samples with |V_B − V*| < x·V*), the modified
  rise time (from 10 % to 90 % of the way from V_B(0) to V*; only if V_B(0) < 0.9 V* and
  V_B later exceeds V*), the settling time (the first time V_B enters the ±10 % band and
  stays there ≥ 10 min) and the steady-state error (mean V_B − V* over the last 2 min, or
  over the 2 min before the last bleed's onset when that bleed ended < 10 min before the
  end). Overshoot, MDPE, MDAPE and wobble are the same as above; their divergence is ours
  in %/min (ours ÷ 60).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

SETTLING_BAND = 0.02


def _time_stats_ms(seconds: Sequence[float]) -> dict[str, float]:
    s = np.asarray(seconds, dtype=float) * 1e3
    if s.size == 0:
        return {'median': float('nan'), 'p99': float('nan'), 'max': float('nan')}
    return {'median': float(np.median(s)), 'p99': float(np.percentile(s, 99)),
            'max': float(np.max(s))}


def settling_time(t: np.ndarray, bv: np.ndarray, target: float,
                  band: float = SETTLING_BAND) -> float | None:
    """First time after which |BV − V*| ≤ band·V* for every later sample.

    Parameters
    ----------
    t : np.ndarray
        Sample times [min].
    bv : np.ndarray
        Blood volume at each sample [mL].
    target : float
        The target V* [mL].
    band : float, optional
        Half-width of the band as a fraction of V*; default ``SETTLING_BAND`` (0.02).

    Returns
    -------
    float or None
        The time [min] of the first sample after the last one outside the band (``t[0]`` if
        none is outside); None if the last sample is outside.
    """
    inside = np.abs(bv - target) <= band * target
    if not inside[-1]:
        return None
    outside = np.nonzero(~inside)[0]
    return float(t[0] if outside.size == 0 else t[outside[-1] + 1])


def rise_time(t: np.ndarray, bv: np.ndarray, target: float) -> float | None:
    """The FDA's modified rise time [min]: first sample ≥ 90 % of the way minus first ≥ 10 %.

    None unless V_B(0) < 0.9·V* and V_B later exceeds V* (Chalumuri et al. 2026).

    Parameters
    ----------
    t : np.ndarray
        Sample times [min].
    bv : np.ndarray
        Blood volume at each sample [mL].
    target : float
        The target V* [mL].

    Returns
    -------
    float or None
        The rise time [min] (the way is from V_B(0) to V*), or None as above.
    """
    if not (bv[0] < 0.9 * target and bv.max() > target):
        return None
    lo, hi = bv[0] + 0.1 * (target - bv[0]), bv[0] + 0.9 * (target - bv[0])
    return float(t[np.argmax(bv >= hi)] - t[np.argmax(bv >= lo)])


def settling_time_10pct(t: np.ndarray, bv: np.ndarray, target: float,
                        band: float = 0.10, hold_min: float = 10.0) -> float | None:
    """The FDA's settling time [min]: entry into a ±10 % run of samples lasting ≥ 10 min.

    Parameters
    ----------
    t : np.ndarray
        Sample times [min].
    bv : np.ndarray
        Blood volume at each sample [mL].
    target : float
        The target V* [mL].
    band : float, optional
        Half-width of the band as a fraction of V*; default 0.10.
    hold_min : float, optional
        How long the run of samples inside the band must last [min]; default 10.

    Returns
    -------
    float or None
        The time [min] of the first sample of the first such run; None if there is none.
    """
    inside = np.abs(bv - target) / target <= band
    k = 0
    while k < inside.size:
        if not inside[k]:
            k += 1
            continue
        end = k
        while end + 1 < inside.size and inside[end + 1]:
            end += 1
        if t[end] - t[k] >= hold_min:
            return float(t[k])
        k = end + 1
    return None


def steady_state_error(t: np.ndarray, bv: np.ndarray, target: float,
                       bleed_ml_min: np.ndarray, window_min: float = 2.0,
                       after_min: float = 10.0) -> float:
    """The FDA's steady-state error [mL]: mean V_B − V* over the last ``window_min``.

    If the last bleed ended less than ``after_min`` before the end, over the
    ``window_min`` before that bleed's onset instead. The windows are whole samples,
    round(window/Δ) of them (at least one).

    Parameters
    ----------
    t : np.ndarray
        Sample times [min], evenly spaced by Δ = t[1] − t[0].
    bv : np.ndarray
        Blood volume at each sample [mL].
    target : float
        The target V* [mL].
    bleed_ml_min : np.ndarray
        The bleed rate of each period [t_k, t_{k+1}) [mL/min].
    window_min : float, optional
        Length of the averaging window [min]; default 2.
    after_min : float, optional
        How long before the end the last bleed must have ended for the last window to be
        used [min]; default 10.

    Returns
    -------
    float
        Mean V_B − V* over the window [mL].
    """
    h = float(t[1] - t[0])
    w = max(1, int(round(window_min / h)))
    bleeding = np.flatnonzero(np.asarray(bleed_ml_min, dtype=float) > 0)
    if bleeding.size == 0 or t[-1] - t[bleeding[-1] + 1] > after_min:
        return float(np.mean(bv[-w:]) - target)
    onset = int(bleeding[-1])
    while onset > 0 and bleed_ml_min[onset - 1] > 0:
        onset -= 1
    return float(np.mean(bv[max(0, onset - w + 1):onset + 1]) - target)


def compute(t_min: Sequence[float], true_bv_ml: Sequence[float], delivered_ml_min: Sequence[float],
            infused_ml: Sequence[float], target_bv_ml: float, u_min_ml_min: float,
            u_max_ml_min: float, volume_cap_ml: float | None,
            step_time_s: Sequence[float] = (),
            solve_time_s: Sequence[float] = (),
            hemorrhage_ml_min: Sequence[float] = (),
            command_ml_min: Sequence[float] = ()) -> dict[str, Any]:
    """Summary metrics of one run.

    Parameters
    ----------
    t_min : Sequence[float]
        Sample times [min]: the control instants and the final sample.
    true_bv_ml : Sequence[float]
        True blood volume at each sample [mL], the final sample included.
    delivered_ml_min : Sequence[float]
        The delivered rate of each period [mL/min].
    infused_ml : Sequence[float]
        The cumulative infused volume after each period [mL].
    target_bv_ml : float
        The target V* [mL].
    u_min_ml_min, u_max_ml_min : float
        The rate bounds [mL/min]; a delivered rate outside them by more than 1e-9 mL/min is a
        bound violation.
    volume_cap_ml : float or None
        The total-volume cap [mL]: each period whose cumulative volume is above it by more
        than 1e-6 mL is a bound violation; None: no cap.
    step_time_s : Sequence[float], optional
        The whole controller step per period [s] (wall clock: gate, observer, QP set-up,
        solve, verification, plan); empty (the default): its statistics are NaN.
    solve_time_s : Sequence[float], optional
        The solver call alone [s], reported only for a controller that solves something (the
        RHC); empty (the default): no ``solve_time_ms``.
    hemorrhage_ml_min : Sequence[float], optional
        The bleed rate of each period [mL/min], for the steady-state error; empty (the
        default): no bleed.
    command_ml_min : Sequence[float], optional
        What the controller asked, one rate per period [mL/min] (``volume_commanded_ml``:
        what it asked for in all, beside ``total_volume_ml``, what the patient got); reported
        only if it holds one rate per period.

    Returns
    -------
    dict
        The metrics of the module docstring: ``target_bv_ml``, ``final_bv_ml``,
        ``final_error_pct``, ``overshoot_pct``, ``settling_time_min``, ``iae_ml_min``,
        ``mdpe_pct``, ``mdape_pct``, ``wobble_pct``, ``divergence_pct_per_h``,
        ``total_volume_ml``, ``volume_commanded_ml`` (see above), ``peak_rate_ml_min``,
        ``first_dose_ml_min``, ``bound_violations``, ``time_within_{10,20,30}pct``,
        ``rise_time_min``, ``settling_time_10pct_min``, ``steady_state_error_ml``,
        ``step_time_ms`` and ``solve_time_ms`` (see above; each median, p99, max [ms]).

    Raises
    ------
    ValueError
        If there are fewer than 2 samples or ``t_min`` and ``true_bv_ml`` differ in length, a
        blood volume or delivered rate is not finite, or the sample times do not increase.
    """
    # Long (53 lines) on purpose: every metric of a run from the same arrays, in the order of
    # msg_docs.
    t = np.asarray(t_min, dtype=float)
    bv = np.asarray(true_bv_ml, dtype=float)
    u = np.asarray(delivered_ml_min, dtype=float)
    vol = np.asarray(infused_ml, dtype=float)
    if t.size < 2 or t.size != bv.size:
        raise ValueError('metrics: need matching time and BV samples (≥ 2)')
    if not (np.all(np.isfinite(bv)) and np.all(np.isfinite(u))):
        raise ValueError('metrics: non-finite samples')
    if not np.all(np.diff(t) > 0):
        raise ValueError('metrics: sample times must increase (a session that ended at once)')
    tgt = float(target_bv_ml)
    pe = 100.0 * (bv - tgt) / tgt
    mdpe = float(np.median(pe))
    divergence = float(np.polyfit(t / 60.0, np.abs(pe), 1)[0]) if t.size > 2 else 0.0
    tol = 1e-9
    viol = int(np.sum((u < u_min_ml_min - tol) | (u > u_max_ml_min + tol)))
    if volume_cap_ml is not None:
        viol += int(np.sum(vol > volume_cap_ml + 1e-6))
    return {
        'target_bv_ml': tgt,
        'final_bv_ml': float(bv[-1]),
        'final_error_pct': float(pe[-1]),
        'overshoot_pct': float(max(0.0, 100.0 * (bv.max() - tgt) / tgt)),
        'settling_time_min': settling_time(t, bv, tgt),
        'iae_ml_min': float(np.trapezoid(np.abs(bv - tgt), t)),
        'mdpe_pct': mdpe,
        'mdape_pct': float(np.median(np.abs(pe))),
        'wobble_pct': float(np.median(np.abs(pe - mdpe))),
        'divergence_pct_per_h': divergence,
        'total_volume_ml': float(vol[-1]) if vol.size else 0.0,
        **({'volume_commanded_ml': float(np.nansum(np.asarray(command_ml_min, dtype=float)
                                                   * np.diff(t)))}
           if len(command_ml_min) == t.size - 1 else {}),
        'peak_rate_ml_min': float(u.max()) if u.size else 0.0,
        'first_dose_ml_min': float(u[0]) if u.size else 0.0,
        'bound_violations': viol,
        **{f'time_within_{x}pct': float(100.0 * np.mean(np.abs(bv - tgt) < x / 100.0 * tgt))
           for x in (10, 20, 30)},
        'rise_time_min': rise_time(t, bv, tgt),
        'settling_time_10pct_min': settling_time_10pct(t, bv, tgt),
        'steady_state_error_ml': steady_state_error(
            t, bv, tgt, np.asarray(hemorrhage_ml_min, dtype=float)
            if len(hemorrhage_ml_min) else np.zeros(t.size - 1)),
        'step_time_ms': _time_stats_ms(step_time_s),
        **({'solve_time_ms': _time_stats_ms(solve_time_s)} if len(solve_time_s) else {}),
    }
