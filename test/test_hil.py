"""HIL: the pump node on the NE-1000 protocol against the stand-in on a pty."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import ne1000_wire as wire
import numpy as np
import pytest
from conftest import fluid_ros_cli
from rosutil import (
    Nodes,
    clock_writer,
    commander,
    env_for,
    fresh_domain,
    params_file,
    ros_context,
    spin_until,
    watch,
)
from std_msgs.msg import Float64

from fluid_ros.nodes import common as c
from fluid_ros.pump import ne1000 as ne
from fluid_ros.pump.standin import Ne1000Emulator, PtyStandin

pytestmark = [pytest.mark.ros, pytest.mark.slow]
U_MAX = 25.0 * 70.0 / 30.0
SCALE = 30.0


def test_codec_round_trips_and_never_rounds_up():
    assert ne.format_number(58.3333) == '58.33'
    assert ne.format_number(1234.9) == '1234'
    assert ne.format_number(0.123456) == '0.123'          # 4 digits including the 0
    assert float(ne.format_number(U_MAX)) <= U_MAX
    r = ne.parse_reply(ne.encode_reply(0, 'A', '?S'))
    assert r.alarm.startswith('stalled')
    assert ne.parse_reply(ne.encode_reply(3, 'S', '?OOR')).error == 'value out of range'
    assert ne.parse_dispensed_ml('I12.34W0ML') == 12.34
    assert ne.parse_rate_ml_min('58.33MM') == 58.33
    with pytest.raises(ne.ProtocolError):
        ne.parse_reply(b'\x02\x30#\xff\x13')
    for bad in (math.nan, -1.0, 1e5):
        with pytest.raises(ValueError):
            ne.format_number(bad)


def standin(tmp: Path, **kw) -> PtyStandin:
    t0 = time.monotonic()
    emu = Ne1000Emulator(clock=lambda: t0 + (time.monotonic() - t0) * SCALE,
                         log_path=tmp / 'standin.jsonl', **kw)
    return PtyStandin(emu, tmp / 'pump0')


def log_of(tmp: Path) -> list[dict]:
    return [json.loads(x) for x in (tmp / 'standin.jsonl').read_text().splitlines()]


def wire_rates(log: list[dict]) -> list[float]:
    """Every RAT rate the driver sent, parsed by the manual's grammar; replies checked.

    The grammar is test/ne1000_wire.py, independent of ne1000.py.
    """
    rates = []
    for e in log:
        if 'raw' not in e:
            continue                              # a stand-in event (disconnect, reconnect)
        cmd, args = wire.parse_command(e['raw'])
        if cmd == 'RAT' and args:
            rates.append(wire.rat_ml_min(args))
        if e.get('reply_hex') and e['reply_hex'] != '023023ff13':     # not the garble fault
            wire.check_reply(bytes.fromhex(e['reply_hex']))
    return rates


def test_hil_smoke_closed_loop_through_the_standin(tmp_path):
    s = standin(tmp_path)
    d = fresh_domain()
    try:
        r = fluid_ros_cli(['launch', '--scenario', 'hil-smoke', '--controllers', 'rhc',
                           '--pump', 'serial', '--port', str(tmp_path / 'pump0'),
                           '--out', str(tmp_path / 'run'), '--domain-id', str(d)],
                          env_for(d), timeout=180)
    finally:
        s.close()
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())['controllers']['rhc']
    log = log_of(tmp_path)
    rates = wire_rates(log)
    assert rates and max(rates) <= U_MAX
    cmds = [e['cmd'] for e in log if 'cmd' in e]
    assert 'RUN' in cmds and cmds[-1] == 'STP'           # stopped when the pump node exits
    delivered = max(e['volume_ml'] for e in log if 'volume_ml' in e)
    assert delivered > 5.0
    # Finding: the patient integrated 21.0 mL while the pump delivered 23.9 mL. Now the
    # summary (Σ the patient's per-period volumes) equals the pump's reported volume at
    # t_end, read independently from the bag (the recorder's clock) and interpolated
    from fluid_ros.io import bag
    reports = [(m.log_time_ns / 60e9, m.msg.data) for m in bag.read(
        tmp_path / 'run' / 'rhc' / 'bag', topics={'/rhc/pump/infused_volume'})]
    # (the recorder's clock is the patient's, which stops at t_end: extrapolate the last two
    # reports before it — the rate is constant across t_end, no command follows)
    t_end = 5.0
    (t0, v0), (t1, v1) = [r for r in reports if r[0] < t_end][-2:]
    pump_at_end = v1 + (v1 - v0) * (t_end - t1) / (t1 - t0)
    print(f'HIL volume: summary {summary["total_volume_ml"]:.3f} mL, pump at t_end '
          f'{pump_at_end:.3f} mL, device total (after the end too) {delivered:.3f} mL')
    # The bag's stamps are the recorder's sim clock, which the patient advances every 20 ms
    # of wall time (0.01 sim-min at ×30): this oracle cannot resolve the volume better than
    # the rate times two clock steps, on top of the 0.1 mL agreement asked for (measured:
    # 0.04 mL idle; 0.12 mL once with the machine fully loaded).
    rate = (v1 - v0) / (t1 - t0)
    clock_step_min = 0.02 * 30.0 / 60.0
    assert summary['total_volume_ml'] == pytest.approx(
        pump_at_end, abs=0.1 + 2 * rate * clock_step_min)
    assert summary['total_volume_ml'] <= delivered + 0.1
    assert summary['final_bv_ml'] > 3940.0 + 0.5 * summary['total_volume_ml'] / 2.5


FAULTS = {
    'noreply': lambda s: s.emu.faults.__setitem__('noreply', 1.0),
    'garble': lambda s: s.emu.faults.__setitem__('garble', 1.0),
    'alarm': lambda s: s.emu.faults.__setitem__('alarm', 1.0),
    'drift': lambda s: s.emu.faults.__setitem__('drift', 1.5),
    'disconnect': lambda s: s.disconnect(back_after_s=2.0),
}


@pytest.mark.parametrize('kind', sorted(FAULTS))
def test_injected_fault_is_detected_and_made_safe(tmp_path, kind):
    s = standin(tmp_path)
    d = fresh_domain()
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=SCALE,
                    pump__backend='serial', pump__port=str(tmp_path / 'pump0'),
                    scenario__duration_min=30.0)
    nodes = Nodes(tmp_path, d)
    nodes.start_loop(p)
    try:
        with ros_context(d) as (node, ex):
            delivered, diags = watch(node)
            assert spin_until(ex, lambda: any(r > 5.0 for _, r in delivered), 90), \
                nodes.log('pump')
            t_fault = time.monotonic()
            n_log = len(s.emu.log)
            FAULTS[kind](s)

            def pump_error():
                return [t for t, a in diags for st in a.status if st.name == 't/pump: safety'
                        and st.level == c.ERROR and 'pump fault' in st.message and t > t_fault]
            assert spin_until(ex, lambda: bool(pump_error()), 30), nodes.log('pump')
            t_err = pump_error()[0]
            spin_until(ex, lambda: False, 3.0 if kind != 'disconnect' else 5.0)

            def ctrl_knows():
                return any(st.name == 't/controller: control' and 'not delivering' in st.message
                           for t, a in diags if t > t_fault for st in a.status)
            assert spin_until(ex, ctrl_knows, 20), nodes.log('controller')
    finally:
        nodes.stop_all()
        s.close()
    # detected within the reply timeout + one poll (drift: one measurement window)
    limit = {'drift': 3 * 0.5 * 2 + 2.0}.get(kind, 0.5 + 0.5 + 1.0)
    assert t_err - t_fault <= limit, (kind, t_err - t_fault)
    after = [r for t, r in delivered if t > t_err]
    assert after and after[0] == 0.0                     # nothing confirmed: reports 0
    cmds = [e for e in s.emu.log[n_log:] if 'cmd' in e]
    if kind == 'disconnect':
        ev = [e.get('event') for e in s.emu.log[n_log:]]
        assert 'disconnect' in ev and 'reconnect' in ev
        first = cmds[0]['cmd'] if cmds else None
        assert first == 'STP'                            # re-configured stopped first
    else:
        assert any(e['cmd'] == 'STP' for e in cmds)      # the safe state was commanded
    assert all(e.get('rate_ml_min', 0.0) <= U_MAX for e in s.emu.log)


def test_fuzzed_commands_never_reach_the_pump_outside_limits(tmp_path):
    s = standin(tmp_path)
    d = fresh_domain()
    cap = 30.0
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=SCALE,
                    pump__backend='serial', pump__port=str(tmp_path / 'pump0'),
                    pump__volume_cap_enabled=True, pump__volume_cap_ml=cap)
    nodes = Nodes(tmp_path, d)
    nodes.start_pump(p)
    try:
        with ros_context(d, 'patient', '/t') as (node, ex):      # the probe plays the patient
            clock_writer(node)
            node.create_subscription(Float64, '/t/pump/infusion_rate', lambda m: None,
                                     c.QOS_DATA)
            pub = commander(node, ex)                          # ... and the controller
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 30)
            rng = np.random.default_rng(1)
            t_end = time.monotonic() + 8.0
            while time.monotonic() < t_end:
                v = rng.choice([math.nan, math.inf, -5.0, 1e9, rng.uniform(0, 200),
                                rng.uniform(0, U_MAX)])
                pub.publish(Float64(data=float(v)))
                spin_until(ex, lambda: False, 0.05)
    finally:
        nodes.stop_all()
        s.close()
    log = log_of(tmp_path)
    rates = wire_rates(log)
    assert len(rates) > 20
    assert max(rates) <= U_MAX and min(rates) >= 0.0
    final_volume = max(e['volume_ml'] for e in log if 'volume_ml' in e)
    # the cap is checked one poll ahead on the measured volume: overshoot ≤ one poll at u_max
    assert final_volume <= cap + U_MAX * 0.5 * SCALE / 60.0 * 1.1


@pytest.mark.parametrize('accuracy, drift', [(0.02, 1.0), (0.0, 1.07)])
def test_measured_rate_above_u_max_is_a_fault(tmp_path, accuracy, drift):
    """Finding: +2 % accuracy measured 59.51 mL/min, drift ×1.07 63.60 mL/min: no fault.

    (The delivery tolerance is 10 %; the patient discarded the reports and integrated 0.)
    """
    s = standin(tmp_path, accuracy=accuracy)
    s.emu.faults['drift'] = drift
    d = fresh_domain()
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=SCALE,
                    pump__backend='serial', pump__port=str(tmp_path / 'pump0'))
    nodes = Nodes(tmp_path, d)
    nodes.start_pump(p)
    try:
        with ros_context(d, 'patient', '/t') as (node, ex):     # the probe plays the patient
            clock_writer(node)
            delivered, diags = watch(node)
            pub = commander(node, ex)                          # ... and the controller
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 30), \
                nodes.log('pump')
            def overrate():
                return [st.message for _, a in diags for st in a.status
                        if st.name == 't/pump: safety' and 'overrate' in st.message]
            for _ in range(100):                  # once per period, as a controller would
                pub.publish(Float64(data=U_MAX))
                if spin_until(ex, lambda: bool(overrate()), 0.2):
                    break
            assert overrate(), nodes.log('pump')
            spin_until(ex, lambda: False, 1.0)
    finally:
        nodes.stop_all()
        s.close()
    assert 'above u_max' in overrate()[0]
    assert max(r for _, r in delivered) <= U_MAX * 1.01     # never reported as delivered
    assert delivered[-1][1] == 0.0                          # stopped, reports 0
    assert any(e.get('cmd') == 'STP' for e in log_of(tmp_path)[-5:])
    assert nodes.procs['pump'].returncode == 3    # the fault is on the record (its supervisor)


def test_wire_oracle_agrees_with_the_codec_and_catches_bad_frames():
    """The manual's grammar (test/ne1000_wire.py) against what ne1000.py puts on the wire."""
    for rate in (0.001, 0.1234, 8.2, 58.3333, 999.99, 1234.9):
        cmd, args = wire.parse_command(ne.rate_command(rate))
        assert cmd == 'RAT'
        assert rate * 0.99 <= wire.rat_ml_min(args) <= rate     # 4 digits, never rounded up
    assert wire.check_reply(ne.encode_reply(0, 'I', '58.33MM')) == 'I'
    for bad in ('RAT 58.333 MM', 'RAT 1e3 MM', 'RAT 5 LM', 'RAT -1 MM'):
        with pytest.raises(ValueError):
            wire.rat_ml_min(wire.parse_command(bad)[1])
    for frame in (b'\x0200I', b'00I\x03', b'\x02xxI\x03', b'\x0200Q\x03'):
        with pytest.raises(ValueError):
            wire.check_reply(frame)
