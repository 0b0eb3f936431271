"""The node graph on real DDS (loopback, an isolated domain per test)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import wait_until
from diagnostic_msgs.msg import DiagnosticArray
from rosutil import (
    Nodes,
    call,
    clock_writer,
    commander,
    env_for,
    fresh_domain,
    handshake,
    heartbeats,
    params_file,
    peer,
    ros_context,
    spin_until,
    wait_for_heartbeats,
)
from std_msgs.msg import Float64

from fluid_ros import graph
from fluid_ros.io import records
from fluid_ros.nodes import common as c
from fluid_ros.run import scenarios, schema, sim
from fluid_ros_interfaces.msg import ControllerDecision, ControllerEstimate, ControllerPlan

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_launch_runs_the_paper_scenario_through_the_graph(lockstep_run):
    r, out = lockstep_run
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((out / 'summary.json').read_text())
    for ctrl in ('rhc', 'pid'):
        m = s['controllers'][ctrl]
        assert m['steps_recorded'] == 60
        assert m['bound_violations'] == 0
        assert abs(m['final_error_pct']) < 4.0
        assert (out / ctrl / 'bag' / 'metadata.yaml').exists()
        # each loop's recorder finished on its own after draining its queue (the PID loop
        # ends first; cutting its recorder off lost 6 step records under load)
        assert 'queue drained' in (out / 'logs' / f'{ctrl}_recorder.log').read_text()
        # the pump and its supervisor share a process: both nodes' health lines in its log
        pump_log = (out / 'logs' / f'{ctrl}_pump.log').read_text()
        assert 'health pump 0 ' in pump_log and 'health supervisor 0 ' in pump_log, pump_log
    assert s['controllers']['rhc']['plan_fidelity_ml'] <= 1.0
    # four processes a loop, no supervisor of its own
    assert sorted(f.name for f in (out / 'logs').iterdir()) == [
        'pid_patient.log', 'pid_pid_controller.log', 'pid_pump.log', 'pid_recorder.log',
        'rhc_controller.log', 'rhc_patient.log', 'rhc_pump.log', 'rhc_recorder.log']


@pytest.mark.parametrize('ctrl', ['rhc', 'pid'])
def test_lockstep_graph_reproduces_in_process_run(lockstep_run, ctrl):
    """Same scenario and seed: the graph equals the in-process simulator to solver tolerance."""
    _, out = lockstep_run
    p = scenarios.load('paper-noise')
    ref = sim.run(p, ctrl).series()
    got = records.from_bag(out / ctrl / 'bag')[ctrl].series()
    assert got['t_min'].shape == ref['t_min'].shape
    assert np.array_equal(got['measured_bv_ml'], ref['measured_bv_ml'])   # same noise draws
    assert np.max(np.abs(got['delivered_ml_min'] - ref['delivered_ml_min'])) < 1e-9
    assert np.max(np.abs(got['true_bv_ml'] - ref['true_bv_ml'])) < 1e-6
    assert np.max(np.abs(got['command_ml_min'] - ref['command_ml_min'])) < 1e-9
    ref_sum = sim.summary(sim.run(p, ctrl), p)
    got_sum = json.loads((out / 'summary.json').read_text())['controllers'][ctrl]
    for k in ('final_bv_ml', 'total_volume_ml', 'iae_ml_min', 'mdape_pct'):
        assert got_sum[k] == pytest.approx(ref_sum[k], rel=1e-9, abs=1e-6), k


def test_exec_spawned_nodes_run_the_loop_as_forked_ones(lockstep_run, tmp_path):
    """``--spawn exec`` (a fresh interpreter per node) records what the fork server's run did."""
    from conftest import fluid_ros_cli
    _, forked = lockstep_run
    d = fresh_domain()
    r = fluid_ros_cli(['launch', '--scenario', 'paper-noise', '--controllers', 'pid',
                       '--mode', 'lockstep', '--out', str(tmp_path), '--domain-id', str(d),
                       '--spawn', 'exec'], env_for(d))
    assert r.returncode == 0, r.stdout + r.stderr
    a = records.from_bag(tmp_path / 'pid' / 'bag')['pid'].series()
    b = records.from_bag(forked / 'pid' / 'bag')['pid'].series()
    for k in ('t_min', 'true_bv_ml', 'measured_bv_ml', 'delivered_ml_min', 'command_ml_min'):
        assert np.array_equal(a[k], b[k]), k


def _shm_segments() -> set[str]:
    """Fast DDS shared-memory segments in /dev/shm (its port files are reused, not these)."""
    return {f for f in os.listdir('/dev/shm')
            if f.startswith('fastdds_') and not f.startswith('fastdds_port')}


def _loopback_udp_receive_buffers(fds: set[str], domain: int) -> list[int]:
    """SO_RCVBUF [bytes] of the DDS listening sockets among this process's ``fds``.

    Those bound to 127.0.0.1 on the domain's well-known ports (RTPS: 7400 + 250·domain
    onwards); the output sockets (ephemeral ports) never receive.
    """
    import socket
    base = 7400 + 250 * domain
    sizes = []
    for fd in fds:
        try:
            s = socket.socket(fileno=os.dup(int(fd)))
        except OSError:                 # not a socket
            continue
        with s:
            if s.family == socket.AF_INET and s.type == socket.SOCK_DGRAM \
                    and s.getsockname()[0] == '127.0.0.1' \
                    and base <= s.getsockname()[1] < base + 250:
                sizes.append(s.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
    return sizes


@pytest.mark.ros
def test_a_participants_loopback_receive_sockets_hold_the_profiles_buffer():
    """The Fast DDS profile's 1 MiB receive buffer reaches every listening socket.

    Read back from the kernel (it reports twice what was set, capped at net.core.rmem_max).
    With Linux's default (208 KiB) a two-loop launch dropped 546-2818 discovery datagrams
    (/proc/net/snmp RcvbufErrors), each repaired only at a later heartbeat or announcement.
    """
    rmem_max = int(open('/proc/sys/net/core/rmem_max').read())
    before = set(os.listdir('/proc/self/fd'))
    d = fresh_domain()
    with ros_context(d):
        sizes = _loopback_udp_receive_buffers(set(os.listdir('/proc/self/fd')) - before, d)
    assert len(sizes) >= 2, sizes                  # metatraffic and user data, at least
    assert min(sizes) >= 2 * min(1 << 20, rmem_max), sizes


@pytest.mark.skipif(not os.path.isdir('/dev/shm'), reason='no /dev/shm')
def test_forked_nodes_leave_no_shared_memory_segment_behind(tmp_path):
    """A forked loop leaves nothing in /dev/shm once the launch has ended.

    Under LOCALHOST rmw_fastrtps gives each participant a shared-memory segment; one never
    destroyed (a forked node ends in os._exit, without the interpreter's teardown) stays in
    /dev/shm for good: 6 of 10 per launch accumulated here before the nodes destroyed
    theirs. A node whose teardown hangs still ends without it (under CI load: one launch),
    so the launcher reclaims what its nodes left (graph/shm.py) and says so.
    """
    from conftest import fluid_ros_command
    d = fresh_domain()
    before = _shm_segments()
    args = ['launch', '--scenario', 'paper', '--controllers', 'pid', '--mode', 'lockstep',
            '--out', str(tmp_path), '--domain-id', str(d), '--spawn', 'fork']
    proc = subprocess.Popen(fluid_ros_command() + args, env=env_for(d),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: set[str] = set()
    while proc.poll() is None:          # the loop's segments, while it runs
        seen |= _shm_segments() - before
        time.sleep(0.05)                # the sampling period: they exist only while it runs
    out = proc.communicate()[0]
    assert proc.returncode == 0, out
    assert len(seen) >= 5, f'expected a segment per node of the loop, saw {sorted(seen)}'
    left = seen & _shm_segments()
    assert not left, f'left in /dev/shm after the launch ended: {sorted(left)}\n{out}'


def _collect(node, topic_type, topic, into, qos=c.QOS_DATA):
    return node.create_subscription(topic_type, topic, lambda m: into.append(m), qos)


def test_bad_commands_never_leave_pump_limits(tmp_path):
    d = fresh_domain()
    # lockstep: volume is accounted per control period of sim time (no /clock here: all
    # of it is period 0), so a burst cannot use up the 50 mL cap: each command replaces
    # the period's rate, and a command above what the cap allows is limited
    p = params_file(tmp_path, pump__volume_cap_enabled=True, pump__volume_cap_ml=50.0)
    lim = scenarios.load(str(p))
    nodes = Nodes(tmp_path, d)
    nodes.start_pump(p)
    delivered, volume, diags = [], [], []
    try:
        with ros_context(d, 'patient', '/t') as (node, ex):     # the probe plays the patient
            clock_writer(node)
            _collect(node, Float64, '/t/pump/infusion_rate', delivered)
            _collect(node, Float64, '/t/pump/infused_volume', volume)
            _collect(node, DiagnosticArray, '/diagnostics', diags, c.QOS_DIAG)
            pub = commander(node, ex)                          # ... and the controller
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 20)
            # the pump obeys this writer (its graph has named it): a first valid command
            # comes back as the delivered rate
            assert handshake(ex, pub, Float64(data=1.0),
                             lambda: bool(delivered) and delivered[-1].data == 1.0), \
                nodes.log('pump')
            bad = [math.nan, math.inf, -math.inf, -5.0, 1e9, 30.0]
            for v in bad:
                pub.publish(Float64(data=v))
                spin_until(ex, lambda: False, 0.05)    # stimulus: one command per 50 ms
            rng = np.random.default_rng(0)
            burst = rng.choice([math.nan, -5.0, 1e9, 20.0, 58.0, 1e308], size=10_000)
            for v in burst:
                pub.publish(Float64(data=float(v)))
                ex.spin_once(timeout_sec=0)
            # keep-last QoS may drop part of a burst (by design), never the newest command:
            # the pump is still alive and obeying once it reports 12 mL/min delivered and
            # 12 mL infused (no rate of the burst comes out as 12); one writer's commands
            # are taken in order, so the whole burst was judged before it
            pub.publish(Float64(data=12.0))
            assert spin_until(ex, lambda: delivered[-1].data == 12.0 and volume
                              and volume[-1].data == pytest.approx(12.0), 60), nodes.log('pump')
    finally:
        nodes.stop_all()
    rates = np.array([m.data for m in delivered])
    assert len(rates) > 100                      # the burst did reach the pump
    assert rates[-1] == 12.0                     # the burst did not exhaust the cap ...
    assert volume[-1].data == pytest.approx(12.0), [v.data for v in volume[-8:]]
    assert np.all(np.isfinite(rates))
    assert rates.min() >= 0.0 and rates.max() <= lim['pump.u_max_ml_min']
    assert max(m.data for m in volume) <= 50.0 + 1e-9
    texts = [s.message for a in diags for s in a.status if s.name == 't/pump: safety']
    assert any('rejected non-finite' in t for t in texts)
    assert any('rejected negative' in t for t in texts)
    assert any('clamped' in t for t in texts)
    assert any('volume cap' in t for t in texts)


@pytest.mark.parametrize('exe', ['controller', 'pid_controller'])
def test_bad_measurements_rejected_and_reported(tmp_path, exe):
    d = fresh_domain()
    p = params_file(tmp_path)
    nodes = Nodes(tmp_path, d)
    nodes.start(exe, p)
    commands, diags, decisions = [], [], []
    try:
        with ros_context(d, 'pump', '/t') as (node, ex):        # the probe plays the pump
            _collect(node, Float64, '/t/infusion_rate/command', commands)
            _collect(node, DiagnosticArray, '/diagnostics', diags, c.QOS_DIAG)
            _collect(node, ControllerDecision, '/t/controller/decision', decisions)
            patient = peer(node, ex, 'patient')                     # ... and the patient
            clock_writer(patient)
            meas = patient.create_publisher(Float64, '/t/patient/blood_volume', c.QOS_DATA)
            vol = node.create_publisher(Float64, '/t/pump/infused_volume', c.QOS_DATA)
            assert spin_until(ex, lambda: meas.get_subscription_count() > 0
                              and vol.get_subscription_count() > 0, 30)
            # settle: the controller obeys a writer once its ROS graph names it, which no
            # event shows here (it holds an unnamed writer's sample HOLD_S = 2 s meanwhile,
            # then ignores it; the first sample is the test's, no handshake can precede it)
            spin_until(ex, lambda: False, 0.5)
            values = [3940.0, math.nan, -100.0, 1e7, math.inf, 3950.0]
            for i, v in enumerate(values):
                meas.publish(Float64(data=v))
                assert spin_until(ex, lambda i=i: len(commands) > i, 10), nodes.log(exe)
                vol.publish(Float64(data=10.0 * (i + 1)))     # play the pump's part
                spin_until(ex, lambda: False, 0.05)    # stimulus: its report, then the next
    finally:
        nodes.stop_all()
    rates = [m.data for m in commands]
    assert all(math.isfinite(r) and 0.0 <= r <= 58.34 for r in rates)
    # the typed record: one per step, status 0 ok / 1 degraded / 2 fallback (its constants)
    assert len(decisions) == len(values)
    status = [d.status for d in decisions]
    ok, degraded, fallback = (ControllerDecision.STATUS_OK, ControllerDecision.STATUS_DEGRADED,
                              ControllerDecision.STATUS_FALLBACK)
    assert (ok, degraded, fallback) == (0, 1, 2)
    assert status == [ok, degraded, degraded, degraded, fallback, ok], status
    assert [d.t_min for d in decisions] == [float(i) for i in range(len(values))]  # t [min]
    assert [d.accepted for d in decisions] == [True, False, False, False, False, True]
    # the reasons: health events on /diagnostics, WARN for degraded, ERROR for the fallback
    name = 't/controller: control' if exe == 'controller' else 't/pid_controller: control'
    dec = [s for a in diags for s in a.status if s.name == name and ' at t=' in s.message
           and s.level != c.OK]       # (an ok decision may give a reason too: the RHC's urgency)
    text = [s.message for s in dec]
    assert len(dec) == 4, text
    assert 'non-finite measurement nan' in text[0]
    assert 'below plausible minimum' in text[1]
    assert 'above plausible maximum' in text[2]
    assert 'non-finite measurement inf' in text[3]
    assert 'measurements lost' in text[3]       # 4th reject in a row > max (3): fallback
    assert dec[3].level == c.ERROR and dec[0].level == c.WARN


def test_missing_measurements_reported_in_paced_mode(tmp_path):
    from rosgraph_msgs.msg import Clock
    d = fresh_domain()
    p = params_file(tmp_path, graph__mode='paced', graph__real_time_factor=600.0)
    nodes = Nodes(tmp_path, d)
    nodes.start('controller', p)
    commands, diags = [], []
    try:
        with ros_context(d, 'pump', '/t') as (node, ex):        # the probe plays the pump
            _collect(node, Float64, '/t/infusion_rate/command', commands)
            _collect(node, DiagnosticArray, '/diagnostics', diags, c.QOS_DIAG)
            patient = peer(node, ex, 'patient')                 # ... and the patient
            clock = patient.create_publisher(Clock, '/t/clock', c.QOS_CLOCK)
            node.create_publisher(Float64, '/t/pump/infused_volume', c.QOS_DATA)  # pump's part
            meas = patient.create_publisher(Float64, '/t/patient/blood_volume', c.QOS_DATA)
            assert spin_until(ex, lambda: meas.get_subscription_count() > 0, 30)
            spin_until(ex, lambda: False, 0.3)      # settle: naming, as above
            meas.publish(Float64(data=3940.0))       # one sample: the session has started
            t0 = time.monotonic()

            def tick():
                msg = Clock()
                ns = int((time.monotonic() - t0) * 600.0 * 1e9)
                msg.clock.sec, msg.clock.nanosec = ns // 10**9, ns % 10**9
                clock.publish(msg)
                return len(commands) >= 6
            deadline = time.monotonic() + 30
            while not tick() and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.01)
    finally:
        nodes.stop_all()
    msgs = [s.message for a in diags for s in a.status if s.name == 't/controller: control']
    assert sum('no measurement this period' in m for m in msgs) >= 4
    assert any('measurements lost' in m for m in msgs)
    # no sample at all is sensor loss: the fallback rate from the first missing period on
    # (finding: with the patient gone the controller dosed open loop for 3 more periods)
    fallback = schema.validate({})['rhc.fallback_rate_ml_min']
    assert commands[0].data > fallback                     # the one real sample: a dose
    assert [m.data for m in commands[1:]] == [fallback] * (len(commands) - 1)


def test_a_controller_starts_only_once_its_writers_have_matched_the_recorder(tmp_path):
    """With a recorder due, each writer of the loop must have matched it (its own view).

    CI lost a paced session's first decision under a rogue's flood: the recorder had matched
    the controller's decision writer, but that writer had not yet matched the recorder's
    reader (DDS matches the two ends separately), so it sent the first decision to nobody.
    Here the controller must not subscribe the measurement (its start) before a recorder reads
    each of its record topics.
    """
    import rclpy
    d = fresh_domain()
    nodes = Nodes(tmp_path, d)
    nodes.start('controller', params_file(tmp_path, graph__expect_recorder=True))
    try:
        with ros_context(d, 'pump', '/t') as (pump, ex):
            beats = heartbeats(pump, 't/controller: control')
            clock_writer(peer(pump, ex, 'patient'))
            cmd = pump.create_subscription(Float64, '/t/infusion_rate/command', lambda m: None,
                                           c.QOS_COMMAND)
            pump.create_publisher(Float64, '/t/pump/infused_volume', c.QOS_DATA)
            recorder = rclpy.create_node('recorder', namespace='/t', context=pump.context)
            ex.add_node(recorder)

            def started() -> bool:
                return any(i.node_name == 'controller' for i in
                           pump.get_subscriptions_info_by_topic('/t/patient/blood_volume'))

            assert spin_until(ex, lambda: cmd.get_publisher_count() > 0, 30), \
                nodes.log('controller')
            from std_msgs.msg import String
            topics = [('infusion_rate/command', Float64), ('controller/plan', ControllerPlan),
                      ('controller/estimate', ControllerEstimate),
                      ('controller/target_ack', String)]
            subs = [recorder.create_subscription(cls, f'/t/{topic}', lambda m: None, c.QOS_DATA)
                    for topic, cls in topics]     # all but the decision
            assert spin_until(ex, lambda: all(s.get_publisher_count() > 0 for s in subs), 30)
            # Not started, proved by a later event: three heartbeats of the controller
            # published after all four matched — its executor then ran its 20 Hz readiness
            # check for two heartbeat periods (~40 times), however loaded the machine.
            assert wait_for_heartbeats(ex, beats, 3), nodes.log('controller')
            assert not started(), 'started before its decision writer matched the recorder'
            recorder.create_subscription(ControllerDecision, '/t/controller/decision',
                                         lambda m: None, c.QOS_DATA)
            assert spin_until(ex, started, 30), nodes.log('controller')
            recorder.destroy_node()
    finally:
        nodes.stop_all()


@pytest.mark.parametrize('body, match', [
    ('/**:\n  ros__parameters:\n    patient:\n      K_per_min: -1.0\n', 'patient.K_per_min'),
    ('/**:\n  ros__parameters:\n    patient:\n      alpha: big\n', 'patient.alpha'),
    ('/**:\n  ros__parameters:\n    pump:\n      typo_ml: 3.0\n', 'pump.typo_ml'),
    ('/**:\n  ros__parameters:\n    pump:\n      u_max_ml_min: .nan\n', 'pump.u_max_ml_min'),
    ('/**:\n  ros__parameters:\n    patient: {K_per_min: -1.0\n', 'params file'),
    ('/**:\n  ros__parameters:\n    qos_overrides:\n      /clock:\n        subscription:\n'
     '          depth: 5\n', 'QoS overrides are not supported'),
])
@pytest.mark.parametrize('exe', ['patient', 'controller', 'pump'])
def test_invalid_parameter_files_give_a_clear_error(tmp_path, body, match, exe):
    f = tmp_path / 'bad.yaml'
    f.write_text(body)
    from fluid_ros.graph import spawn
    r = subprocess.run(spawn.node_command(exe, '/t', f), env=env_for(fresh_domain()),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert match in r.stderr and 'Traceback' not in r.stderr


def test_runtime_changes_only_through_the_authorised_target_topic(tmp_path):
    """No parameter can be changed while running; the target only by the configured clinician.

    Every request is answered on controller/target_ack, in order.
    """
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_msgs.msg import String
    d = fresh_domain()
    p = params_file(tmp_path, graph__target_source='clinician')
    nodes = Nodes(tmp_path, d)
    nodes.start('controller', p)
    results, diags, acks = {}, [], []
    try:
        with ros_context(d) as (node, ex):
            node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, c.QOS_DIAG)
            node.create_subscription(String, '/t/controller/target_ack',
                                     lambda m: acks.append(m.data), c.QOS_DATA)
            cli = node.create_client(SetParameters, '/t/controller/set_parameters')
            assert spin_until(ex, cli.service_is_ready, 30)

            def set_(name, value):          # refused, so a repeated call changes nothing
                v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
                return call(ex, cli, SetParameters.Request(
                    parameters=[ParamMsg(name=name, value=v)])).results[0]
            results['u_max'] = set_('pump.u_max_ml_min', 500.0)        # a safety limit
            results['target'] = set_('scenario.target_bv_ml', 12000.0)  # the finding
            import rclpy
            pubs = {}
            for who in ('rogue', 'clinician'):
                n = rclpy.create_node(who, namespace='/t', context=node.context)
                ex.add_node(n)
                pubs[who] = n.create_publisher(Float64, '/t/controller/target_request',
                                               c.QOS_DATA)
            assert spin_until(ex, lambda: all(q.get_subscription_count() for q in
                                              pubs.values()), 10)
            # settle: the controller's graph must name both writers (the refusal names the
            # rogue), which no event shows here; HOLD_S (2 s) covers a slower graph
            spin_until(ex, lambda: False, 0.5)
            for who, v in (('rogue', 5200.0), ('clinician', 12000.0),
                           ('clinician', float('nan')), ('clinician', 4800.0)):
                pubs[who].publish(Float64(data=v))
                n_acks = len(acks)
                assert spin_until(ex, lambda n=n_acks: len(acks) > n, 10), (who, v, acks)
    finally:
        nodes.stop_all()
    for r in results.values():
        assert not r.successful and 'read-only' in r.reason.lower()
    assert [a.split(' ', 1)[0] for a in acks] == ['refused'] * 3 + ['accepted'], acks
    assert acks[-1] == 'accepted 4800 mL' and '12000.0 mL: outside' in acks[1], acks
    # it refused intrusions (the parameters, the rogue): its status says so
    assert nodes.procs['controller'].returncode == c.EXIT_INTRUSION
    # the events as they happened: not the heartbeat's repeat of the period's worst one
    # (it carries the period's event count; an ERROR of the last second came after the change)
    texts = [st.message for a in diags for st in a.status if st.name == 't/controller: control'
             and 'target' in st.message and all(kv.key != 'events' for kv in st.values)]
    assert any('refused' in t and 'other than /t/clinician' in t for t in texts), texts
    assert any('12000.0 mL refused: outside the clinical range' in t for t in texts), texts
    assert any('nan mL refused' in t for t in texts), texts
    assert texts[-1] == 'target changed to 4800 mL by /t/clinician', texts


def test_a_node_that_ignores_sigint_leaves_its_stacks_before_sigterm(tmp_path):
    """Escalating past SIGINT, the launcher first sends SIGUSR1, then SIGTERM.

    A node (nodes/process.run registers faulthandler for SIGUSR1) then writes every thread's
    Python stack into its log, so a hang at shutdown says where it hung.
    """
    import signal

    from fluid_ros.graph import processes
    log = tmp_path / 'stuck.log'
    code = ('import faulthandler, signal, time\n'
            'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
            'faulthandler.register(signal.SIGUSR1, all_threads=True)\n'
            'print("ready", flush=True)\n'
            'def stuck_in_shutdown():\n'
            '    time.sleep(60)\n'               # the stimulus: a node hung at shutdown
            'stuck_in_shutdown()\n')
    with open(log, 'w') as fh:
        proc = subprocess.Popen([sys.executable, '-c', code], stdout=fh,
                                stderr=subprocess.STDOUT)
    assert wait_until(lambda: 'ready' in log.read_text(), 30.0), log.read_text()
    g = processes.Graph(tmp_path, [processes.Proc('rhc/controller', proc, log)])
    processes._stop(g, None, grace_s=0.3)
    assert proc.wait(60.0) == -signal.SIGTERM      # a failure bound only
    assert 'stuck_in_shutdown' in log.read_text()


def _run_node_process(last_words: str, exit_code: int = 0, extra: str = ''
                      ) -> subprocess.CompletedProcess:
    """``nodes.process.run`` of a node that is done at once, in a fresh process.

    ``last_words``: the body of its ``last_words()``; ``extra``: more methods (source).
    """
    code = ('import sys, time\n'
            'from rclpy.node import Node\n'
            'from rclpy.task import Future\n'
            'from fluid_ros.nodes import process\n'
            'class Quick(Node):\n'
            '    def __init__(self):\n'
            '        super().__init__("quick")\n'
            f'        self.done, self.exit_code = Future(), {exit_code}\n'
            '        self.done.set_result(True)\n'
            '    def last_words(self):\n'
            f'        {last_words}\n'
            f'{extra}'
            'sys.exit(process.run(Quick, ["quick"]))\n')
    return subprocess.run([sys.executable, '-c', code], env=env_for(fresh_domain()),
                          capture_output=True, text=True, timeout=60)


def test_last_words_come_before_rclpy_shuts_down():
    """A node's last words (a recorder's bag, a pump's stop) do not wait on rclpy's shutdown.

    Destroying a node can hang inside the middleware (seen once: a recorder in
    ``destroy_node``), so ``nodes.process.run`` says them while the context is still up; in
    a fresh process, as a node runs.
    """
    r = _run_node_process('print("last words; context up:", self.context.ok(), flush=True)',
                          exit_code=7)
    assert r.returncode == 7, r.stdout + r.stderr
    assert r.stdout.count('last words; context up: True') == 1, r.stdout + r.stderr


def test_a_dead_fork_server_is_one_clear_error(tmp_path):
    """Its preload raising (a broken install) ends the launch: status 2, one line, no node.

    Seen: multiprocessing's EOFError traceback from the launcher itself.
    """
    (tmp_path / 'boom_preload.py').write_text('raise RuntimeError("broken install")\n')
    code = ('import sys\n'
            'from fluid_ros import cli, graph\n'
            'graph.PRELOAD_MODULES += ("boom_preload",)\n'
            'sys.exit(cli.main(["launch", "--scenario", "paper", "--controllers", "pid",'
            f' "--out", {str(tmp_path / "run")!r}]))\n')
    env = env_for(fresh_domain())
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(tmp_path), env.get('PYTHONPATH')]))
    r = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert 'fluid-ros launch: error: the node fork server is gone' in r.stderr, r.stderr
    # the only traceback is the server's own, naming the failed import
    assert r.stderr.count('Traceback') >= 1 and 'broken install' in r.stderr
    assert 'unexpected EOF' not in r.stderr and 'popen_forkserver' not in r.stderr, r.stderr
    assert not list((tmp_path / 'run' / 'logs').glob('*.log'))      # no node started


def test_a_launch_into_a_recorded_directory_refuses_before_any_node(tmp_path):
    """A second launch into the same --out: status 2 at once, the first recording untouched.

    Before: every node started, the recorder refused its bag directory, and the patient
    waited for its recorder until the discovery timeout (30 s), then failed.
    """
    bag = tmp_path / 'run' / 'pid' / 'bag'
    bag.mkdir(parents=True)
    (bag / 'bag_0.mcap').write_bytes(b'first run')
    r = subprocess.run([sys.executable, '-m', 'fluid_ros.cli', 'launch', '--scenario', 'paper',
                        '--controllers', 'pid', '--out', str(tmp_path / 'run')],
                       env=env_for(fresh_domain()), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f'{bag}: holds a recording already' in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr
    assert (bag / 'bag_0.mcap').read_bytes() == b'first run'
    assert not (tmp_path / 'run' / 'logs').exists() and not (tmp_path / 'run' / 'params.yaml'
                                                             ).exists()


def test_composed_nodes_share_a_process_and_end_together():
    """``process.run`` of two nodes (the managed pump's way): one ends, both end.

    The status is the worse of the two, and each says its last words once, in the order
    the nodes were given (the pump's device stop first).
    """
    code = ('import sys\n'
            'from rclpy.node import Node\n'
            'from rclpy.task import Future\n'
            'from fluid_ros.nodes import process\n'
            'class First(Node):\n'
            '    def __init__(self):\n'
            '        super().__init__("first")\n'
            '        self.done, self.exit_code = Future(), 0\n'
            '    def last_words(self):\n'
            '        print("last words first", flush=True)\n'
            'class Second(Node):\n'
            '    def __init__(self):\n'
            '        super().__init__("second")\n'
            '        self.exit_code = 3\n'
            '        self.create_timer(0.2, lambda: self.done.set_result(True))\n'
            '        self.done = Future()\n'
            '        print("same context:", self.context is first[0].context, flush=True)\n'
            '    def last_words(self):\n'
            '        print("last words second", flush=True)\n'
            'first = []\n'
            'def make_first():\n'
            '    first.append(First())\n'
            '    return first[0]\n'
            'sys.exit(process.run((make_first, Second), ["two"]))\n')
    r = subprocess.run([sys.executable, '-c', code], env=env_for(fresh_domain()),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stdout + r.stderr
    assert 'same context: True' in r.stdout, r.stdout
    words = [line for line in r.stdout.splitlines() if line.startswith('last words')]
    assert words == ['last words first', 'last words second'], r.stdout + r.stderr


@pytest.mark.parametrize('exit_code, ends_by', [
    (0, -graph.TEARDOWN_HUNG_SIGNAL),      # a clean run: the launcher warns, does not fail
    (7, 1),                                # a failed run stays a failure
])
def test_a_hung_rclpy_shutdown_ends_the_node_with_its_stacks(exit_code, ends_by):
    """If rclpy's teardown hangs after the last words, the node ends in bounded time.

    Its log gets every thread's stack, and the last words have been said. The hang is
    simulated with a ``destroy_node`` that never returns; the process must end by the
    teardown signal after a clean run and with status 1 after a failed one.
    """
    # the stimulus: a teardown that hangs for 120 s; _run_node_process's 60 s timeout is
    # the failure bound, so ending at all is ending by the signal, not by the sleep's end
    r = _run_node_process('print("last words said", flush=True)', exit_code=exit_code,
                          extra='    def destroy_node(self):\n        time.sleep(120)\n')
    assert r.returncode == ends_by, r.stdout + r.stderr
    assert 'last words said' in r.stdout
    assert 'destroy_node' in r.stderr        # faulthandler's dump says where it hung


def test_the_launcher_warns_of_a_hung_teardown_and_fails_a_failed_node(tmp_path):
    """``outcome.failures`` / ``warnings`` read the exit status of each node process."""
    from fluid_ros.graph import outcome, processes

    class Done:
        def __init__(self, rc):
            self.returncode = rc

        def poll(self):
            return self.returncode

    Proc = processes.Proc
    g = processes.Graph(tmp_path, [Proc('rhc/recorder', Done(-graph.TEARDOWN_HUNG_SIGNAL),
                                        tmp_path / 'a.log'),
                                   Proc('rhc/pump', Done(1), tmp_path / 'b.log'),
                                   Proc('rhc/patient', Done(0), tmp_path / 'c.log')])
    assert [f.split(':')[0] for f in outcome.failures(g)] == ['rhc/pump']
    assert [w.split(':')[0] for w in outcome.warnings(g)] == ['rhc/recorder']
