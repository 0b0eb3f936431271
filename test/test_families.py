"""The patient families against independent oracles.

Integration against scipy, red-cell mass balance, reproduction of their sources' published
responses, and the reachability oracle and the clairvoyant against brute force.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fluid_ros.errors import ParameterError
from fluid_ros.patient import registry
from fluid_ros.patient.body import Patient
from fluid_ros.patient.family import OUTPUTS, SessionStart
from fluid_ros.patient.fda_cvs import FdaCardiovascular
from fluid_ros.patient.hahn import HahnVolumeKinetics
from fluid_ros.patient.physiology import BighamianModel, HemorrhageProfile
from fluid_ros.run import clairvoyant, reachability, scenarios, schema, sim

FAMILIES = tuple(registry.FAMILIES)
EXAMPLE_SHEEP = Path(__file__).with_name('data') / 'fda_example_sheep.json'


def family(name, fluid='crystalloid', bv0=3940.0, prior=900.0, hct=0.40, **values):
    return registry.build(name, values, SessionStart(bv0, hct, prior, fluid))


# ----- the default family is today's eq. (7), bit for bit -----
def test_default_family_steps_exactly_as_eq7():
    """BV of the bighamian2016 body equals eq. (7)'s own ZOH recursion to the last bit."""
    m = BighamianModel(0.05, 1.5, 3940.0)
    pat = Patient(family('bighamian2016'), HemorrhageProfile((10.0, 25.5), (30.0, 0.0)))
    x = m.state_at_rest(3940.0)
    for k in range(60):
        rate = 17.3 + k % 7
        pat.advance(rate, 1.0)
        cuts = [k, *[b for b in (10.0, 25.5) if k < b < k + 1], k + 1]
        for a, b in zip(cuts[:-1], cuts[1:]):
            x = m.step(x, rate - (30.0 if 10.0 <= a < 25.5 else 0.0), b - a)
        assert pat.bv_ml == float(m.blood_volume_ml(x))


# ----- integration: every family's step against scipy's solve_ivp (the oracle) -----
def _oracle(fam, x0, rate, bleed, h):
    """solve_ivp of the family's own right-hand side (eq. 7: its A, B and the cell balance)."""
    if isinstance(fam, (HahnVolumeKinetics, FdaCardiovascular)):
        scale = 1000.0 if isinstance(fam, FdaCardiovascular) else 1.0

        def f(t, y):
            return fam._rhs(y, rate / scale, bleed / scale)
    else:
        m, m0 = fam.model, fam.retained
        crystalloid = fam.start.fluid == 'crystalloid'

        def f(t, y):
            dx = m.A @ y[:2] + (m.B * (rate - bleed) if crystalloid
                                else m0.B * rate - m.B * bleed)
            bv = m.V_B0_ml + y[0]
            return [*dx, rate * fam.start.infused_hct - bleed * y[2] / bv]
    return solve_ivp(f, (0.0, h), x0, method='DOP853', rtol=1e-11, atol=1e-9).y[:, -1]


@pytest.mark.parametrize('name', FAMILIES)
@pytest.mark.parametrize('fluid', ('crystalloid', 'blood'))
@pytest.mark.parametrize('rate,bleed', ((0.0, 0.0), (58.0, 0.0), (20.0, 45.0), (0.0, 250.0)))
def test_step_matches_solve_ivp(name, fluid, rate, bleed):
    """One 1-min ZOH step from a perturbed state, against solve_ivp.

    V_B and every state within 0.01 (mL; the FDA's L and bpm states within 1e-5), even
    where the urine stops within the step.
    """
    fam = family(name, fluid)
    x = fam.initial_state()
    for _ in range(5):                       # leave rest: a state with every term active
        x = fam.step(x, 40.0, 10.0, 1.0)
    got, want = fam.step(x, rate, bleed, 1.0), _oracle(fam, x, rate, bleed, 1.0)
    assert float(fam.blood_volume_ml(got)) == pytest.approx(
        float(fam.blood_volume_ml(want)), abs=0.01)
    assert np.allclose(got, want, rtol=1e-6,
                       atol=1e-5 if isinstance(fam, FdaCardiovascular) else 0.01)


@pytest.mark.parametrize('name', FAMILIES)
def test_batched_step_equals_one_at_a_time(name):
    fam = family(name)
    x0 = fam.step(fam.initial_state(), 30.0, 5.0, 1.0)
    rates = np.array([0.0, 12.5, 58.3])
    batch = fam.step(np.repeat(x0[None], 3, axis=0), rates, 5.0, 1.0)
    for i, r in enumerate(rates):
        assert np.allclose(batch[i], fam.step(x0, float(r), 5.0, 1.0), rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize('name', FAMILIES)
@pytest.mark.parametrize('fluid', ('crystalloid', 'blood'))
def test_the_oracles_volume_step_keeps_the_blood_volume_of_the_full_step(name, fluid):
    """step_volume (reachability, clairvoyant): V_B bit for bit the full step's, one or a batch.

    bighamian2016 leaves its red cells as they were (they do not feed back into eq. 7); every
    other family steps in full.
    """
    if name == 'fda-cvs-2024' and fluid == 'blood':
        pytest.skip('the FDA family refuses a colloid or blood (test_fda_refuses_a_colloid)')
    fam = family(name, fluid)
    x0 = fam.step(fam.initial_state(), 30.0, 5.0, 1.0)
    for x, rate in ((x0, 40.0), (np.repeat(x0[None], 3, axis=0), np.array([0.0, 12.5, 58.3]))):
        full, volume = fam.step(x, rate, 25.0, 1.0), fam.step_volume(x, rate, 25.0, 1.0)
        assert np.array_equal(fam.blood_volume_ml(volume), fam.blood_volume_ml(full))
        if name == 'bighamian2016':
            assert np.array_equal(volume[..., :2], full[..., :2])
            assert np.array_equal(volume[..., 2], np.broadcast_to(x[..., 2], volume.shape[:-1]))
            assert not np.array_equal(volume[..., 2], full[..., 2])      # the bleed took cells
        else:
            assert np.array_equal(volume, full)


@pytest.mark.parametrize('name', FAMILIES)
def test_bolus_is_the_limit_of_a_short_fast_infusion(name):
    fam = family(name)
    x0 = fam.step(fam.initial_state(), 30.0, 0.0, 3.0)
    eps = 1e-5
    fast = fam.step(x0, 200.0 / eps, 0.0, eps)
    assert np.allclose(fam.bolus(x0, 200.0), fast, rtol=1e-4, atol=1e-3)


# ----- red cells: a bleed removes whole blood, crystalloid dilutes, blood adds cells -----
@pytest.mark.parametrize('name', FAMILIES)
def test_red_cells_follow_the_mass_balance(name):
    """Crystalloid: V_RBC only falls by the cells bled, ∫ v·H dt (trapezoid on a fine grid)."""
    fam = family(name)
    pat = Patient(fam, HemorrhageProfile((5.0, 20.0), (60.0, 0.0)))
    rbc0 = pat.outputs()['rbc_ml']
    lost, h = 0.0, 0.01
    for k in range(3000):
        o0 = pat.outputs()
        v = pat.bleed.rate_ml_min(k * h)
        pat.advance(25.0, h)
        lost += 0.5 * h * v * (o0['hematocrit'] + pat.outputs()['hematocrit'])
    out = pat.outputs()
    assert out['rbc_ml'] == pytest.approx(rbc0 - lost, abs=0.05)
    assert out['hematocrit'] == pytest.approx(out['rbc_ml'] / out['true_bv_ml'], rel=1e-12)
    assert out['hemoglobin_g_dl'] == pytest.approx(out['hematocrit'] * 33.0, rel=1e-12)
    assert out['hematocrit'] < 0.40                    # diluted by the crystalloid


@pytest.mark.parametrize('name', FAMILIES)
def test_blood_adds_cells_at_its_hematocrit(name):
    fam = family(name, 'blood')
    x = fam.initial_state()
    rbc0 = fam.outputs(x)['rbc_ml']
    for _ in range(30):
        x = fam.step(x, 20.0, 0.0, 1.0)
    assert fam.outputs(x)['rbc_ml'] == pytest.approx(rbc0 + 0.40 * 600.0, rel=1e-9)


@pytest.mark.parametrize('name', FAMILIES)
def test_outputs_name_every_field_and_nan_only_where_the_family_has_none(name):
    out = family(name).outputs(family(name).initial_state())
    assert tuple(out) == OUTPUTS
    have = {'bighamian2016': 5, 'hahn-volume-kinetics': 7, 'fda-cvs-2024': 9}[name]
    assert sum(math.isfinite(v) for v in out.values()) == have


def test_colloid_stays_in_the_vessels_where_crystalloid_leaves():
    """Hahn 2020: colloid shows almost no distribution; crystalloid leaves.

    Here: > 85 % of the colloid in the blood after an hour, the rest eliminated at its
    2.5-h half-life.
    """
    for name in ('bighamian2016', 'hahn-volume-kinetics'):
        kept = {}
        for fluid in ('crystalloid', 'colloid'):
            fam = family(name, fluid)
            x = fam.initial_state()
            for _ in range(60):
                x = fam.step(x, 20.0, 0.0, 1.0)
            kept[fluid] = (fam.blood_volume_ml(x) - 3940.0) / 1200.0
        assert kept['colloid'] > 0.85 and kept['crystalloid'] < kept['colloid'] - 0.25


def test_fda_refuses_a_colloid():
    with pytest.raises(ParameterError, match='colloid'):
        family('fda-cvs-2024', 'colloid')


# ----- reproduction: volume kinetics against its sources -----
def _hahn_infusion(prior=0.0, bv0=5000.0, infused=1750.0, minutes=30, after=0, k_r_scale=1.0,
                   k_t=None):
    values = {'patient.hahn.k_r_scale': k_r_scale}
    if k_t is not None:
        values['patient.hahn.k_t_ml_min'] = k_t
    fam = family('hahn-volume-kinetics', bv0=bv0, prior=prior, **values)
    x = fam.initial_state()
    pv0, peak_urine = fam.outputs(x)['plasma_ml'], 0.0
    for k in range((minutes + after) * 10):
        nxt = fam.step(x, infused / minutes if k < minutes * 10 else 0.0, 0.0, 0.1)
        peak_urine = max(peak_urine, (nxt[5] - x[5]) / 0.1)
        x = nxt
        if k == minutes * 10 - 1:
            end = {'dilution': (x[0] - fam.V1) / fam.V1,
                   'plasma_gain_ml': fam.outputs(x)['plasma_ml'] - pv0}
    return {**end, 'peak_urine_ml_min': peak_urine}


def test_hahn_distribution_delay_matches_hahn_2010():
    """Hahn 2010: the dilution is 50-75 % larger than with immediate distribution.

    During a crystalloid infusion, against k_t → ∞ (k_t is calibrated on this: ours 62 %).
    """
    delayed = _hahn_infusion()['dilution']
    immediate = _hahn_infusion(k_t=1000.0)['dilution']
    assert 0.50 <= delayed / immediate - 1.0 <= 0.75


def test_hahn_plasma_expansion_matches_hahn_svensen_1997():
    """Hahn & Svensen 1997 (BJA, 6 women): plasma volume towards about +550 mL.

    25 mL/kg Ringer's in 30 min, k_r 95 mL/min. Ours (60 kg, 65 mL/kg): within 15 %.
    """
    got = _hahn_infusion(bv0=60 * 65.0, infused=25 * 60.0, k_r_scale=95.0 / 133.0)
    assert got['plasma_gain_ml'] == pytest.approx(550.0, rel=0.15)


def test_hahn_peak_urine_matches_rodhe_2010():
    """Rodhe et al. 2010: peak urine flow 19 (range 13-31) mL/min; ours in that range.

    10 women, 62.5 kg, 25 mL/kg Ringer's in 30 min.
    """
    got = _hahn_infusion(bv0=62.5 * 65.0, infused=25 * 62.5, after=60)
    assert 13.0 <= got['peak_urine_ml_min'] <= 31.0


def test_hahn_dilution_rises_with_the_blood_withdrawn_as_drobin_hahn_1999():
    """Drobin & Hahn 1999: 0 / 450 / 900 mL withdrawn shift the dilution curves upward.

    k_r 133 / 100 / 34 mL/min; the same 25 mL/kg infusion dilutes more each time.
    """
    dil = [_hahn_infusion(prior=w, bv0=5000.0 - w)['dilution'] for w in (0.0, 450.0, 900.0)]
    assert dil[0] < dil[1] < dil[2]
    assert family('hahn-volume-kinetics').k_r_ml_min(np.array([0, 450, 900, 2000])).tolist() \
        == [133.0, 100.0, 34.0, 34.0]


# ----- reproduction: the FDA model against its published example sheep -----
def _nrmse_example_sheep(row: int) -> dict[str, float]:
    data = json.loads(EXAMPLE_SHEEP.read_text())
    meas = {k: np.array(v['values']) for k, v in data['measured'].items()}
    t_meas = data['measured']['HCT']['t_min']
    values = {f'patient.fda.{b}_subject': row for b in ('bv', 'sv', 'bp', 'hr')}
    values.update({'patient.fda.HR0_bpm': meas['HR'][0], 'patient.fda.SV0_ml': meas['SV'][0],
                   'patient.fda.TPR0_mmHg_min_L': meas['MAP'][0] / meas['CO'][0]})
    fam = FdaCardiovascular(values, SessionStart(1000 * data['BV0_L'], meas['HCT'][0], 0.0))

    def stair(changes, t):
        return [v for ts, v in changes if ts <= t + 1e-9][-1]
    x, dt, sim_at = fam.initial_state(), 0.1, {}
    for k in range(1801):
        t = k * dt
        if round(t, 6) in t_meas:
            hd = fam.hemodynamics(x)
            sim_at[round(t, 6)] = (x[4] / (fam.blood_volume_ml(x) / 1000), hd['hr_bpm'],
                                   hd['co_L_min'] / hd['hr_bpm'] * 1000, hd['co_L_min'],
                                   hd['map_mmhg'])
        if k == 1800:
            break
        fam.urine_L_min = stair(data['urine_L_min'], t)       # a measured input there
        x = fam.step(x, 1000 * data['infusion_L_min'][k],
                     1000 * stair(data['hemorrhage_L_min'], t), dt)
    sim_ = np.array([sim_at[t] for t in t_meas])
    # Cohort_Generation.m's NRMSE: RMSE / mean(measured); SV measured as CO/HR
    ref = {'HCT': meas['HCT'], 'HR': meas['HR'], 'SV': meas['CO'] / meas['HR'] * 1000,
           'CO': meas['CO'], 'MAP': meas['MAP']}
    return {k: float(np.sqrt(np.mean((sim_[:, j] - ref[k]) ** 2)) / np.mean(ref[k]))
            for j, k in enumerate(ref)}


def test_fda_model_reproduces_the_published_example_sheep():
    """The FDA model reproduces the FDA tool's published example sheep.

    Not one of the 26 calibrated; its published inputs (hemorrhage 25 + 2×5 mL/kg,
    titrated infusion, urine): the default subject (row 3) tracks the measured Hct, HR,
    SV, CO and MAP with NRMSE Hct < 0.15, CO and MAP < 0.20, mean of the five < 0.21
    (Cohort_Generation.m's NRMSE; the FDA calls a simulation relevant below 0.25).
    """
    e = _nrmse_example_sheep(3)
    assert e['HCT'] < 0.15 and e['CO'] < 0.20 and e['MAP'] < 0.20
    assert np.mean(list(e.values())) < 0.21


# ----- affine in the dose: the oracles' linear map is exact where it says so -----
@pytest.mark.parametrize('name', ('bighamian2016', 'fda-cvs-2024'))
def test_bv_is_affine_in_the_dose(name):
    p = schema.validate({**scenarios.load('bleed-onset'), 'patient.model': name})
    c, G = reachability.bv_affine(p)
    u = np.random.default_rng(1).uniform(0, 58.3, reachability.periods(p))
    assert np.allclose(reachability.simulate_bv(p, u)[0], c + G @ u, atol=1e-6)


@pytest.mark.parametrize('name', FAMILIES)
@pytest.mark.parametrize('scenario', ('paper', 'bleed-onset', 'paper-capped'))
def test_target_reachable_against_brute_force(name, scenario):
    """No random admissible dosing ends outside the oracle's range.

    Its ends are attained; the verdict is the range's. Brute force: 400 random dosings
    (box or on the cap).
    """
    p = schema.validate({**scenarios.load(scenario), 'patient.model': name})
    r = reachability.target_reachable(p)
    lo, hi = r['reachable_final_bv_ml']
    n, h = reachability.periods(p), p['scenario.control_period_min']
    rng = np.random.default_rng(7)
    u = rng.uniform(0.0, p['pump.u_max_ml_min'], (400, n)) * rng.uniform(0, 1, (400, 1))
    u[:50] = p['pump.u_max_ml_min'] * (rng.uniform(size=(50, n)) < 0.5)    # bang-bang
    cap = p['pump.volume_cap_ml'] if p['pump.volume_cap_enabled'] else None
    if cap is not None:                                  # scale onto the cap: feasible
        u *= np.minimum(1.0, cap / (h * u.sum(axis=1, keepdims=True)))
    final = reachability.simulate_bv(p, u)[:, -1]
    assert final.min() >= lo - 1e-6 and final.max() <= hi + 1e-6
    tol = reachability.TOLERANCE_PCT / 100 * p['scenario.target_bv_ml']
    assert r['target_reachable'] == (lo - tol <= p['scenario.target_bv_ml'] <= hi + tol)


@pytest.mark.parametrize('name', FAMILIES)
@pytest.mark.parametrize('scenario', ('paper', 'bleed-onset'))
def test_clairvoyant_is_no_worse_than_the_rhc_on_its_own_cost(name, scenario):
    """The clairvoyant's dosing costs no more than the one the eq. (7) RHC delivered.

    Eq. 1 on the periods, evaluated here from the simulated BV, noiseless, on the true
    patient; its QP prediction matches the simulation; no bound is violated.
    """
    p = schema.validate({**scenarios.load(scenario), 'patient.model': name})
    h, V, umax = p['scenario.control_period_min'], p['scenario.target_bv_ml'], \
        p['pump.u_max_ml_min']

    def cost(u):
        bv = reachability.simulate_bv(p, u)[0, 1:]
        du = np.diff(np.concatenate([[0.0], u])) / h
        return (p['rhc.q_track'] * h * np.sum(((bv - V) / V) ** 2)
                + p['rhc.q_terminal'] * ((bv[-1] - V) / V) ** 2
                + p['rhc.r_rate'] * h * np.sum((u / umax) ** 2)
                + p['rhc.r_rate_change'] * h * np.sum((du / umax) ** 2))
    ctrl = clairvoyant.controller(p)
    rhc = sim.run(p, 'rhc').column('delivered_ml_min')
    assert ctrl.describe()['mismatch_ml'] <= clairvoyant.AGREE_ML
    assert cost(ctrl.rates) <= cost(rhc) * (1 + 1e-9)
    ref = sim.summary(sim.run(p, 'clairvoyant', controller=ctrl), p, verify_plans=False)
    assert ref['bound_violations'] == 0


# ----- the node graph runs any family; lockstep equals in-process -----
def graph_and_in_process(tmp_path, sets: list[str]) -> tuple[dict, dict]:
    """The typed records of paper-noise with ``sets``, RHC: graph lockstep, in-process.

    ``sets``: --set arguments; both decoded by rosbags (test_bags.typed_records).
    """
    from conftest import fluid_ros_cli
    from rosutil import env_for, fresh_domain
    from test_bags import typed_records
    d = fresh_domain()
    common = ['--scenario', 'paper-noise', *sets, '--controllers', 'rhc']
    r = fluid_ros_cli(['launch', *common, '--mode', 'lockstep', '--out', str(tmp_path / 'g'),
                       '--domain-id', str(d)], env_for(d))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    r = fluid_ros_cli(['simulate', *common, '--out', str(tmp_path / 's'),
                       '--bag', str(tmp_path / 's' / 'bags')])
    assert r.returncode == 0, r.stderr
    return (typed_records(tmp_path / 'g' / 'rhc' / 'bag'),
            typed_records(tmp_path / 's' / 'bags' / 'rhc' / 'bag'))


@pytest.mark.ros
@pytest.mark.parametrize('name', ('hahn-volume-kinetics', 'fda-cvs-2024'))
def test_graph_lockstep_equals_in_process_for_another_family(tmp_path, name):
    """The patient node runs the family; its records equal the in-process run's.

    To 1e-6, the outputs (Hct, urine, MAP, ...) included.
    """
    a, b = (rec['patient/step'] for rec in graph_and_in_process(
        tmp_path, ['--set', f'patient.model={name}']))
    assert len(a) == len(b) == 60
    for ra, rb in zip(a, b):
        for k in ('true_bv_ml', 'measured_bv_ml', 'delivered_ml_min', 'hematocrit',
                  'urine_ml', 'map_mmhg', 'cardiac_output_l_min'):
            assert ra[k] == pytest.approx(rb[k], abs=1e-6, nan_ok=True), k
    assert math.isfinite(a[-1]['urine_ml']) and a[-1]['urine_ml'] > 0


def test_a_family_refusing_its_fluid_fails_validation_in_one_line(tmp_path):
    """The schema builds the family: the CLI (and every node) refuses before anything runs."""
    from conftest import fluid_ros_cli
    with pytest.raises(ParameterError, match='colloid'):
        schema.validate({'patient.model': 'fda-cvs-2024', 'infusion.fluid': 'colloid'})
    r = fluid_ros_cli(['simulate', '--set', 'patient.model=fda-cvs-2024',
                       '--set', 'infusion.fluid=colloid', '--out', str(tmp_path / 'out')])
    assert r.returncode == 2 and 'colloid' in r.stderr and 'Traceback' not in r.stderr


@pytest.mark.ros
def test_graph_lockstep_equals_in_process_with_sensor_faults(tmp_path):
    """Sensor faults reach the graph's controller exactly as the in-process one.

    Dropouts (NaN), spikes and stuck readings: the same samples at the same times, the
    same doses and statuses.
    """
    a, b = graph_and_in_process(tmp_path, [
        '--set', 'sensor.dropout_probability=0.2', '--set', 'sensor.spike_probability=0.05',
        '--set', 'sensor.stuck_probability=0.05'])
    za = [s['measured_bv_ml'] for s in a['patient/step']]
    zb = [s['measured_bv_ml'] for s in b['patient/step']]
    assert [s['t_min'] for s in a['patient/step']] == [s['t_min'] for s in b['patient/step']]
    assert np.array_equal(np.isnan(za), np.isnan(zb)) and np.isnan(za).sum() >= 5
    assert np.allclose(za, zb, equal_nan=True, atol=1e-9)
    ua = [s['command_ml_min'] for s in a['controller/decision']]
    ub = [s['command_ml_min'] for s in b['controller/decision']]
    assert np.allclose(ua, ub, atol=1e-6)
    assert [s['status'] for s in a['controller/decision']] == \
        [s['status'] for s in b['controller/decision']]


SENSOR_SETS = {
    'hemoglobin': ['sensor.kind=hemoglobin'],
    'lab-hematocrit': ['sensor.kind=lab-hematocrit', 'sensor.period_min=15',
                       'sensor.turnaround_min=5', 'sensor.dropout_probability=0.2'],
    'blood-volume-delayed': ['sensor.period_min=2', 'sensor.turnaround_min=3'],
}


@pytest.mark.ros
@pytest.mark.parametrize('name', SENSOR_SETS)
def test_graph_lockstep_equals_in_process_for_each_sensor_kind(tmp_path, name):
    """Every sensor reaches the graph's controller as the in-process one: on patient/sample.

    The same samples, delivered at the same control instants with the same sample times, the
    same estimates, doses and statuses.
    """
    a, b = graph_and_in_process(tmp_path, [x for v in SENSOR_SETS[name] for x in ('--set', v)])
    for field in ('sample_time_min', 'sample_value', 'true_bv_ml', 'delivered_ml_min'):
        fa = [s[field] for s in a['patient/step']]
        fb = [s[field] for s in b['patient/step']]
        assert np.allclose(fa, fb, equal_nan=True, atol=1e-9), field
    delivered = [(s['t_min'], s['sample_time_min']) for s in a['patient/step']
                 if not math.isnan(s['sample_time_min'])]
    period, turnaround = {'hemoglobin': (1, 0), 'lab-hematocrit': (15, 5),
                          'blood-volume-delayed': (2, 3)}[name]
    assert delivered == [(t + turnaround, t) for t in range(0, 60 - turnaround, period)]
    for field in ('command_ml_min', 'estimate_bv_ml'):
        fa = [s[field] for s in a['controller/decision']]
        fb = [s[field] for s in b['controller/decision']]
        assert np.allclose(fa, fb, atol=1e-6), field
    assert [s['status'] for s in a['controller/decision']] == \
        [s['status'] for s in b['controller/decision']]


def test_the_clairvoyant_does_not_see_the_sensor():
    """Dropouts and spikes change every controller's run, never the reference's."""
    p = scenarios.load('paper-noise')
    faulty = schema.validate({**p, 'sensor.dropout_probability': 0.5,
                              'sensor.spike_probability': 0.2})
    runs = [sim.run(q, 'clairvoyant', controller=clairvoyant.controller(q)) for q in (p, faulty)]
    assert np.array_equal(runs[0].column('delivered_ml_min'), runs[1].column('delivered_ml_min'))
    assert np.isnan(runs[1].column('measured_bv_ml')).sum() > 10
    rhc = [sim.run(q, 'rhc').column('delivered_ml_min') for q in (p, faulty)]
    assert not np.allclose(rhc[0], rhc[1])


# ----- a cohort's patients are patients: FDA's physiological-simulation check -----
def _leaves_fda_limits(p: dict, rate_ml_min: float) -> bool:
    """True if the patient of ``p`` leaves FDA's limits within its session at this rate.

    Cohort_Generation.m's check, written out: every sample with 0 < Hct < 50 %,
    0 < SV < 0.1 L, 0 < HR < 300 bpm, 0 < MAP < 150 mmHg; the trajectory from solve_ivp
    of the family's right-hand side (no bleed in these cohorts), sampled every minute.
    """
    fam = registry.build('fda-cvs-2024', p, SessionStart(
        p['scenario.initial_bv_ml'], p['patient.hematocrit0'], p['patient.prior_loss_ml']))
    T = p['scenario.duration_min']
    sol = solve_ivp(lambda t, y: fam._rhs(y, rate_ml_min / 1000.0, 0.0), (0.0, T),
                    fam.initial_state(), method='DOP853', rtol=1e-9, atol=1e-11,
                    t_eval=np.arange(0.0, T + 0.5, 1.0))
    x = sol.y.T
    hd = fam.hemodynamics(x)
    hct = x[:, 4] / (fam.blood_volume_ml(x) / 1000.0)
    inside = ((hct > 0) & (hct < 0.5) & (hd['sv_L'] > 0) & (hd['sv_L'] < 0.1)
              & (hd['hr_bpm'] > 0) & (hd['hr_bpm'] < 300) & (hd['map_mmhg'] > 0)
              & (hd['map_mmhg'] < 150))
    return not (sol.success and inside.all())


def test_every_fda_cohort_patient_stays_physiological_and_only_rejects_are_redrawn():
    """The fda cohort draws again what FDA's own screen would discard, and nothing else.

    Of 30 patients (seed 0): each one drawn stays within FDA's limits under no fluid and
    under the session's deficit spread evenly over it ((V* − V_B(0)) / T); a patient whose
    first draw was replaced had a first draw that leaves them; every other patient is its
    first draw, unchanged (a cohort whose draws are all physiological draws as before).
    """
    from fluid_ros.run import cohort
    co = cohort.load('fda', {})
    redrawn = 0
    for i in range(30):
        p = co.sample(0, i)
        first = co._draw(np.random.default_rng(np.random.SeedSequence(0, spawn_key=(i,))), i)
        protocol = (p['scenario.target_bv_ml'] - p['scenario.initial_bv_ml']) / \
            p['scenario.duration_min']
        assert not _leaves_fda_limits(p, 0.0) and not _leaves_fda_limits(p, protocol), i
        if p != first:
            redrawn += 1
            first_rate = (first['scenario.target_bv_ml'] - first['scenario.initial_bv_ml']) / \
                first['scenario.duration_min']
            assert _leaves_fda_limits(first, 0.0) or _leaves_fda_limits(first, first_rate), i
    assert 0 < redrawn < 30          # mixed sub-models do leave them (about a third)


def test_a_cohort_with_no_physiological_draw_says_so():
    """No physiological draw in 100 attempts: a ParameterError naming the patient and why."""
    import dataclasses

    from fluid_ros.run import cohort
    co = cohort.load('fda', {})
    fixed = {'patient.fda.sv_subject': 1.0, 'patient.fda.hr_subject': 16.0}  # SV through 0
    co = dataclasses.replace(co, base={**co.base, **fixed}, patient={
        k: v for k, v in co.patient.items() if k not in fixed})
    with pytest.raises(ParameterError, match=r'patient 0: no physiological draw in 100 '
                       r'\(the last: sv_L'):
        co.sample(0, 0)


def test_a_mixed_cohort_redraws_within_the_family_it_picked():
    """The screen redraws a patient's parameters, never its family: the weights hold.

    Of the mixed cohort's first 150 patients (seed 0), each has the family of its first
    draw; some were redrawn (fda-cvs-2024 ones), and each family keeps about a third.
    """
    from fluid_ros.run import cohort
    co = cohort.load('mixed', {})
    fams: dict[str, int] = {}
    redrawn = 0
    for i in range(150):
        p = co.sample(0, i)
        first = co._draw(np.random.default_rng(np.random.SeedSequence(0, spawn_key=(i,))), i)
        assert p['patient.model'] == first['patient.model'], i
        redrawn += p != first
        fams[p['patient.model']] = fams.get(p['patient.model'], 0) + 1
    assert redrawn > 0 and set(fams) == set(registry.FAMILIES)
    assert all(abs(n - 50) <= 5 * math.sqrt(150 * (1 / 3) * (2 / 3)) for n in fams.values())
