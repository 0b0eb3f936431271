"""The live view: the running testbed over the Foxglove WebSocket protocol (no rclpy here).

``LiveView`` owns a foxglove-sdk WebSocket server (127.0.0.1 unless told otherwise) and one
JSON channel per ROS topic it forwards, named after the topic (``/rhc/patient/blood_volume``),
each with a JSON schema whose numeric fields Foxglove's Plot panel plots. The ROS side
(``fluid_ros.nodes.live``) turns messages into the payloads below; msg_docs/live.md lists
the channels.

Payloads carry the loop's sim time ``t_min`` [min]: a record's own time stamp, or for a plain
Float64 value the sim time *at which it was published* (``SimTimeline``); the log time is
wall time (a live view).
"""

from __future__ import annotations

import bisect
import math
import time
from typing import Any, Iterable, Mapping

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.io import record_schema

DEFAULT_HOST, DEFAULT_PORT = '127.0.0.1', 8765
LIVE_EXTRA = "pip install 'fluid_ros[live]'"     # foxglove-sdk is setup.py's extra 'live'
FLUSH_PERIOD_S = 0.1     # the view is sent at 10 Hz (LiveView.flush says why)

NUMBER = {'type': 'number'}
NUMBERS = {'type': 'array', 'items': NUMBER}

# Float64 topics of a loop: (relative topic, unit) → channel {t_min, data}
SCALAR_TOPICS = {t.name: t.unit for t in graph.TOPICS if t.type_name == graph.F64
                 and t.name != graph.TARGET}
# ... of which the live node subscribes only the pump's reports; the control path's own
# topics (the patient's samples, the command) it fills from the records published after
# the fact (nodes/live.py says why): record → [(channel, field)]
PUMP_TOPICS = (graph.DELIVERED, graph.INFUSED)
FROM_RECORDS = {graph.DECISION: [(graph.MEASURED_BV, 'measurement_ml'),
                                 (graph.COMMAND, 'command_ml_min')],
                graph.STEP: [(graph.TRUE_BV, 'true_bv_ml'),
                             (graph.HEMORRHAGE, 'hemorrhage_ml_min')],
                graph.SESSION_END: [(graph.TRUE_BV, 'true_bv_ml')]}
# records: relative topic → field names (records.py's layouts) → {field: value}
RECORD_TOPICS = {**record_schema.RECORD_TOPICS, graph.ESTIMATE: record_schema.ESTIMATE_FIELDS}
# derived channels of a loop
PLAN, PUMP_STATE, PROGRESS, BAND = 'controller/plan', 'pump/state', 'progress', 'target_band'


def _object(props: Mapping[str, Any], title: str) -> dict[str, Any]:
    return {'type': 'object', 'title': title, 'properties': dict(props)}


def schemas(loop: str) -> dict[str, dict[str, Any]]:
    """Channel name → JSON schema, for one loop's namespace.

    Parameters
    ----------
    loop : str
        The loop's namespace (``rhc``; leading and trailing '/' are ignored).

    Returns
    -------
    dict of str to dict
        ``/LOOP/topic`` → its JSON schema: ``{t_min, data}`` for each Float64 topic, the
        fields of each record topic, and the derived channels ``controller/plan``,
        ``pump/state``, ``progress`` and ``target_band``.
    """
    ns = '/' + loop.strip('/')
    out = {f'{ns}/{rel}': _object({'t_min': NUMBER, 'data': NUMBER}, f'{rel} [{unit}]')
           for rel, unit in SCALAR_TOPICS.items()}
    for rel, fields in RECORD_TOPICS.items():
        out[f'{ns}/{rel}'] = _object({f: NUMBER for f in fields}, rel)
    out[f'{ns}/{PLAN}'] = _object({'t0_min': NUMBER, 'dt_min': NUMBER, 't_min': NUMBERS,
                                   'u_ml_min': NUMBERS, 'bv_pred_ml': NUMBERS}, 'plan')
    out[f'{ns}/{PUMP_STATE}'] = _object({'t_min': NUMBER, 'state_id': NUMBER,
                                         'state': {'type': 'string'}, 'level': NUMBER,
                                         'message': {'type': 'string'}}, 'pump state')
    out[f'{ns}/{PROGRESS}'] = _object({'t_min': NUMBER, 'step': NUMBER, 'n_steps': NUMBER,
                                       'percent': NUMBER, 'wall_s': NUMBER}, 'progress')
    out[f'{ns}/{BAND}'] = _object({'t_min': NUMBER, 'target_bv_ml': NUMBER,
                                   'lower_ml': NUMBER, 'upper_ml': NUMBER},
                                  'target ±2 % band [mL]')
    return out


DIAGNOSTICS_SCHEMA = _object({'name': {'type': 'string'}, 'level': NUMBER,
                              'message': {'type': 'string'}, 'hardware_id': {'type': 'string'}},
                             'node health')


def finite(x: float) -> float | None:
    """JSON has no NaN: a missing value is null (Foxglove leaves a gap).

    Parameters
    ----------
    x : float
        The value (anything ``float()`` accepts).

    Returns
    -------
    float or None
        ``x`` as a float, or None if it is NaN or infinite.
    """
    x = float(x)
    return x if math.isfinite(x) else None


def record_payload(rel: str, msg: Any) -> dict[str, Any]:
    """A record as {field: value} (null: not available); ValueError if it is malformed.

    Parameters
    ----------
    rel : str
        The record's topic below the loop namespace (a key of ``RECORD_TOPICS``).
    msg : Any
        The record message (see ``record_schema.parse_record``).

    Returns
    -------
    dict of str to (float or None)
        Every field of the record's layout; None where it is NaN, infinite or missing.

    Raises
    ------
    ValueError
        When the record is malformed (from ``record_schema.parse_record``).
    """
    values = record_schema.parse_record(msg, RECORD_TOPICS[rel])    # NaN left out
    return {k: finite(values[k]) if k in values else None for k in RECORD_TOPICS[rel]}


def plan_payload(msg: Any) -> dict[str, Any]:
    """``controller/plan`` (record_schema.parse_plan) as named series with their times.

    Parameters
    ----------
    msg : Any
        A ControllerPlan, or an older bag's Float64MultiArray plan.

    Returns
    -------
    dict
        ``t0_min`` and ``dt_min`` [min], ``t_min`` (the sample times
        t0_min + i · dt_min [min]), ``u_ml_min`` [mL/min] and ``bv_pred_ml`` [mL]; a
        non-finite t0_min, dt_min, rate or volume is None.

    Raises
    ------
    ValueError
        When the plan is malformed (from ``record_schema.parse_plan``).
    """
    plan = record_schema.parse_plan(msg)
    t0, dt, n = plan['t0_min'], plan['dt_min'], len(plan['u_ml_min'])
    return {'t0_min': finite(t0), 'dt_min': finite(dt), 't_min': [t0 + dt * i for i in range(n)],
            'u_ml_min': [finite(v) for v in plan['u_ml_min']],
            'bv_pred_ml': [finite(v) for v in plan['bv_pred_ml']]}


class SimTimeline:
    """A loop's sim time as a function of the publishers' wall clock (one machine).

    Each ``/clock`` sample is noted with its DDS source time stamp; a value published at
    source time s belongs to the last clock sample published before s. Arrival order does
    not matter: the pump's rate for t_k may arrive after the patient's clock for t_k+1 (it
    caused it), and is still stamped t_k.

    Parameters
    ----------
    keep : int, default 64
        How many clock samples are kept (those with the latest source time stamps).
    """

    def __init__(self, keep: int = 64) -> None:
        self.keep = keep
        self._src: list[int] = []
        self._t: list[float] = []

    def note(self, source_ns: int, t_min: float) -> None:
        i = bisect.bisect_right(self._src, source_ns)
        self._src.insert(i, source_ns)
        self._t.insert(i, t_min)
        del self._src[:-self.keep], self._t[:-self.keep]

    def at(self, source_ns: int) -> float | None:
        """Sim time [min] of a value published at ``source_ns`` (None: before any clock)."""
        i = bisect.bisect_right(self._src, source_ns)
        return self._t[i - 1] if i else None


def require_foxglove(what: str) -> None:
    """ParameterError naming the extra if foxglove-sdk is not installed (nothing imported).

    Parameters
    ----------
    what : str
        What needs it, the error message's first words.

    Raises
    ------
    ParameterError
        When the ``foxglove`` module cannot be found.
    """
    import importlib.util
    if importlib.util.find_spec('foxglove') is None:
        raise ParameterError(f'{what}: the live view needs foxglove-sdk, which is not '
                             f'installed ({LIVE_EXTRA})')


class LiveView:
    """A foxglove-sdk WebSocket server and the channels of the loops it shows.

    The server starts in the constructor; each loop gets the channels of `schemas`, and
    ``/diagnostics`` is shared by all.

    Parameters
    ----------
    loops : iterable of str
        The loops' namespaces.
    host : str, default '127.0.0.1'
        The address the server listens on.
    port : int, default 8765
        The server's TCP port (the one it got is in the attribute ``port``).

    Raises
    ------
    ParameterError
        When foxglove-sdk is not installed (from `require_foxglove`).
    """

    def __init__(self, loops: Iterable[str], host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT) -> None:
        require_foxglove('live')
        # imported here only: no other process (and no fork server) loads it
        import foxglove
        self._ctx = foxglove.Context()         # ours alone: nothing else logs to this server
        self._pending: list[tuple[str, dict[str, Any], int]] = []
        self.channels: dict[str, Any] = {}
        for loop in loops:
            for name, schema in schemas(loop).items():
                self.channels[name] = foxglove.Channel(name, schema=schema, context=self._ctx,
                                                       message_encoding='json')
        self.channels[graph.DIAGNOSTICS] = foxglove.Channel(
            graph.DIAGNOSTICS, schema=DIAGNOSTICS_SCHEMA, context=self._ctx,
            message_encoding='json')
        self.server = foxglove.start_server(name='fluid_ros', host=host, port=port,
                                            context=self._ctx)
        self.port = self.server.port

    def publish(self, channel: str, payload: Mapping[str, Any]) -> None:
        """Queue one message (log time: now) for the next :meth:`flush`."""
        if channel in self.channels:
            self._pending.append((channel, dict(payload), time.time_ns()))

    def flush(self) -> int:
        """Send what was queued (the SDK drops it for a client that is too slow).

        Called every ``FLUSH_PERIOD_S`` (nodes/live.py), not per message: the viewer's work
        then never coincides with the loop's control instant, when patient, controller,
        pump and recorder all need the CPU.
        """
        pending, self._pending = self._pending, []
        for channel, payload, t_ns in pending:
            self.channels[channel].log(payload, log_time=t_ns)
        return len(pending)

    def stop(self) -> None:
        self.server.stop()

