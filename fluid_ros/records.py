"""Run records from a bag: the same series and metrics as the in-process simulator.

The ground truth of a run is the patient's per-period ``step`` diagnostic (t_k,
true and measured BV, the delivered rate it integrated over [t_k, t_k + Δ], the
pump's reported volume) plus its ``session end`` record, and each controller
``decision`` diagnostic (command, status, compute time, plan fidelity). They carry
their own time stamps in sim minutes, so a report does not depend on the order in
which a recorder happened to receive topics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros import assembly, bag, metrics


@dataclass
class Record:
    """Per-step data of one loop."""

    namespace: str
    steps: list[dict[str, float]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    end: dict[str, float] = field(default_factory=dict)

    def series(self) -> dict[str, np.ndarray]:
        """Same layout as ``sim.Run.series()``."""
        st = sorted(self.steps, key=lambda s: s['t_min'])
        dec = {round(d['t_min'], 9): d for d in self.decisions}
        t = [s['t_min'] for s in st]
        command = [dec.get(round(s['t_min'], 9), {}).get('command_ml_min', np.nan) for s in st]
        delivered = [s['delivered_ml_min'] for s in st]
        h = (t[1] - t[0]) if len(t) > 1 else 1.0
        infused = np.concatenate([[0.0], np.cumsum(np.asarray(delivered) * h)])
        return {'t_min': np.array(t + [self.end.get('t_min', t[-1] + h if t else 0.0)]),
                'true_bv_ml': np.array([s['true_bv_ml'] for s in st]
                                       + [self.end.get('true_bv_ml', np.nan)]),
                'measured_bv_ml': np.array([s['measured_bv_ml'] for s in st]),
                'command_ml_min': np.array(command, dtype=float),
                'delivered_ml_min': np.array(delivered),
                'infused_ml': infused}

    def compute_times_s(self) -> list[float]:
        return [d['compute_time_ms'] / 1e3 for d in self.decisions if 'compute_time_ms' in d]


def _num(v: str) -> Any:
    try:
        return float(v)
    except ValueError:
        return v


def from_bag(path: str | Path) -> dict[str, Record]:
    """Records per loop namespace found in the bag's /diagnostics."""
    out: dict[str, Record] = {}
    for m in bag.read(path, topics={'/diagnostics'}):
        for st in m.msg.status:
            ns, _, node = st.name.rpartition('/')
            values = {kv.key: _num(kv.value) for kv in st.values}
            rec = out.setdefault(ns, Record(ns))
            if node == 'patient' and st.message == 'step':
                rec.steps.append(values)
            elif node == 'patient' and st.message == 'session end':
                rec.end = values
            elif node in ('controller', 'pid_controller') and st.message.startswith('decision'):
                values['status'] = values.get('status', '')
                rec.decisions.append(values)
    if not out:
        raise bag.BagError(f'{path}: no fluid_ros step records (/diagnostics) in this bag')
    return out


def summary(rec: Record, params: Mapping[str, Any]) -> dict[str, Any]:
    """Metrics of one loop, as ``sim.summary`` computes them."""
    s = rec.series()
    out = metrics.compute(s['t_min'], s['true_bv_ml'], s['delivered_ml_min'], s['infused_ml'],
                          params['scenario.target_bv_ml'], params['pump.u_min_ml_min'],
                          params['pump.u_max_ml_min'], assembly.volume_cap(params),
                          rec.compute_times_s())
    statuses = [d.get('status') for d in rec.decisions]
    out['status_counts'] = {k: statuses.count(k) for k in sorted(set(statuses))}
    fid = [d['plan_fidelity_ml'] for d in rec.decisions if 'plan_fidelity_ml' in d]
    if fid:
        out['plan_fidelity_ml'] = float(max(fid))
    out['steps_recorded'] = len(rec.steps)
    return out
