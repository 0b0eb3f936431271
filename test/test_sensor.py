"""The blood-volume sensor against its stated statistics, on long draws.

Oracles: numpy's generator drawn directly (the noise stream), binomial bounds for the
fault rates, the run-length of stuck readings counted here.
"""

import math

import numpy as np
import pytest

from fluid_ros.errors import ParameterError
from fluid_ros.patient.sensor import BloodVolumeSensor, Faults

N = 100_000
TRUE = 4500.0


def draws(sensor: BloodVolumeSensor, n: int = N) -> np.ndarray:
    return np.array([sensor.measure(TRUE) for _ in range(n)])


def within_binomial(count: int, n: int, p: float) -> bool:
    """Count within 5 SD of n·p (a test that fails on a wrong rate, ~never by chance)."""
    return abs(count - n * p) <= 5.0 * math.sqrt(n * p * (1 - p)) + 1


@pytest.mark.parametrize('noise,amp', [('uniform', 250.0), ('gaussian', 150.0)])
def test_noise_is_the_seeded_stream_with_its_mean_sd_and_no_autocorrelation(noise, amp):
    e = draws(BloodVolumeSensor(noise, amp, seed=9)) - TRUE
    rng = np.random.default_rng(9)
    oracle = (rng.uniform(-amp, amp, N) if noise == 'uniform' else rng.normal(0.0, amp, N))
    assert np.array_equal(e, TRUE + oracle - TRUE)
    sd = amp / math.sqrt(3.0) if noise == 'uniform' else amp
    assert abs(e.mean()) < 5 * sd / math.sqrt(N)
    assert e.std() == pytest.approx(sd, rel=0.02)
    rho = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert abs(rho) < 5 / math.sqrt(N)
    if noise == 'uniform':
        assert np.abs(e).max() <= amp                    # bounded by construction


def test_dropouts_are_nan_at_their_rate_and_leave_the_noise_stream_alone():
    clean = draws(BloodVolumeSensor('uniform', 250.0, seed=4))
    s = BloodVolumeSensor('uniform', 250.0, seed=4, faults=Faults(dropout_probability=0.1))
    z = draws(s)
    lost = np.isnan(z)
    assert within_binomial(int(lost.sum()), N, 0.1) and s.counts['dropouts'] == lost.sum()
    assert np.array_equal(z[~lost], clean[~lost])       # the same noise where delivered
    rho = np.corrcoef(lost[:-1], lost[1:])[0, 1]        # independent from sample to sample
    assert abs(rho) < 5 / math.sqrt(N)


def test_spikes_have_their_rate_and_size():
    s = BloodVolumeSensor('uniform', 250.0, seed=5,
                          faults=Faults(spike_probability=0.02, spike_amplitude_ml=1500.0))
    e = draws(s) - TRUE
    spiked = np.abs(e) > 250.0
    assert within_binomial(int(spiked.sum()), N, 0.02) and s.counts['spikes'] == spiked.sum()
    assert np.all((np.abs(e[spiked]) >= 1250.0) & (np.abs(e[spiked]) <= 1750.0))
    assert within_binomial(int((e[spiked] > 0).sum()), int(spiked.sum()), 0.5)


def test_stuck_readings_hold_for_their_duration_at_their_rate():
    p, minutes, period = 0.01, 5.0, 1.0
    s = BloodVolumeSensor('gaussian', 100.0, seed=6,
                          faults=Faults(stuck_probability=p, stuck_duration_min=minutes),
                          control_period_min=period)
    z = draws(s)
    same = np.concatenate([[False], z[1:] == z[:-1]])   # gaussian noise never repeats
    runs, k = [], 0
    while k < N:
        if same[k]:
            j = k
            while j < N and same[j]:
                j += 1
            runs.append(j - k)
            k = j
        else:
            k += 1
    full = [r for r in runs if r % int(minutes / period) == 0]
    assert len(full) >= 0.95 * len(runs)                 # back-to-back episodes merge
    episodes = sum(r // int(minutes / period) for r in runs)
    # an episode can start on a sample that is not stuck: N·(1 − stuck share)·p of them
    free = N - s.counts['stuck']
    assert within_binomial(episodes, free, p)
    assert s.counts['stuck'] == sum(runs)


def test_bad_fault_parameters_are_refused():
    with pytest.raises(ParameterError, match='dropout_probability'):
        Faults(dropout_probability=1.5)
    with pytest.raises(ParameterError, match='spike_amplitude_ml'):
        Faults(spike_amplitude_ml=-1.0)


# ----- the other kinds: hemoglobin (bias + AR(1)), lab hematocrit (intermittent, delayed) -----
def test_hemoglobin_reads_hb_with_a_session_bias_and_ar1_noise_of_the_published_precision():
    """Tang 2019's limits of agreement −2.3 … +1.7 g/dL: mean −0.3, SD 1.02 across sessions.

    Oracles: the AR(1) recursion written out here (its lag-k autocorrelation φ^k), and
    numpy's normal draws in the documented order (the bias, the noise's start, its steps).
    """
    from fluid_ros.patient.sensor import HemoglobinSensor
    hb, n = 12.0, 20_000
    s = HemoglobinSensor(seed=3)
    e = np.array([s.measure(hb) for _ in range(n)]) - hb
    rng = np.random.default_rng(3)
    bias = -0.3 + 0.72 * rng.normal()
    phi = math.exp(-1.0 / 10.0)
    x = [0.72 * rng.normal()]
    for _ in range(n - 1):
        x.append(phi * x[-1] + math.sqrt(1 - phi ** 2) * 0.72 * rng.normal())
    assert np.allclose(e, bias + np.array(x), atol=1e-12)
    noise = e - e.mean()
    for lag in (1, 5, 10):                            # φ^lag within a few SEs of a long draw
        rho = np.corrcoef(noise[:-lag], noise[lag:])[0, 1]
        assert rho == pytest.approx(phi ** lag, abs=0.05), lag
    assert noise.std() == pytest.approx(0.72, rel=0.1)
    # across sessions: the first reading's error has the published mean and SD
    first = np.array([HemoglobinSensor(seed=k).measure(hb) - hb for k in range(4000)])
    assert first.mean() == pytest.approx(-0.3, abs=5 * 1.02 / math.sqrt(4000))
    assert first.std() == pytest.approx(1.02, rel=0.05)
    lo, hi = np.percentile(first, [2.5, 97.5])
    assert lo == pytest.approx(-2.3, abs=0.15) and hi == pytest.approx(1.7, abs=0.15)


def test_lab_hematocrit_samples_every_period_and_arrives_a_turnaround_later():
    """Sample times k·T, delivery at k·T + turnaround, values the true H at the sample time."""
    from fluid_ros.patient.sensor import LabHematocritSensor, Schedule
    s = LabHematocritSensor(0.0, seed=1, schedule=Schedule(1.0, 15.0, 5.0))
    got = []
    for k in range(120):
        smp = s.sample(float(k), {'hematocrit': 0.40 - 0.001 * k})
        if smp is not None:
            got.append((k, smp.t_sample_min, smp.value))
    assert [g[0] for g in got] == [5, 20, 35, 50, 65, 80, 95, 110]
    assert [g[1] for g in got] == [0, 15, 30, 45, 60, 75, 90, 105]
    assert all(v == pytest.approx(0.40 - 0.001 * t) for _, t, v in got)
    noisy = LabHematocritSensor(0.01, seed=2)
    e = np.array([noisy.measure(0.35) for _ in range(N)]) - 0.35
    assert abs(e.mean()) < 5 * 0.01 / math.sqrt(N) and e.std() == pytest.approx(0.01, rel=0.02)
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 5 / math.sqrt(N)


def test_a_schedule_off_the_control_grid_is_refused():
    from fluid_ros.patient.sensor import Schedule
    with pytest.raises(ParameterError, match='whole number of control periods'):
        Schedule(1.0, 2.5, 0.0)
    with pytest.raises(ParameterError, match='turnaround_min'):
        Schedule(2.0, 10.0, 3.0)


def test_concentration_artefacts_are_a_fraction_of_the_reading():
    from fluid_ros.patient.sensor import LabHematocritSensor
    s = LabHematocritSensor(0.0, seed=8, faults=Faults(spike_probability=0.05,
                                                       spike_fraction=0.25))
    e = np.array([s.measure(0.40) for _ in range(N)]) - 0.40
    spiked = np.abs(e) > 1e-12
    assert within_binomial(int(spiked.sum()), N, 0.05)
    assert np.allclose(np.abs(e[spiked]), 0.10)


def test_the_arterial_line_reads_map_with_its_white_noise_every_period():
    """MAP [mmHg] plus N(0, σ²): numpy's stream drawn directly, its SD, no autocorrelation."""
    from fluid_ros.patient.sensor import ArterialLineSensor
    s = ArterialLineSensor(2.0, seed=3)
    got = [s.sample(float(k), {'map_mmhg': 70.0 + 0.1 * k}) for k in range(10)]
    assert [g.t_sample_min for g in got] == list(range(10))
    rng = np.random.default_rng(3)
    assert [g.value for g in got] == [70.0 + 0.1 * k + 2.0 * rng.normal() for k in range(10)]
    e = np.array([s.measure(65.0) for _ in range(N)]) - 65.0
    assert abs(e.mean()) < 5 * 2.0 / math.sqrt(N) and e.std() == pytest.approx(2.0, rel=0.02)
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 5 / math.sqrt(N)


def test_the_arterial_line_needs_a_family_with_map_and_an_outside_controller():
    from fluid_ros.run import factory, schema
    with pytest.raises(ParameterError, match='arterial-line reads map_mmhg, which '
                       'patient.model bighamian2016 does not model'):
        factory.sensor(schema.validate({'sensor.kind': 'arterial-line'}))
    p = schema.validate({'sensor.kind': 'arterial-line', 'patient.model': 'fda-cvs-2024'})
    for name in ('rhc', 'pid'):
        with pytest.raises(ParameterError, match='not from pressure'):
            factory.controller(name, p)
