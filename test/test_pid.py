import numpy as np
import pytest

from fluid_ros.control.pid import PidGains, margins, tune
from fluid_ros.errors import ParameterError
from fluid_ros.run import factory, sim


def test_auto_tuning_meets_its_margins(model):
    gains, m = tune(model, 1.0, phase_margin_deg=60.0)
    assert m['phase_margin_deg'] == pytest.approx(60.0, abs=1.0)
    assert m['ms'] <= 1.6
    assert m['gain_margin_db'] > 6.0
    assert m['crossover_rad_min'] > 0
    # margins() recomputed independently of the design loop agree
    assert margins(model, gains, 1.0)['ms'] == pytest.approx(m['ms'])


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
    """Independent oracle: python-control discretises eq. (7) and computes the margins."""
    import control
    gains, ours = tune(model, 1.0, phase_margin_deg=pm, ms_max=2.0)
    h = 1.0
    plant = control.c2d(control.ss(model.A, model.B.reshape(2, 1), [[1.0, 0.0]], [[0.0]]),
                        h, 'zoh')
    z = control.tf([1, 0], [1], h)
    # the discrete law of PidController: backward-Euler integral, filtered derivative
    td = gains.kd / gains.kp
    a = td / (td + gains.n_filter * h)
    b = gains.kd * gains.n_filter / (td + gains.n_filter * h)
    pid = gains.kp + gains.ki * h * z / (z - 1) + b * (z - 1) / (z - a)
    loop = pid * control.tf(plant)
    gm, pm_ref, _, wcp = control.margin(loop)
    assert ours['phase_margin_deg'] == pytest.approx(pm_ref, abs=0.2)
    assert ours['crossover_rad_min'] == pytest.approx(wcp, rel=0.01)
    if np.isfinite(ours['gain_margin_db']):
        assert ours['gain_margin_db'] == pytest.approx(20 * np.log10(gm), abs=0.2)
    w = np.logspace(-5, np.log10(np.pi / h * 0.999), 6000)
    mag = np.abs(control.frequency_response(1 / (1 + loop), w).complex.ravel())
    assert ours['ms'] == pytest.approx(mag.max(), rel=0.01)
