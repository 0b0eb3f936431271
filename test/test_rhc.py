import math

import numpy as np
import pytest

from fluid_ros.ocp.problem import SolverFailure
from fluid_ros.run import factory, sim


@pytest.fixture(scope='module')
def paper_runs(paper):
    return {c: sim.summary(sim.run(paper, c), paper) for c in ('rhc', 'pid')}


def test_paper_noiseless_rhc_claims(paper, paper_runs):
    rhc, pid = paper_runs['rhc'], paper_runs['pid']
    assert abs(rhc['final_error_pct']) <= 1.0
    assert rhc['overshoot_pct'] <= 1.0
    assert rhc['total_volume_ml'] < pid['total_volume_ml']
    assert rhc['first_dose_ml_min'] < 0.5 * paper['pump.u_max_ml_min']
    assert rhc['plan_fidelity_ml'] <= 1.0
    assert rhc['bound_violations'] == 0 and pid['bound_violations'] == 0
    assert rhc['plan_bound_excursion_ml_min'] < 0.1


def test_rhc_stays_within_one_percent_once_reached(paper):
    r = sim.run(paper, 'rhc')
    s = r.series()
    err = np.abs(s['true_bv_ml'] - 5000.0) / 5000.0
    first = int(np.argmax(err <= 0.01))
    assert err[first] <= 0.01 and first < 40
    assert np.all(err[first:] <= 0.01)


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_paper_noise_same_qualitatively(paper_noise, seed):
    rhc = sim.summary(sim.run(paper_noise, 'rhc', seed=seed), paper_noise)
    pid = sim.summary(sim.run(paper_noise, 'pid', seed=seed), paper_noise)
    assert abs(rhc['final_error_pct']) <= 1.5
    assert rhc['overshoot_pct'] <= 1.5
    assert rhc['total_volume_ml'] < pid['total_volume_ml']
    assert rhc['first_dose_ml_min'] < 0.5 * paper_noise['pump.u_max_ml_min']
    assert rhc['mdape_pct'] < pid['mdape_pct']


@pytest.mark.parametrize('scenario', ['paper', 'paper-noise', 'bleed-onset', 'paper-capped'])
def test_daqp_hot_path_gives_the_doses_of_casadi_qpoases(scenario):
    """The fast path against the CasADi/qpOASES path as the oracle.

    Fast: horizon terms precomputed, DAQP's own API, one factorisation per horizon, warm
    active set. The same closed loop within 1e-3 mL/min per dose, every step by DAQP.
    """
    from fluid_ros.run import scenarios
    p = scenarios.load(scenario)
    fast = sim.run(p, 'rhc', seed=1)
    slow = sim.run(scenarios.with_overrides(p, {'rhc.solver': 'qpoases'}), 'rhc', seed=1)
    a, b = fast.series()['command_ml_min'], slow.series()['command_ml_min']
    assert a.shape == b.shape and np.max(np.abs(a - b)) <= 1e-3
    assert [d.plan.solver if d.plan is not None else None for d in fast.decisions] \
        == ['daqp'] * len(fast.decisions)


def test_runs_are_deterministic(paper_noise):
    a = sim.run(paper_noise, 'rhc', seed=7).series()
    b = sim.run(paper_noise, 'rhc', seed=7).series()
    for k in a:
        assert np.array_equal(a[k], b[k])


def test_volume_cap_scenario_never_exceeds_cap():
    from fluid_ros.run import scenarios
    p = scenarios.load('paper-capped')
    for c in ('rhc', 'pid'):
        s = sim.summary(sim.run(p, c), p)
        assert s['total_volume_ml'] <= p['pump.volume_cap_ml'] + 1e-6
        assert s['bound_violations'] == 0


def _fail_on(ctrl, steps):
    real = ctrl.ocp.solve
    calls = {'n': 0}

    def solve(*a, **k):
        calls['n'] += 1
        if calls['n'] in steps:
            raise SolverFailure('forced')
        return real(*a, **k)
    ctrl.ocp.solve = solve


def test_solver_failure_uses_shifted_plan(paper):
    ctrl = factory.controller('rhc', paper)
    _fail_on(ctrl, {4})
    decs = [ctrl.step(float(k), 3940.0 + 20 * k, 30.0 * k) for k in range(6)]
    d = decs[3]
    assert d.status == 'degraded' and 'shifted previous plan' in ' '.join(d.reasons)
    assert d.rate_ml_min == pytest.approx(decs[2].plan.mean_rate_ml_min(3.0, 4.0), abs=1e-9)
    assert decs[4].status == 'ok'


def test_solver_failure_without_plan_falls_back(paper):
    ctrl = factory.controller('rhc', paper)
    _fail_on(ctrl, {1})
    d = ctrl.step(0.0, 3940.0, 0.0)
    assert d.status == 'fallback'
    assert d.rate_ml_min == paper['rhc.fallback_rate_ml_min']


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf'), -5.0, 0.0, 1e9])
def test_bad_measurements_rejected_and_reported(paper, bad):
    ctrl = factory.controller('rhc', paper)
    ctrl.step(0.0, 3940.0, 0.0)
    d = ctrl.step(1.0, bad, 10.0)
    assert not d.measurement_accepted
    assert d.status == 'degraded' and d.reasons
    assert math.isfinite(d.rate_ml_min)
    assert 0.0 <= d.rate_ml_min <= paper['pump.u_max_ml_min']


def test_missing_measurement_is_sensor_loss_and_falls_back_at_once(paper):
    """Finding: with the patient gone the controller dosed open loop for 3 more periods."""
    ctrl = factory.controller('rhc', paper)
    assert ctrl.step(0.0, 3940.0, 0.0).rate_ml_min > 0.0
    d = ctrl.step(1.0, None, 10.0)
    assert d.status == 'fallback' and not d.measurement_accepted
    assert d.rate_ml_min == paper['rhc.fallback_rate_ml_min']
    assert ctrl.step(2.0, 3990.0, 10.0).status != 'fallback'      # back when samples are


def test_stale_measurement_rejected(paper):
    ctrl = factory.controller('rhc', paper)
    ctrl.step(0.0, 3940.0, 0.0)
    d = ctrl.step(1.0, 3940.0, 10.0, stale=True)
    assert not d.measurement_accepted and 'stale' in d.reasons[0]


def test_lost_measurements_trigger_fallback(paper):
    ctrl = factory.controller('rhc', paper)
    limit = paper['measurement.max_consecutive_rejects']
    ctrl.step(0.0, 3940.0, 0.0)
    decs = [ctrl.step(float(k + 1), float('nan'), 0.0) for k in range(limit + 1)]
    assert all(d.status == 'degraded' for d in decs[:limit])
    assert decs[limit].status == 'fallback'
    assert decs[limit].rate_ml_min == paper['rhc.fallback_rate_ml_min']
    # recovers on a good sample
    assert ctrl.step(float(limit + 2), 4000.0, 0.0).status == 'ok'


def test_output_limited_even_if_law_misbehaves(paper):
    ctrl = factory.controller('rhc', paper)
    reasons = []
    assert ctrl.limit(float('nan'), 0.0, reasons) == paper['rhc.fallback_rate_ml_min']
    assert ctrl.limit(1e9, 0.0, reasons) == paper['pump.u_max_ml_min']
    assert ctrl.limit(-3.0, 0.0, reasons) == 0.0
    assert len(reasons) == 3


def test_moving_horizon_option(paper):
    from fluid_ros.run import scenarios
    p = scenarios.with_overrides(paper, [('rhc.horizon_mode', 'moving'),
                                         ('rhc.horizon_min', 30.0)])
    s = sim.summary(sim.run(p, 'rhc'), p)
    assert abs(s['final_error_pct']) <= 1.0 and s['bound_violations'] == 0


# ---------------------------------------------------------- shared structure (run.trial speed)
def _trauma(i):
    from fluid_ros.run import cohort
    return cohort.load('trauma', {}).sample(0, i)


def _fresh_process_state():
    """Forget every shared transcription structure, as a new worker process has none."""
    from fluid_ros.ocp.rbf_galerkin import transcription
    transcription._SHARED.clear()


def test_a_cohorts_controllers_share_one_structure_but_not_their_warm_start():
    a, b = _trauma(0), _trauma(1)
    assert a['scenario.initial_bv_ml'] != b['scenario.initial_bv_ml']    # V_B0 differs
    ra, rb = factory.controller('rhc', a), factory.controller('rhc', b)
    assert ra.ocp._terms is rb.ocp._terms and ra.ocp._workspaces is rb.ocp._workspaces
    assert ra.ocp.qp is not rb.ocp.qp and ra.ocp.model != rb.ocp.model
    other = factory.controller('rhc', {**a, 'rhc.r_rate_change': 0.25})   # another QP
    assert other.ocp._terms is not ra.ocp._terms


def test_a_patients_run_does_not_depend_on_the_patients_run_before_it():
    """Bit for bit: patient 3 in a fresh process, and after patients 0–2 in the same one."""
    _fresh_process_state()
    alone = sim.run(_trauma(3), 'rhc')
    _fresh_process_state()
    for i in range(3):
        sim.run(_trauma(i), 'rhc')
    after = sim.run(_trauma(3), 'rhc')
    for k, v in alone.series().items():
        assert np.array_equal(v, after.series()[k], equal_nan=True), k
    assert all(np.array_equal(x.plan.u_nodes_ml_min, y.plan.u_nodes_ml_min)
               for x, y in zip(alone.decisions, after.decisions) if x.plan is not None)


def _drive(controllers, inputs):
    """Step the controllers in turn, period by period, on recorded inputs; their rates."""
    rates = [[] for _ in controllers]
    for k in range(len(inputs[0][0])):
        for c, (z, infused, applied), out in zip(controllers, inputs, rates):
            out.append(c.step(float(k), z[k], infused[k],
                              applied_rate_ml_min=applied[k - 1] if k else None).rate_ml_min)
    return [np.array(r) for r in rates]


def test_controllers_stepped_in_turn_answer_as_each_alone():
    """Two RHCs sharing workspaces, interleaved step by step, dose as each run alone."""
    params = [_trauma(0), _trauma(1)]
    inputs = []
    for p in params:
        s = sim.run(p, 'pid').series()               # a realistic measurement record
        inputs.append((s['measured_bv_ml'], s['infused_ml'], s['delivered_ml_min']))
    alone = []
    for p, inp in zip(params, inputs):
        _fresh_process_state()
        alone += _drive([factory.controller('rhc', p)], [inp])
    _fresh_process_state()
    together = _drive([factory.controller('rhc', p) for p in params], inputs)
    assert not np.array_equal(alone[0], alone[1])
    for a, t in zip(alone, together):
        assert np.array_equal(a, t)
