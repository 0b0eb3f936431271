"""The pump's volume accounting and held commands, without ROS (pump/accounting.py, sim_clock).

Oracles are hand sums of rate × time over the periods the patient integrates, and the
rule each mode states; the pump node's graph tests (test_pump.py) run the same code.
"""

from __future__ import annotations

import pytest

from fluid_ros.errors import ParameterError
from fluid_ros.pump.accounting import VolumeAccount, session_volume_tolerance_ml
from fluid_ros.pump.profiles import PeriodDevice
from fluid_ros.pump.safety import VOLUME_SLACK_ML, PumpLimits, PumpSafety
from fluid_ros.pump.sim_clock import PACED_TOLERANCE, HeldCommands
from fluid_ros.run import factory, schema

H_MIN = 1.0
U_MAX = 58.33


def account(mode: str, cap: float | None = None, **kw) -> VolumeAccount:
    return VolumeAccount(PumpSafety(PumpLimits(U_MAX, volume_cap_ml=cap)), mode, H_MIN, **kw)


def test_lockstep_counts_one_rate_per_period_the_last_one():
    a = account('lockstep')
    rates = {0: [10.0], 1: [20.0, 5.0], 2: [0.0, 30.0, 40.0], 3: [58.33]}
    for k, rs in rates.items():
        for r in rs:
            assert a.period(k, r).delivered_ml_min == r
    # the patient integrates one rate per period: the last one the pump was told
    assert a.infused_ml == pytest.approx(sum(rs[-1] * H_MIN for rs in rates.values()))
    with pytest.raises(ParameterError):
        a.period(2, 1.0)                        # sim time ran backwards
    with pytest.raises(ParameterError):
        a.period(4, float('nan'))


def test_lockstep_cap_holds_however_often_a_period_is_replaced():
    a = account('lockstep', cap=100.0)
    for k in range(4):
        for _ in range(5):                      # a burst of commands in each period
            a.period(k, 40.0)
    assert a.infused_ml == pytest.approx(100.0)  # 40 + 40 + 20 + 0, never 5 × 40


def test_lockstep_through_a_device_replaces_the_period_as_the_ideal_pump_does():
    p = schema.validate({'pump.profile': 'ne1000', 'sensor.seed': 7})
    a = account('lockstep', device=PeriodDevice(factory.pump_device(p)))
    b = account('lockstep', device=PeriodDevice(factory.pump_device(p)))
    for k, r in enumerate([10.0, 15.0, 20.0]):
        a.period(k, 5.0)                        # replaced below: must leave no trace
        da, db = a.period(k, r), b.period(k, r)
        assert da == db
        assert da.set_rate_ml_min is not None
    assert a.infused_ml == b.infused_ml
    assert a.infused_ml == pytest.approx(45.0, rel=0.05)   # within the device's accuracy


def test_paced_integrates_over_sim_time_and_credits_no_more_than_the_wall_allows():
    rtf = 60.0
    a = account('paced', real_time_factor=rtf, sim_s=0.0, wall_s=100.0)
    # 1 wall-s at ×60 is one sim-minute: 30 mL/min for one minute
    assert a.integrate(30.0, 60.0, 101.0) == pytest.approx(30.0)
    # the clock jumps 10 sim-minutes in 1 wall-s: at most 1 min × (1 + tolerance) credited
    assert a.integrate(30.0, 660.0, 102.0) == pytest.approx(30.0 * (1 + PACED_TOLERANCE))
    # a rate above u_max (a faulty report) is credited at u_max
    assert a.integrate(500.0, 720.0, 103.0) == pytest.approx(U_MAX)
    assert a.integrate(30.0, 700.0, 104.0) == 0.0          # backwards: nothing
    assert a.infused_ml == pytest.approx(30.0 + 45.0 + U_MAX)


def test_serial_follows_the_device_and_never_counts_down():
    a = account('serial')
    assert a.device_reading(12.5) == 12.5
    assert a.device_reading(3.0) == 12.5          # a stale or reset reading
    assert a.device_reading(20.0) == a.infused_ml == 20.0


def test_a_new_session_has_its_own_total_and_the_mode_is_checked():
    a = account('lockstep', cap=50.0)
    a.period(0, 40.0)
    a.new_session(PumpSafety(PumpLimits(U_MAX, volume_cap_ml=50.0)), None)
    assert a.infused_ml == 0.0
    a.period(0, 40.0)                            # period numbers start again: no error
    assert a.infused_ml == 40.0
    with pytest.raises(ValueError, match='mode'):
        account('hybrid')


def test_session_volume_tolerance():
    assert session_volume_tolerance_ml(1000.0, 990.0, 0.02) == pytest.approx(
        20.0 + VOLUME_SLACK_ML)
    assert session_volume_tolerance_ml(0.0, 0.0, 0.02) == VOLUME_SLACK_ML


def test_held_commands_paced_run_at_once_or_die_while_inactive():
    h = HeldCommands(lockstep=False)
    assert h.offer('a', 0, 0.0, active=True, may_activate=True) == ['a']
    assert h.offer('b', 0, 0.0, active=False, may_activate=True) == []
    assert h.activated() == []                   # its time has passed


def test_held_commands_lockstep_wait_for_the_activation_unless_it_cannot_come():
    h = HeldCommands(lockstep=True)
    assert h.offer('a', 0, 0.0, active=False, may_activate=True) == []
    assert h.offer('b', 0, 0.0, active=False, may_activate=True) == []
    assert h.activated() == ['b']                # the period's command: the latest
    assert h.activated() == []
    assert h.offer('c', 1, 0.0, active=False, may_activate=False) == []   # stopped for good
    assert h.activated() == []


def test_held_commands_lockstep_wait_for_their_periods_clock():
    h = HeldCommands(lockstep=True, wait_s=1.0)
    assert h.offer('a', 3, 0.0, True, True) == ['a']
    h.account(3)
    # the next command comes while the clock still reads period 3: it waits for period 4
    assert h.offer('b', 3, 10.0, True, True) == []
    assert h.offer('c', 3, 10.2, True, True) == []   # behind it, in order
    assert h.clock(3) == []
    assert h.clock(4) == ['b', 'c']
    h.account(4)
    assert h.offer('d', 4, 20.0, True, True) == []
    assert h.expired(20.5) == []
    assert h.expired(21.0) == ['d']               # waited in vain: run as period 4's
    assert h.offer('e', 4, 22.0, True, True) == ['e']    # no second wait until the clock moves
    h.account(4)
    h2 = HeldCommands(lockstep=True)
    h2.offer('x', 1, 0.0, True, True)
    h2.account(1)
    h2.offer('y', 1, 0.0, True, True)
    assert h2.halted() == ['y'] and h2.clock(2) == []    # a stop drops what waited
