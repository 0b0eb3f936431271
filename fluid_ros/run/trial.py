"""``fluid-ros trial``: a virtual-patient cohort × controllers, locally or on Dask (no ROS).

One code path for every executor: patients are submitted to a ``concurrent.futures``
executor — a local process pool, or ``distributed.Client(...).get_executor()`` for a
Dask cluster — and each finished patient is appended as one JSON line to
``OUT/patients.jsonl`` (flushed at once, fsynced in batches: :class:`Journal`). Each
patient is drawn in the worker that runs it, so the client only journals. ``--resume``
reads that journal and runs only the missing patients. When all are done, the journal is
streamed once into ``patients.csv``, ``trial.json``, the figures and ``report.html``
(trial_report.py); nothing holds all trajectories in
memory: the BV and dose bands are per-minute histograms.

A patient whose run raises, or whose controller's solver failed, is recorded with its
status and reason and never stops the trial.

Test-only: ``FLUID_ROS_TRIAL_HOLD`` (:func:`hold`) parks a trial at a point a test names, so
the test can interrupt it exactly there. Nothing sets it outside test/test_trial.py.
"""
# Over 300 lines: arms, paired statistics and back-ends share the per-patient rows.

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from fluid_ros import blas
from fluid_ros.control.controller import FALLBACK, decision_flags
from fluid_ros.errors import ParameterError
from fluid_ros.run import clairvoyant, factory, reachability, sim
from fluid_ros.run.cohort import Cohort

# the summary.json metrics a trial aggregates (scalars of sim.summary)
METRICS = ('final_bv_ml', 'final_error_pct', 'overshoot_pct', 'settling_time_min',
           'iae_ml_min', 'mdpe_pct', 'mdape_pct', 'wobble_pct', 'total_volume_ml',
           'peak_rate_ml_min', 'first_dose_ml_min', 'bound_violations',
           # the FDA's closed-loop set (msg_docs/metrics.md)
           'time_within_10pct', 'time_within_20pct', 'time_within_30pct', 'rise_time_min',
           'settling_time_10pct_min', 'steady_state_error_ml', 'divergence_pct_per_h')
JOURNAL = 'patients.jsonl'
# a controller's paired gap to the clairvoyant reference (its value − the reference's)
GAP_METRICS = ('abs_final_error_pct', 'mdape_pct', 'total_volume_ml')

# Test-only hook: "POINT:PATH" holds the trial at POINT ("patient=I": patient I's run, in its
# worker; "aggregate": the aggregation, after its first patient's rows). There it appends
# "holding POINT" to PATH and waits (a signal still interrupts it) for at most HOLD_MAX_S.
HOLD_ENV = 'FLUID_ROS_TRIAL_HOLD'
HOLD_MAX_S = 600.0


def hold(point: str) -> None:
    """Test-only: wait here if ``FLUID_ROS_TRIAL_HOLD`` names ``point`` (else return at once).

    So a test can interrupt a trial in a state it chose and knows it is in (the line in
    PATH), instead of sending its signal after a guessed delay. Bounded (``HOLD_MAX_S``):
    a variable left set can delay a trial, never stop it.

    Parameters
    ----------
    point : str
        This point's name: ``patient=I`` (patient I's run) or ``aggregate``.
    """
    want, _, path = os.environ.get(HOLD_ENV, '').partition(':')
    if want != point or not path:
        return
    with open(path, 'a', encoding='utf-8') as fh:
        fh.write(f'holding {point} pid {os.getpid()}\n')
    end = time.monotonic() + HOLD_MAX_S
    while time.monotonic() < end:
        time.sleep(0.05)             # SIGINT raises KeyboardInterrupt here, as anywhere


def run_patient(index: int, params: Mapping[str, Any],
                controllers: Sequence[str]) -> dict[str, Any]:
    """One patient, every controller and the clairvoyant reference.

    Metrics, status and the trajectories for the bands; ``cpu_ms``, the process CPU time of
    each phase [ms] (the trial profile, bench/bench_trial.py): ``reachability``, and per
    controller ``C.build`` (its construction; the clairvoyant's: its open-loop solve),
    ``C.run`` (the closed loop: controller steps, pump, patient) and ``C.metrics``.

    Top-level and picklable: this is what a pool or Dask worker executes.

    Parameters
    ----------
    index : int
        The patient's index in the cohort.
    params : Mapping[str, Any]
        The patient's validated scenario parameters.
    controllers : Sequence[str]
        The controllers to run (``factory.controller`` names); the clairvoyant reference
        is run after them.

    Returns
    -------
    dict
        ``patient`` (the index), ``reachable`` (the oracle's verdict; None, with
        ``reachable_error``, if it raised), ``results`` (per controller and the reference:
        :func:`result_entry`'s entry, or status ``failed`` with the exception as ``reason``
        and ``trace``) and ``cpu_ms``.
    """
    blas.single_thread()                          # a Dask worker has no initializer
    hold(f'patient={index}')                      # test-only (HOLD_ENV); unset: returns
    out: dict[str, Any] = {'patient': index, 'results': {}}
    lap = CpuLaps()
    affine = None                 # V_B's map from the dose: the oracle's and the reference's
    try:
        affine = reachability.bv_affine(params)
        out['reachable'] = bool(reachability.target_reachable(params, affine)['target_reachable'])
    except Exception as exc:  # noqa: BLE001 - reported per patient, never fatal
        out['reachable'] = None
        out['reachable_error'] = f'{type(exc).__name__}: {exc}'
    lap('reachability')
    for c in (*controllers, clairvoyant.NAME):
        try:
            ctrl = clairvoyant.controller(params, affine) if c == clairvoyant.NAME else \
                factory.controller(c, params)
            lap(f'{c}.build')
            run = sim.run(params, c, controller=ctrl)
            lap(f'{c}.run')
            out['results'][c] = _result(run, params)
        except Exception as exc:  # noqa: BLE001 - a patient that raises is a result
            out['results'][c] = {'status': 'failed',
                                 'reason': f'{type(exc).__name__}: {exc}'[:300],
                                 'trace': traceback.format_exc(limit=3)[-500:],
                                 'failed_solves': 0}
        lap(f'{c}.metrics')
    out['cpu_ms'] = lap.ms
    return out


def failed_draw(cohort: Cohort, index: int, controllers: Sequence[str],
                exc: ParameterError) -> dict[str, Any]:
    """The journal line of a patient whose draw failed: every controller failed, why.

    Parameters
    ----------
    cohort : Cohort
        The cohort.
    index : int
        The patient's index.
    controllers : Sequence[str]
        The trial's controllers.
    exc : ParameterError
        Why the draw failed.

    Returns
    -------
    dict
        ``patient``, ``reachable`` None, ``params`` (:func:`param_names`, each None) and
        ``results``: each controller with status ``failed`` and ``str(exc)`` as reason.
    """
    return {'patient': index, 'reachable': None,
            'params': dict.fromkeys(param_names(cohort)),
            'results': {c: {'status': 'failed', 'reason': str(exc)} for c in controllers}}


class CpuLaps:
    """This process's CPU time [ms] per phase: ``lap(name)`` ends the phase begun at the last."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        self._t = time.process_time()

    def __call__(self, phase: str) -> None:
        now = time.process_time()
        self.ms[phase] = round(1e3 * (now - self._t), 3)
        self._t = now


def draw_and_run(cohort: Cohort, seed: int, index: int,
                 controllers: Sequence[str]) -> dict[str, Any]:
    """Draw patient ``index`` and run it (:func:`run_patient`), in the worker.

    The draw (and a family's physiological screen: cohort.unphysiological) is off the
    client, which only journals. A draw that fails is a result: every controller failed,
    with the reason.

    Parameters
    ----------
    cohort : Cohort
        The cohort.
    seed : int
        The trial's seed.
    index : int
        The patient's index.
    controllers : Sequence[str]
        The controllers to run.

    Returns
    -------
    dict
        :func:`run_patient`'s record with ``params`` (:func:`sampled_params`) and the
        draw's CPU time (``cpu_ms['sample']``); :func:`failed_draw`'s if the draw failed.
    """
    blas.single_thread()
    lap = CpuLaps()
    try:
        params = cohort.sample(seed, index)
    except ParameterError as exc:                # an invalid draw is a result, not a stop
        return failed_draw(cohort, index, controllers, exc)
    lap('sample')
    rec = run_patient(index, params, controllers)
    rec['params'] = sampled_params(params, cohort)
    rec['cpu_ms'] = {**lap.ms, **rec['cpu_ms']}
    return rec


def journal_line(cohort: Cohort, seed: int, index: int, controllers: Sequence[str]) -> str:
    """:func:`draw_and_run`'s record as its journal line, encoded in the worker.

    So the client only writes the line (its CPU per patient: bench/bench_trial.py).

    Parameters
    ----------
    cohort : Cohort
        The cohort.
    seed : int
        The trial's seed.
    index : int
        The patient's index.
    controllers : Sequence[str]
        The controllers to run.

    Returns
    -------
    str
        The record as :func:`encode` writes it.
    """
    return encode(draw_and_run(cohort, seed, index, controllers))


def task_lines(task: Callable[..., str], cohort: Cohort, seed: int, indices: Sequence[int],
               controllers: Sequence[str]) -> list[str]:
    """The journal lines of these patients, one after the other (one executor task).

    Parameters
    ----------
    task : Callable[..., str]
        Runs one patient: ``task(cohort, seed, index, controllers)`` → its journal line.
    cohort : Cohort
        The cohort.
    seed : int
        The trial's seed.
    indices : Sequence[int]
        The patients' indices.
    controllers : Sequence[str]
        The controllers to run.

    Returns
    -------
    list of str
        One line per patient, in the order of ``indices``.
    """
    return [task(cohort, seed, i, controllers) for i in indices]


def encode(record: Mapping[str, Any]) -> str:
    """One journal line (JSON, no newline).

    Parameters
    ----------
    record : Mapping[str, Any]
        A patient's record.

    Returns
    -------
    str
        Compact JSON; a NaN or infinity is written as ``NaN`` / ``Infinity``.
    """
    return json.dumps(record, allow_nan=True, separators=(',', ':'))


def _result(run: sim.Run, params: Mapping[str, Any]) -> dict[str, Any]:
    """One controller's entry of a patient's journal line (an in-process run)."""
    decisions = [{'status': d.status, **decision_flags(d)} for d in run.decisions]
    reasons = sorted({r for d in run.decisions if d.status != 'ok' for r in d.reasons})
    return result_entry(sim.summary(run, params, verify_plans=False), decisions,
                        run.series()['true_bv_ml'], run.column('delivered_ml_min'), reasons)


def result_entry(s: Mapping[str, Any], decisions: Sequence[Mapping[str, Any]],
                 bv_ml: Sequence[float], rate_ml_min: Sequence[float],
                 reasons: Sequence[str]) -> dict[str, Any]:
    """A journal entry from a run's metrics (``s``), decisions and trajectories.

    Parameters
    ----------
    s : Mapping[str, Any]
        The run's metrics (``sim.summary``); those of ``METRICS`` are kept.
    decisions : Sequence[Mapping[str, Any]]
        Each one's ``status`` and its flags (record_schema.decision_flags), from an
        in-process run or a bag's decision records (through the graph: io/graph_trial.py).
    bv_ml : Sequence[float]
        The true blood-volume trajectory [mL].
    rate_ml_min : Sequence[float]
        The delivered rate of each period [mL/min].
    reasons : Sequence[str]
        The reasons of the decisions that were not ``ok``.

    Returns
    -------
    dict
        The ``METRICS`` (None where ``s`` has none); ``status`` (``degraded`` if any
        decision was not ``ok``, else ``ok``); the counts ``failed_solves``,
        ``backup_solves``, ``fallback_periods`` and ``lost_periods``; ``reason`` (the
        reasons joined, at most 300 characters); ``bv_ml`` and ``rate_ml_min`` rounded to
        1e-3 mL and 1e-4 mL/min.
    """
    res = {k: s.get(k) for k in METRICS}
    res.update(status='degraded' if any(d['status'] != 'ok' for d in decisions) else 'ok',
               failed_solves=sum(1 for d in decisions if d.get('solver_failed')),
               backup_solves=sum(1 for d in decisions if d.get('backup_solve')),
               # periods dosed at the fallback rate: no usable sample for longer than the
               # gate's gap (measurement.max_gap_min, max_consecutive_rejects), or no plan;
               # lost_periods: those for want of a sample
               fallback_periods=sum(1 for d in decisions if d['status'] == FALLBACK),
               lost_periods=sum(1 for d in decisions if d.get('sample_lost')),
               reason='; '.join(reasons)[:300],
               bv_ml=[round(float(v), 3) for v in bv_ml],
               rate_ml_min=[round(float(v), 4) for v in rate_ml_min])
    return res


def journal_in_patient_order(path: Path) -> Iterator[dict[str, Any]]:
    """The journal's records sorted by patient, one in memory at a time.

    The journal is in completion order (it depends on the executor); one pass collects
    (patient, byte offset), the second reads the lines in patient order. A torn or
    unreadable line ends the journal (the lines after it are not read).

    Parameters
    ----------
    path : Path
        The journal (``patients.jsonl``).

    Yields
    ------
    dict
        One patient's record, by increasing patient index.
    """
    index: list[tuple[int, int]] = []
    with path.open('rb') as fh:
        offset = 0
        for raw in fh:
            if not raw.endswith(b'\n'):
                break
            try:
                index.append((int(json.loads(raw)['patient']), offset))
            except (ValueError, KeyError, TypeError):
                break
            offset += len(raw)
        for _, off in sorted(index):
            fh.seek(off)
            yield json.loads(fh.readline())


def repair_journal(path: Path) -> set[int]:
    """Cut a torn last line; return the patients already done.

    The file is cut after the last complete line that reads as a record (a line that does
    not, and all after it, are removed).

    Parameters
    ----------
    path : Path
        The journal; it need not exist.

    Returns
    -------
    set of int
        The indices of the patients it records (empty if there is no file).
    """
    if not path.exists():
        return set()
    good, done = 0, set()
    with path.open('rb') as fh:
        for raw in fh:
            if not raw.endswith(b'\n'):
                break
            try:
                done.add(int(json.loads(raw)['patient']))
            except (ValueError, KeyError, TypeError):
                break
            good += len(raw)
    with path.open('r+b') as fh:
        fh.truncate(good)
    return done


class Journal:
    """Append-only, one JSON line per finished patient; fsynced in batches.

    Each line goes to the operating system at once (a crash of the trial loses none); the
    file is fsynced once ``SYNC_EVERY`` lines or ``SYNC_S`` have gone by since the last
    fsync, and on close. So a power loss or a kernel crash loses at most the lines of one
    batch (≤ ``SYNC_EVERY`` patients, ≤ ``SYNC_S`` of their results), and ``--resume``
    reruns exactly those (repair_journal). An fsync per patient took 0.3 ms of the
    client's time on this machine's disk (3 s per 10,000 patients).

    Parameters
    ----------
    path : Path
        The journal file, opened for appending (created if it does not exist).
    """

    SYNC_EVERY = 100
    SYNC_S = 1.0

    def __init__(self, path: Path) -> None:
        self.fh = path.open('a', encoding='utf-8')
        self.unsynced, self.synced_at = 0, time.monotonic()

    def write(self, record: Mapping[str, Any] | str) -> None:
        """Append one record, or its line already encoded (:func:`encode`)."""
        self.fh.write((record if isinstance(record, str) else encode(record)) + '\n')
        self.fh.flush()
        self.unsynced += 1
        if self.unsynced >= self.SYNC_EVERY or time.monotonic() - self.synced_at >= self.SYNC_S:
            self.sync()

    def sync(self) -> None:
        os.fsync(self.fh.fileno())
        self.unsynced, self.synced_at = 0, time.monotonic()

    def close(self) -> None:
        if not self.fh.closed:
            self.sync()
            self.fh.close()


def local_executor(jobs: int) -> cf.Executor:
    """A process pool whose workers use single-threaded BLAS (fluid_ros/blas.py).

    Parameters
    ----------
    jobs : int
        The number of worker processes.

    Returns
    -------
    cf.Executor
        A ``ProcessPoolExecutor`` whose workers are spawned (not forked).
    """
    import multiprocessing as mp
    blas.set_env()                               # inherited by the spawned workers
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context('spawn'),
                                  initializer=blas.single_thread)


def stop_local_workers(executor: cf.Executor) -> None:
    """An interrupted trial: end the local pool's workers now, abandoning their patients.

    Only the parent writes the journal, so a killed worker loses nothing recorded; a resume
    runs its patient again. Without this the interpreter's exit would wait for every
    running (and already queued) patient to finish.

    Parameters
    ----------
    executor : cf.Executor
        The pool (:func:`local_executor`): its ``terminate_workers`` where Python has it
        (≥ 3.14), else each of its processes is terminated.
    """
    terminate = getattr(executor, 'terminate_workers', None)      # Python ≥ 3.14
    if terminate is not None:
        terminate()
        return
    for proc in list((getattr(executor, '_processes', None) or {}).values()):
        proc.terminate()                  # the pool then shuts itself down as broken


TRIAL_EXTRA = "pip install 'fluid_ros[trial]'"     # dask + distributed: setup.py's 'trial'


def require_dask() -> None:
    """ParameterError naming the extra if Dask's distributed is not installed (no import).

    Raises
    ------
    ParameterError
        If the ``distributed`` package cannot be found.
    """
    import importlib.util
    if importlib.util.find_spec('distributed') is None:
        raise ParameterError(f'--scheduler: a Dask cluster needs dask and distributed, which '
                             f'are not installed ({TRIAL_EXTRA})')


def dask_executor(address: str) -> tuple[cf.Executor, Any]:
    """An executor on a running Dask scheduler (``tcp://host:8786``) and its client.

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``tcp://host:8786``.

    Returns
    -------
    executor : cf.Executor
        The client's executor (``pure=False``).
    client : distributed.Client
        The client, connected with a 30 s timeout.

    Raises
    ------
    ParameterError
        If Dask's distributed is not installed (:func:`require_dask`).
    """
    require_dask()
    from distributed import Client
    client = Client(address, timeout=30)
    return client.get_executor(pure=False), client


def run(cohort: Cohort, patients: Iterable[int], controllers: Sequence[str], seed: int,
        out: Path, executor: cf.Executor, progress: Callable[[int], None] | None = None,
        max_in_flight: int = 64, task: Callable[..., str] | None = None,
        patients_per_task: int = 1) -> int:
    """Run the patients not yet in the journal; returns how many were run now.

    At most ``max_in_flight`` patients are queued at once, so memory stays flat in N.

    Parameters
    ----------
    cohort : Cohort
        The cohort.
    patients : Iterable[int]
        The patients' indices; those the journal already holds are skipped (its torn last
        line cut first: :func:`repair_journal`).
    controllers : Sequence[str]
        The controllers to run.
    seed : int
        The trial's seed.
    out : Path
        The trial's directory (created if missing); the journal is ``out / JOURNAL``.
    executor : cf.Executor
        Where the tasks run (:func:`local_executor`, :func:`dask_executor`).
    progress : Callable[[int], None] or None, optional
        Called with 1 for each patient journaled; None (the default): not called.
    max_in_flight : int, optional
        The most patients submitted and not yet journaled; default 64.
    task : Callable[..., str] or None, optional
        ``task(cohort, seed, index, controllers)`` runs one patient and returns its journal
        line (default :func:`journal_line`; bench/bench_trial.py times the client with a
        free one).
    patients_per_task : int, optional
        Patients one executor task runs in turn (:func:`task_lines`); their lines are
        journaled when the task ends. More than 1 divides the client's and the scheduler's
        work per patient (a large Dask cluster: msg_docs/trial.md). Default 1.

    Returns
    -------
    int
        The number of patients journaled by this call.
    """
    # Long (41 lines) on purpose: the submit / wait / journal loop and what an interrupt or
    # a failure leaves behind, in one place.
    task = task or journal_line
    out.mkdir(parents=True, exist_ok=True)
    path = out / JOURNAL
    done = repair_journal(path)
    todo = [i for i in patients if i not in done]
    chunks = iter([todo[k:k + patients_per_task]
                   for k in range(0, len(todo), patients_per_task)])
    journal = Journal(path)
    n = 0
    pending: dict[cf.Future, int] = {}          # a task → how many patients it runs
    try:
        while True:
            while sum(pending.values()) < max_in_flight:
                chunk = next(chunks, None)
                if chunk is None:
                    break
                pending[executor.submit(task_lines, task, cohort, seed, chunk,
                                        tuple(controllers))] = len(chunk)
            if not pending:
                break
            finished, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                del pending[fut]
                for line in fut.result():
                    journal.write(line)
                    n += 1
                    if progress is not None:
                        progress(1)
    except KeyboardInterrupt:       # the owner ends the pool (stop_local_workers): a future
        raise                       # cancelled here would crash its manager (CPython 3.11)
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise
    finally:
        journal.close()
    return n


def param_names(cohort: Cohort) -> list[str]:
    """The parameters that vary between patients (columns of patients.csv).

    Parameters
    ----------
    cohort : Cohort
        The cohort.

    Returns
    -------
    list of str
        The cohort's sampled names, then ``hemorrhage.breakpoints_min``,
        ``hemorrhage.rates_ml_min`` and ``sensor.seed``.
    """
    return cohort.sampled_names() + ['hemorrhage.breakpoints_min', 'hemorrhage.rates_ml_min',
                                      'sensor.seed']


def sampled_params(params: Mapping[str, Any], cohort: Cohort) -> dict[str, Any]:
    """One patient's values of :func:`param_names`.

    Parameters
    ----------
    params : Mapping[str, Any]
        The patient's scenario parameters.
    cohort : Cohort
        Its cohort.

    Returns
    -------
    dict
        The values of :func:`param_names` by name.
    """
    return {k: params[k] for k in param_names(cohort)}


# ----------------------------------------------------------------- aggregation
def quantiles(values: Sequence[float]) -> dict[str, float | None]:
    """median, IQR, p5, p95 of the finite values (None when there are none).

    Parameters
    ----------
    values : Sequence[float]
        The values; None and non-finite ones are left out.

    Returns
    -------
    dict
        ``median``, ``iqr`` (p75 − p25), ``p5`` and ``p95``.
    """
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {'median': None, 'iqr': None, 'p5': None, 'p95': None}
    q5, q25, q50, q75, q95 = np.percentile(v, [5, 25, 50, 75, 95])
    return {'median': float(q50), 'iqr': float(q75 - q25), 'p5': float(q5), 'p95': float(q95)}


def bootstrap_median_ci(diff: Sequence[float], n_boot: int = 2000,
                        seed: int = 0) -> list[float] | None:
    """Percentile-bootstrap 95 % CI of the median of paired differences.

    Parameters
    ----------
    diff : Sequence[float]
        The paired differences; None and non-finite ones are left out.
    n_boot : int, optional
        Bootstrap resamples; default 2000.
    seed : int, optional
        Seed of the resampling; default 0.

    Returns
    -------
    list of float or None
        [2.5 %, 97.5 %] percentiles of the resampled medians; None if fewer than two
        differences are left.
    """
    d = np.asarray([x for x in diff if x is not None and math.isfinite(x)], dtype=float)
    if d.size < 2:
        return None
    rng = np.random.default_rng(seed)
    chunk = max(1, min(n_boot, 500_000 // d.size))   # ≤ 0.5 M resampled values at a time
    meds = np.concatenate([np.median(d[rng.integers(0, d.size, size=(min(chunk, n_boot - k),
                                                                     d.size))], axis=1)
                           for k in range(0, n_boot, chunk)])
    lo, hi = np.percentile(meds, [2.5, 97.5])
    return [float(lo), float(hi)]


class Bands:
    """Per-time-step histograms of a trajectory (flat memory), read back as percentiles.

    Parameters
    ----------
    lo, hi : float
        The range of the bin edges, in the trajectory's unit (e.g. [mL]); a value outside it
        falls in the first or the last bin.
    width : float
        The bin width, in the same unit: the percentiles' resolution.
    """

    def __init__(self, lo: float, hi: float, width: float) -> None:
        self.edges = np.arange(lo, hi + width, width)
        self.counts: np.ndarray | None = None

    def add(self, series: Sequence[float]) -> None:
        x = np.asarray(series, dtype=float)
        if self.counts is None:
            self.counts = np.zeros((x.size, self.edges.size + 1), dtype=np.int64)
        n = min(x.size, self.counts.shape[0])
        idx = np.searchsorted(self.edges, x[:n])
        self.counts[np.arange(n), idx] += 1

    def percentiles(self, qs: Sequence[float]) -> np.ndarray:
        """(len(qs), steps) bin-centre percentiles (bin width resolution)."""
        if self.counts is None:
            return np.zeros((len(qs), 0))
        centres = np.concatenate([[self.edges[0]], 0.5 * (self.edges[1:] + self.edges[:-1]),
                                  [self.edges[-1]]])
        cum = np.cumsum(self.counts, axis=1)
        total = cum[:, -1:]
        out = np.empty((len(qs), self.counts.shape[0]))
        for j, q in enumerate(qs):
            k = np.argmax(cum >= np.maximum(1, np.ceil(q / 100.0 * total)), axis=1)
            out[j] = centres[k]
        return out


class _Tally:
    """One controller's counts, metric values and percentile bands over a trial."""

    COUNTS = ('completed', 'failed_patients', 'failed_solves', 'backup_solves',
              'fallback_periods', 'lost_periods', 'patients_lost', 'bound_violations',
              'within_2', 'within_5', 'within_10', 'reachable', 'within_2_reachable',
              'overshoot_gt5')

    def __init__(self) -> None:
        self.k = dict.fromkeys(self.COUNTS, 0)
        self.vals: dict[str, list[float]] = {m: [] for m in METRICS}
        self.bands = (Bands(1500.0, 8000.0, 5.0), Bands(0.0, 1000.0, 0.5))

    def add(self, r: dict[str, Any], reachable: bool | None) -> bool:
        """Count one patient's result; False if it failed (no metrics then)."""
        k = self.k
        if r['status'] == 'failed':
            k['failed_patients'] += 1
            return False
        k['completed'] += 1
        k['failed_solves'] += r.get('failed_solves', 0)
        k['fallback_periods'] += r.get('fallback_periods', 0)
        k['lost_periods'] += r.get('lost_periods', 0)
        k['patients_lost'] += r.get('lost_periods', 0) > 0
        k['backup_solves'] += r.get('backup_solves', 0)
        k['bound_violations'] += int(r.get('bound_violations') or 0)
        err = abs(r['final_error_pct'])
        k['within_2'] += err <= 2.0
        k['within_5'] += err <= 5.0
        k['within_10'] += err <= 10.0
        k['overshoot_gt5'] += (r.get('overshoot_pct') or 0.0) > 5.0
        if reachable:
            k['reachable'] += 1
            k['within_2_reachable'] += err <= 2.0
        for m in METRICS:
            v = r.get(m)
            self.vals[m].append(float('nan') if v is None else float(v))
        self.bands[0].add(r['bv_ml'])
        self.bands[1].add(r['rate_ml_min'])
        return True

    def result(self) -> dict[str, Any]:
        """This controller's entry of trial.json."""
        k = self.k
        done = max(1, k['completed'])
        return {'completed': k['completed'], 'failed_patients': k['failed_patients'],
                'failed_solves': k['failed_solves'], 'backup_solves': k['backup_solves'],
                'fallback_periods': k['fallback_periods'],
                'lost_periods': k['lost_periods'], 'patients_lost': k['patients_lost'],
                'bound_violations': k['bound_violations'],
                'within_2pct_final': k['within_2'] / done,
                'within_5pct_final': k['within_5'] / done,
                'within_10pct_final': k['within_10'] / done,
                'reachable_patients': k['reachable'],
                'within_2pct_final_reachable': k['within_2_reachable'] / max(1, k['reachable']),
                'overshoot_above_5pct': k['overshoot_gt5'] / done,
                'metrics': {m: quantiles(self.vals[m]) for m in METRICS}}


def _median_ci(diff: Sequence[float], seed: int) -> dict[str, Any]:
    """The median of paired differences and its bootstrap 95 % CI."""
    return {'median_diff': quantiles(diff)['median'], 'ci95': bootstrap_median_ci(diff, seed=seed)}


def _median_cis(lists: Mapping[tuple[str, str], Sequence[float]],
                seed: int) -> dict[tuple[str, str], dict[str, Any]]:
    """:func:`_median_ci` of each list, on two threads.

    The bootstrap's partitions release the GIL, and each CI draws from its own generator
    (``seed``), so the numbers are those of one thread; at 10,000 patients its 25 CIs were
    most of the aggregation. Each thread holds ≤ 0.5 M resampled values (~12 MB) at a time.
    """
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        futures = {k: pool.submit(_median_ci, v, seed) for k, v in lists.items()}
        return {k: f.result() for k, f in futures.items()}


def _gap_values(r: Mapping[str, Any], ref: Mapping[str, Any]) -> dict[str, float]:
    """A patient's ``GAP_METRICS`` differences (controller − reference), where both have them."""
    out = {}
    for m in GAP_METRICS:
        key = 'final_error_pct' if m == 'abs_final_error_pct' else m
        a, b = r.get(key), ref.get(key)
        if a is not None and b is not None:
            a, b = (abs(a), abs(b)) if m == 'abs_final_error_pct' else (a, b)
            out[m] = float(a) - float(b)
    return out


def _csv_row(rec: dict[str, Any], c: str, r: dict[str, Any], param_keys: list[str]) -> list:
    return [rec['patient'], c, r['status'], r.get('reason', ''), rec.get('reachable'),
            *[json.dumps(rec['params'][k]) if isinstance(rec['params'][k], list)
              else rec['params'][k] for k in param_keys],
            r.get('failed_solves', 0), *[r.get(m) for m in METRICS]]


def aggregate(out: Path, cohort_name: str, n_patients: int, seed: int,
              controllers: Sequence[str], wall_s: float,
              csv_path: Path | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Stream the journal once: patients.csv, the trial.json dict, and the figure data.

    One pass (a trial can be larger than memory): each patient's rows and every tally.
    The paired differences are the first controller minus the second, per patient; each
    controller's gap to the clairvoyant reference is its own minus the reference's.

    Parameters
    ----------
    out : Path
        The trial's directory, holding the journal (``JOURNAL``).
    cohort_name : str
        The cohort's name, for trial.json.
    n_patients : int
        The trial's number of patients, for trial.json.
    seed : int
        The trial's seed, for trial.json; also seeds the bootstrap CIs.
    controllers : Sequence[str]
        The trial's controllers (the reference is added); the first two are paired.
    wall_s : float
        The trial's wall time [s], for trial.json.
    csv_path : Path or None, optional
        Where patients.csv is written; None (the default): ``out / 'patients.csv'``.

    Returns
    -------
    result : dict
        The trial.json dict: cohort, patients, seed, wall time, ``recorded_patients``, per
        controller its counts and metric quantiles, the reference's name,
        ``gap_to_reference`` (median and 95 % CI of ``GAP_METRICS``) and ``paired``
        (median and 95 % CI of each metric's difference; empty with fewer than two
        controllers, else with ``paired_controllers``).
    figs : dict
        The figure data: ``bands`` (per controller, the 5/25/50/75/95 % bands of BV and
        rate), ``values`` (per controller, each metric's values) and ``volume_pairs``.
    """
    # Long (60 lines) on purpose: the one pass writes the rows and feeds the tallies.
    import csv
    ref = clairvoyant.NAME
    columns = [*controllers, ref]
    tally = {c: _Tally() for c in columns}
    paired: dict[str, list[float]] = {m: [] for m in METRICS}
    gaps: dict[str, dict[str, list[float]]] = {c: {m: [] for m in GAP_METRICS}
                                               for c in controllers}
    volume_pairs: list[tuple[float, float]] = []
    param_keys: list[str] | None = None
    seen = 0
    with (csv_path or out / 'patients.csv').open('w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        for rec in journal_in_patient_order(out / JOURNAL):
            seen += 1
            if param_keys is None:
                param_keys = sorted(rec['params'])
                w.writerow(['patient', 'controller', 'status', 'reason', 'target_reachable',
                            *param_keys, 'failed_solves', *METRICS])
            ok = {}
            for c in columns:
                if c == ref and ref not in rec['results']:
                    continue                 # a journal written without the reference
                r = rec['results'].get(c, {'status': 'failed', 'reason': 'missing'})
                w.writerow(_csv_row(rec, c, r, param_keys))
                if tally[c].add(r, rec.get('reachable')):
                    ok[c] = r
            if seen == 1:
                hold('aggregate')           # test-only (HOLD_ENV); unset: returns
            if len(controllers) >= 2 and controllers[0] in ok and controllers[1] in ok:
                a, b = ok[controllers[0]], ok[controllers[1]]
                for m in METRICS:
                    if a.get(m) is not None and b.get(m) is not None:
                        paired[m].append(float(a[m]) - float(b[m]))
                if a.get('total_volume_ml') is not None and b.get('total_volume_ml') is not None:
                    volume_pairs.append((float(a['total_volume_ml']), float(b['total_volume_ml'])))
            for c in controllers:
                if c in ok and ref in ok:
                    for m, v in _gap_values(ok[c], ok[ref]).items():
                        gaps[c][m].append(v)
    result: dict[str, Any] = {'cohort': cohort_name, 'patients': n_patients, 'seed': seed,
                              'wall_s': wall_s, 'recorded_patients': seen,
                              'controllers': {c: t.result() for c, t in tally.items()
                                              if c != ref or t.k['completed']
                                              or t.k['failed_patients']},
                              'reference': ref, 'paired': {}}
    cis = _median_cis({**{(c, m): v for c, g in gaps.items() for m, v in g.items()},
                       **({('paired', m): v for m, v in paired.items()}
                          if len(controllers) >= 2 else {})}, seed)
    result['gap_to_reference'] = {c: {m: cis[c, m] for m in g} for c, g in gaps.items()}
    if len(controllers) >= 2:
        result['paired_controllers'] = [controllers[0], controllers[1]]
        result['paired'] = {m: cis['paired', m] for m in METRICS}
    pct = [5, 25, 50, 75, 95]
    figs = {'bands': {c: (t.bands[0].percentiles(pct), t.bands[1].percentiles(pct))
                      for c, t in tally.items()},
            'values': {c: t.vals for c, t in tally.items()}, 'volume_pairs': volume_pairs}
    return result, figs
