"""Figures and the self-contained report.html of a trial (matplotlib Agg, no display)."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros.io.report import STYLE

KEY_METRICS = ('final_error_pct', 'overshoot_pct', 'mdape_pct', 'settling_time_min',
               'total_volume_ml')
# the FDA's closed-loop set (msg_docs/metrics.md), in the table only
FDA_METRICS = ('time_within_10pct', 'time_within_20pct', 'time_within_30pct', 'rise_time_min',
               'settling_time_10pct_min', 'steady_state_error_ml', 'mdpe_pct', 'wobble_pct',
               'divergence_pct_per_h')


def _plt() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _png(fig: Any, path: Path) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=110)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return base64.b64encode(buf.getvalue()).decode('ascii')


def bands_figure(figs: Mapping[str, Any], target_bv_ml: float, h_min: float,
                 path: Path) -> str:
    """BV percentile bands (5–95, 25–75, median) per controller, dose bands under them.

    Parameters
    ----------
    figs : Mapping
        The figure data of ``trial.aggregate``: ``figs['bands']`` maps each controller to
        its (BV [mL], rate [mL/min]) percentiles, arrays of 5 rows (5, 25, 50, 75 and
        95th) by control period.
    target_bv_ml : float
        The target blood volume [mL].
    h_min : float
        The control period [min] (the bands' time step).
    path : Path
        The PNG file to write.

    Returns
    -------
    str
        The PNG, base64-encoded (for embedding in report.html).
    """
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for c, (bv, rate) in figs['bands'].items():
        color, label = STYLE.get(c, ('tab:gray', c))
        t = np.arange(bv.shape[1]) * h_min
        ax1.fill_between(t, bv[0], bv[4], color=color, alpha=0.15)
        ax1.fill_between(t, bv[1], bv[3], color=color, alpha=0.3)
        ax1.plot(t, bv[2], color=color, lw=2, label=f'{label}: median, IQR, 5–95 %')
        tr = np.arange(rate.shape[1]) * h_min
        ax2.fill_between(tr, rate[0], rate[4], color=color, alpha=0.15, step='post')
        ax2.fill_between(tr, rate[1], rate[3], color=color, alpha=0.3, step='post')
        ax2.step(tr, rate[2], where='post', color=color, lw=2, label=label)
    ax1.axhline(target_bv_ml, color='k', ls='--', lw=1, label='target')
    ax1.set_ylabel('blood volume [mL]')
    ax1.legend(fontsize=8, loc='lower right')
    ax1.grid(alpha=0.3)
    ax2.set_ylabel('infusion rate [mL/min]')
    ax2.set_xlabel('time [min]')
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig, path)


def boxes_figure(figs: Mapping[str, Any], path: Path) -> str:
    """Box plots of the key metrics, controllers side by side.

    Parameters
    ----------
    figs : Mapping
        The figure data of ``trial.aggregate``: ``figs['values'][controller][metric]`` are
        the metric's values over the patients (non-finite ones left out).
    path : Path
        The PNG file to write.

    Returns
    -------
    str
        The PNG, base64-encoded (for embedding in report.html).
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(KEY_METRICS), figsize=(13, 3.6))
    ctrls = list(figs['values'])
    for ax, m in zip(axes, KEY_METRICS):
        data = [[v for v in figs['values'][c][m] if np.isfinite(v)] for c in ctrls]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=ctrls, showfliers=True,
                   flierprops={'markersize': 2})
        ax.set_title(m, fontsize=9)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig, path)


def volume_scatter(figs: Mapping[str, Any], pair: list[str], path: Path) -> str:
    """Paired total volume per patient: first controller against the second.

    Parameters
    ----------
    figs : Mapping
        The figure data of ``trial.aggregate``: ``figs['volume_pairs']``, the (first,
        second) controller's total volume [mL] per patient.
    pair : list of str
        The two controllers' names (the axis labels).
    path : Path
        The PNG file to write.

    Returns
    -------
    str
        The PNG, base64-encoded (for embedding in report.html).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4.5))
    v = np.asarray(figs['volume_pairs'], dtype=float).reshape(-1, 2)
    ax.scatter(v[:, 1], v[:, 0], s=6, alpha=0.5)
    if v.size:
        lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        ax.plot([lo, hi], [lo, hi], 'k--', lw=1, label='equal volume')
        ax.legend(fontsize=8)
    ax.set_xlabel(f'{pair[1]} total volume [mL]')
    ax.set_ylabel(f'{pair[0]} total volume [mL]')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig, path)


def gap_table(result: Mapping[str, Any]) -> str:
    """Each controller's paired gap to the clairvoyant reference (controller − reference).

    Parameters
    ----------
    result : Mapping
        The trial's result (``trial.aggregate``); its ``gap_to_reference`` is read.

    Returns
    -------
    str
        An HTML heading, explanation and table (median difference and bootstrap 95 % CI
        per metric); '' when there is no gap to show.
    """
    gaps = result.get('gap_to_reference') or {}
    if not gaps:
        return ''
    rows = []
    for c, g in gaps.items():
        cells = []
        for m in g:
            q = g[m]
            cells.append('–' if q['median_diff'] is None or q['ci95'] is None else
                         f"{q['median_diff']:.2f} [{q['ci95'][0]:.2f}, {q['ci95'][1]:.2f}]")
        rows.append(f'<tr><td>{html.escape(c)}</td>' + ''.join(f'<td>{x}</td>' for x in cells)
                    + '</tr>')
    names = next(iter(gaps.values()))
    return ('<h2>Gap to the clairvoyant reference (controller − reference, median and '
            'bootstrap 95 % CI)</h2><p>The reference doses each patient with the open-loop '
            "optimum of the RHC's cost on the true patient, the bleed known, the true BV seen "
            '(msg_docs/patients.md).</p><table><tr><th>controller</th>'
            + ''.join(f'<th>{html.escape(m)}</th>' for m in names) + '</tr>' + ''.join(rows)
            + '</table>')


def write(result: Mapping[str, Any], figs: Mapping[str, Any], target_bv_ml: float,
          h_min: float, out: Path) -> Path:
    """bands.png, metrics.png, volume.png and report.html (images embedded).

    volume.png and the paired differences only when the result has paired controllers.

    Parameters
    ----------
    result : Mapping
        The trial's result (``trial.aggregate``, as trial.json holds it).
    figs : Mapping
        The figure data of ``trial.aggregate``.
    target_bv_ml : float
        The target blood volume [mL].
    h_min : float
        The control period [min].
    out : Path
        The directory the files are written to.

    Returns
    -------
    Path
        The report.html written.
    """
    # Long (51 lines) on purpose: one HTML page, section by section.
    imgs = [('BV and dose bands', bands_figure(figs, target_bv_ml, h_min, out / 'bands.png')),
            ('Key metrics', boxes_figure(figs, out / 'metrics.png'))]
    pair = result.get('paired_controllers')
    if pair:
        imgs.append(('Paired volume', volume_scatter(figs, pair, out / 'volume.png')))
    ctrls = list(result['controllers'])
    rows = []
    for m in KEY_METRICS + ('final_bv_ml',) + FDA_METRICS:
        cells = []
        for c in ctrls:
            q = result['controllers'][c]['metrics'][m]
            cells.append('–' if q['median'] is None else
                         f"{q['median']:.2f} [{q['p5']:.2f}, {q['p95']:.2f}]")
        rows.append(f"<tr><td>{m}</td>{''.join(f'<td>{x}</td>' for x in cells)}</tr>")
    for k in ('within_2pct_final', 'within_2pct_final_reachable', 'within_5pct_final',
              'within_10pct_final', 'overshoot_above_5pct'):
        rows.append(f'<tr><td>{k}</td>' + ''.join(
            f"<td>{100 * result['controllers'][c][k]:.1f} %</td>" for c in ctrls) + '</tr>')
    for k in ('completed', 'failed_patients', 'failed_solves', 'bound_violations'):
        rows.append(f'<tr><td>{k}</td>' + ''.join(
            f"<td>{result['controllers'][c][k]}</td>" for c in ctrls) + '</tr>')
    paired = ''
    if pair:
        p = result['paired']
        paired = (f'<h2>Paired differences ({html.escape(pair[0])} − {html.escape(pair[1])})'
                  '</h2><table><tr><th>metric</th><th>median difference</th>'
                  '<th>bootstrap 95 % CI</th></tr>' + ''.join(
                      f"<tr><td>{m}</td><td>{p[m]['median_diff']:.2f}</td>"
                      f"<td>[{p[m]['ci95'][0]:.2f}, {p[m]['ci95'][1]:.2f}]</td></tr>"
                      for m in KEY_METRICS if p[m]['ci95'] is not None
                      and p[m]['median_diff'] is not None) + '</table>')
    gap = gap_table(result)
    body = (f"<h1>Trial: cohort {html.escape(str(result['cohort']))}, "
            f"{result['patients']} patients, seed {result['seed']}</h1>"
            '<p>Median [5th, 95th percentile] over completed patients. The controllers '
            "believed the nominal model; each patient's parameters are in patients.csv "
            '(rerun one with <code>fluid-ros trial ... --patient N</code>).</p>'
            '<table><tr><th>metric</th>' + ''.join(f'<th>{html.escape(c)}</th>'
                                                   for c in ctrls) + '</tr>'
            + ''.join(rows) + '</table>' + gap + paired
            + ''.join(f'<h2>{t}</h2><img src="data:image/png;base64,{b}" alt="{t}">'
                      for t, b in imgs))
    page = ('<!doctype html><html><head><meta charset="utf-8"><title>fluid_ros trial</title>'
            '<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}'
            'table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px}'
            'img{max-width:100%}</style></head><body>' + body + '</body></html>')
    path = out / 'report.html'
    path.write_text(page, encoding='utf-8')
    return path
