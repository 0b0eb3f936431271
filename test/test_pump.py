import math

import pytest

from fluid_ros.physiology import ParameterError
from fluid_ros.pump import CommandWatchdog, PumpLimits, PumpSafety

LIM = PumpLimits(u_max_ml_min=58.3, volume_cap_ml=100.0, resolution_ml_min=0.1,
                 safe_rate_ml_min=1.0, command_timeout_s=5.0)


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


def test_watchdog_uses_injected_monotonic_clock():
    now = [100.0]
    wd = CommandWatchdog(5.0, clock=lambda: now[0])
    now[0] += 4.9
    assert not wd.tripped
    now[0] += 0.2
    assert wd.tripped
    wd.kick()
    assert not wd.tripped and wd.silence_s == 0.0


@pytest.mark.parametrize('kw', [{'u_max_ml_min': 0.0}, {'u_max_ml_min': math.nan},
                                {'u_max_ml_min': 10.0, 'safe_rate_ml_min': 11.0},
                                {'u_max_ml_min': 10.0, 'command_timeout_s': 0.0},
                                {'u_max_ml_min': 10.0, 'volume_cap_ml': -1.0}])
def test_bad_limits_rejected(kw):
    with pytest.raises(ParameterError):
        PumpLimits(**kw)


def test_fault_latch_needs_healthy_link_and_a_new_command():
    from fluid_ros.pump import FaultLatch
    lat = FaultLatch()
    assert not lat.holding and lat.valid_command() is None
    assert lat.trip('timeout') and not lat.trip('timeout')     # repeats are not new
    assert lat.valid_command() is None and lat.holding         # command while still failing
    assert lat.communication_ok() and not lat.communication_ok()
    assert lat.holding                                          # healthy, but not yet told
    assert lat.valid_command() == 'timeout' and not lat.holding
    lat.trip('alarm')
    lat.communication_ok()
    lat.trip('alarm')                                           # fails again before a command
    assert lat.valid_command() is None and lat.holding
