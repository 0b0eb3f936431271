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

from fluid_ros import assembly, bag, graph, metrics
from fluid_ros.control import DEGRADED, FALLBACK, Decision

# DiagnosticStatus levels (diagnostic_msgs), here so the core needs no ROS import.
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
CONTROLLER_NODE = graph.CONTROLLER_NODE


def step_values(t_min: float, true_bv_ml: float, measured_bv_ml: float,
                delivered_ml_min: float, hemorrhage_ml_min: float) -> dict[str, str]:
    """KeyValues of the patient's ``step`` record (exact float round trip)."""
    return {'t_min': f'{t_min:.9g}', 'true_bv_ml': repr(float(true_bv_ml)),
            'measured_bv_ml': repr(float(measured_bv_ml)),
            'delivered_ml_min': repr(float(delivered_ml_min)),
            'hemorrhage_ml_min': repr(float(hemorrhage_ml_min))}


def end_values(t_min: float, true_bv_ml: float, infused_ml: float,
               session_wall_s: float) -> dict[str, str]:
    """KeyValues of the patient's ``session end`` record."""
    return {'t_min': f'{t_min:.9g}', 'true_bv_ml': repr(float(true_bv_ml)),
            'infused_ml': repr(float(infused_ml)), 'session_wall_s': f'{session_wall_s:.6f}'}


def decision_record(dec: Decision, fidelity_ml: float | None) -> tuple[int, str, dict[str, str]]:
    """(level, message, KeyValues) of a controller ``decision`` record."""
    values = {'t_min': f'{dec.t_min:.9g}', 'command_ml_min': repr(float(dec.rate_ml_min)),
              'status': dec.status, 'compute_time_ms': repr(dec.compute_time_s * 1e3),
              'measurement_ml': repr(dec.measurement_ml),
              'accepted': str(dec.measurement_accepted),
              'estimate_bv_ml': repr(dec.estimate_bv_ml),
              'estimate_loss_ml_min': repr(dec.estimate_loss_ml_min),
              'urgent': str(dec.urgent)}
    if fidelity_ml is not None:
        values['plan_fidelity_ml'] = repr(float(fidelity_ml))
    if dec.plan is not None:
        values['solve_time_ms'] = repr(dec.plan.solve_time_s * 1e3)
    level = {DEGRADED: LEVEL_WARN, FALLBACK: LEVEL_ERROR}.get(dec.status, LEVEL_OK)
    message = 'decision' + (': ' + '; '.join(dec.reasons) if dec.reasons else '')
    return level, message, values


def estimate_array(dec: Decision) -> tuple[list[tuple[str, int, int]], list[float]] | None:
    """``controller/estimate`` layout: [t_min, estimate_bv_ml, estimate_loss_ml_min].

    None for a decision without an estimate (the PID on measured BV).
    """
    if dec.estimate_bv_ml is None:
        return None
    loss = dec.estimate_loss_ml_min
    return ([('t_min', 1, 3), ('estimate_bv_ml', 1, 2), ('estimate_loss_ml_min', 1, 1)],
            [float(dec.t_min), float(dec.estimate_bv_ml),
             float('nan') if loss is None else float(loss)])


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
                'estimate_loss_ml_min': per_step('estimate_loss_ml_min')}

    def compute_times_s(self, key: str = 'compute_time_ms') -> list[float]:
        """Per-decision times [s]: the whole step, or ``solve_time_ms`` (the solver call)."""
        return [d[key] / 1e3 for d in self.decisions if isinstance(d.get(key), float)]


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
            elif node in graph.CONTROLLER_NODES and st.message.startswith('decision'):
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
    from fluid_ros import scenarios
    return {'parameters_yaml': scenarios.render_yaml(scenarios.validate(dict(params)))}


def params_from_bag(path: str | Path) -> dict[str, Any] | None:
    """Parameters embedded in a bag (None if it has none)."""
    import yaml

    from fluid_ros import scenarios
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
    f64, diag_t = 'std_msgs/msg/Float64', 'diagnostic_msgs/msg/DiagnosticArray'
    mlt = 'std_msgs/msg/Float64MultiArray'
    ns = '/' + namespace.strip('/')
    topics = {k: f'{ns}/{k}' for k in ('patient/blood_volume', 'patient/blood_volume_true',
                                       'patient/hemorrhage_rate', 'infusion_rate/command',
                                       'pump/infusion_rate', 'pump/infused_volume',
                                       'controller/plan', 'controller/estimate')}
    w = bag.BagWriter(Path(path))
    for k, name in topics.items():
        w.add_topic(name, mlt if k.startswith('controller/') else f64, bag.QOS_DATA)
    w.add_topic('/diagnostics', diag_t, bag.QOS_DIAG)
    w.add_record('fluid_ros', params_record(params))

    def stamp(t_ns: int) -> Any:
        return T['builtin_interfaces/msg/Time'](sec=t_ns // 10**9, nanosec=t_ns % 10**9)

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

    def diag(node: str, level: int, message: str, values: dict[str, str], t_ns: int) -> None:
        st = T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=level, name=f'{ns.strip("/")}/{node}', message=message[:500],
            hardware_id=f'{ns}/{node}',
            values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in values.items()])
        hdr = T['std_msgs/msg/Header'](stamp=stamp(t_ns), frame_id='')
        w.write('/diagnostics', ts.serialize_cdr(T[diag_t](header=hdr, status=[st]), diag_t),
                t_ns)

    node = CONTROLLER_NODE.get(run.controller, run.controller)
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
        level, message, values = decision_record(dec, fidelity)
        diag(node, level, message, values, t_ns)
        put('pump/infused_volume', st.infused_ml, t_ns)
        put('pump/infusion_rate', st.delivered_ml_min, t_ns)
        diag('patient', LEVEL_OK, 'step', step_values(st.t_min, st.true_bv_ml, st.measured_bv_ml,
                                                      st.delivered_ml_min,
                                                      st.hemorrhage_ml_min), t_ns)
    t_end = int(round(run.final_t_min * 60e9))
    put('patient/blood_volume_true', run.final_true_bv_ml, t_end)
    diag('patient', LEVEL_OK, 'session end',
         end_values(run.final_t_min, run.final_true_bv_ml,
                    run.steps[-1].infused_ml if run.steps else 0.0, 0.0), t_end)
    w.close()
    return Path(path)
