"""``fluid-ros trial --through-graph``: a cohort as sessions of the real nodes (no rclpy here).

Every loop (``rhc``, ``pid``, an outside controller) runs the cohort's patients one after
another as sessions of the same processes, in lockstep (run/sessions.py: the reset
handshake), the loops side by side. Each session is recorded in a bag of its own
(``OUT/graph/LOOP/sessions/session-NNNNN``); once patient *i*'s bag is closed in every loop,
its metrics are computed from those bags (io/records.py, as ``fluid-ros launch`` does),
the clairvoyant reference and the reachability in this process (an oracle, not a
controller under test), and the patient goes to the journal as in an in-process trial
(run/trial.py), so the aggregation, ``patients.csv`` and the report are the same.

A loop whose processes end early (a node failed, a handshake timed out) records its
remaining patients as failed, with the reason; the other loops go on.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from fluid_ros import graph
from fluid_ros.errors import ParameterError
from fluid_ros.graph import launcher, outcome, processes
from fluid_ros.run import sessions, trial
from fluid_ros.run.cohort import Cohort

POLL_S = 0.02
# no session closed in any loop for this long [s] (wall): the trial gives up on the graph
STALL_S = 120.0


def session_bag(out: Path, loop: str, n: int) -> Path:
    """Session ``n``'s bag of ``loop`` (nodes/recorder.py).

    Parameters
    ----------
    out : Path
        The trial's output directory.
    loop : str
        The loop's name (its namespace).
    n : int
        The session's index in the loop, from 0.

    Returns
    -------
    Path
        ``OUT/graph/LOOP/sessions/session-NNNNN``.
    """
    return launcher.bag_dir(out / 'graph', loop, multi=True) / sessions.bag_name(n)


def loop_result(bag_path: Path, loop: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """One loop's journal entry for one session, from its bag.

    A bag that cannot be read, has no records of ``loop``, ends early, has another number
    of steps than the session's periods or a non-zero exit code gives a failed entry.

    Parameters
    ----------
    bag_path : Path
        The session's bag.
    loop : str
        The loop's name (its namespace in the bag).
    params : Mapping
        The session's parameters (flat ``section.name`` keys).

    Returns
    -------
    dict
        ``{'status': 'failed', 'reason': ...}``, or the entry of ``trial.result_entry``
        from the session's metrics, decisions and trajectories (with a ``reason`` naming
        the bag's /diagnostics when its status is not ``ok``).
    """
    from fluid_ros.io import bag, records
    try:
        rec = records.from_bag(bag_path)[loop]
    except (KeyError, bag.BagError, ValueError) as exc:
        return {'status': 'failed', 'reason': f'no usable recording ({exc})'[:300]}
    n = round(params['scenario.duration_min'] / params['scenario.control_period_min'])
    code = rec.end.get('exit_code', 0.0)
    if not rec.complete or len(rec.steps) != n or code:
        return {'status': 'failed', 'reason': f'incomplete session ({len(rec.steps)} of {n} '
                f'steps, exit code {code:g}; see {bag_path})'}
    s = records.summary(rec, params)
    series = rec.series()
    out = trial.result_entry(s, rec.decisions, series['true_bv_ml'],
                             series['delivered_ml_min'], [])
    if out['status'] != 'ok':
        out['reason'] = f"decisions {s['status_counts']}; reasons: {bag_path} /diagnostics"
    return out


def _harvest(g: processes.Graph, out: Path, loop: str, n: int, params: Mapping[str, Any],
             ended: dict[str, float]) -> dict[str, Any] | None:
    """Session ``n``'s entry of ``loop`` once its bag is closed; None while it is not.

    A loop whose patient has ended cleanly closes its last bag as its recorder drains (at
    most ``processes.RECORDER_DRAIN_TIMEOUT_S``); one that failed is stopped at once. Either
    way the stop closes any bag still open, and a session never recorded is a failure.
    """
    bag_path = session_bag(out, loop, n)
    if (bag_path / 'metadata.yaml').exists():
        return loop_result(bag_path, loop, params)
    patient = next(p for p in g.procs if p.name == f'{loop}/{graph.PATIENT}')
    if patient.popen.poll() is None:
        return None
    since = ended.setdefault(loop, time.monotonic())
    if patient.popen.returncode == 0 and g.alive([f'{loop}/{graph.RECORDER}']) and \
            time.monotonic() - since < processes.RECORDER_DRAIN_TIMEOUT_S:
        return None
    processes.stop(g, loop=loop, drain=patient.popen.returncode == 0)
    if (bag_path / 'metadata.yaml').exists():
        return loop_result(bag_path, loop, params)
    return {'status': 'failed', 'reason': f'the loop ended before session {n} '
            f'(logs: {out}/graph/logs)'}


def run(co: Cohort, patients: Sequence[int], loops: Sequence[str], seed: int, out: Path,
        env: Mapping[str, str], external: Mapping[str, Sequence[str] | None] | None = None,
        progress: Callable[[int], None] | None = None,
        loop_params: Mapping[str, Mapping[str, Any]] | None = None) -> list[str]:
    """Run ``patients`` through the graph's ``loops``; the journal as run/trial.py's.

    A patient whose draw is invalid is journaled as failed and not run. The graph is
    stopped and the journal closed on the way out, whatever happens.

    Parameters
    ----------
    co : Cohort
        The cohort the patients are drawn from (and its base parameters).
    patients : sequence of int
        The patients' indices in the cohort.
    loops : sequence of str
        The loops to run side by side (``rhc``, ``pid``, an outside controller's name).
    seed : int
        The trial's seed (the patients' draws).
    out : Path
        The output directory (created if missing): the journal, the sessions files and
        ``graph/`` (the parameters, logs and bags of the loops).
    env : Mapping of str to str
        The environment of the node processes.
    external : Mapping of str to (sequence of str or None), optional
        Loop name → an outside controller's command line, or None for one the user starts
        (as ``launcher.start``).
    progress : callable, optional
        Called with 1 each time a patient has been journaled.
    loop_params : Mapping of str to Mapping, optional
        A loop's own sensor parameters (``--loop-set``), on every session of that loop
        (its own sessions file).

    Returns
    -------
    list of str
        The launcher's failures (nodes that failed; empty when all ran cleanly), and a
        stall: no session closed in any loop for ``STALL_S`` (the patients left are then
        journaled as failed, with that reason). Empty when no draw was valid (the graph is
        then not started).

    Raises
    ------
    ParameterError
        When a loop's sessions directory holds a recording already (from
        ``launcher.start``; nothing is run).
    """
    # Long (64 lines) on purpose: draw, start, harvest in patient order, stop: one pass.
    out.mkdir(parents=True, exist_ok=True)
    journal = trial.Journal(out / trial.JOURNAL)
    drawn: list[tuple[int, dict[str, Any]]] = []
    for i in patients:
        try:
            drawn.append((i, co.sample(seed, i)))
        except ParameterError as exc:             # an invalid draw is a result, not a stop
            journal.write(trial.failed_draw(co, i, loops, exc))
            if progress is not None:
                progress(1)
    if not drawn:
        journal.close()
        return []
    path = out / 'sessions.jsonl'
    sessions.write(path, drawn)
    params = {**co.base, 'graph.mode': 'lockstep', 'graph.sessions_file': str(path.resolve())}
    own: dict[str, dict[str, Any]] = {}
    for loop, over in (loop_params or {}).items():
        lpath = out / f'sessions-{loop}.jsonl'
        sessions.write(lpath, [(i, {**p, **over}) for i, p in drawn])
        own[loop] = {**over, 'graph.sessions_file': str(lpath.resolve())}
    try:
        g = launcher.start(params, list(loops), out / 'graph', env, external=external,
                           loop_params=own)
    except BaseException:
        journal.close()
        raise
    stalled: list[str] = []
    try:
        last_news = time.monotonic()
        ended: dict[str, float] = {}          # loop → when its patient was first seen gone
        for n, (i, p) in enumerate(drawn):
            results: dict[str, Any] = {}
            while len(results) < len(loops):
                for loop in loops:
                    if loop not in results:
                        r = _harvest(g, out, loop, n, p, ended)
                        if r is not None:
                            results[loop] = r
                if len(results) < len(loops):
                    if stalled or time.monotonic() - last_news > STALL_S:
                        if not stalled:           # this patient's missing ones, and the rest
                            stalled.append(f'through the graph: no session closed for '
                                           f'{STALL_S:g} s from session {n} on (logs: '
                                           f'{out}/graph/logs)')
                        results.update({c: {'status': 'failed', 'reason': stalled[0]}
                                        for c in loops if c not in results})
                        break
                    time.sleep(POLL_S)
            last_news = time.monotonic()
            rec = trial.run_patient(i, p, ())          # the reference, the reachability
            rec['results'] = {**results, **rec['results']}
            rec['params'] = trial.sampled_params(p, co)
            journal.write(rec)
            if progress is not None:
                progress(1)
    finally:
        journal.close()
        processes.stop(g)
    return outcome.failures(g) + stalled
