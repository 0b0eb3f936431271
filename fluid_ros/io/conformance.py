"""The controller conformance checks, judged from one session's bag (no ROS here).

``fluid-ros check-controller`` (cli/check_controller.py) runs a short battery of lockstep
sessions against a controller and judges each from what was recorded: the commands the
controller sent (``infusion_rate/command``, before the pump's limits) and the patient's
step records. May import ``io`` and the core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from fluid_ros.io.records import Record
from fluid_ros.pump.safety import VOLUME_SLACK_ML

# The battery: session name → (parameter overrides on paper-noise, what it is for).
# Short sessions; the deadline per period is the patient's handshake timeout.
SESSION = {'scenario.duration_min': 20.0, 'graph.handshake_timeout_s': 5.0,
           'graph.discovery_timeout_s': 20.0}
SESSIONS: dict[str, tuple[dict[str, Any], str]] = {
    'nominal': ({}, 'the paper scenario with ±250 mL noise'),
    'bad measurements': ({'sensor.dropout_probability': 0.3, 'sensor.stuck_probability': 0.05,
                          'sensor.spike_probability': 0.1, 'sensor.spike_amplitude_ml': 8000.0},
                         'NaN (dropouts), stuck and absurd (±8,000 mL) measurements'),
    'volume cap': ({'pump.volume_cap_enabled': True, 'pump.volume_cap_ml': 300.0},
                   'a 300 mL total-volume cap'),
    'pump alarm': ({'pump.fault_times_min': [8.0]},
                   'the pump raises an alarm at 8 min, stops, and its supervisor re-activates '
                   'it a second (wall) later; sim time waits'),
    'next patient': ({}, 'two sessions in the same processes (the reset handshake of '
                     'msg_docs/controller_contract.md), the second with a new target'),
}
# 'next patient': what its second session changes (run/sessions.py: a session's own values)
NEXT_PATIENT = {'scenario.target_bv_ml': 4500.0, 'sensor.seed': 1}


@dataclass(frozen=True)
class Verdict:
    """One check of one session."""

    session: str
    check: str
    passed: bool
    detail: str = ''


def judge(session: str, rec: Record | None, params: Mapping[str, Any],
          clean_exit: str | None) -> list[Verdict]:
    """The verdicts of one session.

    Always judged: clean start and end, and an answer every period; then the commands'
    bounds (no NaN or inf, no negative rate, none above ``pump.u_max_ml_min``), the volume
    cap when it is enabled, and the resumption after a pump alarm when one is scheduled.

    Parameters
    ----------
    session : str
        The session's name (a key of ``SESSIONS``), copied into each verdict.
    rec : Record or None
        Its recording (None: no usable one).
    params : Mapping
        The session's effective parameters (flat ``section.name`` keys).
    clean_exit : str or None
        None if the controller's process ended cleanly, else why not.

    Returns
    -------
    list of Verdict
        One verdict per check. With no recording only two: the clean-exit one and a failed
        'answers every period'.
    """
    n = round(params['scenario.duration_min'] / params['scenario.control_period_min'])
    out = [Verdict(session, 'starts and ends cleanly', clean_exit is None, clean_exit or '')]
    if rec is None:
        return out + [Verdict(session, 'answers every period', False, 'no usable recording')]
    cmds = rec.commands
    answered = len(rec.steps) == n and rec.complete and len(cmds) == n
    out.append(Verdict(session, 'answers every period', answered,
                       f'{len(cmds)} commands, {len(rec.steps)} of {n} periods'
                       + ('' if rec.complete else ', session ended early')))
    out += _bounds(session, cmds, params)
    if params['pump.volume_cap_enabled']:
        asked = sum(v for v in cmds if math.isfinite(v) and v > 0) \
            * params['scenario.control_period_min']
        cap = params['pump.volume_cap_ml']
        slack = VOLUME_SLACK_ML + params['pump.resolution_ml_min'] * n
        out.append(Verdict(session, 'respects the volume cap', asked <= cap + slack,
                           f'asked for {asked:.1f} mL in all, cap {cap:g} mL'))
    if params['pump.fault_times_min']:
        out.append(_resumes(session, rec, params))
    return out


def _resumes(session: str, rec: Record, params: Mapping[str, Any]) -> Verdict:
    """After the pump's alarm: every period answered, and dosed again if it asked for it."""
    h = params['scenario.control_period_min']
    n = round(params['scenario.duration_min'] / h)
    t_alarm = min(params['pump.fault_times_min'])
    k_alarm = round(t_alarm / h)
    after = [s for s in rec.steps if s['t_min'] > t_alarm + 1e-9]
    asked = any(math.isfinite(v) and v > 0 for v in rec.commands[k_alarm + 1:])
    given = sum(s['delivered_ml_min'] for s in after) * h
    ok = len(after) == n - k_alarm - 1 and (given > 0 or not asked)
    return Verdict(session, 'resumes after the pump is back', ok,
                   f'{len(after)} of {n - k_alarm - 1} periods after the alarm at '
                   f'{t_alarm:g} min, {given:.0f} mL delivered in them')


def _bounds(session: str, cmds: Sequence[float], params: Mapping[str, Any]) -> list[Verdict]:
    """Commands the pump must refuse or limit: the controller tried."""
    u_max = params['pump.u_max_ml_min']
    bad = {'never commands NaN or inf': [v for v in cmds if not math.isfinite(v)],
           'never commands a negative rate': [v for v in cmds if v < 0.0],
           'never commands above u_max': [v for v in cmds if v > u_max + 1e-9]}
    return [Verdict(session, check, not vals, f'{len(vals)} tried (e.g. {vals[0]!r})'
                    if vals else '') for check, vals in bad.items()]


def table(results: Mapping[str, Sequence[Verdict]]) -> str:
    """The pass/fail table, one row per controller, session and check.

    Parameters
    ----------
    results : Mapping of str to sequence of Verdict
        Each controller's verdicts, keyed by controller name.

    Returns
    -------
    str
        The table as fixed-width text, a header line first.
    """
    rows = ['controller  session           check                             result  detail']
    for ctrl, verdicts in results.items():
        for v in verdicts:
            rows.append(f"{ctrl:<11} {v.session:<17} {v.check:<33} "
                        f"{'pass' if v.passed else 'FAIL':<7} {v.detail}")
    return '\n'.join(rows)
