import control
import numpy as np
import pytest

from fluid_ros.control.observer import BloodVolumeObserver
from fluid_ros.patient.physiology import BighamianModel
from fluid_ros.patient.sensor import BloodVolumeSensor

MODEL = BighamianModel(0.05, 1.5, 3940.0)


def run(noise: str, amp: float, steps: int = 60, seed: int = 3):
    sensor = BloodVolumeSensor(noise, amp, seed)
    # true patient starts 300 mL above the filter's guess, with a fluid shift under way
    x = np.array([300.0, -8.0])
    obs = BloodVolumeObserver(MODEL, 1.0, [0.0, 0.0], 2.0, 0.5, max(sensor.sigma_ml, 1.0),
                              p0_diag=(400.0 ** 2, 10.0 ** 2))
    errs = []
    u = 0.0
    for k in range(steps):
        if k:
            obs.predict(u)                          # the rate applied over the last period
        obs.update(sensor.measure(float(MODEL.blood_volume_ml(x))))
        errs.append(obs.x - x)
        u = 30.0 + 10.0 * np.sin(0.2 * k)
        x = MODEL.step(x, u, 1.0)
    return np.array(errs)


def test_converges_without_noise():
    e = run('none', 0.0)
    assert abs(e[0, 0]) > 1.0 or abs(e[0, 1]) > 1.0   # started wrong
    assert np.all(np.abs(e[-10:, 0]) < 0.5)
    assert np.all(np.abs(e[-10:, 1]) < 0.5)          # the unmeasured state too


def test_filters_bounded_noise():
    e = run('uniform', 250.0, steps=80)
    raw_sd = 250.0 / np.sqrt(3)
    # after convergence the BV estimate is much better than one raw measurement
    assert np.sqrt(np.mean(e[30:, 0] ** 2)) < raw_sd / 2
    assert np.sqrt(np.mean(e[30:, 1] ** 2)) < 5.0


@pytest.mark.parametrize('sigma_d', [0.0, 2.0])
def test_estimates_are_python_floats(sigma_d):
    """The recursion's state stays on Python floats (the OCP takes them as they are).

    Its copies of F and Q were once numpy scalars: every operation of the recursion was then
    numpy scalar arithmetic, and the estimates numpy scalars all the way into the OCP (16 %
    of the RHC step's instructions, bench/bench_instructions.py).
    """
    obs = BloodVolumeObserver(MODEL, 1.0, np.array([0.0, 0.0]), 2.0, 0.5, 50.0,
                              sigma_d_ml_min=sigma_d)
    for k in range(3):
        obs.predict(np.float64(20.0))
        obs.update(np.float64(3900.0 + k))
        values = [*obs.x, obs.x2_ml_min, obs.d_ml_min, obs.bv_ml, obs.bv_sigma_ml]
        assert [type(v) for v in values] == [float] * len(values)


def test_covariance_stays_symmetric_positive():
    obs = BloodVolumeObserver(MODEL, 1.0, [0, 0], 2.0, 0.5, 144.0)
    for k in range(200):
        obs.predict(20.0)
        if k % 3:
            obs.update(3940.0)
    assert np.allclose(obs.P, obs.P.T)
    assert np.all(np.linalg.eigvalsh(obs.P) > 0)


def _textbook_filter(obs: BloodVolumeObserver):
    """The Kalman recursion in matrix form, written from the textbook, for comparison."""
    F, G, Q, H, R = obs.F, obs.G, obs.Q, obs.H, obs.R
    z, P = obs.z, obs.P

    def predict(w):
        nonlocal z, P
        z, P = F @ z + G * w, F @ P @ F.T + Q

    def update(meas):
        nonlocal z, P
        S = (H @ P @ H.T).item() + R
        K = (P @ H.T / S).ravel()
        z = z + K * (meas - MODEL.V_B0_ml - (H @ z).item())
        A = np.eye(len(z)) - np.outer(K, H)
        P = A @ P @ A.T + R * np.outer(K, K)

    return predict, update, lambda: (z, P)


@pytest.mark.parametrize('sigma_d', [0.0, 0.5])
def test_recursion_matches_the_matrix_form_step_by_step(sigma_d):
    rng = np.random.default_rng(7)
    obs = BloodVolumeObserver(MODEL, 1.0, [120.0, -3.0], 2.0, 0.5, 60.0,
                              sigma_d_ml_min=sigma_d)
    predict, update, state = _textbook_filter(obs)
    for k in range(120):
        w = float(rng.uniform(-20.0, 60.0))
        obs.predict(w)
        predict(w)
        if k % 7 != 3:                       # some periods without an accepted sample
            meas = float(3940.0 + rng.normal(0.0, 60.0))
            obs.update(meas)
            update(meas)
        z, P = state()
        np.testing.assert_allclose(obs.z, z, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(obs.P, P, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize('sigma_d', [0.0, 0.5])
def test_converges_to_python_controls_stationary_filter(sigma_d):
    obs = BloodVolumeObserver(MODEL, 1.0, [0.0, 0.0], 2.0, 0.5, 50.0, sigma_d_ml_min=sigma_d)
    for _ in range(3000):
        obs.update(3940.0)
        obs.predict(10.0)
    n = obs.F.shape[0]
    # the stationary a-priori covariance (discrete Riccati equation) and predictor gain
    L, P, _ = control.dlqe(obs.F, np.eye(n), obs.H, obs.Q, [[obs.R]])
    np.testing.assert_allclose(obs.P, P, rtol=1e-8)
    K = P[:, 0] / (P[0, 0] + obs.R)
    np.testing.assert_allclose(obs.F @ K, np.asarray(L).ravel(), rtol=1e-8)
    before = obs.z
    innov = obs.update(4100.0)
    np.testing.assert_allclose(obs.z - before, K * innov, rtol=1e-8)
