"""Figures in the style of the paper's Fig. 1 / Fig. 2, and the trajectory CSV.

Top panel: blood volume (true, the controller's estimate dashed, and measured when
noisy) with the target and its ±2 % band, RHC vs PID; then the delivered infusion rate
[mL/min] with markers where a decision was degraded (▽) or a fallback (✕) and where the
pump faulted (a bag's pump ERROR events, vertical lines); the cumulative infused volume [mL]
with the volume cap when one is set; the true bleed against each controller's estimated
loss rate v̂ [mL/min] (bleed + model error, observer.py). matplotlib's Agg backend.
"""

from __future__ import annotations

import csv
import os
import threading
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from fluid_ros.run.metrics import SETTLING_BAND

STYLE = {'rhc': ('tab:blue', 'RBF-Galerkin RHC'), 'pid': ('tab:red', 'PID'),
         'pid_estimate': ('tab:orange', 'PID on the Kalman estimate'),
         'clairvoyant': ('tab:green', 'clairvoyant reference (true patient, bleed known)')}


BAND = SETTLING_BAND       # the ±2 % target band


def preload_in_background() -> threading.Thread:
    """Import matplotlib (the Agg backend) in a nice-19 thread while something else runs.

    For ``fluid-ros launch``: its import (about 1.5 s of CPU on a slow 2-core machine) is
    most of the figure's cost; done while the graph runs, it takes CPU only when the nodes
    leave some, and :func:`figure` then finds it loaded.

    Returns
    -------
    threading.Thread
        The started daemon thread (join it to wait for the import).
    """
    def work() -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)  # this thread only
        except (AttributeError, OSError):
            pass
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot  # noqa: F401

    thread = threading.Thread(target=work, name='matplotlib-preload', daemon=True)
    thread.start()
    return thread


def figure(series: Mapping[str, Mapping[str, Sequence[float]]], target_bv_ml: float,
           title: str, path: str | Path, show_measured: bool = False,
           volume_cap_ml: float | None = None) -> Path:
    """Write the four-panel PNG.

    Parameters
    ----------
    series : Mapping of str to Mapping of str to sequence of float
        Per controller (the names of ``STYLE`` get its colour and label), its series:
        ``series[name]`` has t_min [min], true_bv_ml [mL], measured_bv_ml [mL],
        delivered_ml_min [mL/min] (one rate per period, drawn as steps) and infused_ml
        [mL]; optionally the estimates (estimate_bv_ml [mL], estimate_loss_ml_min
        [mL/min]), hemorrhage_ml_min [mL/min], status_code and fault_t_min [min].
    target_bv_ml : float
        The target blood volume [mL], drawn with its ±2 % band.
    title : str
        The figure's title.
    path : str or Path
        The PNG file to write.
    show_measured : bool, default False
        Draw the measured BV too.
    volume_cap_ml : float or None, optional
        The volume cap [mL], drawn on the infused-volume panel; None: no cap.

    Returns
    -------
    Path
        ``path``.
    """
    # Long (68 lines) on purpose: one figure, panel by panel: splitting it would scatter the shared
    # axes.
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax4, ax3) = plt.subplots(4, 1, figsize=(7.5, 10.5), sharex=True,
                                             gridspec_kw={'height_ratios': [3, 2, 1.5, 1.5]})
    bleed_drawn = False
    for name, s in series.items():
        color, label = STYLE.get(name, ('tab:gray', name))
        t = np.asarray(s['t_min'], dtype=float)
        ax1.plot(t, s['true_bv_ml'], color=color, lw=2, label=f'{label} (true)')
        if show_measured:
            ax1.plot(t[:len(s['measured_bv_ml'])], s['measured_bv_ml'], color=color, lw=0.8,
                     alpha=0.5, ls=':', marker='.', ms=3, label=f'{label} (measured)')
        u = np.asarray(s['delivered_ml_min'], dtype=float)
        ax2.step(t[:u.size + 1], np.append(u, u[-1]) if u.size else u, where='post', color=color,
                 lw=2, label=label)
        _markers(ax2, t, u, np.asarray(s.get('status_code', []), dtype=float), color)
        for i, tf in enumerate(np.asarray(s.get('fault_t_min', []), dtype=float)):
            ax2.axvline(tf, color=color, ls=':', lw=1, label=f'{label}: pump fault' if i == 0
                        else None)
        ax4.plot(t[:len(s['infused_ml'])], s['infused_ml'], color=color, lw=2, label=label)
        est = np.asarray(s.get('estimate_bv_ml', []), dtype=float)
        if est.size and np.isfinite(est).any():
            ax1.plot(t[:est.size], est, color=color, lw=1, ls='--', label=f'{label} (estimate)')
        loss = np.asarray(s.get('estimate_loss_ml_min', []), dtype=float)
        if loss.size and np.isfinite(loss).any():
            ax3.plot(t[:loss.size], loss, color=color, lw=1.5, label=f'{label}: v̂')
        v = np.asarray(s.get('hemorrhage_ml_min', []), dtype=float)
        if v.size and not bleed_drawn:
            ax3.step(t[:v.size], v, where='post', color='k', lw=1, label='true bleed')
            bleed_drawn = True
    ax1.axhline(target_bv_ml, color='k', ls='--', lw=1, label='target')
    ax1.axhspan(target_bv_ml * (1 - BAND), target_bv_ml * (1 + BAND), color='k', alpha=0.08,
                label='±2 % band')
    if volume_cap_ml is not None:
        ax4.axhline(volume_cap_ml, color='k', ls='--', lw=1, label='volume cap')
    ax4.set_ylabel('infused [mL]')
    ax4.grid(alpha=0.3)
    ax4.legend(loc='upper left', fontsize=8)
    ax1.set_ylabel('blood volume [mL]')
    ax1.set_title(title)
    ax1.legend(loc='lower right', fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_ylabel('infusion rate [mL/min]')
    ax2.grid(alpha=0.3)
    ax2.legend(loc='upper right', fontsize=8)
    lo3, hi3 = ax3.get_ylim()
    if hi3 - lo3 < 2.0:          # v̂ ≈ 0 to rounding (a model patient): no 1e-13 scale
        mid = 0.5 * (lo3 + hi3)
        ax3.set_ylim(mid - 1.0, mid + 1.0)
    ax3.set_ylabel('loss rate [mL/min]')
    ax3.set_xlabel('time [min]')
    ax3.grid(alpha=0.3)
    ax3.legend(loc='upper right', fontsize=7)
    # fixed margins [in] for 5-digit tick labels and the y labels: tight_layout's extra
    # layout pass (every tick label measured) was a third of the figure's time
    w_in, h_in = fig.get_size_inches()
    fig.subplots_adjust(left=0.85 / w_in, right=1 - 0.15 / w_in, top=1 - 0.35 / h_in,
                        bottom=0.5 / h_in, hspace=0.08)
    path = Path(path)
    # zlib level 1: a third of the default's encoding time for a slightly larger file
    fig.savefig(path, dpi=120, pil_kwargs={'compress_level': 1})
    plt.close(fig)
    return path


def _markers(ax, t: np.ndarray, u: np.ndarray, code: np.ndarray, color: str) -> None:
    """Degraded (▽) and fallback (✕) decisions on the rate panel, at the rate they gave."""
    n = min(code.size, u.size)
    for value, marker, what in ((1.0, 'v', 'degraded'), (2.0, 'x', 'fallback')):
        k = np.nonzero(code[:n] == value)[0]
        if k.size:
            ax.plot(t[k], u[k], ls='none', marker=marker, color=color, ms=6, label=what)


TRAJECTORY_FIELDS = ('true_bv_ml', 'measured_bv_ml', 'command_ml_min', 'delivered_ml_min',
                     'infused_ml')


def write_trajectory_csv(series: Mapping[str, Mapping[str, Sequence[float]]],
                         path: str | Path) -> Path:
    """One row per control instant: t_min, then per controller the TRAJECTORY_FIELDS.

    The last row is the end of the session: true BV only (no decision there). A run that
    ended early (a loop's incomplete bag) has empty cells after its last instant; the
    times are the longest run's (every run of a launch shares the one grid t = k·h).

    Parameters
    ----------
    series : Mapping of str to Mapping of str to sequence of float
        Per controller, its series: t_min [min] and the TRAJECTORY_FIELDS (BVs [mL], rates
        [mL/min], infused volume [mL]).
    path : str or Path
        The CSV file to write.

    Returns
    -------
    Path
        ``path``.
    """
    names = list(series)
    t_ref = max((series[c]['t_min'] for c in names), key=len)
    n = len(t_ref)
    header = ['t_min'] + [f'{c}_{f}' for c in names for f in TRAJECTORY_FIELDS]
    path = Path(path)
    with path.open('w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for i in range(n):
            row: list[str] = [f'{t_ref[i]:.6g}']
            for c in names:
                for f in TRAJECTORY_FIELDS:
                    col = series[c][f]
                    row.append(f'{col[i]:.6f}' if i < len(col) else '')
            w.writerow(row)
    return path
