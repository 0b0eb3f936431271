"""A cohort through the node graph: sessions of the same processes (io/graph_trial.py).

Oracle: the in-process simulator (run/sim.py through run/trial.py), patient by patient, with
the same cohort draws; for the outside example, its control law written out in
test_external.py. The volume cap binds within each session, so a pump or a controller that
carried one patient's volume into the next would dose the next one differently.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import fluid_ros_cli
from rosutil import env_for, fresh_domain

from fluid_ros.run import cohort, trial

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]
CAP = ['--set', 'pump.volume_cap_enabled=true', '--set', 'pump.volume_cap_ml=700']


def journal(out: Path) -> dict[int, dict]:
    return {r['patient']: r for r in trial.journal_in_patient_order(out / trial.JOURNAL)}


@pytest.fixture(scope='module')
def graph_trial(tmp_path_factory):
    out = tmp_path_factory.mktemp('graph-trial')
    d = fresh_domain()
    r = fluid_ros_cli(['trial', '--through-graph', '--cohort', 'mismatch', '--patients', '5',
                       '--controllers', 'rhc,pid', '--out', str(out), '--domain-id', str(d),
                       *CAP], env_for(d))
    return r, out


def test_every_patient_through_the_graph_equals_the_in_process_run(graph_trial):
    r, out = graph_trial
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    co = cohort.load('mismatch', {'pump.volume_cap_enabled': True, 'pump.volume_cap_ml': 700})
    got = journal(out)
    assert sorted(got) == [0, 1, 2, 3, 4]
    capped = 0
    for i in range(5):
        ref = trial.run_patient(i, co.sample(0, i), ('rhc', 'pid'))
        for c in ('rhc', 'pid'):
            a, b = got[i]['results'][c], ref['results'][c]
            assert a['status'] == b['status'] == 'ok', (i, c, a.get('reason'))
            for m in ('final_bv_ml', 'total_volume_ml', 'iae_ml_min', 'mdape_pct'):
                assert a[m] == pytest.approx(b[m], rel=1e-9, abs=1e-6), (i, c, m)
            assert np.allclose(a['bv_ml'], b['bv_ml'], rtol=0, atol=2e-3), (i, c)
            assert np.allclose(a['rate_ml_min'], b['rate_ml_min'], rtol=0, atol=2e-4), (i, c)
            assert a['fallback_periods'] == b['fallback_periods']
            capped += b['total_volume_ml'] > 700 - 1.0
        assert got[i]['results']['clairvoyant']['final_bv_ml'] == \
            ref['results']['clairvoyant']['final_bv_ml']
    assert capped >= 2            # the cap bound: every session's accounting started at 0


def test_each_session_has_its_own_bag_and_the_trial_its_report(graph_trial):
    r, out = graph_trial
    assert r.returncode == 0
    for c in ('rhc', 'pid'):
        bags = sorted(p.name for p in (out / 'graph' / c / 'sessions').iterdir())
        assert bags == [f'session-{n:05d}' for n in range(5)]
    t = json.loads((out / 'trial.json').read_text())
    assert t['controllers']['rhc']['completed'] == 5 and t['patients'] == 5
    assert (out / 'report.html').exists() and (out / 'patients.csv').exists()
    # one set of processes per loop for all five patients
    logs = sorted(p.name for p in (out / 'graph' / 'logs').iterdir())
    assert logs.count('rhc_patient.log') == 1
    assert (out / 'graph' / 'logs' / 'rhc_patient.log').read_text().count('starting 60') == 5


def test_the_example_runs_a_cohort_and_resets_per_patient(tmp_path):
    from test_external import EXAMPLE, steps_of
    d = fresh_domain()
    r = fluid_ros_cli(['trial', '--through-graph', '--cohort', 'mismatch', '--patients', '3',
                       '--controllers', 'pid', '--controller', f'mine={sys.executable} {EXAMPLE}',
                       '--out', str(tmp_path), '--domain-id', str(d), *CAP], env_for(d))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    co = cohort.load('mismatch')
    used = []
    for n in range(3):
        steps = steps_of(tmp_path / 'graph' / 'mine' / 'sessions' / f'session-{n:05d}')
        assert len(steps) == 60
        p = co.sample(0, n)
        asked = 0.0
        for s in steps:   # the law, within the cap counted from this session's start
            bv = s['measured_bv_ml']
            rate = min(max(0.05 * (p['scenario.target_bv_ml'] - bv), 0.0), 25 * 70 / 30) \
                if math.isfinite(bv) else 0.0
            rate = min(rate, max(0.0, 700 - asked))
            asked += rate
            want = math.floor(rate / 0.1 + 1e-9) * 0.1       # the pump's resolution
            assert s['delivered_ml_min'] == pytest.approx(want, abs=1e-9), (n, s['t_min'])
        used.append(asked)
    # the first patient used up the cap: without the reset the next ones would get nothing
    assert used[0] == pytest.approx(700.0) and min(used[1:]) > 100.0, used
    assert journal(tmp_path)[2]['results']['mine']['status'] == 'ok'


def test_a_controller_that_never_answers_the_start_fails_the_trial_loudly(tmp_path):
    """An outside node without the reset handshake: the patient's timeout, a failed trial."""
    d = fresh_domain()
    old_style = ROOT / 'test' / 'bad_controller.py'
    r = fluid_ros_cli(['trial', '--through-graph', '--cohort', 'mismatch', '--patients', '2',
                       '--controllers', 'pid', '--controller',
                       f'old={sys.executable} {old_style} nominal',
                       '--set', 'graph.handshake_timeout_s=2', '--out', str(tmp_path),
                       '--domain-id', str(d)], env_for(d))
    assert r.returncode == 1, r.stdout[-2000:] + r.stderr[-3000:]
    got = journal(tmp_path)
    assert got[0]['results']['pid']['status'] == 'ok'
    assert got[0]['results']['old']['status'] == 'failed'
    assert 'session_ready' in (tmp_path / 'graph' / 'logs' / 'old_patient.log').read_text()


def test_a_pump_alarm_in_a_later_session_is_recorded_in_session_time(tmp_path):
    """The pump's alarm at 5 min of each patient: at t = 5 in every session's bag, not t0 + 5."""
    from fluid_ros.io import records
    d = fresh_domain()
    r = fluid_ros_cli(['trial', '--through-graph', '--cohort', 'mismatch', '--patients', '2',
                       '--controllers', 'pid', '--set', 'pump.fault_times_min=[5.0]',
                       '--out', str(tmp_path), '--domain-id', str(d)], env_for(d))
    # the supervisor's fault fails the run (graph/outcome.failures); both sessions ran
    assert r.returncode == 1 and 'pid/pump: exit status 3' in r.stderr, r.stderr[-3000:]
    for n in range(2):
        rec = records.from_bag(tmp_path / 'graph' / 'pid' / 'sessions' / f'session-{n:05d}')
        alarms = [t for t, why in rec['pid'].faults if 'simulated device alarm' in why]
        assert alarms == [5.0], (n, rec['pid'].faults)
        assert len(rec['pid'].steps) == 60 and rec['pid'].complete


@pytest.mark.ros
def test_the_next_patient_waits_for_the_pumps_end_report_of_the_last(tmp_path):
    """The pump's report at a session's end is never counted in the next session.

    Seen once in 1,000 sessions: the pump's ready for session n+1 (its own topic) reached
    the patient before its end report of session n (the rate topic); the patient started
    and took that report (0 mL/min) as period 0's, so the session ran one period ahead and
    the pump ended one period over. Here the test plays the pump and the controller and
    sends its ready before its end report: the patient must not sample session 1 until the
    report is in, and every step record of session 1 must carry the rate the test delivered.
    """
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from rosutil import Nodes, params_file, peer, ros_context, spin_until
    from std_msgs.msg import Float64, String

    from fluid_ros.io import record_schema as rs
    from fluid_ros.nodes import common as c
    from fluid_ros.run import schema, sessions
    from fluid_ros_interfaces.msg import PatientStep, SessionEnd
    n = 3
    base = schema.validate({'scenario.duration_min': float(n)})
    sfile = tmp_path / 'sessions.jsonl'
    sessions.write(sfile, [(0, base), (1, base)])
    p = params_file(tmp_path, scenario__duration_min=float(n), graph__sessions_file=str(sfile),
                    graph__expect_recorder=False)
    d = fresh_domain()
    nodes = Nodes(tmp_path, d)
    nodes.start('patient', p)
    try:
        with ros_context(d, 'pump', '/t') as (pump, ex):
            ctrl = peer(pump, ex, 'controller')
            meas: list[float] = []
            steps: list[dict] = []
            starts: list[int] = []
            for node in (pump, ctrl):
                node.create_subscription(Clock, '/t/clock', lambda m: None, QoSProfile(depth=1))
            ctrl.create_subscription(Float64, 'patient/blood_volume',
                                     lambda m: meas.append(m.data), c.QOS_DATA)
            pump.create_subscription(SessionEnd, 'patient/session_end', lambda m: None,
                                     c.QOS_DATA)
            pump.create_subscription(String, 'session/start', lambda m: starts.append(
                json.loads(m.data)['session']), c.QOS_DATA)
            ctrl.create_subscription(String, 'session/start', lambda m: None, c.QOS_DATA)
            pump.create_subscription(PatientStep, 'patient/step', lambda m: steps.append(
                rs.parse_record(m, rs.STEP_FIELDS)),
                c.QOS_DATA)
            rate = pump.create_publisher(Float64, 'pump/infusion_rate', c.QOS_DATA)
            volume = pump.create_publisher(Float64, 'pump/infused_volume', c.QOS_DATA)
            ready = {who: node.create_publisher(Float64, f'{who}/session_ready', c.QOS_DATA)
                     for who, node in (('pump', pump), ('controller', ctrl))}
            infused = [0.0]

            def answer(k: int, ml_min: float) -> None:
                """The pump's reports for period k of a session (lockstep)."""
                infused[0] += ml_min
                rate.publish(Float64(data=ml_min))
                volume.publish(Float64(data=infused[0]))

            def play_session(s: int, given: float) -> None:
                assert spin_until(ex, lambda: len(starts) > s, 30), nodes.log('patient')
                for pub in ready.values():
                    pub.publish(Float64(data=float(s)))
                for k in range(n):
                    seen = s * n + k
                    assert spin_until(ex, lambda seen=seen: len(meas) > seen, 30), \
                        nodes.log('patient')
                    answer(k, given)

            play_session(0, 10.0)
            assert spin_until(ex, lambda: len(starts) > 1, 30), nodes.log('patient')
            for pub in ready.values():                   # ready first ...
                pub.publish(Float64(data=1.0))
            # A negative wait: the patient started at once before (within milliseconds);
            # 1 s is ten of its lockstep ticks (under load fewer: a weaker test, never false)
            spin_until(ex, lambda: len(meas) > n, 1.0)
            assert len(meas) == n, 'session 1 started before the end report of session 0'
            infused[0] = 0.0
            rate.publish(Float64(data=0.0))              # ... then the end report of session 0
            volume.publish(Float64(data=10.0 * n))
            for k in range(n):
                assert spin_until(ex, lambda k=k: len(meas) > n + k, 30), nodes.log('patient')
                answer(k, 20.0)
            assert spin_until(ex, lambda: len(steps) == 2 * n, 30), nodes.log('patient')
            assert [s_['delivered_ml_min'] for s_ in steps] == [10.0] * n + [20.0] * n
            assert spin_until(ex, lambda: nodes.procs['patient'].poll() is not None, 30)
    finally:
        nodes.stop_all()
    assert nodes.procs['patient'].returncode == 0, nodes.log('patient')
