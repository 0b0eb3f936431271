"""A loop's sessions: one patient after another through the same nodes (no ROS here).

``fluid-ros trial --through-graph`` runs a cohort through the node graph: every loop runs
session 0, 1, ... of a sessions file (``graph.sessions_file``), its processes reused, a
new session per patient. The file is JSON Lines, one session per line::

    {"session": 0, "patient": 17, "parameters": {"patient.K_per_min": 0.061, ...}}

``parameters`` are the session's effective parameters. A session may differ from the
loop's own parameters (its params file) only in what a cohort varies
(``cohort.SAMPLED_GROUPS``: the patient, the bleed, the fluid, the sensor and
``scenario.*``), and never in the control period Δ: the pump, the controller and the
recorder are the loop's.

Sim time never runs backwards (``sim_clock.ClockGuard`` refuses a reading below the last
one): session *n* runs on [t0_n, t0_n + T_n], t0_0 = 0 and t0_{n+1} = t0_n + T_n + Δ. Its
records keep session time (t = 0 at its start), as a single session's do.

Before each session the patient sends ``session/start`` (std_msgs/String, JSON: ``session``,
``sessions``, ``t0_min``, ``parameters``) and starts only once every peer has answered
``*/session_ready`` (std_msgs/Float64, the session's number): the reset handshake of
msg_docs/controller_contract.md. The start carries only what a controller may know of the
session: its ``scenario.*`` and ``sensor.*``, never ``patient.*``, ``hemorrhage.*`` or
``infusion.*`` (the virtual patient's truth).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from fluid_ros.errors import ParameterError
from fluid_ros.run import schema
from fluid_ros.run.cohort import SAMPLED_GROUPS

TRUTH_GROUPS = ('patient', 'hemorrhage', 'infusion')   # never in a session/start message
FIXED = ('scenario.control_period_min',)               # the loop's, in every session


@dataclass(frozen=True)
class Session:
    """One session of a loop: its number, the cohort's patient, its parameters, t0 [min]."""

    session: int
    patient: int
    params: dict[str, Any]
    t0_min: float


def bag_name(n: int) -> str:
    """The directory of session ``n``'s bag in a loop's ``sessions`` (nodes/recorder.py).

    Parameters
    ----------
    n : int
        The session's number.

    Returns
    -------
    str
        ``session-NNNNN`` (``n`` zero-padded to five digits).
    """
    return f'session-{n:05d}'


def session_params(loop: Mapping[str, Any], values: Mapping[str, Any],
                   where: str = 'session') -> dict[str, Any]:
    """The loop's parameters with a session's ``values``: validated, or ParameterError.

    Parameters
    ----------
    loop : Mapping[str, Any]
        The loop's own parameters (its params file), by dotted name.
    values : Mapping[str, Any]
        The session's parameters; they may change only the cohort's groups
        (``cohort.SAMPLED_GROUPS``), never ``FIXED``.
    where : str, optional
        Where the values come from, for the error messages; default ``'session'``.

    Returns
    -------
    dict
        ``loop`` overlaid with ``values``, validated (``schema.validate``).

    Raises
    ------
    ParameterError
        If ``values`` is not a mapping, names an unknown parameter, changes one outside the
        cohort's groups or in ``FIXED``, or the merged set does not validate.
    """
    if not isinstance(values, Mapping):
        raise ParameterError(f'{where}: parameters must be an object')
    for name, v in values.items():
        if name not in schema.SPEC_BY_NAME:
            raise ParameterError(f'{where}: {name}: unknown parameter')
        if name.split('.')[0] not in SAMPLED_GROUPS and v != loop.get(name):
            raise ParameterError(f'{where}: {name}: a session may vary only '
                                 f'{", ".join(SAMPLED_GROUPS)}, not the loop\'s own parameters')
        if name in FIXED and v != loop.get(name):
            raise ParameterError(f"{where}: {name} must be the loop's ({loop.get(name)!r})")
    try:
        return schema.validate({**loop, **values})
    except ParameterError as exc:
        raise ParameterError(f'{where}: {exc}') from None


def write(path: Path, patients: Iterable[tuple[int, Mapping[str, Any]]]) -> int:
    """Write a sessions file of (cohort patient, its parameters), in order; their number.

    Only what a session may vary is written (the rest is the loop's own).

    Parameters
    ----------
    path : Path
        The JSON Lines file to write (replaced if it exists).
    patients : Iterable[tuple[int, Mapping[str, Any]]]
        (the patient's index in the cohort, its parameters), one per session, in order.

    Returns
    -------
    int
        The number of sessions written.
    """
    n = 0
    with path.open('w', encoding='utf-8') as fh:
        for n, (patient, params) in enumerate(patients, start=1):
            varied = {k: v for k, v in params.items() if k.split('.')[0] in SAMPLED_GROUPS}
            fh.write(json.dumps({'session': n - 1, 'patient': patient, 'parameters': varied},
                                separators=(',', ':')) + '\n')
    return n


def load(path: str | Path, loop: Mapping[str, Any]) -> list[Session]:
    """A sessions file, every line checked against the loop's parameters (ParameterError).

    Parameters
    ----------
    path : str or Path
        The sessions file (``graph.sessions_file``).
    loop : Mapping[str, Any]
        The loop's own parameters.

    Returns
    -------
    list of Session
        The sessions in order, each with its validated parameters (:func:`session_params`)
        and its t0 [min]: t0_0 = 0, t0_{n+1} = t0_n + T_n + Δ.

    Raises
    ------
    ParameterError
        If the file cannot be read as UTF-8 text, a line is not JSON, not an object with
        ``session`` (numbered in order from 0) and a ``patient`` index ≥ 0, its parameters
        are not a session's of this loop (:func:`session_params`), or the file holds no
        session.
    """
    try:
        lines = Path(path).read_text(encoding='utf-8').splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f'graph.sessions_file: cannot read {path}: {exc}') from None
    out: list[Session] = []
    t0 = 0.0
    for i, line in enumerate(lines, start=1):
        where = f'{path}:{i}'
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ParameterError(f'{where}: not JSON ({exc})') from None
        if not (isinstance(rec, dict) and rec.get('session') == len(out)
                and isinstance(rec.get('patient'), int) and rec['patient'] >= 0):
            raise ParameterError(f'{where}: needs "session": {len(out)} (in order), a '
                                 '"patient" index ≥ 0 and "parameters"')
        p = session_params(loop, rec.get('parameters'), where)
        out.append(Session(len(out), rec['patient'], p, t0))
        t0 += p['scenario.duration_min'] + p['scenario.control_period_min']
    if not out:
        raise ParameterError(f'graph.sessions_file: {path} holds no session')
    return out


def start_message(s: Session, sessions: int) -> str:
    """The ``session/start`` text of session ``s`` (of ``sessions``): no patient truth.

    Its ``parameters``: what sessions vary (``cohort.SAMPLED_GROUPS``) that a controller
    may know, i.e. ``scenario.*`` and ``sensor.*``; everything else is the loop's own.

    Parameters
    ----------
    s : Session
        The session.
    sessions : int
        How many sessions the loop runs in all.

    Returns
    -------
    str
        Compact JSON: ``session``, ``sessions``, ``t0_min`` [min], ``parameters``.
    """
    visible = {k: v for k, v in s.params.items() if k.split('.')[0] in SAMPLED_GROUPS
               and k.split('.')[0] not in TRUTH_GROUPS}
    return json.dumps({'session': s.session, 'sessions': sessions, 't0_min': s.t0_min,
                       'parameters': visible}, separators=(',', ':'))


@dataclass(frozen=True)
class Start:
    """A parsed ``session/start``: the session, how many in all, t0 [min], the parameters."""

    session: int
    sessions: int
    t0_min: float
    params: dict[str, Any]


def parse_start(text: str, loop: Mapping[str, Any]) -> Start:
    """A ``session/start`` message against the loop's parameters; ValueError if unusable.

    Parameters
    ----------
    text : str
        The message's JSON text (:func:`start_message`).
    loop : Mapping[str, Any]
        The loop's own parameters.

    Returns
    -------
    Start
        The session's number, the number of sessions, t0 [min] and the loop's parameters
        with the message's (:func:`session_params`; none if it carries none).

    Raises
    ------
    ValueError
        If the text is not a JSON object, the session is not an integer in [0, sessions), t0
        is not a finite number ≥ 0, the parameters carry the patient's truth (``patient.*``,
        ``hemorrhage.*``, ``infusion.*``), or they are not a session's of this loop.
    """
    try:
        rec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f'session/start: not JSON ({exc})') from None
    if not isinstance(rec, dict):
        raise ValueError('session/start: not a JSON object')
    n, total, t0 = rec.get('session'), rec.get('sessions'), rec.get('t0_min')
    if not (isinstance(n, int) and isinstance(total, int) and 0 <= n < total):
        raise ValueError(f'session/start: session {n!r} of {total!r}')
    if not (isinstance(t0, (int, float)) and math.isfinite(t0) and t0 >= 0.0):
        raise ValueError(f'session/start: t0_min {t0!r}')
    values = rec.get('parameters')
    if isinstance(values, Mapping) and any(k.split('.')[0] in TRUTH_GROUPS for k in values):
        raise ValueError("session/start: carries the patient's truth (patient.*, "
                         'hemorrhage.*, infusion.*)')
    try:
        return Start(n, total, float(t0), session_params(loop, values or {}, 'session/start'))
    except ParameterError as exc:
        raise ValueError(str(exc)) from None
