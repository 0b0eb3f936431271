import numpy as np
import pytest

from fluid_ros.run import metrics


def test_settling_time():
    t = np.arange(6.0)
    assert metrics.settling_time(t, np.array([0, 90, 99, 101, 100, 100.]), 100) == 2.0
    assert metrics.settling_time(t, np.array([0, 99, 105, 100, 100, 100.]), 100) == 3.0
    assert metrics.settling_time(t, np.array([100, 100, 100, 100, 100, 90.]), 100) is None
    assert metrics.settling_time(t, np.full(6, 100.0), 100) == 0.0


def test_varvel_and_volume_metrics():
    t = np.array([0.0, 60.0, 120.0])
    bv = np.array([90.0, 105.0, 100.0])      # PE = -10, 5, 0 %
    m = metrics.compute(t, bv, [10.0, 0.0], [0.0, 600.0, 600.0], 100.0, 0.0, 20.0, None,
                        [0.001, 0.003])
    assert m['mdpe_pct'] == pytest.approx(0.0)
    assert m['mdape_pct'] == pytest.approx(5.0)
    assert m['wobble_pct'] == pytest.approx(5.0)
    # |PE| = 10, 5, 0 over 0, 1, 2 h: slope −5 %/h
    assert m['divergence_pct_per_h'] == pytest.approx(-5.0)
    assert m['overshoot_pct'] == pytest.approx(5.0)
    assert m['iae_ml_min'] == pytest.approx(0.5 * 60 * 15 + 0.5 * 60 * 5)
    assert m['total_volume_ml'] == 600.0 and m['first_dose_ml_min'] == 10.0
    assert m['step_time_ms']['median'] == pytest.approx(2.0)
    assert 'solve_time_ms' not in m            # nothing solved: no solve time
    assert m['bound_violations'] == 0


def test_bound_violations_counted():
    m = metrics.compute([0, 1, 2], [1, 1, 1], [25.0, -1.0], [0.0, 25.0, 26.0], 1.0, 0.0, 20.0,
                        25.5)
    assert m['bound_violations'] == 3        # 25 > 20, −1 < 0, 26 > cap


def test_non_finite_input_rejected():
    with pytest.raises(ValueError):
        metrics.compute([0, 1], [1, np.nan], [1.0], [0, 1], 1.0, 0, 2, None)
