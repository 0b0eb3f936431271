"""The loop's start-up/shutdown state machine (graph/startup.py) and the launcher driving it.

The machine takes its time as an argument, so its deadlines are driven here without
waiting; the launcher's loop (``launcher.wait_for_loops``) is driven with stand-in
processes and a scripted monitor, no ROS. The table in msg_docs/architecture.md is read
back and compared with the code's (a parser of the markdown, not the code's own helper).
"""

from __future__ import annotations

import re
import signal
from pathlib import Path

import pytest

from fluid_ros.graph import launcher, processes, startup
from fluid_ros.graph.startup import Event, LoopMachine, Report, State

ROOT = Path(__file__).resolve().parents[1]
DL = startup.Deadlines(starting_s=60.0, connecting_s=60.0, step_s=45.0)


def run(events: list[tuple[float, Event]], start: float = 0.0) -> LoopMachine:
    """A machine fed ``events`` at their times, polled (deadlines) before each."""
    m = LoopMachine('rhc', DL, start)
    for t, ev in events:
        m.poll(t)
        if ev is not Event.DEADLINE:
            m.handle(ev, t)
    return m


def test_a_clean_session_goes_through_every_start_up_state_to_done():
    m = LoopMachine('rhc', DL, 0.0)
    seen = [m.state]
    for t, ev in [(1, Event.PUMP_ACTIVE), (2, Event.STEP), (3, Event.STEP),
                  (4, Event.SESSION_END), (5, Event.PATIENT_DONE), (6, Event.BAG_CLOSED)]:
        if m.handle(ev, t) is not None:
            seen.append(m.state)
    assert seen == [State.STARTING, State.CONNECTING, State.RUNNING, State.ENDED,
                    State.DRAINING, State.DONE]
    assert m.done and m.reasons == [] and m.steps == 2


def test_a_pump_that_never_activates_fails_the_loop_at_the_starting_deadline():
    m = run([(59.0, Event.DEADLINE)])
    assert m.state is State.STARTING                     # not yet past 60 s
    assert m.poll(60.5) is State.FAILING
    assert m.reasons == ['the pump never became active']
    m.handle(Event.BAG_CLOSED, 61.0)
    assert m.state is State.FAILED


def test_a_missing_recorder_keeps_the_loop_connecting_until_its_deadline():
    # the pump came up, but the readiness chain never completes: no step ever comes
    m = run([(1.0, Event.PUMP_ACTIVE), (60.9, Event.DEADLINE)])
    assert m.state is State.CONNECTING
    assert m.poll(61.1) is State.FAILING
    assert 'never started' in m.reasons[0] and 'recorder' in m.reasons[0]


def test_a_lost_response_fails_a_running_loop_at_the_step_deadline():
    m = run([(1.0, Event.PUMP_ACTIVE), (2.0, Event.STEP), (40.0, Event.STEP)])
    assert m.poll(84.9) is None           # each step re-arms the deadline: 40 + 45
    assert m.poll(85.1) is State.FAILING
    assert m.reasons == ['the loop stopped stepping (a lost response?)']


def test_a_dead_controller_waits_for_the_safe_state_before_the_loop_is_stopped():
    m = run([(1.0, Event.PUMP_ACTIVE), (2.0, Event.STEP)])
    assert m.handle(Event.CONTROLLER_FAILED, 3.0, 'rhc/controller: exit status 3') \
        is State.SAFING
    assert m.handle(Event.SAFE_STATE, 3.4) is State.SAFE
    assert m.poll(3.4 + DL.safe_s / 2) is None          # its report is being recorded
    assert m.poll(3.5 + DL.safe_s) is State.FAILING
    assert m.reasons == ['rhc/controller: exit status 3']


def test_no_safe_state_report_is_a_failure_reason_of_its_own():
    m = run([(1.0, Event.PUMP_ACTIVE), (2.0, Event.STEP)])
    m.handle(Event.CONTROLLER_FAILED, 3.0, 'rhc/controller: exit status 3')
    assert m.poll(3.0 + DL.safing_s + 0.1) is State.FAILING
    assert m.reasons[1].startswith('no safe-state report')


@pytest.mark.parametrize('state_events', [[], [Event.PUMP_ACTIVE],
                                          [Event.PUMP_ACTIVE, Event.STEP]])
def test_a_node_that_fails_in_any_live_state_fails_the_loop(state_events):
    m = run([(1.0, e) for e in state_events])
    assert m.handle(Event.NODE_FAILED, 2.0, 'rhc/pump: exit status 3') is State.FAILING
    assert m.handle(Event.BAG_CLOSED, 3.0) is State.FAILED
    assert m.reasons == ['rhc/pump: exit status 3']


def test_events_the_table_does_not_list_change_nothing_but_are_kept():
    m = run([(1.0, Event.PUMP_ACTIVE), (2.0, Event.STEP), (3.0, Event.PATIENT_DONE)])
    assert m.state is State.DRAINING
    assert m.handle(Event.STEP, 3.1) is None and m.handle(Event.NODE_FAILED, 3.2) is None
    assert m.state is State.DRAINING and m.history[-1] == (State.DRAINING, Event.NODE_FAILED,
                                                            State.DRAINING)
    m.handle(Event.BAG_CLOSED, 4.0)
    assert m.state is State.DONE and m.handle(Event.ABORT, 5.0) is None    # terminal


def test_the_architecture_doc_holds_the_transition_table_the_code_runs():
    text = (ROOT / 'msg_docs' / 'architecture.md').read_text(encoding='utf-8')
    section = text.split('## Start-up and shutdown', 1)[1].split('\n### ', 1)[0]
    doc: dict[tuple[str, str], str] = {}
    for row in re.findall(r'^\| `(\w+)` \| (.+?) \| `(\w+)` \|', section, flags=re.M):
        for ev in re.findall(r'`([a-z ]+)`', row[1]):
            doc[(row[0], ev)] = row[2]
    code = {(s.name, e.value): n.name for (s, e), n in startup.TRANSITIONS.items()}
    assert doc == code


# ----- the launcher's loop, driven by stand-ins -----
class FakePopen:
    """A node process that ends when told (``end``) or signalled."""

    def __init__(self) -> None:
        self.returncode: int | None = None
        self.pid = 0

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int | None:
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:
            self.returncode = 0 if sig == signal.SIGINT else -sig


class Script:
    """A monitor that hands over scripted reports, a batch per call, then acts."""

    def __init__(self, steps: list) -> None:
        self.steps = list(steps)

    def reports(self) -> list[Report]:
        if not self.steps:
            return []
        step = self.steps.pop(0)
        return step() if callable(step) else step


def fake_graph(tmp_path: Path) -> tuple[processes.Graph, dict[str, FakePopen]]:
    g = processes.Graph(tmp_path)
    procs = {}
    for role in ('recorder', 'patient', 'pump', 'controller'):
        procs[role] = FakePopen()
        g.procs.append(processes.Proc(f'rhc/{role}', procs[role], tmp_path / f'{role}.log'))
    return g, procs


PARAMS = {'graph.mode': 'lockstep', 'graph.handshake_timeout_s': 15.0,
          'graph.discovery_timeout_s': 30.0, 'supervisor.activate_timeout_s': 30.0,
          'scenario.control_period_min': 1.0, 'graph.real_time_factor': 1.0,
          'scenario.duration_min': 60.0}


def test_the_launcher_drains_a_finished_loop_and_returns_once_its_bag_is_closed(tmp_path):
    g, procs = fake_graph(tmp_path)

    def patient_leaves() -> list[Report]:
        procs['patient'].returncode = 0
        return [Report('rhc', Event.SESSION_END, 'patient', 0, 'exit code 0')]

    script = Script([[Report('rhc', Event.PUMP_ACTIVE, 'supervisor', 0, 'pump active')],
                     [Report('rhc', Event.STEP, 'patient', 0, '', {'t_min': 0.0})],
                     patient_leaves])
    machines = launcher.wait_for_loops(g, PARAMS, script)
    assert machines['rhc'].state is State.DONE
    processes.stop(g)
    assert all(p.returncode is not None for p in procs.values())


def test_a_pump_that_fails_to_activate_fails_its_loop_with_the_pumps_last_error(tmp_path):
    g, procs = fake_graph(tmp_path)

    def supervisor_gives_up() -> list[Report]:
        procs['pump'].returncode = 3
        return [Report('rhc', None, 'supervisor', 2, 'pump not active after 30 s')]

    machines = launcher.wait_for_loops(g, PARAMS, Script([supervisor_gives_up]))
    m = machines['rhc']
    assert m.state is State.FAILED
    assert m.reasons == ['rhc/pump: exit status 3 (error: supervisor: pump not active '
                         'after 30 s)']
    processes.stop(g)


def test_the_launcher_fails_a_loop_that_stops_stepping_at_its_deadline(tmp_path):
    g, procs = fake_graph(tmp_path)
    script = Script([[Report('rhc', Event.PUMP_ACTIVE, 'supervisor', 0, 'pump active')],
                     [Report('rhc', Event.STEP, 'patient', 0, '', {'t_min': 0.0})]])
    # no further step ever comes: a lost response that no node's own timeout caught
    short = startup.Deadlines(starting_s=60.0, connecting_s=60.0, step_s=0.05)
    machines = launcher.wait_for_loops(g, PARAMS, script, deadlines=short)
    m = machines['rhc']
    assert m.state is State.FAILED and m.reasons == [startup.DEADLINE_REASONS[State.RUNNING]]
    assert procs['pump'].returncode == 0 and procs['recorder'].returncode == 0   # stopped


# ----- through a real graph: the nodes' own failures reach the machine -----
def launch_failing(tmp_path: Path, break_it, **overrides: object) -> LoopMachine:
    """One PID loop launched (exec) and broken by ``break_it(g)``; its machine at the end."""
    from rosutil import env_for, fresh_domain

    from fluid_ros.nodes.monitor import Monitor
    from fluid_ros.run import schema
    env = env_for(fresh_domain())
    params = schema.validate({'graph.discovery_timeout_s': 5.0, **overrides})
    with Monitor(['pid'], env) as monitor:
        g = launcher.start(params, ['pid'], tmp_path, env, spawn='exec')
        try:
            break_it(g)
            machines = launcher.wait_for_loops(g, params, monitor)
        finally:
            processes.stop(g)
    return machines['pid']


def test_a_loop_whose_recorder_is_missing_fails_naming_it(tmp_path):
    def kill_recorder(g: processes.Graph) -> None:
        [rec] = [p for p in g.procs if p.role == 'recorder']
        rec.popen.send_signal(signal.SIGKILL)      # before its interpreter is even up

    m = launch_failing(tmp_path, kill_recorder)
    assert m.state is State.FAILED
    assert m.reasons[0].startswith('pid/patient: exit status 3'), m.reasons
    # the patient's own words: its recorder (and the controller, which waits for the
    # recorder's readers before it reads) never matched
    assert re.search(r'error: patient: peers not found: .*its recorder', m.reasons[0]), \
        m.reasons
    assert (State.STARTING, Event.PUMP_ACTIVE, State.CONNECTING) in m.history  # the pump was up


def test_a_pump_that_cannot_activate_fails_its_loop_from_starting(tmp_path):
    m = launch_failing(tmp_path, lambda g: None, **{
        'pump.backend': 'serial', 'graph.mode': 'paced', 'graph.real_time_factor': 1.0,
        'pump.port': str(tmp_path / 'no-such-device')})
    assert m.state is State.FAILED
    assert m.history[0][0] is State.STARTING and m.history[0][2] is State.FAILING, m.history
    # the pump's own words: from /diagnostics if the monitor heard them before the pump
    # exited, else from the first ERROR line of its log
    assert m.reasons[0].startswith('pid/pump: exit status 3 (error: pump: cannot configure '
                                   'the serial pump'), m.reasons
    assert 'no-such-device' in m.reasons[0]


def test_the_monitor_reads_the_supervisors_and_the_pumps_words_as_events():
    from fluid_ros.nodes.monitor import classify
    assert classify('supervisor', 0, 'pump active') is Event.PUMP_ACTIVE
    assert classify('supervisor', 2, 'pump not active after 30 s') is None
    assert classify('pump', 2, 'safe state: controller liveliness lost (lease 0.5 s)') \
        is Event.SAFE_STATE
    assert classify('pump', 1, 'stop requested: pump stopped, commands ignored') \
        is Event.SAFE_STATE
    assert classify('pump', 0, 'session ended at t=60 min: pump stopped') is None   # OK
    assert classify('controller', 2, 'safe state') is None      # only the pump's own words


def test_a_failed_nodes_first_logged_error_is_read_in_rclpys_console_format(tmp_path):
    from fluid_ros.graph import outcome
    log = tmp_path / 'pump.log'
    # rcutils' default console format: [{severity}] [{time}] [{name}]: {message}
    log.write_text('health pump 0 inactive\n'
                   '[WARN] [1797881658.1] [pid.pump]: a warning\n'
                   '[ERROR] [1797881658.125494279] [pid.pump]: cannot configure: no port\n'
                   '[ERROR] [1797881658.126427318] [pid.supervisor]: pump refused\n')
    assert outcome.first_error(log) == 'pump: cannot configure: no port'
    assert outcome.first_error(tmp_path / 'absent.log') is None


def test_the_monitor_takes_a_loops_events_only_from_the_nodes_that_may_make_them():
    """A stranger's `pump active` and session end are refused; the patient's step is taken."""
    import time as _time

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rosutil import env_for, fresh_domain, ros_context

    from fluid_ros.nodes import common as c
    from fluid_ros.nodes.monitor import QOS_STEPS, Monitor
    from fluid_ros_interfaces.msg import PatientStep, SessionEnd
    d = fresh_domain()
    with Monitor(['rhc'], env_for(d)) as mon, \
            ros_context(d, 'rogue') as (rogue, rex), \
            ros_context(d, 'patient', '/rhc') as (patient, pex):
        diag = rogue.create_publisher(DiagnosticArray, '/diagnostics', c.QOS_DIAG)
        end = rogue.create_publisher(SessionEnd, '/rhc/patient/session_end', c.QOS_DATA)
        step = patient.create_publisher(PatientStep, '/rhc/patient/step', QOS_STEPS)
        got: list[Report] = []
        give_up = _time.monotonic() + 60.0        # a failure guard, not a threshold
        while not (mon.node.refused['/diagnostics'] and
                   mon.node.refused['/rhc/patient/session_end'] and
                   any(r.event is Event.STEP for r in got)):
            assert _time.monotonic() < give_up, (mon.node.refused, got)
            diag.publish(DiagnosticArray(status=[DiagnosticStatus(
                level=DiagnosticStatus.OK, name='rhc/supervisor: pump lifecycle',
                message='pump active')]))
            end.publish(SessionEnd(t_min=1.0))
            step.publish(PatientStep(t_min=0.0, true_bv_ml=4000.0))
            for ex in (rex, pex):
                ex.spin_once(timeout_sec=0.05)
            got += mon.reports()
    assert {r.event for r in got} == {Event.STEP}, got
