import numpy as np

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


def test_covariance_stays_symmetric_positive():
    obs = BloodVolumeObserver(MODEL, 1.0, [0, 0], 2.0, 0.5, 144.0)
    for k in range(200):
        obs.predict(20.0)
        if k % 3:
            obs.update(3940.0)
    assert np.allclose(obs.P, obs.P.T)
    assert np.all(np.linalg.eigvalsh(obs.P) > 0)
