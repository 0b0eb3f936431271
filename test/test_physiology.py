import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from fluid_ros.errors import ParameterError
from fluid_ros.patient.physiology import BighamianModel, HemorrhageProfile

MODEL = BighamianModel(0.05, 1.5, 3940.0)


def closed_form(m: BighamianModel, w: float, t: np.ndarray) -> np.ndarray:
    """From rest, constant w: X2 = −βw(1−e^{−Kt}), X1 = (1−β)wt + βw(1−e^{−Kt})/K."""
    K, beta = m.K_per_min, m.alpha / (1 + m.alpha)
    x2 = -beta * w * (1 - np.exp(-K * t))
    x1 = (1 - beta) * w * t + beta * w * (1 - np.exp(-K * t)) / K
    return np.stack([x1, x2], axis=-1)


def test_zoh_step_matches_closed_form():
    for t in (0.5, 1.0, 7.3, 60.0):
        assert np.allclose(MODEL.step([0, 0], 40.0, t), closed_form(MODEL, 40.0, np.array(t)),
                           rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize('K', [5.0, 0.5, 0.05, 1e-3, 1e-6, 1e-9])
@pytest.mark.parametrize('h', [0.01, 1.0, 60.0])
def test_zoh_matches_scipy_expm(K, h):
    """The closed-form Φ, Γ against scipy's expm of [[A h, B h], [0, 0]] (the oracle)."""
    m = BighamianModel(K, 1.5, 3940.0)
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = m.A * h, m.B * h
    E = expm(M)
    Phi, Gam = m.zoh(h)
    assert np.allclose(Phi, E[:2, :2], rtol=1e-12, atol=1e-13 * h)
    assert np.allclose(Gam, E[:2, 2], rtol=1e-12, atol=1e-13 * h)


@pytest.mark.parametrize('K', [1e-4, 0.05, 2.0])
def test_response_both_branches_match_tight_ode_solve(K):
    """The modal convolution (K > 1e-3) and the small-K loop against DOP853."""
    m = BighamianModel(K, 1.5, 3940.0)

    def w(t):
        return 30 + 20 * np.sin(0.3 * t)
    t = np.linspace(0, 60, 601)
    ours = m.response([5.0, -1.0], w, t)
    ref = solve_ivp(lambda tt, x: m.f(x, w(tt)), (0, 60), [5.0, -1.0], t_eval=t,
                    method='DOP853', rtol=1e-12, atol=1e-10)
    assert np.max(np.abs(ours - ref.y.T)) < 1e-7


def test_long_run_fraction_kept_is_one_over_one_plus_alpha():
    # 1000 mL in 10 min, then wait 600 min: ΔV_B → 1000/(1+α)
    x = MODEL.step([0, 0], 100.0, 10.0)
    x = MODEL.step(x, 0.0, 600.0)
    assert MODEL.blood_volume_ml(x) - 3940.0 == pytest.approx(1000 / 2.5, rel=1e-9)


def test_closed_form_satisfies_eq7():
    # ÿ + K ẏ = K w / (V_B0 (1+α)) for constant w (u̇ = v̇ = 0 for t > 0)
    t = np.linspace(1.0, 50.0, 200)
    w = 30.0
    y = closed_form(MODEL, w, t)[:, 0] / MODEL.V_B0_ml
    d = 1e-3
    yp = closed_form(MODEL, w, t + d)[:, 0] / MODEL.V_B0_ml
    ym = closed_form(MODEL, w, t - d)[:, 0] / MODEL.V_B0_ml
    ydot, yddot = (yp - ym) / (2 * d), (yp - 2 * y + ym) / d ** 2
    rhs = MODEL.K_per_min * w / (MODEL.V_B0_ml * (1 + MODEL.alpha))
    assert np.allclose(yddot + MODEL.K_per_min * ydot, rhs, rtol=1e-5)


def test_step_composes():
    a = MODEL.step(MODEL.step([10.0, -2.0], 25.0, 0.4), 25.0, 0.6)
    assert np.allclose(a, MODEL.step([10.0, -2.0], 25.0, 1.0), rtol=1e-13)


@pytest.mark.parametrize('kwargs, name', [
    ({'K_per_min': 0.0}, 'K_per_min'), ({'K_per_min': float('nan')}, 'K_per_min'),
    ({'alpha': -1.0}, 'alpha'), ({'alpha': math.inf}, 'alpha'),
    ({'V_B0_ml': 50.0}, 'V_B0_ml'), ({'V_B0_ml': 'lots'}, 'V_B0_ml'),
])
def test_bad_parameters_rejected_with_name(kwargs, name):
    args = {'K_per_min': 0.05, 'alpha': 1.5, 'V_B0_ml': 3940.0, **kwargs}
    with pytest.raises(ParameterError, match=name):
        BighamianModel(**args)


def test_bad_step_length_rejected():
    with pytest.raises(ParameterError):
        MODEL.zoh(float('nan'))
    with pytest.raises(ParameterError):
        MODEL.zoh(-1.0)


def test_hemorrhage_profile():
    prof = HemorrhageProfile((5.0, 20.0), (30.0, 0.0))
    assert [prof.rate_ml_min(t) for t in (0, 5, 10, 20, 30)] == [0, 30, 30, 0, 0]
    assert prof.breakpoints_between(0, 10) == [5.0]
    with pytest.raises(ParameterError):
        HemorrhageProfile((5.0, 1.0), (1.0, 1.0))
    with pytest.raises(ParameterError):
        HemorrhageProfile((5.0,), (-3.0,))
    with pytest.raises(ParameterError):
        HemorrhageProfile((5.0,), ())
