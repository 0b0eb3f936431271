"""Run records from a bag: the same series and metrics as the in-process simulator.

The ground truth of a run is the patient's per-period ``step`` diagnostic (t_k,
true and measured BV, the delivered rate it integrated over [t_k, t_k + Δ], the
pump's reported volume) plus its ``session end`` record, and each controller
``decision`` diagnostic (command, status, compute time, plan fidelity). They carry
their own time stamps in sim minutes, so a report does not depend on the order in
which a recorder happened to receive topics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros import graph
from fluid_ros.control.controller import DEGRADED, FALLBACK, STATUS_CODE, Decision
from fluid_ros.io import bag
from fluid_ros.run import factory, metrics

# DiagnosticStatus levels (diagnostic_msgs), here so the core needs no ROS import.
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
CONTROLLER_NODE = graph.CONTROLLER_NODE


# ----- the run's records: std_msgs/Float64MultiArray, one labelled dimension per field -----
# Each record is one flat array of float64; dimension i is labelled with field i's name
# (size 1, stride = fields left), so a bag is self-describing and Foxglove plots
# ``/rhc/patient/step.data[1]``. NaN: not available (e.g. no plan, no measurement).
STEP_FIELDS = ('t_min', 'true_bv_ml', 'measured_bv_ml', 'delivered_ml_min',
               'hemorrhage_ml_min')
END_FIELDS = ('t_min', 'true_bv_ml', 'infused_ml', 'session_wall_s', 'exit_code')
DECISION_FIELDS = ('t_min', 'command_ml_min', 'status', 'compute_time_ms', 'measurement_ml',
                   'accepted', 'estimate_bv_ml', 'estimate_loss_ml_min', 'urgent',
                   'plan_fidelity_ml', 'solve_time_ms')
ESTIMATE_FIELDS = ('t_min', 'estimate_bv_ml', 'estimate_loss_ml_min')
STATUS_NAME = {v: k for k, v in STATUS_CODE.items()}

Layout = list[tuple[str, int, int]]


def record_array(fields: tuple[str, ...], values: Mapping[str, Any]) -> tuple[Layout, list[float]]:
    """(dims, data) of one record: a float per field, NaN for a missing or None value."""
    dims = [(name, 1, len(fields) - i) for i, name in enumerate(fields)]
    return dims, [_float(values.get(name)) for name in fields]


def _float(v: Any) -> float:
    return float('nan') if v is None else float(v)


def parse_array(labels: list[str], data: Any, fields: tuple[str, ...]) -> dict[str, float]:
    """A record's fields by label; NaN (not available) left out. ValueError if malformed."""
    data = [float(x) for x in data]
    if len(labels) != len(data) or labels[:len(fields)] != list(fields):
        raise ValueError(f'record layout {labels} does not match {list(fields)} '
                         f'({len(data)} values)')
    return {k: v for k, v in zip(labels, data) if not math.isnan(v)}


def step_array(t_min: float, true_bv_ml: float, measured_bv_ml: float,
               delivered_ml_min: float, hemorrhage_ml_min: float) -> tuple[Layout, list[float]]:
    """The patient's ``patient/step`` record."""
    return record_array(STEP_FIELDS, locals())


def end_array(t_min: float, true_bv_ml: float, infused_ml: float, session_wall_s: float,
              exit_code: int = 0) -> tuple[Layout, list[float]]:
    """The patient's ``patient/session_end`` record."""
    return record_array(END_FIELDS, locals())


def decision_array(dec: Decision, fidelity_ml: float | None) -> tuple[Layout, list[float]]:
    """A controller's ``controller/decision`` record."""
    return record_array(DECISION_FIELDS, {
        't_min': dec.t_min, 'command_ml_min': dec.rate_ml_min,
        'status': STATUS_CODE.get(dec.status, 2.0), 'compute_time_ms': dec.compute_time_s * 1e3,
        'measurement_ml': dec.measurement_ml, 'accepted': float(dec.measurement_accepted),
        'estimate_bv_ml': dec.estimate_bv_ml, 'estimate_loss_ml_min': dec.estimate_loss_ml_min,
        'urgent': float(dec.urgent), 'plan_fidelity_ml': fidelity_ml,
        'solve_time_ms': dec.plan.solve_time_s * 1e3 if dec.plan is not None else None})


def decision_event(dec: Decision) -> tuple[int, str] | None:
    """(level, message) of the health event a decision raises: None if it gives no reason."""
    if not dec.reasons:
        return None
    level = {DEGRADED: LEVEL_WARN, FALLBACK: LEVEL_ERROR}.get(dec.status, LEVEL_OK)
    return level, f'{dec.status} at t={dec.t_min:g} min: ' + '; '.join(dec.reasons)


def estimate_array(dec: Decision) -> tuple[Layout, list[float]] | None:
    """``controller/estimate``: [t_min, estimate_bv_ml, estimate_loss_ml_min].

    None for a decision without an estimate (the PID on measured BV).
    """
    if dec.estimate_bv_ml is None:
        return None
    return record_array(ESTIMATE_FIELDS, {'t_min': dec.t_min, 'estimate_bv_ml': dec.estimate_bv_ml,
                                          'estimate_loss_ml_min': dec.estimate_loss_ml_min})


def plan_array(plan: Any, samples_per_min: int = 1) -> tuple[list[tuple[str, int, int]],
                                                             list[float]]:
    """``controller/plan`` layout: dims and data [t0_min, dt_min, n, u_1..u_n, bv_1..bv_n]."""
    n = max(2, int(round(plan.horizon_min * samples_per_min)) + 1)
    dt = plan.horizon_min / (n - 1)
    t = plan.t0_min + dt * np.arange(n)
    dims = [('header', 3, 3 + 2 * n), ('u_ml_min', n, n), ('bv_pred_ml', n, n)]
    data = [plan.t0_min, dt, float(n), *map(float, plan.u_ml_min(t)), *map(float, plan.bv_ml(t))]
    return dims, data


@dataclass
class Record:
    """Per-step data of one loop."""

    namespace: str
    steps: list[dict[str, float]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    end: dict[str, float] = field(default_factory=dict)
    faults: list[tuple[float, str]] = field(default_factory=list)   # pump ERRORs: (t_min, why)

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
        dec = {round(d['t_min'], 9): d for d in self.decisions}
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
                'measured_bv_ml': np.array([s['measured_bv_ml'] for s in st]),
                'command_ml_min': np.array(command, dtype=float),
                'delivered_ml_min': np.array(delivered),
                'infused_ml': infused,
                'hemorrhage_ml_min': np.array([s['hemorrhage_ml_min'] for s in st]),
                'estimate_bv_ml': per_step('estimate_bv_ml'),
                'estimate_loss_ml_min': per_step('estimate_loss_ml_min'),
                'status_code': np.array([STATUS_CODE.get(dec.get(round(s['t_min'], 9), {})
                                                         .get('status'), 2.0) for s in st]),
                'fault_t_min': np.array(sorted(t for t, _ in self.faults))}

    def compute_times_s(self, key: str = 'compute_time_ms') -> list[float]:
        """Per-decision times [s]: the whole step, or ``solve_time_ms`` (the solver call)."""
        return [d[key] / 1e3 for d in self.decisions if isinstance(d.get(key), float)]


RECORD_TOPICS = {graph.STEP: STEP_FIELDS, graph.SESSION_END: END_FIELDS,
                 graph.DECISION: DECISION_FIELDS}


def from_bag(path: str | Path) -> dict[str, Record]:
    """Records per loop namespace, from its typed record topics.

    ``patient/step``, ``patient/session_end`` and ``controller/decision``
    (msg_docs/topics.md).
    """
    out: dict[str, Record] = {}
    faults: list[tuple[str, float, str]] = []
    for m in bag.read(path):
        if m.topic == graph.DIAGNOSTICS:
            faults += _pump_faults(m.msg)
            continue
        ns, rel = _split(m.topic)
        fields = RECORD_TOPICS.get(rel)
        if fields is None or m.type != graph.F64A:
            continue
        try:
            values = parse_array([d.label for d in m.msg.layout.dim], m.msg.data, fields)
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
    if not out:
        raise bag.BagError(f'{path}: no fluid_ros step records ({graph.STEP}) in this bag')
    for ns, t, why in faults:
        if ns in out:
            out[ns].faults.append((t, why))
    return out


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
    """Metrics of one loop, as ``sim.summary`` computes them."""
    s = rec.series()
    out = metrics.compute(s['t_min'], s['true_bv_ml'], s['delivered_ml_min'], s['infused_ml'],
                          params['scenario.target_bv_ml'], params['pump.u_min_ml_min'],
                          params['pump.u_max_ml_min'], factory.volume_cap(params),
                          rec.compute_times_s(), rec.compute_times_s('solve_time_ms'))
    statuses = [d.get('status') for d in rec.decisions]
    out['status_counts'] = {k: statuses.count(k) for k in sorted(set(statuses))}
    fid = [d['plan_fidelity_ml'] for d in rec.decisions if 'plan_fidelity_ml' in d]
    if fid:
        out['plan_fidelity_ml'] = float(max(fid))
    out['steps_recorded'] = len(rec.steps)
    out['complete'] = rec.complete
    return out


def params_record(params: Mapping[str, Any]) -> dict[str, str]:
    """The ``fluid_ros`` MCAP metadata record: the run's effective parameters."""
    from fluid_ros.run import scenarios
    return {'parameters_yaml': scenarios.render_yaml(scenarios.validate(dict(params)))}


def params_from_bag(path: str | Path) -> dict[str, Any] | None:
    """Parameters embedded in a bag (None if it has none)."""
    import yaml

    from fluid_ros.run import scenarios
    recs = bag.records_of(path, 'fluid_ros')
    if not recs or 'parameters_yaml' not in recs[0]:
        return None
    doc = yaml.safe_load(recs[0]['parameters_yaml'])
    return scenarios.validate(scenarios.flatten(doc['/**']['ros__parameters']))


def write_run_bag(run: Any, params: Mapping[str, Any], path: str | Path,
                  namespace: str) -> Path:
    """Record an in-process ``sim.Run`` as the graph's recorder would (same topics, records).

    Serialised with rosbags' ROS 2 Kilted typestore (byte-identical CDR to rclpy's);
    log times are sim time, t = 0 at the session start.
    """
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_KILTED)
    T = ts.types
    f64, mlt = graph.F64, graph.F64A
    ns = '/' + namespace.strip('/')
    topics = {t.name: f'{ns}/{t.name}' for t in graph.TOPICS
              if t.name not in (graph.TARGET, graph.DIAGNOSTICS)}
    w = bag.BagWriter(Path(path))
    for k, name in topics.items():
        tname = graph.TOPIC_BY_NAME[k].type_name
        w.add_topic(name, tname, bag.QOS_DATA)
    w.add_record('fluid_ros', params_record(params))

    def put(key: str, value: float, t_ns: int) -> None:
        w.write(topics[key], ts.serialize_cdr(T[f64](data=float(value)), f64), t_ns)

    def put_array(key: str, dims_data: tuple[list[tuple[str, int, int]], list[float]],
                  t_ns: int) -> None:
        dims, data = dims_data
        layout = T['std_msgs/msg/MultiArrayLayout'](dim=[
            T['std_msgs/msg/MultiArrayDimension'](label=lb, size=n, stride=s)
            for lb, n, s in dims], data_offset=0)
        w.write(topics[key], ts.serialize_cdr(T[mlt](layout=layout, data=np.array(data)), mlt),
                t_ns)

    for st, dec in zip(run.steps, run.decisions):
        t_ns = int(round(st.t_min * 60e9))
        put('patient/blood_volume_true', st.true_bv_ml, t_ns)
        put('patient/blood_volume', st.measured_bv_ml, t_ns)
        put('patient/hemorrhage_rate', st.hemorrhage_ml_min, t_ns)
        put('infusion_rate/command', dec.rate_ml_min, t_ns)
        fidelity = None
        if dec.plan is not None:
            put_array('controller/plan', plan_array(dec.plan), t_ns)
            fidelity = dec.plan.fidelity_ml()
        est = estimate_array(dec)
        if est is not None:
            put_array('controller/estimate', est, t_ns)
        put_array(graph.DECISION, decision_array(dec, fidelity), t_ns)
        put('pump/infused_volume', st.infused_ml, t_ns)
        put('pump/infusion_rate', st.delivered_ml_min, t_ns)
        put_array(graph.STEP, step_array(st.t_min, st.true_bv_ml, st.measured_bv_ml,
                                         st.delivered_ml_min, st.hemorrhage_ml_min), t_ns)
    t_end = int(round(run.final_t_min * 60e9))
    put('patient/blood_volume_true', run.final_true_bv_ml, t_end)
    put_array(graph.SESSION_END, end_array(run.final_t_min, run.final_true_bv_ml,
                                           run.steps[-1].infused_ml if run.steps else 0.0,
                                           0.0), t_end)
    w.close()
    return Path(path)
