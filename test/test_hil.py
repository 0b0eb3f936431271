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


def hil_smoke(tmp_path: Path, **standin_kw):
    """hil-smoke through the stand-in at ×30: (launch result, stand-in log, bag directory)."""
    s = standin(tmp_path, **standin_kw)
    d = fresh_domain()
    try:
        r = fluid_ros_cli(['launch', '--scenario', 'hil-smoke', '--controllers', 'rhc',
                           '--pump', 'serial', '--port', str(tmp_path / 'pump0'),
                           '--out', str(tmp_path / 'run'), '--domain-id', str(d)],
                          env_for(d), timeout=180)
    finally:
        s.close()
    return r, log_of(tmp_path), tmp_path / 'run' / 'rhc' / 'bag'


def test_hil_smoke_closed_loop_through_the_standin(tmp_path):
    r, log, bag_dir = hil_smoke(tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())['controllers']['rhc']
    rates = wire_rates(log)
    assert rates and max(rates) <= U_MAX
    cmds = [e['cmd'] for e in log if 'cmd' in e]
    assert 'RUN' in cmds and cmds[-1] == 'STP'           # stopped when the pump node exits
    delivered = max(e['volume_ml'] for e in log if 'volume_ml' in e)
    assert delivered > 5.0
    # Finding: the stand-in dispensed 30.5 mL, the summary said 21.0: the pump ran on after
    # the session until the launcher stopped it. Now the session end stops it in the pump
    # node: after the last RUN comes the session's STP, then the DIS the pump read the
    # device's volume with, all before the shutdown's STP; nothing runs after it.
    from fluid_ros.io import bag
    last_run = max(i for i, e in enumerate(log) if e.get('cmd') == 'RUN')
    after = [e for e in log[last_run + 1:] if 'cmd' in e]
    after = after[[e['cmd'] for e in after].index('STP'):]      # polls (DIS) until the stop
    assert [e['cmd'] for e in after[:2]] == ['STP', 'DIS'], after
    assert 'RUN' not in [e['cmd'] for e in after] and after[-1]['cmd'] == 'STP'
    final_dis = wire.dis_ml(after[1]['reply_data'])              # the device's own answer
    reports = [m for m in bag.read(bag_dir, topics={'/rhc/pump/infused_volume',
                                                    '/rhc/patient/session_end'})]
    end = next(m for m in reports if m.topic.endswith('session_end'))
    last = [m.msg.data for m in reports if m.topic.endswith('infused_volume')][-1]
    assert last == pytest.approx(final_dis, abs=1e-9)        # recorded: the device's last word
    # the stop follows the session end: the stand-in's STP after the bag's send time
    # (both on the wall clock; its latency is measured in bench/bench_hil.py)
    assert after[0]['wall_s'] * 1e9 >= end.publish_time_ns
    print(f'HIL volume: summary {summary["total_volume_ml"]:.3f} mL, device after the stop '
          f'{delivered:.3f} mL, STP {after[0]["wall_s"] - end.publish_time_ns / 1e9:.3f} s '
          'after the session end')
    # the summary, the bag and the device agree (the issue: within 0.5 mL)
    assert summary['total_volume_ml'] == pytest.approx(end.msg.infused_ml, abs=1e-6)
    assert delivered == pytest.approx(summary['total_volume_ml'], abs=0.5)
    assert summary['final_bv_ml'] > 3940.0 + 0.5 * summary['total_volume_ml'] / 2.5


def test_a_pump_that_delivers_more_than_the_session_recorded_fails_the_launch(tmp_path):
    # the stand-in's stop comes late: 2 mL more, above the 1 % stated accuracy + 0.1 mL
    r, log, _ = hil_smoke(tmp_path, faults={'overrun': 2.0})
    assert r.returncode != 0
    out = r.stdout + r.stderr
    assert 'volume mismatch' in out and 'pump' in out, out
    cmds = [e['cmd'] for e in log if 'cmd' in e]
    assert cmds[-1] == 'STP'


def test_a_serial_pump_paced_faster_than_its_device_is_refused_before_any_command(tmp_path):
    """Finding: a real pump's clock was the simulation's (time_scale = real_time_factor).

    Paced at 10× against a device at 30× (or a real pump, 1×): refused in one line naming
    both parameters, by the launcher's pre-flight and by the pump node itself (as ``ros2
    run`` starts it), before the device hears a single command.
    """
    s = standin(tmp_path)
    d = fresh_domain()
    try:
        r = fluid_ros_cli(['launch', '--scenario', 'hil-smoke', '--controllers', 'rhc',
                           '--pump', 'serial', '--port', str(tmp_path / 'pump0'), '--rate', '10',
                           '--out', str(tmp_path / 'run'), '--domain-id', str(d)],
                          env_for(d), timeout=120)
        f = tmp_path / 'mismatched.yaml'
        f.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n    pump:\n'
                     f'      backend: serial\n      port: {tmp_path / "pump0"}\n'
                     '    graph:\n      mode: paced\n      real_time_factor: 10.0\n')
        nodes = Nodes(tmp_path, d)
        nodes.start_pump(f)
        try:
            code = nodes.procs['pump'].wait(60)
        finally:
            nodes.stop_all()
    finally:
        s.close()
    assert r.returncode == 2, r.stdout + r.stderr
    named = [ln for ln in (r.stdout + r.stderr).splitlines()
             if 'graph.real_time_factor' in ln and 'pump.device_time_scale' in ln]
    assert len(named) == 1 and '10' in named[0] and '30' in named[0], r.stdout + r.stderr
    assert code == 2, nodes.log('pump')
    log = nodes.log('pump').strip()
    assert len(log.splitlines()) == 1, log
    assert 'graph.real_time_factor 10 ' in log and 'pump.device_time_scale 1:' in log, log
    assert [e for e in s.emu.log if 'cmd' in e] == []         # not even the configure's STP


FAULTS = {
    'noreply': lambda s: s.emu.faults.__setitem__('noreply', 1.0),
    'garble': lambda s: s.emu.faults.__setitem__('garble', 1.0),
    'alarm': lambda s: s.emu.faults.__setitem__('alarm', 1.0),
    'drift': lambda s: s.emu.faults.__setitem__('drift', 1.5),
    'disconnect': lambda s: s.disconnect(back_after_s=2.0),
}


def answered(kind: str, s: PtyStandin, n_log: int) -> bool:
    """The stand-in has seen the pump's answer to the fault: an STP.

    After a disconnect: the link back and the pump's first command on it.
    """
    new = s.emu.log[n_log:]
    cmds = [e['cmd'] for e in new if 'cmd' in e]
    if kind == 'disconnect':
        return 'reconnect' in [e.get('event') for e in new] and bool(cmds)
    return 'STP' in cmds


@pytest.mark.parametrize('kind', sorted(FAULTS))
def test_injected_fault_is_detected_and_made_safe(tmp_path, kind):
    """Each fault: an ERROR alarm, 0 reported, the device stopped, the controller told.

    Checked by the order of events; how soon a fault is detected is measured by
    bench/bench_hil.py (fault detection, against its design bound).
    """
    s = standin(tmp_path)
    d = fresh_domain()
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=SCALE,
                    pump__backend='serial', pump__port=str(tmp_path / 'pump0'),
                    pump__device_time_scale=SCALE,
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
            assert spin_until(ex, lambda: bool(pump_error()), 60), nodes.log('pump')
            t_err = pump_error()[0]
            assert spin_until(ex, lambda: answered(kind, s, n_log), 60), s.emu.log[n_log:]

            def ctrl_knows():
                return any(st.name == 't/controller: control' and 'not delivering' in st.message
                           for t, a in diags if t > t_fault for st in a.status)
            assert spin_until(ex, ctrl_knows, 60), nodes.log('controller')
            assert spin_until(ex, lambda: any(r == 0.0 for t, r in delivered if t > t_err), 60)
    finally:
        nodes.stop_all()
        s.close()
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
                    pump__device_time_scale=SCALE,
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

            def rats() -> int:
                return sum(e.get('cmd') == 'RAT' for e in s.emu.log)
            # the stimulus: 160 fuzzed commands at 20 Hz (a controller gone mad), and on
            # until the device has been sent enough rates to judge (the failure bound: 2 min)
            t_end = time.monotonic() + 120.0
            sent = 0
            while (sent < 160 or rats() <= 20) and time.monotonic() < t_end:
                v = rng.choice([math.nan, math.inf, -5.0, 1e9, rng.uniform(0, 200),
                                rng.uniform(0, U_MAX)])
                pub.publish(Float64(data=float(v)))
                sent += 1
                spin_until(ex, lambda: False, 0.05)      # the 20 Hz pacing of the stimulus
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
                    pump__backend='serial', pump__port=str(tmp_path / 'pump0'),
                    pump__device_time_scale=SCALE)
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
            # its answer: 0 reported, STP on the wire, the fault on its supervisor's record

            def recorded() -> bool:
                return any(st.name == 't/supervisor: pump lifecycle'
                           and 'pump left active' in st.message
                           for _, a in diags for st in a.status)
            assert spin_until(ex, lambda: bool(delivered) and delivered[-1][1] == 0.0 and any(
                e.get('cmd') == 'STP' for e in s.emu.log[-5:]) and recorded(), 60), \
                nodes.log('pump')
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
