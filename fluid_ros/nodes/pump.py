"""``pump``: the pump-actuator driver, a managed (lifecycle) node and the last line of defence.

Lifecycle (driven by the loop's ``supervisor``, in this process, and by nobody else: the
pump has no public lifecycle interface; its ``~/change_state`` refuses every request as an
intrusion, ``~/get_state`` answers honestly):

* configure: build the backend named by the declared ``pump.backend`` (serial: open the
  port, set the syringe diameter, arm the device's own watchdog, STP). A missing device
  fails the transition and the process exits 3 — never a silent simulated pump.
* activate: accept commands (serial: only if the device answers). Releases and re-takes
  the command lock (``authority.CommandAuthority``).
* deactivate: STP, report 0, ignore commands. A device fault deactivates the pump
  itself; only a new ``activate`` resumes it, never the next message. In lockstep the
  patient's clock waits meanwhile: the controller's command of the period is kept and run
  at the activation (paced, it is dropped: its time has passed). A simulated device
  raises such a fault at ``pump.fault_times_min`` (session time).
* cleanup / shutdown / error: STP and close.

A command is executed only if it comes from the locked writer of ``pump.command_source``
with a rising DDS sequence number (``guarded.GuardedInput``); anything else is ignored as
an intrusion. Sim time is the patient's only (``guarded.Guarded``); a reading that fails
its checks puts the pump in its safe state, and paced delivery is never credited for more
sim time than the wall time that passed allows (``sim_clock.credit_min``).

Session end (the patient's ``patient/session_end``, from the loop's patient only): the pump
stops at once, in this node (serial: STP, then the device's dispensed volume is read), and
reports 0 and its last ``pump/infused_volume``; it then refuses commands and activation for
the rest of the run. If that volume differs from the session's (the record's ``infused_ml``)
by more than ``accounting.session_volume_tolerance_ml``, an ERROR names both
and the process's status is 3, so the launch fails.

Several sessions (``graph.sessions_file``, run/sessions.py): the patient's ``session/start``
of the next session (from the loop's patient only; held until the last session's end is
in) resets the pump for it: new volume accounting (the cap is per session), a new simulated
device seeded by the session's ``sensor.seed``, the watchdog re-armed, commands accepted
again. The pump answers ``pump/session_ready`` once it is active and listening; a pump that
is not active (a fault, a stop) does not, and the patient's handshake fails the run.

Stop (anyone, always: stopping is safe): a ``std_msgs/String`` on ``pump/stop`` (the reason)
stops the pump for the rest of the run, reports 0 and ends the process with status 3, so
the launch fails; SIGINT/SIGTERM stop it too. Nothing outside the process starts it.
It then passes ``pump.PumpSafety`` (NaN/inf/negative → safe rate; clamped to
[u_min, u_max]; floored to the resolution; volume cap). The safe state
(``pump.safe_rate_ml_min``) is entered when the command watchdog trips
(``factory.command_watchdog``: control periods of sim time, a wall ceiling) or the
controller's liveliness lease (graph.COMMAND_LEASE_S) runs out; the next valid command
from the locked controller resumes.

Accounting (``pump.accounting.VolumeAccount``): lockstep — per control period of sim time
(a second rate in the same period replaces the first); paced — the delivered rate
integrated over sim time; serial — the device's own dispensed volume. Which command runs
when (it waits for its period's clock, or for the activation) is
``sim_clock.HeldCommands``.

Process: ``ros2 run fluid_ros pump`` runs the pump with its supervisor (:func:`main`): two
nodes, one process, the only one that may drive the pump's lifecycle.
"""
# Over 300 lines: lifecycle, commands, watchdog, sessions act on one device state.

from __future__ import annotations

import time
from typing import Any

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future
from std_msgs.msg import Float64, String

from fluid_ros import graph
from fluid_ros.graph import COMMAND_LEASE_S
from fluid_ros.io import record_schema
from fluid_ros.nodes import common as c
from fluid_ros.nodes import guarded, process
from fluid_ros.nodes.base import FluidNode
from fluid_ros.nodes.guarded import GuardedInput
from fluid_ros.nodes.supervisor import SupervisorNode
from fluid_ros.pump import ne1000 as ne
from fluid_ros.pump.accounting import VolumeAccount, session_volume_tolerance_ml
from fluid_ros.pump.authority import controller_alive
from fluid_ros.pump.profiles import PeriodDevice
from fluid_ros.pump.safety import PumpBackend, PumpSafety, SimulatedPumpBackend
from fluid_ros.pump.sim_clock import HeldCommands
from fluid_ros.run import factory, schema
from fluid_ros_interfaces.msg import SessionEnd

LIVELINESS_LOST = f'controller liveliness lost (lease {COMMAND_LEASE_S} s)'
# A loss must persist this long [s, steady clock] before the pump acts on it: a starved but
# live controller's lease can lapse and come back within tens of ms (seen on a loaded
# 2-core machine), while a dead one never comes back. Lease + this stays under 1 s.
LIVELINESS_CONFIRM_S = 0.2
# How long a command from a writer the graph has not named yet is held for its verdict
# (guarded.GuardedInput). Paced, at most one control period of wall time as well: a held
# command is never older than the controller's next one.
COMMAND_HOLD_S = guarded.HOLD_S
STOP = graph.PUMP_STOP              # anyone may stop the pump (std_msgs/String: the reason)
STOP_LINGER_S = 0.5                 # after a stop: the 0 report leaves before the process ends
OK_, FAIL = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class PumpNode(FluidNode, LifecycleNode):
    """Pump driver over a simulated or NE-1000 serial backend."""

    task = 'safety'

    def __init__(self) -> None:
        super().__init__('pump', ('scenario', 'pump', 'graph', 'sensor'),
                         enable_communication_interface=False)
        p = self.params
        if p['pump.backend'] == 'serial':
            self.hardware_id = p['pump.port']       # diagnostic_updater: the device
        self.limits = factory.pump_limits(p)
        self.watchdog = factory.command_watchdog(p)
        self.h_min = p['scenario.control_period_min']
        self.lockstep = p['graph.mode'] == 'lockstep'
        self.serial = p['pump.backend'] == 'serial'
        self.backend: PumpBackend | None = None
        self.rate = self.commanded_rate = 0.0   # told the backend; last valid command [mL/min]
        self.liveliness_lost_at: float | None = None   # steady time of an unconfirmed loss
        self.alive_count = 0                # the command reader's alive writers (DDS)
        self.safe_reason: str | None = None  # set while in the safe state
        self.stopped: str | None = None     # why the pump was stopped for good (pump/stop)
        self.session_over: str | None = None    # set once the patient ended the session
        self.active, self.commanded_once, self.faults = False, False, 0
        self.commands: GuardedInput | None = None     # once active and the patient matched
        self.held = HeldCommands(self.lockstep)
        self.done, self.exit_code = Future(), 0
        self._last_report = time.monotonic()
        self.account = VolumeAccount(     # its device (lockstep, pump.profile): on configure
            PumpSafety(self.limits), 'serial' if self.serial else p['graph.mode'], self.h_min,
            p['graph.real_time_factor'], sim_s=self.sim_s(), wall_s=self._last_report)
        self.pub_rate = self.create_publisher(Float64, c.DELIVERED, c.QOS_DATA)
        self.pub_vol = self.create_publisher(Float64, c.INFUSED, c.QOS_DATA)
        self.listen_for_sessions()
        self.arm_faults(0)
        self.create_subscription(String, STOP, self.on_stop, c.QOS_DATA)
        self.session_end = GuardedInput(self, SessionEnd, c.SESSION_END, graph.PATIENT,
                                        self.on_session_end, c.QOS_DATA, 'session authority')
        # the lifecycle's services, closed to the domain: a request is refused as an intrusion
        self.create_service(ChangeState, '~/change_state', self.on_change_state)
        self.create_service(GetState, '~/get_state', self.on_get_state)
        self.steady_timer(0.05, self.tick)
        if self.serial:
            self.steady_timer(p['pump.poll_period_s'], self.poll)

    @property
    def safety(self) -> PumpSafety:
        """The session's limits and volume cap: the one its volume account holds."""
        return self.account.safety

    def health(self) -> tuple[bytes, str, dict]:
        values = {'rate_ml_min': f'{self.rate:g}', 'faults': self.faults,
                  # a pump whose sim clock does not advance shows it here (/diagnostics)
                  'sim_t_s': f'{self.sim_s():g}',
                  'clock_readings': self.clock_readings}
        if self.safe_reason is not None:
            return c.ERROR, f'safe state: {self.safe_reason}', values
        if self.session_over is not None:
            return c.OK, f'{self.session_over}: stopped', values
        return c.OK, 'active' if self.active else 'inactive', values

    # ----- lifecycle (the supervisor's, in this process) -----
    def lifecycle_state(self) -> int:
        """The current lifecycle state id (lifecycle_msgs/State)."""
        return self._state_machine.current_state[0]

    def on_change_state(self, req: ChangeState.Request,
                        res: ChangeState.Response) -> ChangeState.Response:
        """A lifecycle transition requested over the domain: refused as an intrusion.

        Only the supervisor, in this process, drives the pump; pump/stop stops it.
        """
        t = req.transition
        label = t.label or next((k[len('TRANSITION_'):].lower() for k in dir(Transition)
                                 if k.startswith('TRANSITION_') and getattr(Transition, k) == t.id
                                 and not k.startswith('TRANSITION_ON_')), str(t.id))
        self.intrusion(f'lifecycle transition {label!r} requested over the domain '
                       f"(only the loop's supervisor drives the pump; to stop it: {STOP})")
        res.success = False
        return res

    def on_get_state(self, req: GetState.Request, res: GetState.Response) -> GetState.Response:
        sid, label = self._state_machine.current_state
        res.current_state = State(id=sid, label=label)
        return res

    def on_stop(self, msg: String, info: dict[str, Any]) -> None:
        """An operator's stop: obeyed from anyone (stopping is safe); the run then fails."""
        if self.stopped is not None:
            return
        who = guarded.writer_name(self, STOP, guarded.sender(info)[0])
        self.stopped = f'stopped by {who}: {msg.data[:200]!r}'
        self.halt(self.stopped, level=c.ERROR)
        if self.lifecycle_state() == State.PRIMARY_STATE_ACTIVE:
            self.trigger_deactivate()
        self.exit_code = max(self.exit_code, c.EXIT_FAULT)
        self.steady_timer(STOP_LINGER_S,
                          lambda: self.done.done() or self.done.set_result(False))

    def on_session_end(self, msg: SessionEnd, gid: bytes | None) -> None:
        """The patient ended the session: stop now, read the device, compare the volumes."""
        if self.session_over is not None:
            return
        try:
            rec = record_schema.parse_record(msg, record_schema.END_FIELDS)
        except ValueError as exc:
            self.diagnose(c.ERROR, f'malformed session end ({exc}): stopping all the same')
            rec = {}
        self.session_over = f"session ended at t={rec.get('t_min', float('nan')):g} min"
        if self.backend is not None and not self.lockstep and not self.serial:
            self.integrate()            # the volume delivered up to the stop
        self.halt(self.session_over, level=c.OK, report=False)
        device_ml = self.read_volume()
        self.publish_report(0.0)        # the last pump/infused_volume: the device's
        session_ml = rec.get('infused_ml')
        if session_ml is None or device_ml is None:
            return
        # the device may differ from the session by the stated accuracy plus the slack
        tol = session_volume_tolerance_ml(device_ml, session_ml,
                                          self.params['pump.stated_accuracy'])
        if abs(device_ml - session_ml) > tol:
            self.diagnose(c.ERROR, f'volume mismatch: the pump delivered {device_ml:.3f} mL, '
                          f'the session recorded {session_ml:.3f} mL (tolerance {tol:.3f} mL: '
                          'pump.stated_accuracy × volume + slack)')
            self.exit_code = max(self.exit_code, c.EXIT_FAULT)
        else:
            self.get_logger().info(f'session volume: pump {device_ml:.3f} mL, session '
                                   f'{session_ml:.3f} mL (tolerance {tol:.3f} mL)')
        if self.next_start is not None:     # the next session's start came in first
            self.begin_session()

    def listen_for_sessions(self) -> None:
        """Several sessions: the patient's starts (held while a session runs), our ready."""
        self.multi = bool(self.params['graph.sessions_file'])
        self.session_no, self.next_start, self.ready_due = -1, None, False
        if self.multi:
            self.pub_ready = self.create_publisher(Float64, graph.PUMP_READY, c.QOS_DATA)
            self.starts = GuardedInput(self, String, graph.SESSION_START, graph.PATIENT,
                                       self.on_session_start, c.QOS_DATA, 'session authority')

    def on_session_start(self, msg: String, gid: bytes | None) -> None:
        """The next session's start: applied once the running session has ended."""
        start = self.session_start(msg.data, self.session_no + 1)
        if start is None:
            return
        self.next_start = start
        if self.session_no < 0 or self.session_over is not None:
            self.begin_session()

    def begin_session(self) -> None:
        """Reset for the held session start: accounting, device, watchdog; then ready."""
        start, self.next_start = self.next_start, None
        self.session_no = start.session
        # the volume cap is per session: a new PumpSafety
        device = PeriodDevice(factory.pump_device(start.params)) \
            if schema.simulated_device(start.params) else None
        self.account.new_session(PumpSafety(self.limits), device)
        self.watchdog = factory.command_watchdog(self.params)
        self.held = HeldCommands(self.lockstep)
        self.arm_faults(round(start.t0_min / self.h_min))
        self.commanded_once, self.safe_reason, self.session_over = False, None, None
        if self.lifecycle_state() == State.PRIMARY_STATE_ACTIVE and self.stopped is None \
                and self.backend is not None:
            self.active = True
        self.ready_due = True                 # answered once listening (maybe_ready)
        self.maybe_ready()

    def maybe_ready(self) -> None:
        """Answer the held session start once active and listening for commands."""
        if self.ready_due and self.active and self.commands is not None:
            self.ready_due = False
            self.pub_ready.publish(Float64(data=float(self.session_no)))

    def read_volume(self) -> float | None:
        """The volume delivered so far [mL]: serial, the device's own (DIS); None if unread."""
        if self.serial and self.backend is not None:
            try:
                self.account.device_reading(self.backend.read_volume_ml())
            except ne.ProtocolError as exc:       # the session's volume is unverified
                self.diagnose(c.ERROR, f'cannot read the volume after the stop: {exc}')
                self.exit_code = max(self.exit_code, c.EXIT_FAULT)
                return None
        return self.safety.infused_ml

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.params
        if not self.serial:
            self.backend = SimulatedPumpBackend(p['pump.response_lag_s'])
            # the simulated device (pump/profiles.py), seeded by sensor.seed (one seed per
            # session), delivering once per period of sim time; None: the ideal pump
            self.account.device = (PeriodDevice(factory.pump_device(p))
                                   if schema.simulated_device(p) else None)
            return OK_
        from fluid_ros.pump.serial_backend import SerialPumpBackend
        self.backend = SerialPumpBackend(
            p['pump.port'], p['pump.baud'], p['pump.reply_timeout_s'],
            p['pump.syringe_diameter_mm'], p['pump.device_safe_mode_s'],
            p['pump.u_max_ml_min'], delivery_tolerance=p['pump.delivery_tolerance'],
            window_s=3.0 * p['pump.poll_period_s'],        # rate = volume slope over 3 polls
            time_scale=p['pump.device_time_scale'])
        try:
            self.backend.open()
        except ne.ProtocolError as exc:
            self.diagnose(c.ERROR, f'cannot configure the serial pump on {p["pump.port"]!r}: '
                          f'{exc}; refusing to start', fault=exc.kind)
            self.backend = None
            self.exit_code = c.EXIT_FAULT
            self.steady_timer(0.3, lambda: self.done.done() or self.done.set_result(False))
            return FAIL
        return OK_

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.backend is None or self.stopped is not None or self.session_over is not None:
            return FAIL
        if self.serial:
            try:
                if not self.backend.is_open:
                    self.backend.open()         # after an unplug: reopen, re-configure, STP
                self.backend.poll()
            except ne.ProtocolError as exc:
                self.diagnose(c.WARN, f'activate refused: pump not healthy ({exc})')
                return FAIL
        if self.commands is not None:
            self.commands.release()
        self.watchdog = factory.command_watchdog(self.params)
        self.commanded_once, self.safe_reason, self.active = False, None, True
        self.liveliness_lost_at = None
        who = f"{self.get_namespace().rstrip('/')}/{self.params['pump.command_source']}"
        self.diagnose(c.OK, f'active: obeying {who} only')
        for msg in self.held.activated():     # lockstep: the period's command, now
            self.execute(msg)
        return OK_

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.halt('deactivated')
        return OK_

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.halt('cleaned up')
        self.last_words()
        self.backend = None
        return OK_

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self.on_cleanup(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self.on_cleanup(state)

    def halt(self, why: str, level: bytes = c.WARN, report: bool = True) -> None:
        """Stop delivering and ignore commands until the next activation (and report 0)."""
        self.active = False
        self.held.halted()                  # so do the commands waiting for their clock
        if self.commands is not None:
            self.commands.release()         # a pending command dies with the activation
        if self.backend is not None:
            try:
                self.backend.set_rate(0.0, self.sim_s())
            except ne.ProtocolError:
                self.backend.stop()
        self.rate = 0.0
        if report:
            self.publish_report(0.0)
        until = 'for the rest of the run' if self.stopped or (
            self.session_over and not self.multi) else \
            'until the next session' if self.session_over else 'until activated'
        self.diagnose(level, f'{why}: pump stopped, commands ignored {until}')

    # ----- helpers -----
    def sim_s(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

    def period(self) -> int:
        """lockstep: the control period the sim clock (the patient's) is in."""
        return int(round(self.sim_s() / (60.0 * self.h_min)))

    def publish_report(self, delivered: float) -> None:
        self.pub_vol.publish(Float64(data=self.safety.infused_ml))
        self.pub_rate.publish(Float64(data=delivered))
        self._last_report = time.monotonic()

    def apply(self, rate: float) -> None:
        """Run at ``rate`` (already limited) and, unless the device reports itself, report."""
        if self.backend is None:
            return
        if not self.lockstep and not self.serial:
            self.integrate()
        try:
            self.backend.set_rate(rate, self.sim_s())
        except ne.ProtocolError as exc:
            self.on_fault(exc)
            return
        self.rate = rate
        if not self.serial:
            delivered = self.backend.delivered_rate(self.sim_s())
            if self.lockstep:
                delivered = self.account_period(delivered)
            self.publish_report(delivered)

    def account_period(self, rate: float) -> float:
        """lockstep: this period at ``rate`` (through the device, if any); what it delivered."""
        self.held.account(self.period())
        try:
            dl = self.account.period(self.period(), rate)
        except c.ParameterError as exc:     # sim time ran backwards: not ours to fix
            self.diagnose(c.ERROR, f'volume accounting: {exc}')
            return rate
        for e in dl.events:
            self.diagnose(c.WARN, f'device: {e}', set_rate_ml_min=dl.set_rate_ml_min,
                          delivered_ml_min=dl.delivered_ml_min)
        return dl.delivered_ml_min

    def integrate(self) -> None:
        """paced, simulated: account the volume delivered since the last call (sim time).

        Never for more sim time than the wall time that passed allows (sim_clock.credit_min):
        a clock that jumps is not a volume.
        """
        now = self.sim_s()
        self.account.integrate(self.backend.delivered_rate(now), now, time.monotonic())

    def clock_refused(self, why: str) -> None:
        """The patient's clock failed its checks: an alarm naming the clock, the safe state."""
        super().clock_refused(why)
        if self.active:
            self.enter_safe_state(f'clock refused ({why})')

    def enter_safe_state(self, why: str) -> None:
        safe = self.safety.cap_rate(self.limits.safe_rate_ml_min, self.h_min,
                                    self.period() if self.lockstep else None)
        if self.safe_reason is None:
            self.safe_reason = why
            self.diagnose(c.ERROR, f'{why}: safe state {safe:g} mL/min',
                          silence_s=f'{self.watchdog.silence_s:.3f}')
            self.apply(safe)
        elif self.lockstep:
            self.apply(safe)                     # keep the patient's clock going

    # ----- commands -----
    def on_command(self, msg: Float64, gid: bytes | None) -> None:
        """A command of the locked controller (guarded.GuardedInput); lockstep: with its clock."""
        may_activate = self.stopped is None and self.session_over is None
        for m in self.held.offer(msg, self.period(), time.monotonic(), self.active,
                                 may_activate):
            self.execute(m)

    def _on_clock(self, msg: Any, gid: bytes | None) -> None:
        """A reading of the patient's clock (guarded.Guarded), then the commands it releases."""
        super()._on_clock(msg, gid)
        for m in self.held.clock(self.period()):
            self.execute(m)

    def arm_faults(self, period0: int) -> None:
        """The simulated device's alarms of a session starting at period ``period0``."""
        self.period0 = period0
        self.alarms = sorted(self.params['pump.fault_times_min'])

    def alarm_due(self) -> bool:
        """lockstep, simulated: a ``pump.fault_times_min`` alarm in this period (then raised)."""
        t = (self.period() - self.period0) * self.h_min
        if not (self.alarms and t >= self.alarms[0] - 1e-9):
            return False
        self.alarms.pop(0)
        self.on_fault(ne.ProtocolError('alarm', f'simulated device alarm at t={t:g} min '
                                                '(pump.fault_times_min)'))
        return True

    def execute(self, msg: Float64) -> None:
        """One command through the safety limits, run and reported."""
        if self.lockstep and self.alarm_due():
            return
        acc = self.safety.accept(msg.data, self.h_min, self.period() if self.lockstep else None)
        if acc.rejected:
            self.diagnose(c.WARN, f'{acc.reason}; safe rate {acc.rate_ml_min:g} mL/min',
                          command=repr(msg.data), rejections=self.safety.rejections)
        else:
            self.watchdog.kick(None if self.lockstep else self.sim_s())
            self.commanded_once, self.commanded_rate = True, acc.rate_ml_min
            if self.safe_reason is not None:
                self.diagnose(c.WARN, f'valid command after "{self.safe_reason}": resuming')
                self.safe_reason = None
            if acc.reason:
                self.diagnose(c.WARN, acc.reason, command=repr(msg.data))
        self.apply(acc.rate_ml_min)

    def on_liveliness(self, event: Any) -> None:
        """The command reader's count of alive writers changed (a lease ran out, or came back).

        DDS does not say *which* writer: the count is kept, and a loss is judged
        LIVELINESS_CONFIRM_S later against the graph (:meth:`confirm_liveliness`).
        """
        self.alive_count = event.alive_count
        if not (self.active and event.alive_count_change != 0):
            return
        if event.alive_count_change < 0:
            if self.liveliness_lost_at is None:
                self.liveliness_lost_at = time.monotonic()     # confirmed in tick()
        elif self.liveliness_lost_at is None and self.safe_reason == LIVELINESS_LOST:
            self.on_liveliness_regained()

    def confirm_liveliness(self) -> None:
        """Per writer: act only if the locked controller's own lease is the one that lapsed.

        ``authority.controller_alive`` from the alive count and the leased writers the graph
        lists: a stranger's lapse or exit is logged, never acted on; a lapse that cannot be
        attributed (as many strangers as alive writers) leaves the command watchdog on guard.
        """
        since = time.monotonic() - self.liveliness_lost_at
        self.liveliness_lost_at = None
        lease_ns = int(COMMAND_LEASE_S * 1e9)
        leased = {bytes(i.endpoint_gid) for i in self.get_publishers_info_by_topic(
                  self.resolve_topic_name(c.COMMAND))
                  if i.qos_profile.liveliness_lease_duration.nanoseconds <= lease_ns}
        verdict = controller_alive(self.commands.authority.locked, self.alive_count, leased)
        if verdict is False:
            self.enter_safe_state(LIVELINESS_LOST)
        elif verdict is True:
            self.diagnose(c.WARN, f"a command writer's liveliness changed {since:.3f} s ago; "
                          f'the controller is alive ({self.alive_count} alive, '
                          f'{len(leased) - 1} foreign): not acted on')
        else:
            self.diagnose(c.WARN, f"a command writer's liveliness lapsed, not attributable "
                          f'({len(leased) - 1} foreign writer(s), {self.alive_count} alive): '
                          'the command watchdog guards the controller')

    def on_liveliness_regained(self) -> None:
        """paced: a controller that was starved past its lease (not dead) asserts again.

        Its last valid command is resumed if the command watchdog still holds it fresh;
        otherwise the safe state stays until a new command. Lockstep waits for the next
        command instead (an extra report there would advance the patient's clock).
        """
        if self.lockstep or self.safe_reason != LIVELINESS_LOST or \
                self.watchdog.tripped(self.sim_s()):
            return
        rate = self.safety.cap_rate(self.commanded_rate, self.h_min)
        self.diagnose(c.WARN, f'controller liveliness regained: resuming its last command '
                      f'{rate:g} mL/min')
        self.safe_reason = None
        self.apply(rate)

    def reports_matched(self) -> bool:
        """The rate writer has matched the patient's reader, both report writers the controller's.

        The writers' own view (common.py's chain): a report sent before this writer matched
        the controller's reader never reaches it, and a lockstep controller that missed its
        first report waited 1 s for every period after (seen: a 64 s launch).
        """
        ctrl = (self.params['pump.command_source'],)
        patient = c.peer_matched(self, self.pub_rate, c.DELIVERED, (graph.PATIENT,))
        if ctrl == (graph.EXTERNAL_CONTROLLER,):    # an outside controller need not read them
            return patient
        return (patient and c.peer_matched(self, self.pub_rate, c.DELIVERED, ctrl)
                and c.peer_matched(self, self.pub_vol, c.INFUSED, ctrl))

    def listen_for_commands(self) -> None:
        """Subscribe the command: from the locked writer of pump.command_source only."""
        hold_s = COMMAND_HOLD_S if self.lockstep else min(
            COMMAND_HOLD_S, self.h_min * 60.0 / self.params['graph.real_time_factor'])
        self.commands = GuardedInput(
          self, Float64, c.COMMAND, self.params['pump.command_source'], self.on_command,
          c.QOS_COMMAND, 'command authority', hold_s,
          event_callbacks=SubscriptionEventCallbacks(liveliness=self.on_liveliness))

    def tick(self) -> None:
        self.session_end.tick()
        if self.multi:
            self.starts.tick()
            self.maybe_ready()
        if self.commands is None:           # readiness chain (common.py)
            if self.active and self.reports_matched() and self.clock_ready() \
                    and self.recorder_matched():
                self.listen_for_commands()
            return
        if not self.active:
            return
        if self.liveliness_lost_at is not None and \
                time.monotonic() - self.liveliness_lost_at >= LIVELINESS_CONFIRM_S:
            self.confirm_liveliness()
        self.commands.tick()
        late = self.held.expired(time.monotonic())
        if late:
            gate = self.held.gate
            self.diagnose(c.WARN, f'{len(late)} command(s) waited {gate.wait_s:g} s for '
                          f'the clock of period {gate.accounted + 1}: accounted in period '
                          f'{gate.accounted} (each replaces its rate)')
        for m in late:
            self.execute(m)
        if self.commanded_once and self.watchdog.tripped(None if self.lockstep else self.sim_s()):
            self.enter_safe_state(f'no valid command for {self.watchdog.silence_s:.2f} s wall '
                                  f'/ {self.watchdog.timeout_periods:g} periods')
        if not self.lockstep and not self.serial and (
                time.monotonic() - self._last_report >= self.params['pump.publish_period_s']):
            self.integrate()
            self.publish_report(self.backend.delivered_rate(self.sim_s()))

    # ----- serial device -----
    def on_fault(self, exc: Exception) -> None:
        """Device fault: STP, report 0, deactivate; only a new activation resumes."""
        kind = getattr(exc, 'kind', 'error')
        self.faults += 1
        if self.backend is not None:
            self.backend.stop()
        self.rate = 0.0
        self.diagnose(c.ERROR, f'pump fault ({kind}): {exc}; stopped, deactivating',
                      fault=kind, faults=self.faults)
        self.publish_report(0.0)
        if self.active:
            self.trigger_deactivate()

    def poll(self) -> None:
        if not self.active or self.backend is None:
            return
        try:
            reading = self.backend.poll()
            fault = self.safety.check_measured(reading.rate_ml_min,
                                               self.params['pump.stated_accuracy'])
            if fault:
                raise ne.ProtocolError('overrate', fault)
        except ne.ProtocolError as exc:
            self.on_fault(exc)
            return
        self.account.device_reading(reading.volume_ml)
        # the cap, checked against the measured volume one poll ahead
        period_min = self.params['pump.poll_period_s'] / 60.0 * max(
            1.0, self.params['pump.device_time_scale'])
        if self.rate > 0 and self.safety.cap_rate(self.rate, period_min) < self.rate:
            self.diagnose(c.WARN, 'volume cap reached: stopping the pump')
            self.apply(0.0)
        self.publish_report(reading.rate_ml_min)

    def destroy_node(self) -> None:
        """Destroy the lifecycle state machine too, then the node.

        rclpy's LifecycleNode leaves its state machine holding the node, and with it the DDS
        participant, until the interpreter's teardown, which a forked node never has.
        """
        self._state_machine.destroy_when_not_in_use()
        super().destroy_node()

    def last_words(self) -> None:
        if self.backend is not None:
            self.backend.stop()
            close = getattr(self.backend, 'close', None)
            if close is not None:
                close()
            # on stdout (no ROS here): the log's record that the device was told to stop
            print(f'pump: stopped on shutdown ({self.backend.name} backend): 0 mL/min',
                  flush=True)


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros pump``: the pump and its supervisor.

    Two nodes composed in one process (process.run): what ``fluid-ros launch`` and the
    launch file start (graph.loop_processes). The supervisor drives the pump's lifecycle
    by direct calls, the only way it is driven. The pump is built first and says its last
    words (the device's stop) first; the process's status is the worse of the two.
    """
    built: list[PumpNode] = []

    def pump() -> PumpNode:
        built.append(PumpNode())
        return built[0]
    return process.run((pump, lambda: SupervisorNode(built[0])), args)


if __name__ == '__main__':
    raise SystemExit(main())
