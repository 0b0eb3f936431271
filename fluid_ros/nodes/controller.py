"""``controller`` (RBF-Galerkin RHC) and ``pid_controller`` (PID): one adapter, two laws.

Subscribes the measured BV and the pump's infused volume; once per control
period publishes ``infusion_rate/command`` [mL/min] (and, for the RHC, its plan on
``controller/plan``), its state estimate on ``controller/estimate`` (when it has one)
plus its ``controller/decision`` record (records.py; a decision with reasons is also a
health event on /diagnostics). All logic — measurement gate,
observer, OCP, fallbacks, output limits — is in the core controller.

lockstep: each measurement is the next control instant t_k = kΔ (the patient
publishes exactly one per period); the step waits (≤ 1 s wall) until the pump's
report (delivered rate and volume) for the previous command has arrived, so the
observer and the volume cap see the same numbers as in-process. paced: t is the
sim clock rounded to the control grid; a period without a measurement
(steady-clock watchdog, 1.5 Δ after the last one) is a missing sample, and a missing
sample sends the controller to its fallback rate at once (``measurement.MeasurementGate``).
Run-time target changes come only on ``controller/target_request`` from the writer of the
node named by ``graph.target_source`` (locked, as the pump's command: guarded.GuardedInput)
and within ``graph.TARGET_RANGE_ML``; every request gets its verdict on
``controller/target_ack`` (``accepted V mL`` / ``refused V mL: reason``). A request from
anyone else is refused as an intrusion.

Several sessions (``graph.sessions_file``): on the patient's ``session/start`` (from the
loop's patient only) the node waits for the pump's reports of the session that ended
(one per command, plus the pump's report at the session end; at most ``common.REPAIR_S``:
a lost one comes with the pump's next heartbeat, and one counted in the new session would
release its steps early), builds
a new core controller from the session's parameters (what a controller may know:
run/sessions.py) and answers ``controller/session_ready``.
"""

from __future__ import annotations

import math
import time

from std_msgs.msg import Float64, String

from fluid_ros import graph
from fluid_ros.io import record_schema
from fluid_ros.nodes import common as c
from fluid_ros.nodes import guarded, process
from fluid_ros.nodes.base import FluidNode
from fluid_ros.nodes.guarded import GuardedInput
from fluid_ros.patient.sensor import Sample
from fluid_ros.run import factory, sessions
from fluid_ros_interfaces.msg import (
    ControllerDecision,
    ControllerEstimate,
    ControllerPlan,
    SensorSample,
)

# Everything a controller may know; never ``patient.*`` (the virtual patient's truth) nor
# ``hemorrhage.*`` (a bleed the controller is not told about).
GROUPS = ('scenario', 'model', 'pump', 'measurement', 'observer', 'rhc', 'pid', 'sensor',
          'graph')


class ControllerNode(FluidNode):
    """Adapter from topics to a core ``Controller`` (``rhc`` or ``pid``)."""

    task = 'control'

    def __init__(self, kind: str) -> None:
        super().__init__(graph.CONTROLLER_NODE[kind], GROUPS)
        p = self.params
        self.kind = kind
        self.h_min = p['scenario.control_period_min']
        self.n_steps = int(round(p['scenario.duration_min'] / self.h_min))
        self.lockstep = p['graph.mode'] == 'lockstep'
        self.k = 0
        self.infused_ml, self.infused_msgs = 0.0, 0
        # (value or Sample, arrival monotonic)
        self.pending: tuple[float | Sample, float] | None = None
        self.last_step_k = -1
        self.last_step_wall = -float('inf')
        # the missing-sample watchdog arms at the first sample (the session's start), so the
        # wait for the other nodes at start-up is not taken for a lost sensor
        self.last_sample_wall: float | None = None
        self.pub_cmd = self.create_publisher(Float64, c.COMMAND, c.QOS_COMMAND)
        self.pub_ack = self.create_publisher(String, graph.TARGET_ACK, c.QOS_DATA)
        self.listen_for_targets(p['graph.target_source'])
        self.pub_plan = self.create_publisher(ControllerPlan, c.PLAN, c.QOS_DATA)
        self.pub_est = self.create_publisher(ControllerEstimate, c.ESTIMATE, c.QOS_DATA)
        self.pub_dec = self.create_publisher(ControllerDecision, c.DECISION, c.QOS_DATA)
        self.last_status = 'none yet'
        # every input from its one writer (guarded.GuardedInput): the pump's reports, the
        # patient's measurement
        self.inputs = [GuardedInput(self, Float64, c.INFUSED, graph.PUMP, self.on_infused,
                                    c.QOS_DATA, 'report authority'),
                       GuardedInput(self, Float64, c.DELIVERED, graph.PUMP, self.on_delivered,
                                    c.QOS_DATA, 'report authority')]
        self.vol_sub = self.inputs[0].sub
        self.delivered: float | None = None
        self.delivered_msgs = 0
        self.meas_sub = None                 # subscribed once the pump is matched
        # the core controller last: DDS discovery matches the endpoints above in its own
        # threads meanwhile (building the RHC's horizons is most of this node's start-up)
        self.ctrl = factory.controller(kind, p)
        if hasattr(self.ctrl, 'keep_plans'):
            self.ctrl.keep_plans = False
        self.listen_for_sessions()
        self.steady_timer(0.05, self.tick)

    def listen_for_sessions(self) -> None:
        """Several sessions: the patient's next start (and when it came), our ready."""
        self.session_no = -1
        self.next_start: tuple[sessions.Start, float] | None = None
        if self.params['graph.sessions_file']:
            self.pub_ready = self.create_publisher(Float64, graph.CONTROLLER_READY, c.QOS_DATA)
            self.inputs.append(GuardedInput(self, String, graph.SESSION_START, graph.PATIENT,
                                            self.on_session_start, c.QOS_DATA,
                                            'session authority'))

    def on_session_start(self, msg: String, gid: bytes | None) -> None:
        """The next session's start: taken up in tick() (:meth:`begin_session`)."""
        start = self.session_start(msg.data, self.session_no + 1)
        if start is None:
            return
        self.next_start = (start, time.monotonic())
        if self.meas_sub is not None:
            self.begin_session(time.monotonic())     # else tick(), once armed

    def begin_session(self, now: float) -> None:
        """The held start, once the last session's reports are in: a new controller, ready.

        A report of the last session counted in the new one would release its step k
        before the pump's report of step k − 1 (lockstep: ``try_step``).
        """
        start, since = self.next_start
        owed = self.k + 1 if self.session_no >= 0 else 0   # a report per command, and the end's
        if min(self.infused_msgs, self.delivered_msgs) < owed and now - since < c.REPAIR_S:
            return
        if min(self.infused_msgs, self.delivered_msgs) < owed:
            self.diagnose(c.WARN, f"session {start.session}: the pump's reports of the last "
                          'session are late; starting without them')
        self.next_start, self.session_no = None, start.session
        self.n_steps = int(round(start.params['scenario.duration_min'] / self.h_min))
        self.ctrl = factory.controller(self.kind, start.params)
        if hasattr(self.ctrl, 'keep_plans'):
            self.ctrl.keep_plans = False
        self.k, self.last_step_k, self.pending = 0, -1, None
        self.infused_ml, self.infused_msgs, self.delivered, self.delivered_msgs = 0.0, 0, None, 0
        self.pub_ready.publish(Float64(data=float(start.session)))

    def arm(self) -> None:
        topic = graph.measurement_topic(self.params)
        on_msg = self.on_measurement if topic == c.MEASURED_BV else self.on_sample
        self.inputs.append(GuardedInput(self, Float64 if topic == c.MEASURED_BV
                                        else SensorSample, topic, graph.PATIENT, on_msg,
                                        c.QOS_DATA, 'measurement authority'))
        self.meas_sub = self.inputs[-1].sub

    def listen_for_targets(self, source: str) -> None:
        """controller/target_request: from ``source``'s locked writer; none if ``source`` is ''."""
        if source:
            self.target_input = GuardedInput(self, Float64, c.TARGET, source, self.on_target,
                                             c.QOS_DATA, 'target authority',
                                             on_refused=self.target_refused)
            self.steady_timer(0.1, self.target_input.tick)
        else:
            self.create_subscription(Float64, c.TARGET, self.on_unauthorised_target, c.QOS_DATA)

    def on_target(self, msg: Float64, gid: bytes | None) -> None:
        """A target request of the configured source's locked writer: only in TARGET_RANGE_ML."""
        lo, hi = graph.TARGET_RANGE_ML
        v = float(msg.data)
        if not (math.isfinite(v) and lo <= v <= hi):
            why = f'outside the clinical range [{lo:g}, {hi:g}] mL'
            self.diagnose(c.ERROR, f'target request {v!r} mL refused: {why}', request=repr(v))
            self.ack(v, why)
            return
        self.ctrl.target_bv_ml = v
        self.diagnose(c.WARN, f'target changed to {v:g} mL by {self.target_input.authority.who}')
        self.ack(v, None)

    def target_refused(self, msg: Float64, reason: str) -> None:
        """A request the target authority refused (the alarm is the GuardedInput's)."""
        self.ack(float(msg.data), reason)

    def on_unauthorised_target(self, msg: Float64, info: dict) -> None:
        """No source configured: every request is a stranger's."""
        who = guarded.writer_name(self, c.TARGET, guarded.sender(info)[0])
        why = 'no clinician is configured for this loop (graph.target_source)'
        self.intrusion(f'target request {float(msg.data)!r} mL from {who}: {why}')
        self.ack(float(msg.data), why)

    def ack(self, value: float, refused: str | None) -> None:
        """The verdict on one target request, on controller/target_ack."""
        text = f'accepted {value:g} mL' if refused is None else f'refused {value!r} mL: {refused}'
        self.pub_ack.publish(String(data=text))

    def on_infused(self, msg: Float64, gid: bytes | None = None) -> None:
        v = float(msg.data)
        if not (math.isfinite(v) and v >= 0.0):
            self.diagnose(c.WARN, f'rejected infused-volume report {v!r}')
            return
        self.infused_ml, self.infused_msgs = v, self.infused_msgs + 1
        self.try_step()

    def on_delivered(self, msg: Float64, gid: bytes | None = None) -> None:
        v = float(msg.data)
        if math.isfinite(v) and v >= 0.0:
            self.delivered, self.delivered_msgs = v, self.delivered_msgs + 1
            self.try_step()
        else:
            self.diagnose(c.WARN, f'rejected delivered-rate report {v!r}')

    def on_measurement(self, msg: Float64, gid: bytes | None = None) -> None:
        self.last_sample_wall = time.monotonic()
        self.pending = (float(msg.data), time.monotonic())
        self.try_step()

    def on_sample(self, msg: SensorSample, gid: bytes | None = None) -> None:
        """A ``patient/sample`` record: the sample delivered now, with the time it was taken."""
        try:
            r = record_schema.parse_record(msg, record_schema.SAMPLE_FIELDS)
            smp: float | Sample = Sample(r.get('sample_time_min', math.nan),
                                         r.get('value', math.nan), self.params['sensor.kind'])
        except ValueError as exc:
            # still this period's answer (lockstep waits for it): an unusable sample
            self.diagnose(c.WARN, f'malformed sample record rejected: {exc}')
            smp = math.nan
        self.last_sample_wall = time.monotonic()
        self.pending = (smp, time.monotonic())
        self.try_step()

    def try_step(self, force: bool = False) -> None:
        if self.pending is None:
            return
        if self.lockstep and min(self.infused_msgs, self.delivered_msgs) < self.k and not force:
            return                              # wait for the pump's report of the last period
        z, _ = self.pending
        self.pending = None
        if self.lockstep:
            k = self.k
        else:
            # A second sample within half a period is stale; the sim clock only tells how
            # many periods were skipped (it may lag the sample by a callback or two).
            if time.monotonic() - self.last_step_wall < 0.5 * self.period_wall_s():
                self.diagnose(c.WARN, 'stale measurement (second one this period) ignored',
                              measurement_ml=repr(z))
                return
            now_min = self.get_clock().now().nanoseconds / 60e9
            k = max(self.last_step_k + 1, int(round(now_min / self.h_min)))
        self.step(k, z)

    def period_wall_s(self) -> float:
        return self.h_min * 60.0 / self.params['graph.real_time_factor']

    def step(self, k: int, z: float | Sample | None) -> None:
        if k >= self.n_steps:
            return
        t = k * self.h_min
        asked = self.ctrl.last_rate_ml_min
        if self.delivered is not None and asked > 1.0 and self.delivered < 0.5 * asked:
            self.diagnose(c.WARN, f'pump reports {self.delivered:g} mL/min delivered while '
                          f'{asked:g} was commanded: not delivering', delivered=self.delivered)
        dec = self.ctrl.step(t, z, self.infused_ml, applied_rate_ml_min=self.delivered)
        self.pub_cmd.publish(Float64(data=float(dec.rate_ml_min)))
        self.k, self.last_step_k, self.last_step_wall = k + 1, k, time.monotonic()
        fidelity = None
        if dec.plan is not None:
            self.pub_plan.publish(ControllerPlan(**record_schema.plan_record(dec.plan)))
            fidelity = dec.plan.fidelity_ml()
        est = record_schema.estimate_record(dec)
        if est is not None:
            self.pub_est.publish(ControllerEstimate(**est))
        self.pub_dec.publish(ControllerDecision(**record_schema.decision_record(dec, fidelity)))
        self.last_status = dec.status
        event = record_schema.decision_event(dec)
        if event is not None:
            self.diagnose(bytes([event[0]]), event[1])

    def health(self) -> tuple[bytes, str, dict]:
        level = bytes([record_schema.STATUS_LEVEL.get(self.last_status, record_schema.LEVEL_OK)])
        return level, f'step {self.k} of {self.n_steps}; last decision {self.last_status}', {}

    def tick(self) -> None:
        now = time.monotonic()
        for each in self.inputs:
            each.tick()
        if self.meas_sub is None:           # readiness chain (common.py)
            if (c.peer_matched(self, self.pub_cmd, c.COMMAND, ('pump',))
                    and c.peer_matched(self, self.vol_sub, c.INFUSED, ('pump',))
                    and self.clock_ready() and self.recorder_matched()):
                self.arm()
            return
        if self.next_start is not None:
            self.begin_session(now)
        if self.lockstep:
            if self.pending is not None and now - self.pending[1] > 1.0:
                self.diagnose(c.WARN, 'volume report late; stepping with the last one')
                self.try_step(force=True)
            return
        if self.last_sample_wall is not None and self.k < self.n_steps and \
                now - self.last_sample_wall > 1.5 * self.period_wall_s():
            self.last_sample_wall = now
            now_min = self.get_clock().now().nanoseconds / 60e9
            k = max(self.last_step_k + 1, int(round(now_min / self.h_min)))
            self.step(k, None)                  # missing sample: the gate reports it


def main_rhc(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros controller``."""
    return process.run(lambda: ControllerNode('rhc'), args)


def main_pid(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros pid_controller``."""
    return process.run(lambda: ControllerNode('pid'), args)


if __name__ == '__main__':
    raise SystemExit(main_rhc())
