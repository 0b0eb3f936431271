"""Bags of in-process runs, and the run's parameters embedded in any bag.

``write_run_bag`` records a ``run.sim`` run in the graph's format (the same topics,
types, QoS and typed records as a recorder would), so ``report``, ``compare`` and
``redrive`` treat both alike; ``params_record`` / ``params_from_bag`` embed and read back
the effective parameters (an MCAP metadata record), which makes a bag self-describing.
May import ``io.bag``, ``io.record_schema``, ``graph`` and the core.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fluid_ros import graph
from fluid_ros.io import bag
from fluid_ros.io.record_schema import (
    decision_record,
    end_record,
    estimate_record,
    plan_record,
    sample_record,
    step_record,
)
from fluid_ros.run import scenarios, schema


def params_record(params: Mapping[str, Any]) -> dict[str, str]:
    """The ``fluid_ros`` MCAP metadata record: the run's effective parameters.

    Parameters
    ----------
    params : Mapping
        The run's parameters (flat ``section.name`` keys); validated, defaults filled in.

    Returns
    -------
    dict of str to str
        ``{'parameters_yaml': ...}``: the whole parameter set as ROS 2 parameter YAML.

    Raises
    ------
    ParameterError
        When ``params`` do not validate (from ``schema.validate``).
    """
    return {'parameters_yaml': scenarios.render_yaml(schema.validate(dict(params)))}


def params_from_bag(path: str | Path) -> dict[str, Any] | None:
    """Parameters embedded in a bag (None if it has none).

    Parameters
    ----------
    path : str or Path
        The bag (a bag directory, or an MCAP file).

    Returns
    -------
    dict or None
        The validated parameters (flat ``section.name`` keys) of its first ``fluid_ros``
        record; None if the bag has no such record, or it has no ``parameters_yaml``.

    Raises
    ------
    BagError
        When the bag cannot be read (from `bag.records_of`).
    ParameterError
        When the embedded parameters do not validate (from ``schema.validate``).
    """
    import yaml

    recs = bag.records_of(path, 'fluid_ros')
    if not recs or 'parameters_yaml' not in recs[0]:
        return None
    doc = yaml.safe_load(recs[0]['parameters_yaml'])
    return schema.validate(schema.flatten(doc['/**']['ros__parameters']))


def write_run_bag(run: Any, params: Mapping[str, Any], path: str | Path,
                  namespace: str) -> Path:
    """Record an in-process ``sim.Run`` as the graph's recorder would (same topics, records).

    Serialised with rosbags' ROS 2 Kilted typestore and our messages (``bag.typestore``:
    byte-identical CDR to rclpy's); log times are sim time, t = 0 at the session start.

    Parameters
    ----------
    run : sim.Run
        The run to record.
    params : Mapping
        Its effective parameters (flat ``section.name`` keys): which topics exist, and the
        ``fluid_ros`` record embedded in the bag.
    path : str or Path
        The new bag directory (must not exist, or be empty).
    namespace : str
        The loop's namespace (``rhc``; leading and trailing '/' are ignored).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    BagError
        When ``path`` exists and is not empty, or the bag cannot be written.
    ParameterError
        When ``params`` do not validate (from ``schema.validate``).
    """
    # Long (56 lines) on purpose: one message per topic per period, in the order a recorder
    # receives them; the two writers are closures over the bag.
    ts = bag.typestore()
    T = ts.types
    f64 = graph.F64
    ns = '/' + namespace.strip('/')
    unused = {graph.TARGET, graph.DIAGNOSTICS} | graph.unused_topics(params)
    topics = {t.name: f'{ns}/{t.name}' for t in graph.TOPICS if t.name not in unused}
    w = bag.BagWriter(Path(path))
    for k, name in topics.items():
        tname = graph.TOPIC_BY_NAME[k].type_name
        w.add_topic(name, tname, bag.QOS_DATA)
    w.add_record('fluid_ros', params_record(params))

    def put(key: str, value: float, t_ns: int) -> None:
        w.write(topics[key], ts.serialize_cdr(T[f64](data=float(value)), f64), t_ns)

    def put_record(key: str, values: dict[str, Any], t_ns: int) -> None:
        tname = graph.TOPIC_BY_NAME[key].type_name
        fields = {k: np.array(v, dtype=np.float64) if isinstance(v, list) else v
                  for k, v in values.items()}          # rosbags: a float64[] is an array
        w.write(topics[key], ts.serialize_cdr(T[tname](**fields), tname), t_ns)

    for st, dec in zip(run.steps, run.decisions):
        t_ns = int(round(st.t_min * 60e9))
        put('patient/blood_volume_true', st.true_bv_ml, t_ns)
        if graph.MEASURED_BV in topics:
            put(graph.MEASURED_BV, st.measured_bv_ml, t_ns)
        if graph.SAMPLE in topics:
            put_record(graph.SAMPLE, sample_record(st.t_min, st.outputs.get('sample_time_min'),
                                                   st.outputs.get('sample_value')), t_ns)
        put('patient/hemorrhage_rate', st.hemorrhage_ml_min, t_ns)
        put('infusion_rate/command', dec.rate_ml_min, t_ns)
        fidelity = None
        if dec.plan is not None:
            put_record(graph.PLAN, plan_record(dec.plan), t_ns)
            fidelity = dec.plan.fidelity_ml()
        est = estimate_record(dec)
        if est is not None:
            put_record(graph.ESTIMATE, est, t_ns)
        put_record(graph.DECISION, decision_record(dec, fidelity), t_ns)
        put('pump/infused_volume', st.infused_ml, t_ns)
        put('pump/infusion_rate', st.delivered_ml_min, t_ns)
        put_record(graph.STEP, step_record(st.t_min, st.true_bv_ml, st.measured_bv_ml,
                                           st.delivered_ml_min, st.hemorrhage_ml_min,
                                           st.outputs), t_ns)
    t_end = int(round(run.final_t_min * 60e9))
    infused_ml = run.steps[-1].infused_ml if run.steps else 0.0
    put('patient/blood_volume_true', run.final_true_bv_ml, t_end)
    put_record(graph.SESSION_END, end_record(run.final_t_min, run.final_true_bv_ml, infused_ml,
                                             0.0), t_end)
    # the pump stops at the session end and reports it, as the graph's pump does
    put('pump/infused_volume', infused_ml, t_end)
    put('pump/infusion_rate', 0.0, t_end)
    w.close()
    return Path(path)
