"""Re-drive a controller from a recording (open loop) and compare recordings.

``redrive``: feed the recorded measurement stream of a bag into a freshly built
controller and record the commands it would have given — to check a new controller
version against a recorded HIL session. Before each step the controller is told the
rate that was *actually delivered* over the previous period, exactly as in the loop
(its observer predicts with what the patient received, not with what it asked for).

``compare``: per-topic differences between two bags (topics matched by their name
below the loop namespace): counts, max and RMS difference, first divergence time; the
typed records (``patient/step``, ``controller/decision``, …) field by field
(``controller/decision.command_ml_min``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros.io import bag, records
from fluid_ros.run import factory


def redrive(src: str | Path, controller: str, params: Mapping[str, Any],
            out_bag: str | Path) -> dict[str, Any]:
    """Run ``controller`` open loop on ``src``'s measurements; write ``out_bag``."""
    from fluid_ros.run.sim import Run, Step
    recs = records.from_bag(src)
    if len(recs) != 1:
        raise bag.BagError(f'{src}: expected one loop, found {sorted(recs)}')
    rec = next(iter(recs.values()))
    s = rec.series()
    ctrl = factory.controller(controller, params)
    run = Run(controller, describe=ctrl.describe())
    n = s['measured_bv_ml'].size
    for k in range(n):
        z = float(s['measured_bv_ml'][k])
        applied = float(s['delivered_ml_min'][k - 1]) if k else None
        dec = ctrl.step(float(s['t_min'][k]), z, float(s['infused_ml'][k]),
                        applied_rate_ml_min=applied)
        run.decisions.append(dec)
        run.steps.append(Step(float(s['t_min'][k]), float(s['true_bv_ml'][k]), z,
                              dec.rate_ml_min, float(s['delivered_ml_min'][k]),
                              float(s['infused_ml'][k + 1]), 0.0, dec.status,
                              dec.compute_time_s))
    run.final_t_min, run.final_true_bv_ml = float(s['t_min'][-1]), float(s['true_bv_ml'][-1])
    records.write_run_bag(run, params, out_bag, controller)
    new = np.array([d.rate_ml_min for d in run.decisions])
    return {'controller': controller, 'steps': n,
            **difference(s['t_min'][:n], s['command_ml_min'][:n], new)}


def difference(t_min: np.ndarray, a: np.ndarray, b: np.ndarray,
               tol: float = 1e-9) -> dict[str, Any]:
    """max/RMS of b − a and the first time they differ by more than ``tol``."""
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
    """Per-topic comparison of two bags (Float64 topics by value, records per field, in order)."""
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
        fields = records.RECORD_TOPICS.get(key)
        if fields and ma and mb:
            for i, name in enumerate(fields):
                va = np.array([_field(m.msg, i) for _, m in ma])
                vb = np.array([_field(m.msg, i) for _, m in mb])
                report[f'{key}.{name}'] = {'count_a': len(ma), 'count_b': len(mb),
                                           **difference(t, va, vb, tol)}
    return report


def _field(msg: Any, i: int) -> float:
    """Field i of a record (NaN where the record is shorter, e.g. a malformed one)."""
    return float(msg.data[i]) if i < len(msg.data) else float('nan')
