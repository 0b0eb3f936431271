import math

import pytest

from fluid_ros.errors import ParameterError
from fluid_ros.pump.safety import CommandWatchdog, PumpLimits, PumpSafety, wall_ceiling_s

LIM = PumpLimits(u_max_ml_min=58.3, volume_cap_ml=100.0, resolution_ml_min=0.1,
                 safe_rate_ml_min=1.0)


@pytest.mark.parametrize('cmd', [math.nan, math.inf, -math.inf, -5.0, None, 'x', True])
def test_invalid_commands_rejected_to_safe_rate(cmd):
    p = PumpSafety(LIM)
    a = p.accept(cmd, 1.0)
    assert a.rejected and a.rate_ml_min == LIM.safe_rate_ml_min and a.reason
    assert p.rejections == 1


def test_clamp_quantise_and_cap():
    p = PumpSafety(LIM)
    assert p.accept(1e9, 1.0).rate_ml_min == 58.3
    assert p.accept(12.34, 1.0).rate_ml_min == pytest.approx(12.3)   # floored, never more
    p.deliver(58.3, 1.0)
    a = p.accept(58.3, 1.0)                                           # 41.7 mL left
    assert a.rate_ml_min == pytest.approx(41.7) and 'volume cap' in a.reason
    p.deliver(a.rate_ml_min, 1.0)
    assert p.accept(58.3, 1.0).rate_ml_min == 0.0
    assert p.infused_ml <= 100.0 + 1e-9


def test_fuzzed_commands_never_leave_limits():
    import random
    rng = random.Random(0)
    p = PumpSafety(LIM)
    for _ in range(5000):
        cmd = rng.choice([rng.uniform(-1e3, 1e3), rng.uniform(0, 70), math.nan, math.inf,
                          -0.0, 1e308, -1e-300])
        a = p.accept(cmd, 0.01)
        assert 0.0 <= a.rate_ml_min <= LIM.u_max_ml_min
        p.deliver(a.rate_ml_min, 0.01)
        assert p.infused_ml <= LIM.volume_cap_ml + 1e-9


def test_deliver_refuses_unsafe_rates():
    p = PumpSafety(LIM)
    for bad in (math.nan, -1.0, 60.0):
        with pytest.raises(ParameterError):
            p.deliver(bad, 1.0)


def test_watchdog_counts_control_periods_of_sim_time_with_a_wall_ceiling():
    now = [100.0]
    # Δ = 1 min, 1.5 periods; paced at 10× real time: ceiling 9 s + 5 s slack
    ceiling = wall_ceiling_s('paced', 1.5, 1.0, 10.0, 5.0)
    assert ceiling == pytest.approx(14.0)
    wd = CommandWatchdog(1.5, 1.0, ceiling, clock=lambda: now[0])
    wd.kick(sim_s=600.0)
    now[0] += 6.0                      # one healthy period at 10×: 60 s sim, 6 s wall
    assert not wd.tripped(sim_s=660.0)
    assert not wd.tripped(sim_s=689.9)
    assert wd.tripped(sim_s=690.1)     # 1.5 periods of sim time without a command
    wd.kick(sim_s=690.0)
    now[0] += 14.1                     # sim time stopped (dead patient): the wall ceiling
    assert wd.tripped(sim_s=690.0)
    assert wall_ceiling_s('lockstep', 1.5, 1.0, 10.0, 5.0) == 5.0


def test_lockstep_volume_is_per_period_not_per_message():
    p = PumpSafety(PumpLimits(u_max_ml_min=58.3, volume_cap_ml=100.0))
    for _ in range(10_000):            # a burst within one period replaces, never adds
        assert p.cap_rate(58.3, 1.0, period=0) == 58.3
        p.deliver_period(0, 58.3, 1.0)
    assert p.infused_ml == pytest.approx(58.3)
    assert p.accept(58.3, 1.0, period=1).rate_ml_min == pytest.approx(100.0 - 58.3)
    p.deliver_period(1, 41.7, 1.0)
    assert p.infused_ml == pytest.approx(100.0)
    p.deliver_period(1, 20.0, 1.0)     # a corrected rate for the same period
    assert p.infused_ml == pytest.approx(78.3)
    with pytest.raises(ParameterError):
        p.deliver_period(0, 1.0, 1.0)  # time does not run backwards


def test_measured_rate_above_u_max_beyond_stated_accuracy_is_a_fault():
    p = PumpSafety(PumpLimits(u_max_ml_min=58.33))
    assert p.check_measured(58.9, 0.01) == ''
    assert 'above u_max' in p.check_measured(59.51, 0.01)      # the stand-in's +2 %
    assert 'above u_max' in p.check_measured(63.60, 0.01)      # drift ×1.07
    assert p.check_measured(math.nan, 0.01)


@pytest.mark.parametrize('kw', [{'u_max_ml_min': 0.0}, {'u_max_ml_min': math.nan},
                                {'u_max_ml_min': 10.0, 'safe_rate_ml_min': 11.0},
                                {'u_max_ml_min': 10.0, 'resolution_ml_min': -0.1},
                                {'u_max_ml_min': 10.0, 'volume_cap_ml': -1.0}])
def test_bad_limits_rejected(kw):
    with pytest.raises(ParameterError):
        PumpLimits(**kw)


@pytest.mark.parametrize('ceiling_s', [0.0, -1.0, math.nan])
def test_a_watchdog_without_a_positive_wall_ceiling_is_refused(ceiling_s):
    """pump.command_timeout_s is the watchdog's wall ceiling: it must be a positive time."""
    with pytest.raises(ParameterError, match='pump.command_timeout_s'):
        CommandWatchdog(3.0, 1.0, ceiling_s)
