"""``patient``: the simulated patient and its sensor (``sensor.kind``); owns sim time.

Steps the patient's family (``patient.model``; ``body.Patient``) under the delivered rate
reported on ``pump/infusion_rate`` and the scenario's hemorrhage; publishes the sensor's
reading (``patient/blood_volume`` for the paper's sensor, ``patient/sample`` records with
their sample times for any other: graph.measurement_topic), true BV, hemorrhage rate,
``/clock`` and, on ``patient/step``, the family's outputs (hematocrit, urine, MAP, ...
where it has them) and the delivered sample.

lockstep (deterministic): at each control instant t_k publish /clock, true and
measured BV, then wait for the pump's delivered rate; one delivered-rate message
releases exactly one control period [t_k, t_k + Δ]. No rate within
``graph.handshake_timeout_s`` (wall) is a fault: ERROR diagnostic, exit 3.

paced: sim time runs at ``graph.real_time_factor`` × wall time; the latest
delivered rate is integrated exactly between changes; BV is sampled every Δ. The
patient receives what the pump *reports as dispensed* (``pump/infused_volume``): each
report's difference from what it has integrated goes in as a bolus, so patient, pump and
summary agree on the volume (HIL: the device's measured volume). The session ends the
moment sim time reaches t_end, with the volume the patient has then received (the last
report plus the reported rate since); the pump stops on ``patient/session_end`` and checks
the device's final volume against it (nodes/pump.py).

Per control period it publishes its ``patient/step`` record (t, true/measured BV, the
rate it integrated over the period, the bleed), and ``patient/session_end`` once per
session: the run's ground-truth records for metrics (records.py).

Several sessions (``graph.sessions_file``, lockstep: run/sessions.py): one patient after
another, each on its own stretch of sim time. Before each the patient sends
``session/start`` and starts it once the pump, the controller and the recorder have each
answered ``*/session_ready`` with its number (within ``graph.handshake_timeout_s``, else
the run ends with an error) and the pump's report at the last session's end is in
(:meth:`PatientNode.maybe_start`); after the last one it ends as a single session does.
"""
# Over 300 lines: sim time and the session (start, step, end) are one sequence.

from __future__ import annotations

import math
import time

from rclpy.duration import Duration
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String

from fluid_ros import graph
from fluid_ros.io import record_schema
from fluid_ros.nodes import common as c
from fluid_ros.nodes import process
from fluid_ros.nodes.base import FluidNode
from fluid_ros.nodes.guarded import GuardedInput
from fluid_ros.patient.sensor import nothing_new, sample_fields
from fluid_ros.pump.safety import VOLUME_SLACK_ML
from fluid_ros.run import factory, sessions
from fluid_ros_interfaces.msg import PatientStep, SensorSample, SessionEnd

# After the session end the patient stays until its messages are delivered [s]: for the
# loop's recorder until it has finished (it leaves only once it has recorded the session
# end), at most common.REPAIR_S, since a lost sample is repaired only at the writer's next
# heartbeat: a patient gone by then left its recorder without the last step records and
# the session end (seen once in about 100 launches: an incomplete bag). For any other
# reader (e.g. the live view) until it acknowledged, at most LINGER_S.
LINGER_S = 0.5
SETTLE_S = 0.2                    # after every peer is matched, before the first sample [s]
EXTERNAL_SETTLE_S = 1.0           # an outside controller's endpoints known this long [s]; assumed
# The tick: the start-up chain's poll, and paced integration. A lockstep session is driven by
# the pump's reports; its tick only watches the handshake timeout, so it slows down then
# (every executor wake costs ~1 ms of CPU in rclpy, on a 2-core machine shared by 10 nodes).
TICK_S = 0.02
LOCKSTEP_TICK_S = 0.1
NO_WAIT = Duration(nanoseconds=0)  # wait_for_all_acked: only ask whether they are
# paced: the volume the patient accepts from the pump's reports is at most
# u_max × (sim time since the start) × (1 + this) + VOLUME_SLACK_ML (pump/safety.py)
VOLUME_TOLERANCE = 0.01    # the pump's stated accuracy (pump.stated_accuracy's default)


class PatientNode(FluidNode):
    """Simulated patient + sensor; publisher of /clock."""

    task = 'simulation'

    def __init__(self) -> None:
        super().__init__(graph.PATIENT, ('scenario', 'patient', 'hemorrhage', 'sensor', 'graph',
                                     'pump', 'infusion'))
        p = self.params
        # several sessions (run/sessions.py), or one of these parameters
        self.sessions = sessions.load(p['graph.sessions_file'], p) \
            if p['graph.sessions_file'] else None
        self.session = 0
        self.mode = p['graph.mode']
        self.begin(self.sessions[0].params if self.sessions else p)
        self._closing = False              # paced: t_end reached, the last period to record
        self.done, self.exit_code = Future(), 0
        self.pub_meas = self.create_publisher(Float64, c.MEASURED_BV, c.QOS_DATA)
        # a sensor other than the paper's: its samples with their times (graph.measurement_topic)
        self.pub_sample = (self.create_publisher(SensorSample, graph.SAMPLE, c.QOS_DATA)
                           if graph.measurement_topic(p) == graph.SAMPLE else None)
        self.pub_true = self.create_publisher(Float64, c.TRUE_BV, c.QOS_DATA)
        self.pub_bleed = self.create_publisher(Float64, c.HEMORRHAGE, c.QOS_DATA)
        self.pub_clock = self.create_publisher(Clock, '/clock', c.QOS_CLOCK)
        self.pub_step = self.create_publisher(PatientStep, c.STEP, c.QOS_DATA)
        self.pub_end = self.create_publisher(SessionEnd, c.SESSION_END, c.QOS_DATA)
        self.offer_sessions()
        # the pump's reports, from the loop's pump only (guarded.GuardedInput)
        self.delivered_input = GuardedInput(self, Float64, c.DELIVERED, graph.PUMP,
                                            self.on_delivered, c.QOS_DATA, 'report authority')
        self.sub_delivered = self.delivered_input.sub
        self.infused_input = GuardedInput(self, Float64, c.INFUSED, graph.PUMP,
                                          self.on_infused, c.QOS_DATA, 'report authority')
        self._awaiting = False
        self._t_wait = 0.0
        self._started_at: float | None = None
        self._created = time.monotonic()
        self._peers_seen: float | None = None
        self._external_since: float | None = None
        self._wall0 = 0.0
        self.timer = self.steady_timer(TICK_S, self.tick)

    # ----- helpers -----
    def begin(self, p: dict) -> None:
        """A session of parameters ``p``: the patient, its sensor, t0, and nothing given yet."""
        self.body = factory.patient(p)
        self.sensor = factory.sensor(p)
        self.h_min = p['scenario.control_period_min']
        self.n_steps = int(round(p['scenario.duration_min'] / self.h_min))
        self.u_max = p['pump.u_max_ml_min']
        # the most a simulated device may deliver: u_max within its accuracy, or a free flow
        self.rate_bound = factory.max_delivered_ml_min(p)
        self.t0_min = self.sessions[self.session].t0_min if self.sessions else 0.0
        self.k = 0
        self.rate = 0.0                    # delivered rate being integrated [mL/min]
        self.given_ml = 0.0                # volume the patient has received [mL]
        self._given_at_k = 0.0

    def offer_sessions(self) -> None:
        """Several sessions: the start's writer, and a reader of each peer's ready."""
        self.pub_start = None
        self.ready_inputs: dict[str, GuardedInput] = {}
        self._ready: set[str] = set()
        self._offered_at: float | None = None    # the current session/start went out then
        # the pump's report at the last session's end, still to come (one per session), and
        # since when every peer is ready (the start waits for that report: :meth:`maybe_start`)
        self._owed, self._ready_at = 0, None
        if not self.sessions:
            return
        self.pub_start = self.create_publisher(String, graph.SESSION_START, c.QOS_DATA)
        for peer, topic in self.ready_peers().items():
            self.ready_inputs[peer] = GuardedInput(
              self, Float64, topic, peer, lambda m, g, who=peer: self.on_ready(who, m),
              c.QOS_DATA, 'session authority')

    def ready_peers(self) -> dict[str, str]:
        """The nodes that answer each session/start: node → its ready topic."""
        peers = {graph.PUMP: graph.PUMP_READY,
                 self.params['pump.command_source']: graph.CONTROLLER_READY}
        if self.params['graph.expect_recorder']:
            peers[graph.RECORDER] = graph.RECORDER_READY
        return peers

    def offer(self, now: float) -> None:
        """Send this session's session/start; it begins once every peer is ready for it."""
        self._ready, self._offered_at = set(), now
        self.pub_start.publish(String(data=sessions.start_message(
            self.sessions[self.session], len(self.sessions))))

    def awaiting_ready(self, now: float) -> bool:
        """Several sessions: True while the peers' ready is awaited (the handshake's timeout)."""
        for ready in self.ready_inputs.values():
            ready.tick()
        if self._offered_at is None:
            return False
        timeout = self.params['graph.handshake_timeout_s']
        if now - self._offered_at > timeout:
            late = sorted(set(self.ready_peers()) - self._ready)
            self.diagnose(c.ERROR, f'session {self.session}: no session_ready from '
                          f"{', '.join(late)} within {timeout} s")
            self._offered_at = None
            self.finish(c.EXIT_FAULT)
        return True

    def on_ready(self, who: str, msg: Float64) -> None:
        """A peer is ready for a session: the session starts once all are, for this one."""
        if self._offered_at is None or msg.data != float(self.session):
            return                   # not the session on offer (an old answer): not counted
        self._ready.add(who)
        if self._ready >= set(self.ready_peers()):
            self._offered_at, self._ready_at = None, time.monotonic()
            self.maybe_start(self._ready_at)

    def maybe_start(self, now: float) -> None:
        """Start the session every peer is ready for, once the last one's reports are in.

        The pump's report at the last session's end travels on its rate topic, its ready on
        another, so the ready can come first; counted after the start, that report would
        release the new session's first period (seen in 2 of 1,000 sessions per loop: the session
        one period short and the pump one period over). A report lost on its way is repaired
        within ``common.REPAIR_S``; after that the session starts without it, with a warning.
        """
        if self._ready_at is None or (self._owed and now - self._ready_at < c.REPAIR_S):
            return
        if self._owed:
            self.diagnose(c.WARN, f"session {self.session}: the pump's report at the end of "
                          'the last session did not come; starting without it')
            self._owed = 0
        self._ready_at = None
        self.start(now)

    def next_session(self) -> bool:
        """Several sessions: offer the next one, if there is one (True)."""
        if not (self.sessions and self.session + 1 < len(self.sessions)):
            return False
        self.session += 1                   # the next patient, once every peer is ready
        self.begin(self.sessions[self.session].params)
        self._started_at, self._awaiting, self._owed = None, False, 1
        self.offer(time.monotonic())
        return True

    def start(self, now: float) -> None:
        """The session's first control instant: sim time t0, the first sample."""
        self._started_at = self._wall0 = now
        if self.mode == 'lockstep':
            self.timer.timer_period_ns = int(LOCKSTEP_TICK_S * 1e9)
        where = f' (session {self.session + 1} of {len(self.sessions)})' if self.sessions else ''
        self.get_logger().info(f'starting {self.n_steps} steps ({self.mode}){where}')
        self.sample()
        self._awaiting, self._t_wait = True, now

    def publish_clock(self, t_min: float) -> None:
        """The loop's sim time at session time ``t_min``: t0 of the session + t_min."""
        ns = int(round((self.t0_min + t_min) * 60e9))
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        self.pub_clock.publish(msg)

    def sample(self) -> None:
        """Publish the state at the control instant t_k (the sensor samples here)."""
        t = self.k * self.h_min
        self.publish_clock(t)
        true_bv = self.body.bv_ml
        self._outputs = self.body.outputs()
        smp = self.sensor.sample(t, self._outputs) or nothing_new(self.sensor.kind)
        self._outputs.update(sample_fields(smp))
        self._z = smp.blood_volume_ml
        self.pub_true.publish(Float64(data=true_bv))
        if self.sensor.kind == 'blood-volume':
            self.pub_meas.publish(Float64(data=self._z))
        if self.pub_sample is not None:
            self.pub_sample.publish(SensorSample(**record_schema.sample_record(
                t, smp.t_sample_min, smp.value)))
        self.pub_bleed.publish(Float64(data=self.body.bleed.rate_ml_min(t)))
        self._true_k = true_bv

    def record_step(self) -> None:
        """The per-period ground-truth record (read by the metrics from a bag).

        lockstep: called before the period is integrated, with its one rate; paced: after,
        with the mean rate the patient actually received over the period (volume / Δ).
        """
        t = self.k * self.h_min
        rate = self.rate if self.mode == 'lockstep' else \
            (self.given_ml - self._given_at_k) / self.h_min
        self._given_at_k = self.given_ml
        self.pub_step.publish(PatientStep(**record_schema.step_record(
            t, self._true_k, self._z, rate, self.body.bleed.rate_ml_min(t), self._outputs)))

    def advance(self, rate: float, dt_min: float) -> None:
        self.body.advance(rate, dt_min)
        self.given_ml += rate * dt_min

    def finish(self, code: int = 0) -> None:
        """End of session: final clock and true BV, then stop."""
        t = self.k * self.h_min
        self.publish_clock(t)
        self.pub_true.publish(Float64(data=self.body.bv_ml))
        wall = time.monotonic() - self._started_at if self._started_at is not None else 0.0
        # the volume the patient received: lockstep, the pump's reported rate of every
        # period (its volume report of the last one travels on another topic and may not
        # be in yet: it was, or was not, counted from run to run); paced, the pump's last
        # reported volume plus its reported rate since, to t_end
        self.pub_end.publish(SessionEnd(**record_schema.end_record(t, self.body.bv_ml,
                                                                   self.given_ml, wall, code)))
        if code:
            self.diagnose(c.ERROR, f'session ended early at t={t:g} min (exit {code})')
        elif self.next_session():
            return
        self.exit_code = code
        self.timer.cancel()
        # let the last messages leave before the process ends (LINGER_S, common.REPAIR_S;
        # Fast DDS acknowledges on its heartbeat, every 3 s: all acknowledged is rare soon)
        t_end = time.monotonic()
        end_topic = self.resolve_topic_name(c.SESSION_END)

        def leave() -> None:
            if self.done.done():
                return
            late = time.monotonic() - t_end
            recording = self.params['graph.expect_recorder'] and any(
                i.node_name == graph.RECORDER and i.node_namespace == self.get_namespace()
                for i in self.get_subscriptions_info_by_topic(end_topic))
            if recording:
                go = late > c.REPAIR_S
            else:
                go = (late > LINGER_S or self.pub_end.get_subscription_count() == 0
                      or all(p.wait_for_all_acked(NO_WAIT) for p in self.publishers))
            if go:
                self.done.set_result(code)
        self.steady_timer(0.02, leave)

    def health(self) -> tuple[bytes, str, dict]:
        state = ('waiting for peers' if self._started_at is None
                 else f'step {self.k} of {self.n_steps}')
        if self.sessions:
            state += f', session {self.session + 1} of {len(self.sessions)}'
        return c.OK, state, {'t_min': f'{self.k * self.h_min:g}'}

    def missing_peers(self) -> list[str]:
        """The peers the session waits for: matched (not merely discovered), see common.py."""
        meas = (self.pub_meas, c.MEASURED_BV) if self.pub_sample is None else \
            (self.pub_sample, graph.SAMPLE)
        need = [('a controller', lambda: c.peer_matched(self, *meas, graph.CONTROLLER_NODES)),
                ('a pump', lambda: c.peer_matched(self, self.sub_delivered, c.DELIVERED,
                                                  (graph.PUMP,))),
                # /clock and the session end are volatile: a reading sent before the reader
                # matched is never delivered (a pump whose clock stays at period 0 replaces
                # that period's volume all session), so the writer's own side must match
                ("the pump's and the controller's clock readers", lambda: all(
                    c.peer_matched(self, self.pub_clock, c.CLOCK, peers)
                    for peers in ((graph.PUMP,), graph.CONTROLLER_NODES))),
                ('the pump on the session end', lambda: c.peer_matched(
                    self, self.pub_end, c.SESSION_END, (graph.PUMP,))),
                ('its recorder', self.recorder_matched)]
        if self.pub_start is not None:       # several sessions: the handshake's readers too
            need.append(('the readers of the session start', lambda: c.peer_matched(
                self, self.pub_start, graph.SESSION_START, tuple(self.ready_peers()))))
        if self.params['pump.command_source'] == graph.EXTERNAL_CONTROLLER:
            need.append(('the pump reading the controller', self.external_settled))
        return [what for what, matched in need if not matched()]

    def external_settled(self) -> bool:
        """An outside controller's command writer and the pump's reader, known for a while.

        Ours wait for the pump's command reader before they take a sample
        (nodes/controller.py); an outside one may not, and a first command it sends before
        its writer has matched that reader is lost (volatile), which stalls the lockstep
        session (seen under a loaded CI machine). Both endpoints in the graph for
        ``EXTERNAL_SETTLE_S`` leaves the controller's side time to match too; the contract
        asks an outside controller to wait for that reader itself.
        """
        cmd = self.resolve_topic_name(c.COMMAND)
        both = any(i.node_name == graph.PUMP for i in self.get_subscriptions_info_by_topic(cmd)) \
            and any(i.node_name == graph.EXTERNAL_CONTROLLER
                    for i in self.get_publishers_info_by_topic(cmd))
        if not both:
            self._external_since = None
            return False
        if self._external_since is None:
            self._external_since = time.monotonic()
        return time.monotonic() - self._external_since >= EXTERNAL_SETTLE_S

    # ----- callbacks -----
    def on_infused(self, msg: Float64, gid: bytes | None = None) -> None:
        v = float(msg.data)
        if not (math.isfinite(v) and v >= 0.0):
            self.diagnose(c.ERROR, f'pump reported an impossible volume {v!r} mL; ignored')
            return
        if self._started_at is not None:
            # physics, whatever any clock says: no more than u_max over the session so far
            most = self.u_max * self.sim_elapsed_min() * (1.0 + VOLUME_TOLERANCE) \
                + VOLUME_SLACK_ML if self.mode == 'paced' else math.inf
            if v > most:
                self.diagnose(c.ERROR, f'pump reported {v:.6g} mL, more than u_max × the '
                              f'session so far allows ({most:.6g} mL); taking {most:.6g}',
                              reported=repr(v))
                v = most
        if self.mode == 'paced' and self._started_at is not None:
            # The patient receives what the pump reports as dispensed: the rate it
            # integrates lags the pump's measurement, so the difference goes in as a bolus
            # (x += B·ΔV, eq. 7's input) and patient, pump and summary agree on the volume.
            if not self._closing:
                self.advance_to_now()
                self.receive(v)

    def receive(self, volume_ml: float) -> None:
        """paced: make the volume received equal to the pump's reported volume (bolus)."""
        delta = volume_ml - self.given_ml
        if delta != 0.0:
            self.body.receive_bolus(delta)
            self.given_ml = volume_ml

    def on_delivered(self, msg: Float64, gid: bytes | None = None) -> None:
        r = float(msg.data)
        if not (math.isfinite(r) and 0.0 <= r <= self.rate_bound + 1e-9):
            self.diagnose(c.ERROR, f'pump reported an impossible rate {r!r} mL/min; '
                          'integrating 0', reported=repr(r))
            r = 0.0
        if self._started_at is None:
            if self._owed:                   # the last session's end report: counted there
                self._owed -= 1
                self.maybe_start(time.monotonic())
                return
            self.rate = r                    # before the session: remember, do not integrate
            return
        if self.mode == 'lockstep':
            if not self._awaiting:
                return                       # not our turn: one message per period
            self._awaiting = False
            self.rate = r
            self.record_step()
            self.advance(r, self.h_min)
            self.k += 1
            if self.k >= self.n_steps:
                self.finish()
            else:
                self.sample()
                self._awaiting, self._t_wait = True, time.monotonic()
        else:
            self.advance_to_now()
            self.rate = r

    def sim_elapsed_min(self) -> float:
        """paced: sim time since the session start, not capped at its end [min]."""
        return (time.monotonic() - self._wall0) * self.params['graph.real_time_factor'] / 60.0

    def sim_now_min(self) -> float:
        return min(self.sim_elapsed_min(), self.n_steps * self.h_min)

    def advance_to_now(self) -> None:
        """paced: integrate to the current sim time, sampling at control instants.

        At t_end it stops (``_closing``): the tick records the last period and ends the
        session at once, so that the pump stops at t_end (its delivery after that is no
        part of the session).
        """
        target = self.sim_now_min()
        while self.k < self.n_steps and (self.k + 1) * self.h_min <= target + 1e-12:
            self.advance(self.rate, (self.k + 1) * self.h_min - self.body.t_min)
            if self.k + 1 == self.n_steps:
                self._closing = True
                break
            self.record_step()
            self.k += 1
            self.sample()
        if target > self.body.t_min:
            self.advance(self.rate, target - self.body.t_min)
        self.publish_clock(target)

    def tick(self) -> None:
        now = time.monotonic()
        p = self.params
        self.delivered_input.tick()
        self.infused_input.tick()
        if self.awaiting_ready(now):
            return
        if self._ready_at is not None:
            self.maybe_start(now)
            return
        if self._started_at is None:
            missing = self.missing_peers()
            if missing:
                self._peers_seen = None
                if now - self._created > p['graph.discovery_timeout_s']:
                    self.diagnose(c.ERROR, f'peers not found: {", ".join(missing)}')
                    self.finish(c.EXIT_FAULT)
                return
            if self._peers_seen is None:     # let endpoint matching settle
                self._peers_seen = now
                return
            if now - self._peers_seen < SETTLE_S:
                return
            if self.sessions:
                self.offer(now)
            else:
                self.start(now)
            return
        if self.mode == 'lockstep':
            if self._awaiting and now - self._t_wait > p['graph.handshake_timeout_s']:
                self.diagnose(c.ERROR, f'lockstep: no delivered rate for step {self.k} within '
                              f"{p['graph.handshake_timeout_s']} s", step=self.k)
                self.finish(c.EXIT_FAULT)
        else:
            self.advance_to_now()
            if self._closing:
                self.record_step()
                self.k += 1
                self.finish()


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros patient``."""
    return process.run(PatientNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
