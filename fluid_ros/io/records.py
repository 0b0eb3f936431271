"""Run records from a bag: the same series and metrics as the in-process simulator.

The ground truth of a run is the patient's per-period ``patient/step`` record (t_k, true
and measured BV, the delivered rate it integrated over [t_k, t_k + Δ], the bleed) plus its
``patient/session_end`` record, and each controller's ``controller/decision`` record
(command, status, compute time, plan fidelity): the typed records of
``io.record_schema``. They carry their own time stamps in sim minutes, so a report does
not depend on the order in which a recorder happened to receive topics.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros import graph
from fluid_ros.control.controller import FALLBACK, STATUS_CODE
from fluid_ros.io import bag
from fluid_ros.io.record_schema import (
    LEVEL_ERROR,
    RECORD_TOPICS,
    STATUS_NAME,
    parse_record,
)
from fluid_ros.run import factory, metrics

CONTROLLER_NODE = graph.CONTROLLER_NODE


@dataclass
class Record:
    """Per-step data of one loop."""

    namespace: str
    steps: list[dict[str, float]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    end: dict[str, float] = field(default_factory=dict)
    faults: list[tuple[float, str]] = field(default_factory=list)   # pump ERRORs: (t_min, why)
    # infusion_rate/command in the order received [mL/min]: the commands of an outside
    # controller that publishes no controller/decision records
    commands: list[float] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """True if the recording has the patient's session-end record."""
        return bool(self.end)

    def series(self) -> dict[str, np.ndarray]:
        """Same layout as ``sim.Run.series()``.

        Without a session-end record (a crash, a recovered bag) the series ends at the
        last recorded control instant: its true BV is the final point, and the period
        after it — whose outcome was never recorded — is left out.
        """
        st = sorted(self.steps, key=lambda s: s['t_min'])
        end = self.end
        if not end and st:
            end, st = {'t_min': st[-1]['t_min'], 'true_bv_ml': st[-1]['true_bv_ml']}, st[:-1]
        dec = {round(d['t_min'], 9): d for d in self.decisions or self._command_records(st)}
        t = [s['t_min'] for s in st]
        def per_step(key: str) -> np.ndarray:
            vals = [dec.get(round(s['t_min'], 9), {}).get(key, np.nan) for s in st]
            return np.array([v if isinstance(v, float) else np.nan for v in vals])
        command = per_step('command_ml_min')
        delivered = [s['delivered_ml_min'] for s in st]
        h = (t[1] - t[0]) if len(t) > 1 else 1.0
        infused = np.concatenate([[0.0], np.cumsum(np.asarray(delivered) * h)])
        return {'t_min': np.array(t + [end.get('t_min', t[-1] + h if t else 0.0)]),
                'true_bv_ml': np.array([s['true_bv_ml'] for s in st]
                                       + [end.get('true_bv_ml', np.nan)]),
                # NaN (left out of the record): the sensor gave no usable sample
                'measured_bv_ml': np.array([s.get('measured_bv_ml', np.nan) for s in st]),
                # the sample delivered in each period (NaN: none; bags before samples: none)
                'sample_time_min': np.array([s.get('sample_time_min', np.nan) for s in st]),
                'sample_value': np.array([s.get('sample_value', np.nan) for s in st]),
                'command_ml_min': np.array(command, dtype=float),
                'delivered_ml_min': np.array(delivered),
                'infused_ml': infused,
                'hemorrhage_ml_min': np.array([s['hemorrhage_ml_min'] for s in st]),
                'estimate_bv_ml': per_step('estimate_bv_ml'),
                'estimate_loss_ml_min': per_step('estimate_loss_ml_min'),
                'status_code': np.array([STATUS_CODE.get(dec.get(round(s['t_min'], 9), {})
                                                         .get('status'), 2.0) for s in st]),
                'fault_t_min': np.array(sorted(t for t, _ in self.faults))}

    def _command_records(self, steps: list[dict[str, float]]) -> list[dict[str, Any]]:
        """Decision records from the bare commands, in the order received (status ok).

        The contract's one command per sample (msg_docs/controller_contract.md). Not by log
        time: the recorder's sim clock may still read the last period when the command for
        the next arrives.
        """
        return [{'t_min': s['t_min'], 'command_ml_min': v, 'status': 'ok'}
                for s, v in zip(steps, self.commands)]

    def compute_times_s(self, key: str = 'compute_time_ms') -> list[float]:
        """Per-decision times [s]: the whole step, or ``solve_time_ms`` (the solver call)."""
        return [d[key] / 1e3 for d in self.decisions if isinstance(d.get(key), float)]


def from_bag(path: str | Path) -> dict[str, Record]:
    """Records per loop namespace, from its typed record topics.

    ``patient/step``, ``patient/session_end`` and ``controller/decision``
    (msg_docs/topics.md). Also filed per loop: its ``infusion_rate/command`` values in the
    order received (not those under ``foreign/``), and the pump's ERROR events from
    /diagnostics, in session time (a recorded ``session/start`` gives the session's t0).

    Parameters
    ----------
    path : str or Path
        The bag (a bag directory, or an MCAP file).

    Returns
    -------
    dict of str to Record
        Loop namespace → its records; loops with no step, session-end or decision record
        are left out.

    Raises
    ------
    BagError
        When the bag cannot be read (from `bag.read`), a record is malformed, or the bag has
        no fluid_ros record at all.
    """
    out: dict[str, Record] = {}
    faults: list[tuple[str, float, str]] = []
    t0: dict[str, float] = {}             # a session of several: its start on the sim clock
    for m in bag.read(path):
        if m.topic == graph.DIAGNOSTICS:
            faults += _pump_faults(m.msg)
            continue
        if _command(out, m) or _session_start(t0, m):
            continue
        ns, rel = _split(m.topic)
        fields = RECORD_TOPICS.get(rel)
        if fields is None or m.type not in (graph.F64A, graph.TOPIC_BY_NAME[rel].type_name):
            continue
        try:
            values = parse_record(m.msg, fields)
        except ValueError as exc:
            raise bag.BagError(f'{path}: {m.topic}: {exc}') from None
        rec = out.setdefault(ns, Record(ns))
        if rel == graph.STEP:
            rec.steps.append(values)
        elif rel == graph.SESSION_END:
            rec.end = values
        else:
            values['status'] = STATUS_NAME.get(values.get('status', 2.0), FALLBACK)
            rec.decisions.append(values)
    out = {ns: r for ns, r in out.items() if r.steps or r.end or r.decisions}
    if not out:
        raise bag.BagError(f'{path}: no fluid_ros step records ({graph.STEP}) in this bag')
    for ns, t, why in faults:
        if ns in out:     # in session time, as every record (run/sessions.py)
            out[ns].faults.append((round(t - t0.get(ns, 0.0), 6), why))
    return out


def _session_start(t0: dict[str, float], m: Any) -> bool:
    """File a loop's recorded ``session/start``: its t0 [min] (run/sessions.py)."""
    if not (m.topic.endswith('/' + graph.SESSION_START) and m.type == graph.STR):
        return False
    t0[m.topic[:-len(graph.SESSION_START) - 1].strip('/')] = _session_t0(m.msg.data)
    return True


def _session_t0(text: str) -> float:
    """t0 [min] of a recorded ``session/start`` (0 if unreadable: sim time as recorded)."""
    try:
        t0 = float(json.loads(text)['t0_min'])
    except (ValueError, KeyError, TypeError):
        return 0.0
    return t0 if math.isfinite(t0) else 0.0


def _command(out: dict[str, Record], m: Any) -> bool:
    """File a loop's ``infusion_rate/command`` (not a stranger's: those are ``foreign/``)."""
    if not (m.topic.endswith('/' + graph.COMMAND) and m.type == graph.F64) or \
            '/foreign/' in m.topic:
        return False
    ns = m.topic[:-len(graph.COMMAND) - 1].strip('/')
    out.setdefault(ns, Record(ns)).commands.append(float(m.msg.data))
    return True


def _pump_faults(msg: Any) -> list[tuple[str, float, str]]:
    """(loop, sim t [min], message) of the pump's ERROR events (its sim-clock stamp).

    Events only: a heartbeat (its ``events`` value) repeats the standing state.
    """
    t = (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) / 60.0
    out = []
    for st in msg.status:
        loop, _, rest = st.name.partition('/')
        level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
        heartbeat = any(kv.key == 'events' for kv in st.values)
        if rest.startswith(f'{graph.PUMP}:') and level == LEVEL_ERROR and not heartbeat:
            out.append((loop, round(t, 6), st.message))
    return out


def _split(topic: str) -> tuple[str, str]:
    """'/rhc/patient/step' → ('rhc', 'patient/step')."""
    for rel in RECORD_TOPICS:
        if topic.endswith('/' + rel):
            return topic[:-len(rel) - 1].strip('/'), rel
    return '', ''


def summary(rec: Record, params: Mapping[str, Any]) -> dict[str, Any]:
    """Metrics of one loop, as ``sim.summary`` computes them.

    Parameters
    ----------
    rec : Record
        The loop's records.
    params : Mapping
        The run's effective parameters (flat ``section.name`` keys): the target, the pump's
        bounds and the volume cap.

    Returns
    -------
    dict
        The metrics of ``metrics.compute``, and ``status_counts`` (decisions per status),
        ``plan_fidelity_ml`` (the worst plan fidelity [mL], only when a decision has one),
        ``steps_recorded`` and ``complete`` (whether the session-end record is there).
    """
    s = rec.series()
    out = metrics.compute(s['t_min'], s['true_bv_ml'], s['delivered_ml_min'], s['infused_ml'],
                          params['scenario.target_bv_ml'], params['pump.u_min_ml_min'],
                          factory.delivery_bound_ml_min(params), factory.volume_cap(params),
                          rec.compute_times_s(), rec.compute_times_s('solve_time_ms'),
                          s['hemorrhage_ml_min'], s['command_ml_min'])
    statuses = [d.get('status') for d in rec.decisions]
    out['status_counts'] = {k: statuses.count(k) for k in sorted(set(statuses))}
    fid = [d['plan_fidelity_ml'] for d in rec.decisions if 'plan_fidelity_ml' in d]
    if fid:
        out['plan_fidelity_ml'] = float(max(fid))
    out['steps_recorded'] = len(rec.steps)
    out['complete'] = rec.complete
    return out


