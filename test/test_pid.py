import control
import numpy as np
import pytest

from fluid_ros.control.pid import PidGains, tune
from fluid_ros.errors import ParameterError
from fluid_ros.run import factory, sim

# The oracle: python-control, on transfer functions written here from the paper and the
# discrete law, never from fluid_ros's own responses (pid._plant_response, _pid_response).


def plant_tf(model, h_min: float):
    """Eq. (7) as a transfer function, rate [mL/min] → ΔBV [mL], ZOH-discretised by control.

    From ÿ + Kẏ = ẇ/V_B0 + K w/(V_B0 (1 + α)) with ΔBV = V_B0·y:
    G(s) = (s + K/(1 + α)) / (s (s + K)).
    """
    K, alpha = model.K_per_min, model.alpha
    return control.c2d(control.tf([1.0, K / (1.0 + alpha)], [1.0, K, 0.0]), h_min, 'zoh')


def pid_tf(gains: PidGains, h_min: float, integral: str):
    """C(z) of the discrete PID, written from its difference equations.

    ``integral``: 'forward' (ki·h/(z−1), what PidController runs: its integral is updated
    after the output) or 'backward' (ki·h·z/(z−1), the law tune() and margins() wrongly
    assumed until the oracle showed it: the paper PID then ran at a 46.6° phase margin, not
    60°). Derivative filtered, on the measurement (the loop is the same).
    """
    z = control.tf([1, 0], [1], h_min)
    td = gains.kd / gains.kp
    a = td / (td + gains.n_filter * h_min)
    b = gains.kd * gains.n_filter / (td + gains.n_filter * h_min)
    i_term = gains.ki * h_min * (z if integral == 'backward' else 1) / (z - 1)
    return gains.kp + i_term + b * (z - 1) / (z - a)


def oracle_margins(loop) -> dict[str, float]:
    """python-control's margins of a loop transfer function.

    Phase margin [deg], Ms, crossover [rad/min] and the upper gain margins [dB] (phase
    crossings above the crossover; the lower ones are gain reductions).
    """
    gms, pms, sms, wpcs, wgcs, _ = control.stability_margins(loop, returnall=True)
    assert len(pms) == 1, pms                         # one gain crossover
    upper = [20 * np.log10(g) for g, w in zip(gms, wpcs) if w > wgcs[0]]
    return {'phase_margin_deg': float(pms[0]), 'ms': 1.0 / float(np.min(sms)),
            'crossover_rad_min': float(wgcs[0]), 'upper_gain_margins_db': upper}


def test_auto_tuning_meets_its_margins(model):
    gains, m = tune(model, 1.0, phase_margin_deg=60.0)
    assert m['phase_margin_deg'] == pytest.approx(60.0, abs=1.0)
    assert m['ms'] <= 1.6
    assert m['gain_margin_db'] > 6.0
    assert m['crossover_rad_min'] > 0
    # the same targets, met by the loop the controller runs, as python-control computes it
    ref = oracle_margins(pid_tf(gains, 1.0, 'forward') * plant_tf(model, 1.0))
    assert ref['phase_margin_deg'] == pytest.approx(60.0, abs=1.0)
    assert ref['ms'] <= 1.6 and ref['ms'] == pytest.approx(m['ms'], rel=1e-3)
    assert all(g > 6.0 for g in ref['upper_gain_margins_db'])


def test_the_oracles_pid_is_the_law_the_controller_runs(paper):
    """pid_tf(..., 'forward') reproduces PidController's outputs (unsaturated, fixed target).

    The first error is 0, so the derivative's first difference (the controller has no
    previous sample) and the zero initial state of the transfer function agree.
    """
    ctrl = factory.controller('pid', paper)
    h, n = ctrl.period_min, 15
    e = np.r_[0.0, 10.0 + 3.0 * np.sin(np.arange(1, n))]             # mL below target
    u = [ctrl.step(k * h, ctrl.target_bv_ml - e[k], 0.0).rate_ml_min for k in range(n)]
    assert 0.0 < min(u[1:]) and max(u) < paper['pump.u_max_ml_min']    # linear regime
    for integral, same in (('forward', True), ('backward', False)):
        sim_u = control.forced_response(pid_tf(ctrl.gains, h, integral), T=np.arange(n) * h,
                                        U=e).outputs
        assert (np.max(np.abs(sim_u - u)) < 1e-9) == same, integral


def test_the_loop_as_run_meets_the_design_phase_margin(paper):
    ctrl = factory.controller('pid', paper)
    model, h = factory.controller_model(paper), ctrl.period_min
    ref = oracle_margins(pid_tf(ctrl.gains, h, 'forward') * plant_tf(model, h))
    assert ref['phase_margin_deg'] == pytest.approx(paper['pid.phase_margin_deg'], abs=1.0)
    assert ref['ms'] <= 1.6


def test_lower_phase_margin_gives_faster_loop(model):
    _, slow = tune(model, 1.0, phase_margin_deg=70.0)
    _, fast = tune(model, 1.0, phase_margin_deg=45.0, ms_max=2.0)
    assert fast['crossover_rad_min'] > slow['crossover_rad_min']


def test_pid_closed_loop_behaves_like_a_tuned_pid(paper):
    r = sim.run(paper, 'pid')
    s = sim.summary(r, paper)
    u = r.column('delivered_ml_min')
    assert u[0] == pytest.approx(paper['pump.u_max_ml_min'], abs=0.1)  # starts saturated
    assert abs(s['final_error_pct']) < 1.0
    assert s['overshoot_pct'] < 3.0            # anti-windup: no large overshoot after saturation
    assert s['settling_time_min'] is not None
    assert s['bound_violations'] == 0


def test_anti_windup_keeps_integrator_bounded(paper):
    ctrl = factory.controller('pid', paper)
    for k in range(40):                        # unreachable error: saturated for 40 min
        ctrl.step(float(k), 3000.0, 0.0)
    assert ctrl.integral <= paper['pump.u_max_ml_min'] + 1e-6
    d = ctrl.step(40.0, 5100.0, 0.0)           # above target: output must come off the limit now
    assert d.rate_ml_min < paper['pump.u_max_ml_min']


@pytest.mark.parametrize('kw', [{'kp': -1, 'ki': 0, 'kd': 0}, {'kp': 0, 'ki': 0, 'kd': 0},
                                {'kp': float('nan'), 'ki': 0, 'kd': 0}])
def test_bad_gains_rejected(kw):
    with pytest.raises(ParameterError):
        PidGains(**kw)


def test_pid_holds_on_bad_measurement(paper):
    ctrl = factory.controller('pid', paper)
    first = ctrl.step(0.0, 4000.0, 0.0).rate_ml_min
    d = ctrl.step(1.0, float('nan'), 60.0)
    assert d.status == 'degraded' and not d.measurement_accepted
    assert d.rate_ml_min == first
    assert np.isfinite(d.rate_ml_min)


@pytest.mark.parametrize('pm', [45.0, 60.0, 70.0])
def test_margins_agree_with_python_control(model, pm):
    """margins() against python-control on the loop tune() designs (its numerics: grid, ω_c)."""
    gains, ours = tune(model, 1.0, phase_margin_deg=pm, ms_max=2.0)
    ref = oracle_margins(pid_tf(gains, 1.0, 'forward') * plant_tf(model, 1.0))
    assert ours['phase_margin_deg'] == pytest.approx(ref['phase_margin_deg'], abs=0.2)
    assert ours['crossover_rad_min'] == pytest.approx(ref['crossover_rad_min'], rel=0.01)
    assert ours['ms'] == pytest.approx(ref['ms'], rel=0.01)
    if np.isfinite(ours['gain_margin_db']):
        assert ours['gain_margin_db'] == pytest.approx(min(ref['upper_gain_margins_db']),
                                                       abs=0.2)
    else:
        assert ref['upper_gain_margins_db'] == []
