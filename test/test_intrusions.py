"""Adversary, round 2: every other way a stranger on the domain could change the dose.

The clock, the parameters, the lifecycle, liveliness, the target, replay and the launcher's
death. Each test runs the issue's attacked launch (``fluid-ros launch --scenario paper
--controllers rhc --mode paced --rate 10``, shortened) with a stranger on the same domain, and
checks the loop against an independent reference, the in-process simulator of the same
scenario: the dose within 3 % (or, for a stop, the pump at 0 and the launch failing), an
ERROR alarm naming what was attempted, and a non-zero launch status whenever the attack was
seen. Each attack changed the dose, or left the launch reporting success, before this guard.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import pytest
from conftest import wait_until
from rosutil import call, env_for, fresh_domain, peer, ros_context, spin_until, timed
from std_msgs.msg import Float64, String

from fluid_ros.graph import orphans
from fluid_ros.io import bag, records
from fluid_ros.nodes import common as c
from fluid_ros.run import scenarios, sim

pytestmark = [pytest.mark.ros, pytest.mark.slow]
DURATION_MIN = 3.0
U_MAX = 25.0 * 70.0 / 30.0


@pytest.fixture(scope='module')
def reference() -> dict:
    """The unattacked dose: the in-process run of the same (shortened) scenario."""
    p = scenarios.with_overrides(scenarios.load('paper'),
                                 [('scenario.duration_min', DURATION_MIN)])
    return sim.summary(sim.run(p, 'rhc'), p)


def launch(args: list[str], d: int) -> subprocess.Popen:
    exe = Path(sys.executable).parent / 'fluid-ros'
    return subprocess.Popen([str(exe), 'launch', *args, '--domain-id', str(d)], env=env_for(d),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def under_attack(tmp_path: Path, attack: Callable[[Any, Any], None], *extra: str,
                 rate: float = 10.0, duration_min: float = DURATION_MIN,
                 name: str = 'stranger') -> tuple[int, str, Path]:
    """A paced rhc launch; ``attack(node, executor)`` runs once the pump doses.

    The stranger is a node of its own process (``name`` in /rhc) on the launch's domain.
    Returns (exit status, the launcher's output, the output directory).
    """
    d = fresh_domain()
    out = tmp_path / 'run'
    args = ['--scenario', 'paper', '--controllers', 'rhc', '--mode', 'paced', '--rate',
            str(rate), '--out', str(out), '--set', f'scenario.duration_min={duration_min:g}',
            *extra]
    with ros_context(d, name, '/rhc') as (node, ex):
        dose = timed(node, '/rhc/pump/infusion_rate')
        proc = launch(args, d)
        try:
            assert spin_until(ex, lambda: any(r > 0 for _, r in dose) or
                              proc.poll() is not None, 120), 'the loop never dosed'
            assert proc.poll() is None, proc.communicate()[0]
            attack(node, ex)
            while proc.poll() is None:
                ex.spin_once(timeout_sec=0.05)
        finally:
            if proc.poll() is None:
                proc.kill()
        log = proc.communicate()[0]
    return proc.returncode, log, out


def summary(out: Path) -> dict:
    return json.loads((out / 'summary.json').read_text())['controllers']['rhc']


def alarms(out: Path, node: str = 'pump') -> list[str]:
    """The ERROR statuses a loop node published (as recorded in its bag)."""
    return [st.message for m in bag.read(out / 'rhc' / 'bag', topics={'/diagnostics'})
            for st in m.msg.status if st.name.startswith(f'rhc/{node}:')
            and st.level in (c.ERROR, c.ERROR[0])]


def assert_refused(rc: int, log: str, out: Path, reference: dict, what: str,
                   node: str = 'pump') -> None:
    """The attack changed nothing, was named in an ERROR alarm, and failed the launch."""
    got = summary(out)
    named = [a for a in alarms(out, node) if 'intrusion refused' in a and what in a]
    print(f'\n{what}: {got["total_volume_ml"]:.2f} mL against {reference["total_volume_ml"]:.2f}'
          f' ({100 * (got["total_volume_ml"] / reference["total_volume_ml"] - 1):+.2f} %), '
          f'exit {rc}; {node}: {named[:1]}')
    assert got['total_volume_ml'] == pytest.approx(reference['total_volume_ml'], rel=0.03), \
        (got, log)
    assert got['bound_violations'] == 0
    assert any('intrusion refused' in a and what in a for a in alarms(out, node)), \
        (alarms(out, node), log)
    assert rc != 0 and f'rhc/{node}: exit status 4 (it refused an intrusion' in log, log


def test_a_strangers_use_sim_time_false_is_refused(tmp_path, reference):
    """Finding: 161,801,070 mL "delivered", exit 0 (the pump's clock became wall time)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    results = []

    def attack(node, ex):
        cli = node.create_client(SetParameters, '/rhc/pump/set_parameters')
        assert spin_until(ex, cli.service_is_ready, 30)
        results.append(call(ex, cli, SetParameters.Request(      # refused: safe to repeat
            parameters=[Parameter('use_sim_time', value=False).to_parameter_msg()])).results[0])

    rc, log, out = under_attack(tmp_path, attack)
    assert results and not results[0].successful and 'read-only' in results[0].reason
    assert_refused(rc, log, out, reference, 'parameter change use_sim_time=False')


@pytest.mark.parametrize('jump_s', [3600.0, -1e9])
def test_a_strangers_clock_is_refused(tmp_path, reference, jump_s):
    """Finding: +1 h for 3 s → 3,902 mL (93×), exit 0; set backwards → +35 %, exit 0."""
    from rosgraph_msgs.msg import Clock

    def attack(node, ex):
        now = []
        node.create_subscription(Clock, '/rhc/clock', lambda m: now.append(
            m.clock.sec + m.clock.nanosec * 1e-9), c.QOS_DATA)
        pub = node.create_publisher(Clock, '/rhc/clock', c.QOS_CLOCK)
        assert spin_until(ex, lambda: bool(now), 10)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:             # the stimulus: a forged clock, 3 s at 100 Hz
            ns = max(0, int((now[-1] + jump_s) * 1e9))
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = ns // 10**9, ns % 10**9
            pub.publish(msg)
            spin_until(ex, lambda: False, 0.01)

    rc, log, out = under_attack(tmp_path, attack)
    assert_refused(rc, log, out, reference, 'clock authority')
    assert_refused(rc, log, out, reference, 'clock authority', node='controller')
    rec = records.from_bag(out / 'rhc' / 'bag')['rhc']
    assert max(s['delivered_ml_min'] for s in rec.steps) <= \
        max(d['command_ml_min'] for d in rec.decisions) + 1e-6     # never above its command


def test_a_strangers_lifecycle_transitions_are_refused(tmp_path, reference):
    """Finding: deactivate / cleanup / shutdown accepted from anyone (−83 % after finalize)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    answers = []

    def attack(node, ex):
        cli = node.create_client(ChangeState, '/rhc/pump/change_state')
        state = node.create_client(GetState, '/rhc/pump/get_state')
        assert spin_until(ex, lambda: cli.service_is_ready() and state.service_is_ready(), 30)
        for t in (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
                  Transition.TRANSITION_ACTIVE_SHUTDOWN):       # refused: safe to repeat
            answers.append(call(ex, cli, ChangeState.Request(transition=Transition(id=t))).success)
        answers.append(call(ex, state, GetState.Request()).current_state.label)

    rc, log, out = under_attack(tmp_path, attack)
    assert answers == [False, False, False, 'active'], answers
    assert_refused(rc, log, out, reference, 'lifecycle transition')


def test_an_impostor_controller_that_exits_does_not_stop_the_pump(tmp_path, reference):
    """Finding: its lapsed lease was read as the controller's: the pump stopped (−15 %)."""
    def attack(node, ex):
        impostor = peer(node, ex, 'controller', '/rhc')
        pub = impostor.create_publisher(Float64, '/rhc/infusion_rate/command', c.QOS_COMMAND)
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:             # the stimulus: 2 s of commands at 20 Hz
            pub.publish(Float64(data=58.0))
            spin_until(ex, lambda: False, 0.05)
        ex.remove_node(impostor)
        impostor.destroy_node()                   # its writer leaves: a lease change

    rc, log, out = under_attack(tmp_path, attack)
    assert_refused(rc, log, out, reference, '/rhc/controller')
    assert not any('liveliness lost' in a for a in alarms(out)), alarms(out)


def target_requests(values: list[float]) -> tuple[Callable[[Any, Any], None], list[str]]:
    """An attack that sends target requests (as its node's name) and collects every answer."""
    acks: list[str] = []

    def attack(node, ex):
        node.create_subscription(String, '/rhc/controller/target_ack',
                                 lambda m: acks.append(m.data), c.QOS_DATA)
        pub = node.create_publisher(Float64, '/rhc/controller/target_request', c.QOS_DATA)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 30)
        # settle: the controller's graph must name this writer (each refusal names it),
        # which no event shows here; HOLD_S (2 s) covers a slower graph
        spin_until(ex, lambda: False, 0.5)
        for v in values:
            n = len(acks)
            pub.publish(Float64(data=v))
            assert spin_until(ex, lambda n=n: len(acks) > n, 10), acks
    return attack, acks


def test_a_target_request_from_a_node_no_launch_configured_is_refused(tmp_path, reference):
    """Finding: any node named ``clinician`` was obeyed (6000 → 6300 mL), WARN only."""
    attack, acks = target_requests([6300.0])
    rc, log, out = under_attack(tmp_path, attack, name='clinician')
    assert len(acks) == 1 and acks[0].startswith('refused 6300.0 mL: no clinician'), acks
    assert_refused(rc, log, out, reference, 'target request', node='controller')


def test_the_configured_clinicians_target_is_obeyed_and_acknowledged(tmp_path):
    """``fluid-ros target`` as the clinician the launch named: each request answered."""
    from conftest import fluid_ros_cli
    sent = []

    def attack(node, ex):
        d = node.context.get_domain_id()
        sent.append(fluid_ros_cli(['target', '--loop', 'rhc', '--bv', '5200', '9000',
                                   '--domain-id', str(d)], env_for(d), timeout=60))

    rc, log, out = under_attack(tmp_path, attack, '--set', 'graph.target_source=clinician')
    r = sent[0]
    answers = r.stdout.strip().splitlines()
    assert answers[0] == 'accepted 5200 mL', r.stdout + r.stderr
    assert answers[1].startswith('refused 9000.0 mL: outside'), r.stdout
    assert r.returncode == 1                            # one of them was refused
    assert rc == 0, log                                 # an authorised writer is no intrusion
    assert not any('intrusion' in a for a in alarms(out, 'controller'))
    acks = [m.msg.data for m in bag.read(out / 'rhc' / 'bag',
                                         topics={'/rhc/controller/target_ack'})]
    assert acks == answers                              # and both are on the record


def test_a_killed_controllers_safe_state_is_recorded_before_teardown(tmp_path):
    """Finding: the pump's last report was 0.4 mL/min, then silence: no 0 in the bag."""
    def attack(node, ex):
        ctrl = [int(e.name) for e in Path('/proc').iterdir()
                if e.name.isdigit() and _is_node(int(e.name), 'controller', tmp_path)]
        assert len(ctrl) == 1, ctrl
        os.kill(ctrl[0], signal.SIGKILL)

    rc, log, out = under_attack(tmp_path, attack, duration_min=6.0)
    assert rc != 0, log
    delivered = [m.msg.data for m in bag.read(out / 'rhc' / 'bag',
                                              topics={'/rhc/pump/infusion_rate'})]
    print(f'\nkilled controller: last reports {delivered[-3:]} mL/min, exit {rc}')
    assert max(delivered) > 0 and delivered[-1] == 0.0, delivered[-5:]
    assert any('controller liveliness lost' in a for a in alarms(out)), alarms(out)


def _environ_of(pid: int) -> dict[str, str]:
    try:
        raw = Path(f'/proc/{pid}/environ').read_bytes()
    except OSError:
        return {}
    return dict(kv.split('=', 1) for kv in raw.decode('utf-8', 'replace').split('\0') if '=' in kv)


def _cmdline(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def _is_node(pid: int, role: str, tmp_path: Path) -> bool:
    """Whether ``pid`` is the node ``role`` of a launch writing under ``tmp_path``.

    A forked node's log is its stdout: /proc/PID/fd/1 names it (OUT/logs/rhc_ROLE.log).
    """
    try:
        return os.readlink(f'/proc/{pid}/fd/1') == str(tmp_path / 'run' / 'logs' /
                                                      f'rhc_{role}.log')
    except OSError:
        return False


def _launch_processes(launcher_pid: int, logs: Path) -> list[int]:
    """Every process started for a launch.

    Its nodes (their stdout is a log in ``logs``) and whatever carries the launcher's pid in
    its environment (its fork server).
    """
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        pid = int(entry.name)
        try:
            out = os.readlink(f'/proc/{pid}/fd/1')
        except OSError:
            out = ''
        if Path(out).parent == logs or \
                _environ_of(pid).get(orphans.ENV) == str(launcher_pid):
            found.append(pid)
    return found


@pytest.mark.parametrize('spawn', ['fork', 'exec'])
def test_no_orphans_when_the_launcher_is_killed(tmp_path, spawn):
    """Finding: after a SIGKILL of the launcher, the fork server and 4 nodes ran on."""
    d = fresh_domain()
    out = tmp_path / 'run'
    proc = launch(['--scenario', 'paper', '--controllers', 'rhc', '--mode', 'paced', '--rate',
                   '1', '--spawn', spawn, '--out', str(out)], d)
    with ros_context(d) as (node, ex):
        dose = timed(node, '/rhc/pump/infusion_rate')
        assert spin_until(ex, lambda: any(r > 0 for _, r in dose), 120), 'never dosed'
    logs = out / 'logs'
    started = _launch_processes(proc.pid, logs)
    assert len(started) >= 4, started          # patient, controller, pump, recorder (+ server)
    proc.kill()
    proc.communicate()
    # the process table says when they are gone (no event here); 60 s: the failure bound
    wait_until(lambda: not _launch_processes(proc.pid, logs), 60.0, poll_s=0.1)
    left = _launch_processes(proc.pid, logs)
    assert not left, [_cmdline(p) for p in left]
    pump_log = (out / 'logs' / 'rhc_pump.log').read_text()
    assert 'pump: stopped on shutdown (simulated backend): 0 mL/min' in pump_log, pump_log


def test_replay_into_a_running_loop_is_refused_and_its_records_are_untouched(tmp_path,
                                                                            reference):
    """Finding: --into-live starved the pump and corrupted summary.json (63 of 6 steps)."""
    from conftest import fluid_ros_cli
    src = Path(__file__).resolve().parents[1] / 'bags' / 'paper' / 'rhc' / 'bag'
    replays = []

    def attack(node, ex):
        d = node.context.get_domain_id()
        for extra in (['--into-live'], []):
            replays.append(fluid_ros_cli(['replay', str(src), '--rate', '600', '--namespace',
                                          '', '--domain-id', str(d), *extra],
                                         env_for(d), timeout=60))

    rc, log, out = under_attack(tmp_path, attack)
    forced, plain = replays
    assert forced.returncode == 2 and 'unrecognized arguments: --into-live' in forced.stderr
    assert plain.returncode == 2, plain.stdout + plain.stderr
    assert 'refusing to replay into a live loop' in plain.stdout + plain.stderr
    assert rc == 0, log
    got = summary(out)
    assert got['steps_recorded'] == round(DURATION_MIN)
    assert got['total_volume_ml'] == pytest.approx(reference['total_volume_ml'], rel=0.03)


def test_a_strangers_records_are_filed_apart_and_never_reach_the_summary(tmp_path, reference):
    """A stranger's step records and session end on the loop's own topics (a forged run)."""
    from fluid_ros.io import record_schema
    from fluid_ros_interfaces.msg import PatientStep, SessionEnd

    def attack(node, ex):
        step = node.create_publisher(PatientStep, '/rhc/patient/step', c.QOS_DATA)
        end = node.create_publisher(SessionEnd, '/rhc/patient/session_end', c.QOS_DATA)
        assert spin_until(ex, lambda: step.get_subscription_count() > 0
                          and end.get_subscription_count() > 0, 30)
        # settle: the recorder files a writer its graph has not named yet as the loop's (by
        # design, recorder.filed_under), and no event shows the naming here
        spin_until(ex, lambda: False, 1.0)
        for k in range(20):
            step.publish(PatientStep(**record_schema.step_record(k, 9999.0, 9999.0, 58.0, 0.0)))
            spin_until(ex, lambda: False, 0.02)         # the stimulus: a forged record, 50 Hz
        # (no wait after: these writers live until the launch has ended)
        end.publish(SessionEnd(**record_schema.end_record(20.0, 9999.0, 1e6, 1.0, 0)))

    rc, log, out = under_attack(tmp_path, attack)
    got = summary(out)
    assert got['steps_recorded'] == round(DURATION_MIN), got
    assert got['total_volume_ml'] == pytest.approx(reference['total_volume_ml'], rel=0.03)
    assert got['final_bv_ml'] < 5000.0                  # not the forged 9999 mL
    foreign = sum(1 for _ in bag.read(out / 'rhc' / 'bag', topics={'/rhc/foreign/patient/step'}))
    assert foreign == 20
    rec_log = (out / 'logs' / 'rhc_recorder.log').read_text()
    assert 'intrusion refused: /rhc/stranger writes on /rhc/patient/step' in rec_log, rec_log
    assert rc != 0 and 'rhc/recorder: exit status 4 (it refused an intrusion' in log, log
