"""Compare two recordings: per topic, and the typed records field by field.

Topics are matched by their name below the loop namespace: counts, max and RMS
difference, first divergence time; the typed records (``patient/step``,
``controller/decision``, …) field by field (``controller/decision.command_ml_min``).
May import ``io.bag`` and ``io.records``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fluid_ros.io import bag, record_schema


def difference(t_min: np.ndarray, a: np.ndarray, b: np.ndarray,
               tol: float = 1e-9) -> dict[str, Any]:
    """max/RMS of b − a and the first time they differ by more than ``tol``.

    Only the first ``min(a.size, b.size)`` samples are compared. A non-finite difference
    counts as a divergence but is left out of the max and the RMS.

    Parameters
    ----------
    t_min : ndarray
        Time of each sample of ``a`` [min].
    a, b : ndarray
        The two series, sample by sample.
    tol : float, default 1e-9
        Largest absolute difference that is not a divergence (in the series' unit).

    Returns
    -------
    dict
        ``compared`` (number of samples compared), ``max_abs_diff`` and ``rms_diff``
        (over the finite differences; ``rms_diff`` None if none is finite) and
        ``first_divergence_min`` (time of the first divergence [min], None if none);
        all but ``compared`` are None when nothing was compared.
    """
    m = min(a.size, b.size)
    d = np.asarray(b[:m], dtype=float) - np.asarray(a[:m], dtype=float)
    if m == 0:
        return {'compared': 0, 'max_abs_diff': None, 'rms_diff': None,
                'first_divergence_min': None}
    finite = np.isfinite(d)
    bad = np.nonzero(~finite | (np.abs(np.where(finite, d, 0.0)) > tol))[0]
    return {'compared': int(m), 'max_abs_diff': float(np.max(np.abs(d[finite]), initial=0.0)),
            'rms_diff': float(np.sqrt(np.mean(d[finite] ** 2))) if finite.any() else None,
            'first_divergence_min': float(t_min[bad[0]]) if bad.size else None}


def _key(topic: str) -> str:
    parts = topic.strip('/').split('/')
    return '/'.join(parts[1:]) if len(parts) >= 3 else topic


def compare(a: str | Path, b: str | Path, tol: float = 1e-9) -> dict[str, Any]:
    """Per-topic comparison of two bags (Float64 topics by value, records per field, in order).

    Topics are matched by their name below the loop namespace; messages are paired in
    log-time order, and the times are bag ``a``'s. A malformed record has none of its
    fields, so each of them then differs (NaN).

    Parameters
    ----------
    a, b : str or Path
        The two bags (bag directories, or MCAP files); differences are b − a.
    tol : float, default 1e-9
        Largest absolute difference that is not a divergence (see `difference`).

    Returns
    -------
    dict
        Keyed by topic (below the namespace) and, for the typed records, by
        ``topic.field``: ``count_a`` and ``count_b`` (messages in each bag), and for the
        Float64 topics and the record fields the entries of `difference`.

    Raises
    ------
    BagError
        When either bag cannot be read (from `bag.read`).
    """
    def load(path: str | Path) -> dict[str, list[tuple[int, Any]]]:
        out: dict[str, list[tuple[int, Any]]] = {}
        for m in bag.read(path):
            out.setdefault(_key(m.topic), []).append((m.log_time_ns, m))
        return out
    ta, tb = load(a), load(b)
    report: dict[str, Any] = {}
    for key in sorted(set(ta) | set(tb)):
        ma, mb = ta.get(key, []), tb.get(key, [])
        row: dict[str, Any] = {'count_a': len(ma), 'count_b': len(mb)}
        t = np.array([lt for lt, _ in ma]) / 60e9
        if ma and mb and ma[0][1].type == 'std_msgs/msg/Float64':
            va = np.array([m.msg.data for _, m in ma])
            vb = np.array([m.msg.data for _, m in mb])
            row.update(difference(t, va, vb, tol))
        report[key] = row
        fields = record_schema.RECORD_TOPICS.get(key)
        if fields and ma and mb:
            ra, rb = ([_values(m.msg, fields) for _, m in ms] for ms in (ma, mb))
            for name in fields:
                va = np.array([r.get(name, np.nan) for r in ra])
                vb = np.array([r.get(name, np.nan) for r in rb])
                report[f'{key}.{name}'] = {'count_a': len(ma), 'count_b': len(mb),
                                           **difference(t, va, vb, tol)}
    return report


def _values(msg: Any, fields: tuple[str, ...]) -> dict[str, float]:
    """A record's fields by name (none of a malformed one: every field then differs)."""
    try:
        return record_schema.parse_record(msg, fields)
    except ValueError:
        return {}
