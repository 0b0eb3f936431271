"""The run's records: fluid_ros_interfaces messages, one named field per value.

Each record topic carries one message of our package (``graph.*_MSG``; the .msg files in
``fluid_ros_interfaces/msg`` and msg_docs/topics.md document the fields): every value has its
own field, named with its unit, NaN where it is not available (no plan, no measurement). The
``*_record`` functions make a record's field values as a dict; the nodes build the message
from it, ``io.run_bag`` serialises the same dict without rclpy. ``parse_record`` reads a
record back by field name, from such a message or from a bag recorded before the package
existed, when a record was a std_msgs/Float64MultiArray with one labelled dimension per
field (``parse_array``). May import ``graph`` (topics, types), ``control`` (decisions) and
``patient`` (the family outputs).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from fluid_ros import graph
from fluid_ros.control.controller import (
    DEGRADED,
    FALLBACK,
    OK,
    STATUS_CODE,
    Decision,
    decision_flags,
)
from fluid_ros.patient.family import OUTPUTS

# DiagnosticStatus levels (diagnostic_msgs), here so the core needs no ROS import.
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
# a decision's status as a health level (the controller node's heartbeat and its events)
STATUS_LEVEL = {OK: LEVEL_OK, DEGRADED: LEVEL_WARN, FALLBACK: LEVEL_ERROR}


# ----- the records' fields, in the order of their .msg files -----
# Bags recorded before fluid_ros_interfaces hold each record as a std_msgs/Float64MultiArray:
# dim[i] (size 1) is labelled with field i's name, then a last dim ``fields`` (size n) runs over
# the n values; bags older still have only the n named dims. Both are read by label.
FIELDS_DIM = 'fields'
# patient/step: the period's values, the family's outputs, then the sample delivered in the
# period: when it was taken [min] and its value (in the sensor's unit, sensor.KINDS; NaN: none
# delivered, or a dropout)
STEP_FIELDS = ('t_min', 'true_bv_ml', 'measured_bv_ml', 'delivered_ml_min',
               'hemorrhage_ml_min', *(f for f in OUTPUTS if f != 'true_bv_ml'),
               'sample_time_min', 'sample_value')
# the fields of records recorded before a record grew, still read (their fields a prefix)
OLDER_LAYOUTS: dict[tuple[str, ...], tuple[tuple[str, ...], ...]] = {
    STEP_FIELDS: (STEP_FIELDS[:5], STEP_FIELDS[:-2])}


# patient/sample: the control instant it is delivered at, when it was taken (NaN: no new
# sample this period), its value in the sensor's unit (NaN: a dropout)
SAMPLE_FIELDS = ('t_min', 'sample_time_min', 'value')


# controller/decision's last fields: control.controller.decision_flags
DECISION_FLAGS = ('solver_failed', 'backup_solve', 'sample_lost')
END_FIELDS = ('t_min', 'true_bv_ml', 'infused_ml', 'session_wall_s', 'exit_code')


DECISION_FIELDS = ('t_min', 'command_ml_min', 'status', 'compute_time_ms', 'measurement_ml',
                   'accepted', 'estimate_bv_ml', 'estimate_loss_ml_min', 'urgent',
                   'plan_fidelity_ml', 'solve_time_ms', *DECISION_FLAGS)
OLDER_LAYOUTS[DECISION_FIELDS] = (DECISION_FIELDS[:-len(DECISION_FLAGS)],)


ESTIMATE_FIELDS = ('t_min', 'estimate_bv_ml', 'estimate_loss_ml_min')


STATUS_NAME = {v: k for k, v in STATUS_CODE.items()}

# controller/plan in a bag recorded before fluid_ros_interfaces: its parts in order
PLAN_PARTS = ('header', 'u_ml_min', 'bv_pred_ml')


# the fields the .msg files type bool or integer (every other one is float64)
BOOL_FIELDS = frozenset({'accepted', 'urgent', *DECISION_FLAGS})
INT_FIELDS = frozenset({'status', 'exit_code'})


def record(fields: tuple[str, ...], values: Mapping[str, Any]) -> dict[str, Any]:
    """A record's field values as its message types them: NaN for a missing float64.

    A missing (or None) bool field is False, a missing integer one 0.

    Parameters
    ----------
    fields : tuple of str
        The record's field names, in order (``STEP_FIELDS``, ...).
    values : Mapping
        Field name → value; names not in ``fields`` are ignored.

    Returns
    -------
    dict
        Each of ``fields`` → its value as bool, int or float.
    """
    out: dict[str, Any] = {}
    for name in fields:
        v = values.get(name)
        if name in BOOL_FIELDS:
            out[name] = bool(v)
        elif name in INT_FIELDS:
            out[name] = int(v or 0)
        else:
            out[name] = _float(v)
    return out


def _float(v: Any) -> float:
    return float('nan') if v is None else float(v)


def parse_record(msg: Any, fields: tuple[str, ...]) -> dict[str, float]:
    """A record's fields by name, as floats, NaN (not available) left out.

    Parameters
    ----------
    msg : Any
        Our message (rclpy's, rosbags' or mcap's decoded object alike), or a
        Float64MultiArray of a bag recorded before it (read by `parse_array`).
    fields : tuple of str
        The record's field names (``STEP_FIELDS``, ...).

    Returns
    -------
    dict of str to float
        Field name → value, the NaN ones left out.

    Raises
    ------
    ValueError
        If it lacks a field (or a field is not numeric), or a multi-array's layout does
        not match.
    """
    if hasattr(msg, 'layout'):
        return parse_array([d.label for d in msg.layout.dim], msg.data, fields)
    out = {}
    for name in fields:
        try:
            v = float(getattr(msg, name))
        except (AttributeError, TypeError, ValueError):
            raise ValueError(f'record has no numeric field {name!r} (fields: '
                             f'{list(fields)})') from None
        if not math.isnan(v):
            out[name] = v
    return out


def field_labels(labels: Sequence[str], n_values: int) -> list[str]:
    """The field names of an older bag's record, from its dimension labels.

    The multi-array layout ends in the ``fields`` dimension (n + 1 labels for n values); the
    oldest one had just the n names.

    Parameters
    ----------
    labels : sequence of str
        The multi-array's dimension labels.
    n_values : int
        The number of values in its data.

    Returns
    -------
    list of str
        The labels without a last ``fields`` dimension when there are n + 1 of them; the
        labels as they are otherwise.
    """
    names = list(labels)
    if len(names) == n_values + 1 and names[-1] == FIELDS_DIM:
        names.pop()
    return names


def parse_array(labels: Sequence[str], data: Any, fields: tuple[str, ...]) -> dict[str, float]:
    """An older bag's multi-array record by label; NaN left out. ValueError if malformed.

    Parameters
    ----------
    labels : sequence of str
        The multi-array's dimension labels (see `field_labels`).
    data : Any
        Its values (an iterable of numbers).
    fields : tuple of str
        The record's field names; the layouts of ``OLDER_LAYOUTS`` for them are accepted too.

    Returns
    -------
    dict of str to float
        Label → value, the NaN ones left out.

    Raises
    ------
    ValueError
        When the number of names and values differ, or the names do not begin with
        ``fields`` or one of its older layouts.
    """
    data = [float(x) for x in data]
    names = field_labels(labels, len(data))
    known = [list(fields), *(list(f) for f in OLDER_LAYOUTS.get(fields, ()))]
    if len(names) != len(data) or not any(names[:len(f)] == f for f in known):
        raise ValueError(f'record layout {list(labels)} does not match {list(fields)} '
                         f'({len(data)} values)')
    return {k: v for k, v in zip(names, data) if not math.isnan(v)}


def step_record(t_min: float, true_bv_ml: float, measured_bv_ml: float,
                delivered_ml_min: float, hemorrhage_ml_min: float,
                outputs: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The patient's ``patient/step`` record (PatientStep).

    The period's fields, then from ``outputs`` the family's outputs at t_k
    (``patient.family.OUTPUTS``) and the sample delivered in the period (``sample_time_min``,
    ``sample_value``): NaN where they have none.

    Parameters
    ----------
    t_min : float
        The control instant t_k [min].
    true_bv_ml : float
        The true blood volume [mL].
    measured_bv_ml : float
        The measured blood volume [mL].
    delivered_ml_min : float
        The rate the pump delivered [mL/min].
    hemorrhage_ml_min : float
        The hemorrhage rate [mL/min].
    outputs : Mapping of str to float, optional
        The family's outputs and the period's sample, by field name.

    Returns
    -------
    dict
        The ``STEP_FIELDS`` values (see `record`).
    """
    return record(STEP_FIELDS, {**(outputs or {}), 't_min': t_min, 'true_bv_ml': true_bv_ml,
                                'measured_bv_ml': measured_bv_ml,
                                'delivered_ml_min': delivered_ml_min,
                                'hemorrhage_ml_min': hemorrhage_ml_min})


def end_record(t_min: float, true_bv_ml: float, infused_ml: float, session_wall_s: float,
               exit_code: int = 0) -> dict[str, Any]:
    """The patient's ``patient/session_end`` record (SessionEnd).

    Parameters
    ----------
    t_min : float
        The session's end time [min].
    true_bv_ml : float
        The true blood volume there [mL].
    infused_ml : float
        The volume infused in the session [mL].
    session_wall_s : float
        The session's wall time [s].
    exit_code : int, default 0
        The session's exit code.

    Returns
    -------
    dict
        The ``END_FIELDS`` values (see `record`).
    """
    return record(END_FIELDS, locals())


def sample_record(t_min: float, sample_time_min: float | None,
                  value: float | None) -> dict[str, Any]:
    """``patient/sample`` (SensorSample): delivered at t_min, taken at sample_time_min.

    Parameters
    ----------
    t_min : float
        The control instant the sample is delivered at [min].
    sample_time_min : float or None
        When it was taken [min]; None (NaN): no new sample this period.
    value : float or None
        Its value, in the sensor's unit; None (NaN): a dropout.

    Returns
    -------
    dict
        The ``SAMPLE_FIELDS`` values (see `record`).
    """
    return record(SAMPLE_FIELDS, locals())


def decision_record(dec: Decision, fidelity_ml: float | None) -> dict[str, Any]:
    """A controller's ``controller/decision`` record (ControllerDecision).

    Parameters
    ----------
    dec : Decision
        The decision.
    fidelity_ml : float or None
        The fidelity of its plan [mL] (``Plan.fidelity_ml``); None (NaN): no plan.

    Returns
    -------
    dict
        The ``DECISION_FIELDS`` values (see `record`): the status as its code (2, fallback,
        for an unknown status), the compute and solve times in [ms], and the flags of
        ``decision_flags``.
    """
    return record(DECISION_FIELDS, {
        't_min': dec.t_min, 'command_ml_min': dec.rate_ml_min,
        'status': STATUS_CODE.get(dec.status, 2.0), 'compute_time_ms': dec.compute_time_s * 1e3,
        'measurement_ml': dec.measurement_ml, 'accepted': dec.measurement_accepted,
        'estimate_bv_ml': dec.estimate_bv_ml, 'estimate_loss_ml_min': dec.estimate_loss_ml_min,
        'urgent': dec.urgent, 'plan_fidelity_ml': fidelity_ml,
        'solve_time_ms': dec.plan.solve_time_s * 1e3 if dec.plan is not None else None,
        **decision_flags(dec)})


def decision_event(dec: Decision) -> tuple[int, str] | None:
    """(level, message) of the health event a decision raises: None if it gives no reason.

    Parameters
    ----------
    dec : Decision
        The decision.

    Returns
    -------
    tuple of (int, str) or None
        The DiagnosticStatus level of its status (``STATUS_LEVEL``; error for an unknown
        one) and a message naming the status, time and reasons; None if it has no reason.
    """
    if not dec.reasons:
        return None
    message = f'{dec.status} at t={dec.t_min:g} min: ' + '; '.join(dec.reasons)
    return STATUS_LEVEL.get(dec.status, LEVEL_ERROR), message


def estimate_record(dec: Decision) -> dict[str, Any] | None:
    """``controller/estimate`` (ControllerEstimate); None for a decision without an estimate.

    (The PID on measured BV has none.)

    Parameters
    ----------
    dec : Decision
        The decision.

    Returns
    -------
    dict or None
        The ``ESTIMATE_FIELDS`` values (see `record`), or None if ``dec.estimate_bv_ml``
        is None.
    """
    if dec.estimate_bv_ml is None:
        return None
    return record(ESTIMATE_FIELDS, {'t_min': dec.t_min, 'estimate_bv_ml': dec.estimate_bv_ml,
                                    'estimate_loss_ml_min': dec.estimate_loss_ml_min})


def plan_record(plan: Any, samples_per_min: int = 1) -> dict[str, Any]:
    """``controller/plan`` (ControllerPlan): the plan sampled every 1/samples_per_min min.

    u_ml_min[i], bv_pred_ml[i] at t0_min + i · dt_min over the horizon (n ≥ 2 samples).

    Parameters
    ----------
    plan : Plan
        A solved plan (``ocp.transcription.Plan``).
    samples_per_min : int, default 1
        Samples per minute of the horizon [1/min].

    Returns
    -------
    dict
        ``t0_min`` and ``dt_min`` [min], ``u_ml_min`` (the planned rates [mL/min]) and
        ``bv_pred_ml`` (the predicted blood volumes [mL]).
    """
    n = max(2, int(round(plan.horizon_min * samples_per_min)) + 1)
    dt = plan.horizon_min / (n - 1)
    t = plan.t0_min + dt * np.arange(n)
    return {'t0_min': float(plan.t0_min), 'dt_min': float(dt),
            'u_ml_min': [float(v) for v in plan.u_ml_min(t)],
            'bv_pred_ml': [float(v) for v in plan.bv_ml(t)]}


def parse_plan(msg: Any) -> dict[str, Any]:
    """A ``controller/plan`` as {t0_min, dt_min, u_ml_min, bv_pred_ml}; ValueError if malformed.

    ``msg``: a ControllerPlan, or the Float64MultiArray of a bag recorded before it
    (``data = [t0_min, dt_min, n, u_1..u_n, bv_1..bv_n]``, its first dimension ``header``).

    Parameters
    ----------
    msg : Any
        A ControllerPlan, or the Float64MultiArray of a bag recorded before it.

    Returns
    -------
    dict
        ``t0_min`` and ``dt_min`` [min], ``u_ml_min`` (list of rates [mL/min]) and
        ``bv_pred_ml`` (list of predicted blood volumes [mL]).

    Raises
    ------
    ValueError
        When the rates and volumes differ in number, or a multi-array's first dimension
        is not ``header``, it has fewer than 3 values, or its length is not 3 + 2n.
    """
    if not hasattr(msg, 'layout'):
        u, bv = [float(v) for v in msg.u_ml_min], [float(v) for v in msg.bv_pred_ml]
        if len(u) != len(bv):
            raise ValueError(f'controller/plan: {len(u)} rates for {len(bv)} volumes')
        return {'t0_min': float(msg.t0_min), 'dt_min': float(msg.dt_min), 'u_ml_min': u,
                'bv_pred_ml': bv}
    labels, data = [d.label for d in msg.layout.dim], [float(v) for v in msg.data]
    if labels[:1] != [PLAN_PARTS[0]] or len(data) < 3:
        raise ValueError(f'controller/plan: layout {labels} is not a plan')
    n = int(data[2]) if math.isfinite(data[2]) else -1
    if len(data) != 3 + 2 * n:
        raise ValueError(f'controller/plan: {len(data)} values for n = {data[2]}')
    return {'t0_min': data[0], 'dt_min': data[1], 'u_ml_min': data[3:3 + n],
            'bv_pred_ml': data[3 + n:]}


RECORD_TOPICS = {graph.STEP: STEP_FIELDS, graph.SESSION_END: END_FIELDS,
                 graph.DECISION: DECISION_FIELDS}
