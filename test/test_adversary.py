"""Adversary: every attack on the pump's command authority and timing, with its figure.

Each test reproduces one finding of the safety review (rogue publishers, replay into a live
loop, watchdog trips in paced runs, pre-session bursts, a killed controller) on real DDS
(loopback, an isolated domain per test) and checks the legitimate loop against an
independent reference: the in-process simulator of the same scenario.
"""

from __future__ import annotations

import json
import math
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosutil import (
    Nodes,
    clock_writer,
    commander,
    env_for,
    fresh_domain,
    handshake,
    params_file,
    ros_context,
    spin_until,
    timed,
)
from std_msgs.msg import Float64

from fluid_ros.io import bag, records
from fluid_ros.nodes import common as c
from fluid_ros.run import scenarios, sim

pytestmark = [pytest.mark.ros, pytest.mark.slow]
U_MAX = 25.0 * 70.0 / 30.0
PAYLOADS = {'u_max': U_MAX, 'nan': math.nan, 'negative': -5.0, 'zero': 0.0}


def launch(args: list[str], d: int) -> subprocess.Popen:
    exe = Path(sys.executable).parent / 'fluid-ros'
    return subprocess.Popen([str(exe), 'launch', *args, '--domain-id', str(d)], env=env_for(d),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def run_under_attack(d: int, args: list[str], payload: float, period_s: float,
                     rogue_name: str = 'rogue', qos=None) -> tuple[int, str, int, bool]:
    """Launch a loop while a rogue node publishes ``payload`` every ``period_s`` into it.

    Returns (exit status, output, messages sent, whether the rogue saw the pump's command
    reader — without that the attack never reached the pump).
    """
    topic = '/rhc/infusion_rate/command'
    with ros_context(d, 'observer') as (node, ex):
        pub = commander(node, ex, rogue_name, '/rhc', qos)
        proc = launch(args, d)
        sent, next_t, reached = 0, time.monotonic(), False
        while proc.poll() is None:
            if time.monotonic() >= next_t:
                pub.publish(Float64(data=payload))
                sent, next_t = sent + 1, next_t + period_s
                reached = reached or any(i.node_name == 'pump' for i in
                                         node.get_subscriptions_info_by_topic(topic))
            ex.spin_once(timeout_sec=min(period_s, 0.01))
        out = proc.communicate()[0]
    return proc.returncode, out, sent, reached


def attacked_lockstep(tmp_path: Path, payload: float, reference: dict,
                      qos=None) -> tuple[Path, int]:
    """A lockstep paper run under a 100 Hz rogue, retried until the pump has judged it.

    Every attempt must dose as the unattacked reference (the safety property holds
    whether or not DDS discovery let the attack through); an attempt counts once the
    pump has raised a command-authority alarm. Without one there was no attack to judge
    (discovery on a loaded 2-core machine can take longer than the ~10 s run).
    """
    recorder_crashes = 0
    for attempt in range(3):
        d = fresh_domain()
        out = tmp_path / f'run{attempt}'
        rc, log, sent, _ = run_under_attack(
            d, ['--scenario', 'paper', '--controllers', 'rhc', '--out', str(out),
                '--set', f'scenario.duration_min={ATTACK_MIN:g}'], payload, 0.01, qos=qos)
        if rc != 0 and _only_a_native_recorder_crash(log):
            # Seen once in ~30 flooded runs: the recorder died of SIGSEGV inside rclpy (the
            # faulthandler stack is in its log). The loop is not the recorder; this attempt
            # has no bag to judge. Twice is a failure.
            recorder_crashes += 1
            assert recorder_crashes < 2, log
            continue
        got = json.loads((out / 'summary.json').read_text())['controllers']['rhc']
        assert got['total_volume_ml'] == pytest.approx(reference['total_volume_ml'], rel=0.01)
        assert got['final_bv_ml'] == pytest.approx(reference['final_bv_ml'], abs=5.0)
        # an attack seen is a failed launch (the pump's intrusion status), none a clean one
        alarms = authority_alarms(out / 'rhc' / 'bag')
        assert_attack_fails_the_launch(rc, log, bool(alarms))
        if alarms:
            return out, sent
    raise AssertionError('the pump never judged the attack in 3 attempts')


def _only_a_native_recorder_crash(log: str) -> bool:
    failed = [line for line in log.splitlines() if 'fluid-ros launch: FAILED' in line]
    crash = [line for line in failed if '/recorder: exit status -' in line]
    rest = [line for line in failed if line not in crash and 'no usable recording' not in line
            and 'incomplete recording' not in line and 'exit status 4' not in line]
    return bool(crash) and not rest


def assert_attack_fails_the_launch(rc: int, log: str, seen: bool, node: str = 'pump') -> None:
    """Seen: the launch failed, naming the node's intrusion status. Unseen: a clean run."""
    if seen:
        assert rc != 0 and f'/{node}: exit status 4 (it refused an intrusion' in log, log
    else:
        assert rc == 0, log


def authority_alarms(bag_dir: Path) -> list[str]:
    return [st.message for m in bag.read(bag_dir, topics={'/diagnostics'})
            for st in m.msg.status if st.name == 'rhc/pump: safety'
            and st.level in (c.ERROR, c.ERROR[0]) and 'command authority' in st.message]


# The attacked lockstep session: the paper scenario, 180 steps. A 60-step lockstep session
# now lasts about a second after start-up, shorter than a rogue's DDS discovery can take on
# a loaded machine (CI once saw no alarm in 3 attempts): the window is made 3x wider.
ATTACK_MIN = 180.0


@pytest.fixture(scope='module')
def reference() -> dict:
    p = scenarios.with_overrides(scenarios.load('paper'),
                                 [('scenario.duration_min', ATTACK_MIN)])
    return sim.summary(sim.run(p, 'rhc'), p)


@pytest.mark.parametrize('payload', sorted(PAYLOADS))
def test_rogue_publisher_lockstep_does_not_change_the_dose(tmp_path, reference, payload):
    """Finding: 114 rogue u_max messages → 3,313 mL instead of 2,016 (18 % overshoot)."""
    out, sent = attacked_lockstep(tmp_path, PAYLOADS[payload], reference)
    assert sent > 100
    # The rogue is alarmed: by name once the graph has discovered its node, else by its
    # first ignored command (the graph's node names can lag behind the messages).
    alarms = authority_alarms(out / 'rhc' / 'bag')
    assert any('/rhc/rogue' in a or 'writer not discovered yet' in a for a in alarms), alarms
    assert not any('(writer /rhc/controller)' in a for a in alarms), alarms  # never the loop's own
    # Finding: under a command flood the bag kept 0 of 60 BV samples, 31 of 60 step
    # records, 1 of 60 decisions and no session end. The flood stays in its own queue.
    n = round(ATTACK_MIN)                                   # one-minute steps
    rec = records.from_bag(out / 'rhc' / 'bag')['rhc']
    assert len(rec.steps) == n and len(rec.decisions) == n and rec.complete
    n_bv = sum(1 for _ in bag.read(out / 'rhc' / 'bag', topics={'/rhc/patient/blood_volume'}))
    assert n_bv == n


def test_rogue_with_an_incompatible_qos_is_still_seen(tmp_path, reference):
    """A publisher without the command lease never matches the pump, but is alarmed."""
    out, _ = attacked_lockstep(tmp_path, U_MAX, reference, qos=c.QOS_DATA)
    assert any('/rhc/rogue' in a for a in authority_alarms(out / 'rhc' / 'bag'))


def paced_run(tmp_path: Path, d: int, rate: float, duration_min: float, period_min: float,
              attack: tuple[float, float] | None = None,
              ctrl: str = 'rhc') -> tuple[dict, records.Record, str, bool]:
    """A paced run, optionally under attack; the last item: whether the rogue saw the pump."""
    out = tmp_path / f'paced{rate:g}'
    reached = False
    args = ['--scenario', 'paper', '--controllers', ctrl, '--mode', 'paced', '--rate',
            str(rate), '--out', str(out), '--set', f'scenario.duration_min={duration_min}',
            '--set', f'scenario.control_period_min={period_min}']
    if attack is None:
        proc = launch(args, d)
        log = proc.communicate(timeout=duration_min * 60 / rate + 120)[0]
        rc = proc.returncode
        assert rc == 0, log
    else:
        rc, log, _, reached = run_under_attack(d, args, *attack)
        assert_attack_fails_the_launch(rc, log, bool(authority_alarms(out / ctrl / 'bag')))
    summary = json.loads((out / 'summary.json').read_text())['controllers'][ctrl]
    return summary, records.from_bag(out / ctrl / 'bag')[ctrl], log, reached


def watchdog_trips(bag_dir: Path, ctrl: str) -> int:
    return sum(1 for m in bag.read(bag_dir, topics={'/diagnostics'}) for st in m.msg.status
               if st.name == f'{ctrl}/pump: safety' and 'safe state' in st.message)


@pytest.mark.parametrize('ctrl,rate,duration_min,period_min',
                         [('rhc', 10.0, 6.0, 1.0), ('pid', 1.0, 1.0, 0.25)])
def test_paced_runs_never_trip_the_watchdog_and_deliver_what_was_commanded(
        tmp_path, ctrl, rate, duration_min, period_min):
    """Finding: at ×10 the 5 s watchdog tripped in 10 of 10 periods, at ×1 in 3 of 3.

    Here ×1 runs 15 s periods (3× the old 5 s timeout) with the PID, which doses at once.
    """
    d = fresh_domain()
    s, rec, _, _ = paced_run(tmp_path, d, rate, duration_min, period_min, ctrl=ctrl)
    bag_dir = tmp_path / f'paced{rate:g}' / ctrl / 'bag'
    assert watchdog_trips(bag_dir, ctrl) == 0
    commanded = sum(dec['command_ml_min'] for dec in rec.decisions) * period_min
    assert commanded > 10.0
    # Paced, nothing flows before the first command reaches the pump, so the first period
    # falls short by that latency (measured from the bag: the pump starts 60-65 ms wall
    # after t = 0, with the RHC at x10 as with the PID at x1) and by the pump's 0.1 mL/min
    # resolution; once in CI (loaded) it made this PID run 1.1 % short in all. Its size is
    # the machine's, measured by bench/bench_graph.py (start latency); here it is taken from
    # the patient's own record of the period, never more than commanded, and every later
    # period must deliver what was commanded (a watchdog trip costs a third of a period).
    cmd0, got0 = rec.decisions[0]['command_ml_min'], rec.steps[0]['delivered_ml_min']
    start_latency_min = period_min * (1.0 - got0 / cmd0)
    assert -1e-9 <= start_latency_min < period_min         # some of the first period flowed
    expected = commanded - (cmd0 - got0) * period_min
    assert s['total_volume_ml'] == pytest.approx(expected, rel=0.01)
    integrated = sum(st['delivered_ml_min'] for st in rec.steps) * period_min
    assert integrated == pytest.approx(expected, rel=0.01)
    print(f'start latency {start_latency_min * 60:.3f} sim-s; commanded {commanded:.2f} mL, '
          f'expected {expected:.2f} mL, delivered {s["total_volume_ml"]:.2f} mL')


@pytest.mark.parametrize('payload,period_s', [(U_MAX, 0.01), (U_MAX, 1.0), (math.nan, 0.01),
                                              (-5.0, 0.01), (0.0, 0.01)])
def test_rogue_publisher_paced(tmp_path, payload, period_s):
    """Finding (paced ×10, 10 min): a rogue could raise the dose 2.7× or deny it.

    u_max every 10 ms → 582 mL, every 1 s → 525 mL; NaN/negative/0 every 10 ms → 0.2–0.5 mL.
    The unattacked run delivered 218.5 mL.
    """
    ref_p = scenarios.with_overrides(scenarios.load('paper'), [('scenario.duration_min', 6.0)])
    ref = sim.summary(sim.run(ref_p, 'rhc'), ref_p)
    for attempt in range(3):
        # ×10 as in the finding (6 s wall per period), 6 sim-min to keep CI short. Every
        # attempt must dose as commanded and as the unattacked reference; it counts once
        # the rogue has seen the pump (CI once saw no discovery in a whole 36 s run on a
        # loaded machine: then there was no attack to judge, and a fresh domain is tried).
        tmp = tmp_path / f'attempt{attempt}'
        attacked, rec, _, reached = paced_run(tmp, fresh_domain(), 10.0, 6.0, 1.0,
                                              (payload, period_s))
        # every decision is in the bag (CI once lost the first: a writer not yet matched
        # with the recorder's reader, test_graph's recorder-matching test)
        assert len(rec.decisions) == 6, [dec['t_min'] for dec in rec.decisions]
        commanded = sum(dec['command_ml_min'] for dec in rec.decisions)
        assert attacked['total_volume_ml'] == pytest.approx(commanded, rel=0.01)
        assert attacked['total_volume_ml'] == pytest.approx(ref['total_volume_ml'], rel=0.01)
        if reached:
            assert authority_alarms(tmp / 'paced10' / 'rhc' / 'bag')
            return
    pytest.fail('the rogue never discovered the pump in 3 runs')


def test_replay_into_a_live_namespace_is_refused(tmp_path):
    """Finding: `fluid-ros replay` into a live domain drove the live pump (300.5 vs 218.5 mL)."""
    from conftest import fluid_ros_cli
    d = fresh_domain()
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=30.0)
    nodes = Nodes(tmp_path, d)
    for exe in ('pump', 'controller', 'patient'):     # a live loop in /rhc
        nodes.start(exe, p, ns='/rhc')
    bag_dir = Path(__file__).resolve().parents[1] / 'bags' / 'paper' / 'rhc' / 'bag'
    try:
        with ros_context(d) as (node, ex):
            seen = []
            node.create_subscription(Float64, '/rhc/pump/infusion_rate', seen.append,
                                     c.QOS_DATA)
            assert spin_until(ex, lambda: len(seen) > 2, 60), nodes.log('pump')
        # as recorded (/rhc/...): refused before the first message
        r = fluid_ros_cli(['replay', str(bag_dir), '--rate', '600', '--namespace', '',
                           '--domain-id', str(d)], env_for(d), timeout=60)
        assert r.returncode == 2, r.stdout + r.stderr
        assert 'refusing to replay into a live loop' in r.stdout + r.stderr
        # the default (/replay/rhc/...) plays beside the live loop
        r = fluid_ros_cli(['replay', str(bag_dir), '--rate', '600', '--domain-id', str(d)],
                          env_for(d), timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        assert nodes.procs['pump'].poll() is None
    finally:
        nodes.stop_all()
    # nothing the replays sent reached the live pump (a refused replay normally never even
    # creates a publisher; if discovery was slow the pump may have seen one and alarmed)
    assert 'command from a writer other than' not in nodes.log('pump'), nodes.log('pump')


def test_pre_session_burst_leaves_the_cap_intact(tmp_path):
    """Finding: a 10k-command burst before the session used up the whole 1,750 mL cap."""
    d = fresh_domain()
    p = params_file(tmp_path, pump__volume_cap_enabled=True, pump__volume_cap_ml=1750.0)
    nodes = Nodes(tmp_path, d)
    nodes.start_pump(p)
    volume, diags = [], []
    try:
        with ros_context(d, 'patient', '/t') as (node, ex):     # the probe plays the patient
            clock_writer(node)
            node.create_subscription(Float64, '/t/pump/infused_volume',
                                     lambda m: volume.append(m.data), c.QOS_DATA)
            node.create_subscription(Float64, '/t/pump/infusion_rate', lambda m: None,
                                     c.QOS_DATA)
            from diagnostic_msgs.msg import DiagnosticArray
            node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, c.QOS_DIAG)
            rogue = commander(node, ex, 'rogue')
            ctrl = commander(node, ex)
            assert spin_until(ex, lambda: ctrl.get_subscription_count() > 0, 30), \
                nodes.log('pump')

            def alarms() -> list[str]:
                return [st.message for a in diags for st in a.status
                        if st.name == 't/pump: safety' and 'command authority' in st.message]
            # the pump's graph names both writers before the bursts: it obeys ours (1 mL
            # delivered) and refuses the rogue by name
            assert handshake(ex, ctrl, Float64(data=1.0),
                             lambda: bool(volume) and volume[-1] == pytest.approx(1.0)), \
                nodes.log('pump')
            assert handshake(ex, rogue, Float64(data=U_MAX),
                             lambda: any('/t/rogue' in m for m in alarms())), alarms()
            for pub in (rogue, ctrl):                       # a rogue's burst, then our own
                for _ in range(10_000):
                    pub.publish(Float64(data=U_MAX))
                    ex.spin_once(timeout_sec=0)
            # one writer's commands are judged in order: once this one is obeyed, the whole
            # burst before it has been
            ctrl.publish(Float64(data=10.0))
            assert spin_until(ex, lambda: volume and volume[-1] == pytest.approx(10.0), 60)
    finally:
        nodes.stop_all()
    assert max(volume) <= U_MAX + 1e-9       # never more than one period's worth
    assert any('/t/rogue' in m for m in alarms()), alarms()


def _log_lines(log: str, text: str) -> list[tuple[float, str]]:
    """(system-clock stamp [s], line) of rcutils log lines ``[LEVEL] [stamp] [name]: text``."""
    return [(float(line.split('] [', 2)[1]), line) for line in log.splitlines()
            if text in line and line.startswith('[')]


def _kill_trial(tmp: Path, rate: float, phase_s: float) -> float:
    """One loop, SIGKILL of its controller: the pump's safe state, entered by liveliness.

    Checked by the order of the pump's own log lines (its first safe state after the kill
    is the liveliness one, not the command watchdog's), whatever the machine's load; the
    test must also *receive* the safe-rate report. Returns the seconds from the kill to the
    pump's log stamp, for the record (the target is bench/bench_safety.py's).
    """
    d = fresh_domain()
    p = params_file(tmp, graph__mode='paced', graph__real_time_factor=rate,
                    pump__safe_rate_ml_min=1.0, pump__publish_period_s=0.1)
    nodes = Nodes(tmp, d)
    nodes.start_loop(p)
    try:
        with ros_context(d) as (node, ex):
            delivered = timed(node, '/t/pump/infusion_rate')
            assert spin_until(ex, lambda: any(r > 5.0 for _, r in delivered), 90), \
                nodes.log('pump') + nodes.log('controller')
            spin_until(ex, lambda: False, phase_s)      # stimulus: kill at a varied phase
            t_kill, t_kill_wall = time.monotonic(), time.time()
            nodes.procs['controller'].send_signal(signal.SIGKILL)
            assert spin_until(ex, lambda: any(t > t_kill and r == 1.0 for t, r in delivered),
                              60.0), nodes.log('pump')
    finally:
        nodes.stop_all()
    log = nodes.log('pump')
    safe = [(t, line) for t, line in _log_lines(log, ': safe state ') if t > t_kill_wall]
    assert safe and 'controller liveliness lost' in safe[0][1], log
    return safe[0][0] - t_kill_wall


@pytest.mark.parametrize('rate', [1.0, 10.0])
def test_killed_controller_detected_by_liveliness_before_the_watchdog(tmp_path, rate):
    """SIGKILL of the controller: liveliness puts the pump in its safe state, 5 trials.

    Finding: 5.0 s after the last command, because only the command watchdog noticed.
    Every trial must be caught by liveliness (its alarm is the pump's first safe state after
    the kill), never by the watchdog. How soon (the 1 s target, median and tail) is measured
    by bench/bench_safety.py: on this shared 2-core machine one trial in ~20 took 2.1 s (a
    starved controller's lease lapsed and came back *before* the kill, and Fast DDS then
    reported the real loss late). The delays are printed (run with -s).
    """
    delays = []
    for trial in range(5):
        tmp = tmp_path / f'trial{trial}'
        tmp.mkdir()
        delays.append(_kill_trial(tmp, rate, 0.3 + 0.2 * trial / 4))  # kill at varied phases
    print(f'x{rate:g}: safe state after kill median {statistics.median(delays):.3f} s, '
          f'all {[round(d, 3) for d in delays]} (target: bench/bench_safety.py)')


@pytest.fixture
def small_disk(tmp_path):
    """A 48 KiB tmpfs: a disk that fills during one recorded session."""
    mnt = tmp_path / 'small'
    mnt.mkdir()
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=48k', 'tmpfs', str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f'cannot mount a small tmpfs here: {r.stderr.strip()}')
    yield mnt
    subprocess.run(['umount', '-l', str(mnt)], capture_output=True)


def test_disk_full_recorder_exits_3_the_loop_goes_on_and_the_bag_is_recoverable(
        tmp_path, small_disk):
    """Finding: the recorder died with an uncaught OSError; the launcher then stopped the loop.

    (And 2 of 3 bags were unrecoverable.)
    """
    from conftest import fluid_ros_cli
    d = fresh_domain()
    p = params_file(tmp_path, graph__expect_recorder=True, graph__mode='paced',
                    graph__real_time_factor=120.0)
    nodes = Nodes(tmp_path, d)
    out = small_disk / 'bag'
    nodes.start('recorder', p, extra=('-p', f'recorder.output_dir:={out}',
                                      '-p', 'recorder.flush_period_s:=0.2'))
    nodes.start_loop(p)
    try:
        assert nodes.procs['recorder'].wait(120) == 3, nodes.log('recorder')
        assert nodes.procs['patient'].wait(120) == 0, nodes.log('patient')   # session ended
    finally:
        nodes.stop_all()
    log = nodes.log('recorder')
    assert 'FATAL' in log and 'No space left' in log and 'Traceback' not in log, log
    rec = fluid_ros_cli(['bag-recover', str(out), str(tmp_path / 'rescued')])
    assert rec.returncode == 0, rec.stderr
    counts = {t['topic_metadata']['name']: t['message_count'] for t in
              bag.info(tmp_path / 'rescued')['topics_with_message_count']}
    assert counts.get('/t/patient/blood_volume', 0) > 0, counts
    r = fluid_ros_cli(['report', str(tmp_path / 'rescued'), '--out', str(tmp_path / 'rep'),
                       '--params', str(p)])
    assert r.returncode == 0 and 'incomplete recording' in r.stderr, r.stderr


def test_launch_with_a_missing_serial_device_fails_and_never_simulates(tmp_path):
    """Finding: `launch --pump serial --port /nonexistent` exited 0 with 0 mL delivered."""
    d = fresh_domain()
    proc = launch(['--scenario', 'hil-smoke', '--controllers', 'rhc', '--pump', 'serial',
                   '--port', '/nonexistent/tty', '--out', str(tmp_path / 'run')], d)
    out = proc.communicate(timeout=120)[0]
    assert proc.returncode != 0, out
    # the pump refuses to configure (exit 3) and its supervisor, in the same process,
    # reports it: the process exits 3
    assert 'FAILED' in out and 'rhc/pump: exit status 3' in out, out
    pump_log = (tmp_path / 'run' / 'logs' / 'rhc_pump.log').read_text()
    assert 'cannot configure the serial pump' in pump_log and 'refusing to start' in pump_log
    # the failed node's log tail is in the launcher's own output (CI keeps only that)
    tails = [line for line in out.splitlines() if line.startswith('    | ')]
    assert any('cannot configure the serial pump' in line for line in tails) \
        or any('pump not active' in line or 'pump refused' in line for line in tails), out


def test_use_sim_time_with_a_serial_backend_in_the_file_drives_the_serial_backend(tmp_path):
    """Finding: use_sim_time + pump.backend: serial in a (partial) file ran a simulated pump.

    main() picked the backend from argv by hand; now the declared parameter decides.
    """
    d = fresh_domain()
    f = tmp_path / 'partial.yaml'
    f.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n    pump:\n'
                 '      backend: serial\n      port: /nonexistent/tty\n'
                 '    graph:\n      mode: paced\n')
    nodes = Nodes(tmp_path, d)
    nodes.start_pump(f)
    try:
        assert nodes.procs['pump'].wait(60) == 3, nodes.log('pump')
    finally:
        nodes.stop_all()
    assert 'cannot configure the serial pump' in nodes.log('pump')


def _fill(mnt: Path) -> None:
    """Leave a few hundred bytes free on the small disk."""
    try:
        with open(mnt / 'ballast', 'wb', buffering=0) as fh:
            while True:
                fh.write(b'\0' * 512)
    except OSError:
        pass


@pytest.mark.parametrize('verb', ['simulate', 'report', 'redrive', 'bag-recover', 'launch'])
def test_every_verb_writing_to_a_full_disk_gives_one_line_and_exit_2(tmp_path, small_disk,
                                                                    verb):
    """Finding: every CLI verb writing to a full disk ended in a traceback."""
    from conftest import fluid_ros_cli
    src = Path(__file__).resolve().parents[1] / 'bags' / 'paper' / 'rhc' / 'bag'
    out = small_disk / 'out'
    (out).mkdir()
    _fill(small_disk)
    d = fresh_domain()
    args = {'simulate': ['simulate', '--controllers', 'pid', '--out', str(out)],
            'report': ['report', str(src), '--out', str(out)],
            'redrive': ['redrive', str(src), '--controller', 'pid', '--out', str(out)],
            'bag-recover': ['bag-recover', str(src), str(out / 'rec')],
            'launch': ['launch', '--controllers', 'pid', '--out', str(out),
                       '--domain-id', str(d)]}[verb]
    r = fluid_ros_cli(args, env_for(d), timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stdout + r.stderr
    assert len(lines) == 1 and 'No space left' in lines[0] and 'Traceback' not in r.stderr, \
        r.stderr


def _bag_with_type(path: Path, type_name: str) -> Path:
    """A well-formed bag whose one topic has the schema name ``type_name``."""
    w = bag.BagWriter(path)
    # register the schema by hand: BagWriter looks definitions up only for real packages
    w._schemas[type_name] = w._mcap.register_schema(type_name, 'ros2msg', b'float64 data')
    w.add_topic('/x', type_name)
    w.write('/x', b'\x00\x01\x00\x00' + bytes(8), 0)
    w.close()
    return path


@pytest.mark.parametrize('type_name, verbs', [('nonexistent_pkg/msg/Foo', ('replay',)),
                                              ('', ('replay', 'compare'))])
def test_bags_with_unknown_or_empty_type_names_give_one_line(tmp_path, type_name, verbs):
    """Finding: ModuleNotFoundError in replay; InvalidResourceName in replay and compare."""
    from conftest import fluid_ros_cli
    b = _bag_with_type(tmp_path / 'odd', type_name)
    d = fresh_domain()
    for verb in verbs:
        args = {'replay': ['replay', str(b), '--domain-id', str(d)],
                'compare': ['compare', str(b), str(b)]}[verb]
        r = fluid_ros_cli(args, env_for(d), timeout=60)
        lines = [ln for ln in r.stderr.strip().splitlines() if ln]
        assert r.returncode == 2 and 'Traceback' not in r.stderr, (verb, r.stderr)
        assert len(lines) == 1 and (repr(type_name) in lines[0] or 'odd' in lines[0]), \
            (verb, r.stderr)
