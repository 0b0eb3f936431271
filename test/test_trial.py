"""Issue 10: cohorts and `fluid-ros trial` (local pool, Dask, resume, failures, bookkeeping).

Oracles: numpy's own percentiles and medians for the aggregates; a Dask LocalCluster
(real scheduler and worker processes on 127.0.0.1) against the local pool; an
uninterrupted trial against an interrupted-then-resumed one.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from fluid_ros.errors import ParameterError
from fluid_ros.run import cohort, scenarios, trial

EXE = [sys.executable, '-m', 'fluid_ros.cli']


def cli(args: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(EXE + args, capture_output=True, text=True, timeout=600, **kw)


def rows(out: Path) -> list[str]:
    return (out / 'patients.csv').read_text().splitlines()


def stable(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != 'wall_s'}


# ----- cohort files
@pytest.mark.parametrize('name', ['nominal', 'mismatch', 'trauma'])
def test_shipped_cohorts_load_and_keep_the_nominal_model(name):
    co = cohort.load(name)
    p = co.sample(7, 3)
    assert (p['model.K_per_min'], p['model.alpha']) == (0.05, 1.5)
    assert p['sensor.noise'] == 'uniform'
    for d in co.patient.values():
        assert d.provenance


def test_a_patient_is_the_same_whatever_the_order():
    co = cohort.load('trauma')
    forward = [co.sample(11, i) for i in range(20)]
    backward = [co.sample(11, i) for i in reversed(range(20))][::-1]
    assert forward == backward
    assert forward[0] != forward[1]
    bleeding = [p for p in forward if p['hemorrhage.rates_ml_min']]
    assert 0 < len(bleeding) < 20          # probability 0.5


@pytest.mark.parametrize('bad, words', [
    ({'dist': 'gamma', 'provenance': 'x'}, 'dist'),
    ({'dist': 'normal', 'mean': 0.05, 'provenance': 'x'}, 'sd'),
    ({'dist': 'normal', 'mean': 0.05, 'sd': -1, 'provenance': 'x'}, 'spread'),
    ({'dist': 'lognormal', 'median': 0.05, 'sigma': 0.5}, 'provenance'),
    ({'dist': 'uniform', 'lo': 0.2, 'hi': 0.1, 'provenance': 'x'}, 'lo < hi'),
    ({'dist': 'fixed', 'value': float('nan'), 'provenance': 'x'}, 'finite'),
    ({'dist': 'fixed', 'value': 99.0, 'provenance': 'x'}, 'outside'),
])
def test_a_bad_distribution_fails_naming_the_field(tmp_path, bad, words):
    f = tmp_path / 'bad.yaml'
    import yaml
    f.write_text(yaml.safe_dump({'cohort': {'name': 'bad', 'patient': {
        'patient.K_per_min': bad}}}))
    with pytest.raises(ParameterError) as e:
        cohort.load(str(f))
    assert 'patient.K_per_min' in str(e.value) and words in str(e.value)
    out = tmp_path / 'out'
    r = cli(['trial', '--cohort', str(f), '--patients', '3', '--out', str(out)])
    assert r.returncode == 2 and r.stderr.count('\n') == 1, r.stderr
    assert not out.exists()                 # nothing written


def test_a_cohort_cannot_change_the_controllers_model(tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text('cohort:\n  name: x\n  overrides: {model.alpha: 3.0}\n')
    with pytest.raises(ParameterError, match="never the controllers' model"):
        cohort.load(str(f))


# ----- failures are results
def test_a_patient_that_raises_is_recorded_not_fatal():
    p = dict(scenarios.load('paper'), **{'rhc.epsilon': 1e4})   # singular transcription
    rec = trial.run_patient(5, p, ('rhc', 'pid'))
    assert rec['results']['rhc']['status'] == 'failed'
    assert 'epsilon' in rec['results']['rhc']['reason']
    assert rec['results']['pid']['status'] == 'ok'


# ----- aggregates against numpy
def test_quantiles_and_bootstrap_against_numpy():
    rng = np.random.default_rng(1)
    x = rng.normal(3.0, 2.0, 501)
    q = trial.quantiles(list(x) + [float('nan')])
    assert q['median'] == pytest.approx(np.median(x))
    assert q['iqr'] == pytest.approx(np.percentile(x, 75) - np.percentile(x, 25))
    assert q['p5'] == pytest.approx(np.percentile(x, 5))
    lo, hi = trial.bootstrap_median_ci(x, seed=3)
    assert lo < np.median(x) < hi
    assert hi - lo < 1.0                      # ~ 2·1.96·1.25·σ/√n = 0.55


def test_bands_match_numpy_percentiles_to_the_bin_width():
    rng = np.random.default_rng(2)
    data = rng.normal(5000.0, 300.0, (400, 61))
    b = trial.Bands(1500.0, 8000.0, 5.0)
    for row in data:
        b.add(row)
    got = b.percentiles([5, 50, 95])
    # the bands are rank-based: the smallest value whose empirical CDF reaches q
    want = np.percentile(data, [5, 50, 95], axis=0, method='inverted_cdf')
    assert np.max(np.abs(got - want)) <= 5.0


def test_bookkeeping_of_10000_patients_stays_flat(tmp_path):
    """A 10,000-patient journal (180-min trajectories) is aggregated without holding them."""
    rng = np.random.default_rng(4)
    j = trial.Journal(tmp_path / trial.JOURNAL)
    bv = list(np.linspace(3940.0, 5000.0, 181))
    rate = [20.0] * 180
    for i in range(10_000):
        res = {c: {'status': 'ok', 'reason': '', 'failed_solves': 0, 'bv_ml': bv,
                   'rate_ml_min': rate,
                   **{m: float(rng.normal()) for m in trial.METRICS}} for c in ('rhc', 'pid')}
        j.fh.write(json.dumps({'patient': i, 'reachable': True, 'params': {'sensor.seed': i},
                               'results': res}) + '\n')
    j.close()
    tracemalloc.start()
    result, _ = trial.aggregate(tmp_path, 'synthetic', 10_000, 0, ['rhc', 'pid'], 0.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert result['controllers']['rhc']['completed'] == 10_000
    assert len(rows(tmp_path)) == 1 + 20_000
    # held trajectories alone would be 10,000 × 2 × 361 floats ≈ 115 MB as Python lists; the
    # bootstrap's two threads hold ≤ 0.5 M resampled values each (~12 MB, whatever N)
    assert peak < 60e6, peak


def test_the_journal_reaches_the_os_at_once_and_the_disk_in_batches(tmp_path, monkeypatch):
    """Each line is readable at once (a crash of the trial loses none); fsync is batched.

    Once per 100 lines, once a second, and at close. The fsyncs are counted by replacing
    os.fsync (the oracle: the calls themselves).
    """
    synced: list[int] = []
    monkeypatch.setattr(trial.os, 'fsync', lambda fd: synced.append(fd))
    path = tmp_path / trial.JOURNAL
    j = trial.Journal(path)
    for i in range(250):
        j.write({'patient': i})
        assert len(path.read_text().splitlines()) == i + 1
    assert len(synced) == 2                      # after lines 100 and 200
    j.synced_at -= trial.Journal.SYNC_S          # a second has gone by
    j.write({'patient': 250})
    assert len(synced) == 3
    j.close()
    assert len(synced) == 4 and trial.repair_journal(path) == set(range(251))


def test_each_patient_carries_its_cpu_per_phase():
    co = cohort.load('trauma', {})
    rec = trial.draw_and_run(co, 0, 3, ('rhc', 'pid'))
    assert rec['params'] == trial.sampled_params(co.sample(0, 3), co)
    phases = rec['cpu_ms']
    assert list(phases) == ['sample', 'reachability'] + [
        f'{c}.{p}' for c in ('rhc', 'pid', 'clairvoyant') for p in ('build', 'run', 'metrics')]
    assert all(v >= 0 for v in phases.values()) and phases['rhc.run'] > 0


def test_an_invalid_draw_is_a_failed_patient_from_the_worker():
    import dataclasses
    co = cohort.load('fda', {})
    fixed = {'patient.fda.sv_subject': 1.0, 'patient.fda.hr_subject': 16.0}  # never a patient
    co = dataclasses.replace(co, base={**co.base, **fixed}, patient={
        k: v for k, v in co.patient.items() if k not in fixed})
    rec = trial.draw_and_run(co, 0, 0, ('rhc',))
    assert rec['results']['rhc']['status'] == 'failed'
    assert 'no physiological draw' in rec['results']['rhc']['reason']


# ----- executors and resume (real processes)
@pytest.fixture(scope='module')
def reference_trial(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('trial') / 'jobs1'
    r = cli(['trial', '--cohort', 'trauma', '--patients', '8', '--seed', '5', '--jobs', '1',
             '--out', str(out)])
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.slow
@pytest.mark.parametrize('per_task', ['1', '3'])
def test_jobs_and_tasks_do_not_change_any_patient(reference_trial, tmp_path, per_task):
    """Two workers, a task per patient or per three (8 = 3 + 3 + 2): the same trial."""
    out = tmp_path / 'jobs2'
    r = cli(['trial', '--cohort', 'trauma', '--patients', '8', '--seed', '5', '--jobs', '2',
             '--patients-per-task', per_task, '--out', str(out)])
    assert r.returncode == 0, r.stderr
    assert rows(out) == rows(reference_trial)
    a = json.loads((out / 'trial.json').read_text())
    b = json.loads((reference_trial / 'trial.json').read_text())
    assert stable(a) == stable(b)
    for f in ('report.html', 'bands.png', 'metrics.png', 'volume.png'):
        assert (out / f).stat().st_size > 1000


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_patients(reference_trial, tmp_path):
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as lc:
        out = tmp_path / 'dask'
        r = cli(['trial', '--cohort', 'trauma', '--patients', '8', '--seed', '5',
                 '--scheduler', lc.scheduler_address, '--patients-per-task', '3',
                 '--out', str(out)])
    assert r.returncode == 0, r.stderr
    assert rows(out) == rows(reference_trial)


TRIAL_8 = ['trial', '--cohort', 'trauma', '--patients', '8', '--seed', '5']


def default_sigint() -> None:
    """In the child before exec: SIGINT's default disposition, whatever the suite's was.

    A suite started in the background (``cmd &``, nohup, some CI runners) has SIGINT ignored,
    children inherit that, and Python then installs no KeyboardInterrupt handler: the trial
    swallowed the test's interrupt (seen: a fresh-clone run, exit 0 where 130 was due, and
    here a hang until the held patient's bound).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_held(out: Path, point: str, jobs: int) -> tuple[subprocess.Popen, Path, Path]:
    """A reference-sized trial that parks at ``point`` (trial.HOLD_ENV: test-only hook)."""
    hold, err = out.parent / f'{out.name}.hold', out.parent / f'{out.name}.stderr'
    env = dict(os.environ, **{trial.HOLD_ENV: f'{point}:{hold}'})
    with err.open('w') as fh:
        proc = subprocess.Popen(EXE + TRIAL_8 + ['--jobs', str(jobs), '--out', str(out)],
                                env=env, stdout=subprocess.DEVNULL, stderr=fh, text=True,
                                preexec_fn=default_sigint)
    return proc, hold, err


def wait_for(what: str, ready, proc: subprocess.Popen, bound_s: float = 300.0) -> None:
    """Until ``ready()`` (a state the trial writes to a file); the bound is a failure bound."""
    end = time.monotonic() + bound_s
    while not ready():
        assert proc.poll() is None, f'the trial ended ({proc.returncode}) before {what}'
        assert time.monotonic() < end, f'{what}: not within {bound_s} s'
        time.sleep(0.02)


def holding(hold: Path, point: str):
    """Whether the trial wrote that it holds at ``point`` (trial.hold's line)."""
    return lambda: f'holding {point}' in (hold.read_text() if hold.exists() else '')


def interrupt_held(out: Path, point: str, jobs: int,
                   *states: tuple[str, Callable[[], bool]]) -> tuple[subprocess.Popen, str]:
    """A trial held at ``point``, interrupted once it holds and every state is reached."""
    proc, hold, err = start_held(out, point, jobs=jobs)
    try:
        wait_for(f'{point} held', holding(hold, point), proc)
        for what, ready in states:
            wait_for(what, ready, proc)
        text = interrupt(proc, err)
    finally:
        proc.kill()
    return proc, text


def assert_interrupted(proc: subprocess.Popen, text: str, recorded: int) -> None:
    """Exit 130 with the resume hint naming how many of the 8 patients are recorded."""
    assert proc.returncode == 130, text
    assert f'interrupted: {recorded} of 8 patients recorded' in text, text
    assert 'finish with --resume' in text and 'Traceback' not in text, text


def journal_patients(out: Path) -> list[int]:
    return [json.loads(ln)['patient'] for ln in (out / trial.JOURNAL).read_text().splitlines()]


def interrupt(proc: subprocess.Popen, err: Path) -> str:
    """SIGINT, as a terminal's Ctrl-C would send it; the trial's stderr."""
    proc.send_signal(signal.SIGINT)
    # not waiting for the held patient (it would hold for trial.HOLD_MAX_S): the interrupt
    # ends the pool's workers
    proc.wait(timeout=120)
    return err.read_text()


def assert_resumes_to(out: Path, reference: Path) -> None:
    r = cli(TRIAL_8 + ['--jobs', '1', '--out', str(out), '--resume'])
    assert r.returncode == 0, r.stderr
    assert rows(out) == rows(reference)
    a = json.loads((out / 'trial.json').read_text())
    b = json.loads((reference / 'trial.json').read_text())
    assert stable(a) == stable(b)


@pytest.mark.slow
def test_a_trial_interrupted_mid_cohort_resumes_to_the_same_result(reference_trial, tmp_path):
    """SIGINT while patient 3 runs and 0–2 are journaled: 130, the hint, then the same trial."""
    out = tmp_path / 'killed'
    # one worker takes the patients in order: 0, 1, 2 done, 3 running (held), 4–7 queued
    proc, text = interrupt_held(out, 'patient=3', 1, (
        'patients 0-2 journaled', lambda: len(journal_patients(out)) == 3))
    assert_interrupted(proc, text, 3)
    assert journal_patients(out) == [0, 1, 2]           # the held patient was not recorded
    with (out / trial.JOURNAL).open('a') as fh:          # and a torn line, as a crash leaves
        fh.write('{"patient": 99, "resul')
    r = cli(TRIAL_8 + ['--jobs', '1', '--out', str(out)])
    assert r.returncode == 2 and '--resume' in r.stderr
    assert_resumes_to(out, reference_trial)


@pytest.mark.slow
def test_a_trial_interrupted_while_aggregating_says_so_and_resumes(reference_trial, tmp_path):
    """SIGINT after the last patient, mid-aggregation: 130, the hint; a resume reruns none."""
    out = tmp_path / 'aggregating'
    proc, text = interrupt_held(out, 'aggregate', 2)
    assert_interrupted(proc, text, 8)
    assert not (out / 'trial.json').exists()            # the aggregation never finished
    journal = (out / trial.JOURNAL).read_bytes()
    assert sorted(journal_patients(out)) == list(range(8))
    assert_resumes_to(out, reference_trial)
    assert (out / trial.JOURNAL).read_bytes() == journal  # no patient was run again


@pytest.mark.slow
def test_a_trial_on_dask_interrupted_mid_cohort_resumes(reference_trial, tmp_path, monkeypatch):
    """--scheduler: SIGINT while patient 3 holds and the rest are journaled: 130, the hint."""
    distributed = pytest.importorskip('distributed')
    out = tmp_path / 'dask-killed'
    hold = tmp_path / 'dask.hold'
    monkeypatch.setenv(trial.HOLD_ENV, f'patient=3:{hold}')     # the workers inherit it
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as lc:
        monkeypatch.delenv(trial.HOLD_ENV)
        err = tmp_path / 'dask.stderr'
        with err.open('w') as fh:
            proc = subprocess.Popen(EXE + TRIAL_8 + ['--scheduler', lc.scheduler_address,
                                                     '--out', str(out)],
                                    stdout=subprocess.DEVNULL, stderr=fh, text=True,
                                    preexec_fn=default_sigint)
        try:
            wait_for('patient 3 held', holding(hold, 'patient=3'), proc)
            wait_for('the other 7 journaled', lambda: (out / trial.JOURNAL).exists()
                     and len(journal_patients(out)) == 7, proc)
            text = interrupt(proc, err)
        finally:
            proc.kill()
    assert_interrupted(proc, text, 7)
    assert sorted(journal_patients(out)) == [0, 1, 2, 4, 5, 6, 7]
    assert_resumes_to(out, reference_trial)


def test_the_hold_hook_is_inert_unless_named(tmp_path, monkeypatch):
    """trial.hold returns at once when the variable is unset or names another point."""
    monkeypatch.delenv(trial.HOLD_ENV, raising=False)
    trial.hold('aggregate')
    monkeypatch.setenv(trial.HOLD_ENV, f'patient=3:{tmp_path / "h"}')
    trial.hold('patient=2')
    trial.hold('aggregate')
    assert not (tmp_path / 'h').exists()


def test_one_patient_reruns_exactly(reference_trial, tmp_path):
    r = cli(['trial', '--cohort', 'trauma', '--patients', '8', '--seed', '5',
             '--patient', '3', '--controllers', 'rhc', '--out', str(tmp_path)])
    assert r.returncode == 0, r.stderr
    f = tmp_path / 'patient-3.yaml'
    r2 = cli(['simulate', '--scenario', str(f), '--controllers', 'rhc', '--out',
              str(tmp_path / 'sim')])
    assert r2.returncode == 0, r2.stderr
    got = json.loads((tmp_path / 'sim' / 'summary.json').read_text())['controllers']['rhc']
    import csv
    with (reference_trial / 'patients.csv').open() as fh:
        row = next(r for r in csv.DictReader(fh)
                   if (r['patient'], r['controller']) == ('3', 'rhc'))
    want = float(row['final_bv_ml'])
    assert math.isclose(got['final_bv_ml'], want, rel_tol=0, abs_tol=1e-6)


def test_an_invalid_draw_is_recorded_and_the_trial_goes_on(tmp_path):
    """A sampled value outside the schema is that patient's failure, with its reason."""
    import concurrent.futures as cf
    f = tmp_path / 'c.yaml'
    f.write_text('cohort:\n  name: sometimes-invalid\n  patient:\n    patient.K_per_min:\n'
                 '      {dist: uniform, lo: 0.00005, hi: 0.0002, provenance: "test"}\n')
    co = cohort.load(str(f))
    with cf.ThreadPoolExecutor(1) as ex:     # any concurrent.futures executor will do
        assert trial.run(co, range(6), ['pid'], 3, tmp_path / 'out', ex) == 6
    result, _ = trial.aggregate(tmp_path / 'out', co.name, 6, 3, ['pid'], 0.0)
    import csv
    with (tmp_path / 'out' / 'patients.csv').open() as fh:
        status = {int(r['patient']): (r['status'], r['reason']) for r in csv.DictReader(fh)}
    assert status[1][0] == status[2][0] == 'failed' and 'K_per_min' in status[1][1]
    assert status[0][0] == 'ok'
    assert result['controllers']['pid']['failed_patients'] == 2
    assert result['controllers']['pid']['completed'] == 4


# ----- patient families, published bleeds, the clairvoyant reference
@pytest.mark.parametrize('name', ['hahn', 'fda', 'mixed', 'trauma-literature'])
def test_family_cohorts_load_with_provenance_and_keep_the_nominal_model(name):
    co = cohort.load(name)
    p = co.sample(3, 1)
    assert (p['model.K_per_min'], p['model.alpha']) == (0.05, 1.5)
    for d in [*co.patient.values(), *(d for f in co.families for d in f.patient.values())]:
        assert d.provenance
    assert all(p.provenance for p in co.profiles)


def test_a_mixed_cohort_draws_each_family_by_weight_with_its_own_cohorts_spread():
    co = cohort.load('mixed')
    draws = [co.sample(2, i) for i in range(600)]
    counts = {f: sum(d['patient.model'] == f for d in draws) for f in
              ('bighamian2016', 'hahn-volume-kinetics', 'fda-cvs-2024')}
    assert all(150 <= n <= 250 for n in counts.values()), counts     # 1/3 each (±4.3 SD)
    hahn = cohort.load('hahn').patient['patient.hahn.k_r_scale']
    k_r = [d['patient.hahn.k_r_scale'] for d in draws
           if d['patient.model'] == 'hahn-volume-kinetics']
    assert len(set(k_r)) == len(k_r) and hahn.lo <= min(k_r) and max(k_r) <= hahn.hi
    # an eq. 7 patient keeps the hahn defaults (it never drew them)
    eq7 = next(d for d in draws if d['patient.model'] == 'bighamian2016')
    assert eq7['patient.hahn.k_r_scale'] == 1.0 and eq7['patient.K_per_min'] != 0.05


def test_published_bleeds_are_drawn_shifted_and_scaled_to_the_patient():
    co = cohort.load('trauma-literature')
    names = {p.name: p for p in co.profiles}
    seen = set()
    for i in range(200):
        d = co.sample(4, i)
        bp, rates = d['hemorrhage.breakpoints_min'], d['hemorrhage.rates_ml_min']
        match = [p for p in names.values() if len(p.breakpoints_min) == len(bp)
                 and np.allclose(np.array(bp) - bp[0], np.array(p.breakpoints_min))
                 and np.allclose(rates, np.array(p.rates_ml_min)
                                 * d['scenario.initial_bv_ml'] / 5000.0)]
        assert match and 0.0 <= bp[0] <= 5.0, (bp, rates)
        seen.add(match[0].name)
    assert len(seen) >= 6
    assert scenarios.load('hemorrhage-atls-class4')['hemorrhage.rates_ml_min'][0] == 225.0


def test_set_on_a_drawn_parameter_is_refused():
    with pytest.raises(ParameterError, match='draws'):
        cohort.load('hahn', {'patient.hahn.k_r_scale': 2.0})
    assert cohort.load('hahn', {'sensor.noise': 'none'}).sample(0, 0)['sensor.noise'] == 'none'


def test_the_trial_reports_the_clairvoyant_reference_and_the_paired_gap(tmp_path):
    """The reference is in trial.json and patients.csv; the paired gap is right.

    Each controller's gap is the median of its per-patient differences (recomputed here
    from patients.csv).
    """
    import csv
    out = tmp_path / 't'
    r = cli(['trial', '--cohort', 'mixed', '--patients', '12', '--seed', '1', '--jobs', '1',
             '--set', 'sensor.noise=none', '--out', str(out)])
    assert r.returncode == 0, r.stderr
    res = json.loads((out / 'trial.json').read_text())
    assert set(res['controllers']) == {'rhc', 'pid', 'clairvoyant'}
    assert res['controllers']['clairvoyant']['failed_patients'] == 0
    by = {}
    with (out / 'patients.csv').open() as fh:
        for row in csv.DictReader(fh):
            by.setdefault(row['controller'], {})[row['patient']] = float(row['final_error_pct'])
    for c in ('rhc', 'pid'):
        gap = [abs(by[c][i]) - abs(by['clairvoyant'][i]) for i in by[c]]
        assert res['gap_to_reference'][c]['abs_final_error_pct']['median_diff'] == \
            pytest.approx(float(np.median(gap)), abs=1e-9)
    meta = json.loads((out / 'trial-meta.json').read_text())
    assert meta['set'] == ['sensor.noise=none']
    assert 'clairvoyant' in (out / 'report.html').read_text()
