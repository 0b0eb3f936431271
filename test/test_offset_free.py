"""Issue 9: a patient that is not the model, unknown bleeds, an offset-free RHC.

Oracles: the exact ZOH patient of sim.py (the truth), the scenario's own bleed, and a
brute-force evaluation of the reachable range (constant u_min / u_max runs of the
patient) for the linear-programming reachability oracle.
"""

from __future__ import annotations

import numpy as np
import pytest

from fluid_ros.control.observer import BloodVolumeObserver
from fluid_ros.io import run_bag
from fluid_ros.patient import body
from fluid_ros.patient.bighamian2016 import Bighamian2016
from fluid_ros.patient.physiology import BighamianModel
from fluid_ros.run import reachability, scenarios, schema, sim

TRIALS = ('bleed-constant', 'bleed-onset', 'bleed-multi', 'bleed-overwhelming',
          'mismatch-fast-leak', 'mismatch-slow-leak')


@pytest.fixture(scope='module')
def noiseless() -> dict[str, dict[str, sim.Run]]:
    return {n: {c: sim.run(scenarios.load(n), c) for c in ('rhc', 'pid')} for n in TRIALS}


@pytest.mark.parametrize('name', TRIALS)
def test_controllers_do_not_know_the_truth(name):
    p = scenarios.load(name)
    assert p['scenario.duration_min'] == 180.0
    assert p['rhc.hemorrhage_estimate_ml_min'] == 0.0
    assert (p['model.K_per_min'], p['model.alpha']) == (0.05, 1.5)
    assert (p['hemorrhage.rates_ml_min'] != [] or
            (p['patient.K_per_min'], p['patient.alpha']) != (0.05, 1.5))


@pytest.mark.parametrize('name', TRIALS)
def test_rhc_is_offset_free_where_the_target_is_reachable(noiseless, name):
    p = scenarios.load(name)
    run = noiseless[name]['rhc']
    # zero failed or unverified QP solves
    assert {d.status for d in run.decisions} == {'ok'}
    if reachability.target_reachable(p)['target_reachable']:
        err = abs(run.final_true_bv_ml - p['scenario.target_bv_ml'])
        assert err <= 0.005 * p['scenario.target_bv_ml'], err
    else:
        assert name == 'bleed-overwhelming'


def test_dose_when_it_matters(noiseless):
    """A bleed above u_max: the RHC gives ≥ 99 % of the PID's volume (it was 96-98 %)."""
    rhc, pid = noiseless['bleed-overwhelming']['rhc'], noiseless['bleed-overwhelming']['pid']
    v_rhc, v_pid = rhc.column('delivered_ml_min').sum(), pid.column('delivered_ml_min').sum()
    assert v_rhc >= 0.99 * v_pid, (v_rhc, v_pid)
    assert any(d.urgent for d in rhc.decisions)
    # from the first period the fall is observable on, the RHC is at u_max
    u_max = scenarios.load('bleed-overwhelming')['pump.u_max_ml_min']
    assert np.all(rhc.column('delivered_ml_min')[2:] >= u_max - 0.1)


def test_urgency_never_fires_in_the_paper_scenario():
    run = sim.run(scenarios.load('paper'), 'rhc')
    assert not any(d.urgent for d in run.decisions)


def test_the_loss_estimate_finds_an_unknown_bleed(noiseless):
    est = noiseless['bleed-constant']['rhc'].series()['estimate_loss_ml_min']
    assert est[-30:] == pytest.approx(10.0, abs=0.05)      # the scenario's own bleed


@pytest.mark.parametrize('name', ('paper', 'bleed-onset', 'bleed-overwhelming',
                                  'mismatch-slow-leak'))
def test_reachability_oracle_matches_brute_force(name):
    """LP range = the ends of constant u_min / u_max runs (no cap: g > 0 makes them optimal)."""
    p = scenarios.load(name)
    lo, hi = reachability.target_reachable(p)['reachable_final_bv_ml']
    h = p['scenario.control_period_min']
    n = int(round(p['scenario.duration_min'] / h))
    for u, expect in ((p['pump.u_min_ml_min'], lo), (p['pump.u_max_ml_min'], hi)):
        pat = body.Patient(Bighamian2016(p, schema.session_start(p)),
                           sim.factory.hemorrhage(p))
        for _ in range(n):
            pat.advance(u, h)
        assert pat.bv_ml == pytest.approx(expect, abs=1e-6)


def test_an_over_infused_patient_is_flagged_unreachable():
    p = schema.validate({'scenario.initial_bv_ml': 5600.0})
    r = reachability.target_reachable(p)
    assert r['target_reachable'] is False and 'cannot be removed' in r['why']


def test_disturbance_state_is_detectable_and_converges():
    """Independent of the RHC: the augmented filter recovers a constant loss rate."""
    m = BighamianModel(0.05, 1.5, 3940.0)
    obs = BloodVolumeObserver(m, 1.0, [0.0, 0.0], 2.0, 0.5, 0.1, sigma_d_ml_min=0.5)
    x, v = np.zeros(2), 17.0
    for k in range(120):
        if k:
            obs.predict(25.0)
        obs.update(float(m.blood_volume_ml(x)))
        x = m.step(x, 25.0 - v, 1.0)
    assert obs.d_ml_min == pytest.approx(v, abs=0.05)


def test_pid_feedback_variant_uses_the_estimate():
    p = schema.validate({**scenarios.load('bleed-onset'), 'sensor.noise': 'uniform'})
    measured, estimate = sim.run(p, 'pid'), sim.run(p, 'pid_estimate')
    assert estimate.describe['feedback'] == 'estimate'
    assert measured.describe['feedback'] == 'measured'
    assert not np.allclose(measured.column('command_ml_min'), estimate.column('command_ml_min'))


def test_a_bag_carries_the_estimates(tmp_path):
    """records.from_bag (what `fluid-ros report` reads) gives back the run's estimates."""
    from fluid_ros.io import bag, records
    p = scenarios.load('bleed-onset')
    run = sim.run(p, 'rhc')
    run_bag.write_run_bag(run, p, tmp_path / 'bag', 'rhc')
    back = records.from_bag(tmp_path / 'bag')['rhc'].series()
    for key in ('estimate_bv_ml', 'estimate_loss_ml_min', 'hemorrhage_ml_min'):
        assert back[key] == pytest.approx(run.series()[key], abs=1e-9), key
    topic = [m.msg for m in bag.read(tmp_path / 'bag', {'/rhc/controller/estimate'})]
    assert len(topic) == len(run.decisions)
    assert [d.estimate_loss_ml_min for d in topic] == pytest.approx(
        run.series()['estimate_loss_ml_min'])
