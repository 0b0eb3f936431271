"""``live``: the running loops over the Foxglove WebSocket protocol (``fluid_ros.io.live``).

Subscribes, for each loop in ``live.loops``, the records (``patient/step``, ``…/session_end``,
``controller/decision``, ``…/estimate``, ``…/plan``), the pump's reports, the loop's
``/clock`` and ``pump/transition_event``, and forwards them as JSON on channels named after
the ROS topics; derives the pump state, the session's progress and the ±2 % target band.

A passive observer: best-effort readers (a reliable writer never waits for them), no
publisher on any loop topic, nothing sent to DDS; a message it cannot convert is counted and
logged once, never raised. It never reads the control path itself (the patient's samples,
the controller's command): one more reader there cost the paced measurement → command
latency 1–2 ms on a 2-core machine (bench/bench_graph.py). Those channels are filled from
the records published after the fact: measured BV and command from ``controller/decision``
(the same values, at the same t), true BV and bleed from ``patient/step`` (in paced mode a
period after the sample: the patient records a period once it is over).

    ros2 run fluid_ros live --ros-args -p live.loops:=[rhc,pid] -p live.port:=8765
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from fluid_ros import graph
from fluid_ros.io import live
from fluid_ros.nodes import common as c
from fluid_ros.nodes import process
from fluid_ros.nodes.type_supports import RECORDS
from fluid_ros.run import metrics

# best effort, keep last: the view may miss a sample under load, the loop never waits for it
QOS_VIEW = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
BAND = metrics.SETTLING_BAND     # the ±2 % target band


class LiveNode(Node):
    """ROS topics → ``live.LiveView`` channels."""

    def __init__(self) -> None:
        super().__init__('live')
        ro = ParameterDescriptor(read_only=True)
        loops = list(self.declare_parameter('live.loops', ['rhc'], ro).value)
        host = str(self.declare_parameter('live.host', live.DEFAULT_HOST, ro).value)
        port = int(self.declare_parameter('live.port', live.DEFAULT_PORT, ro).value)
        duration = float(self.declare_parameter('scenario.duration_min', 60.0, ro).value)
        period = float(self.declare_parameter('scenario.control_period_min', 1.0, ro).value)
        self.target = float(self.declare_parameter('scenario.target_bv_ml', 5000.0, ro).value)
        if not loops or not all(isinstance(x, str) and x.isidentifier() for x in loops):
            raise c.ParameterError(f'live.loops: {loops!r}: name the loops, e.g. [rhc, pid]')
        if not 0 <= port <= 65535:
            raise c.ParameterError(f'live.port: {port} is not a TCP port')
        self.period_min = period
        self.n_steps = max(1, int(round(duration / period)))
        try:
            self.view = live.LiveView(loops, host, port)
        except (OSError, RuntimeError) as exc:      # e.g. the port is taken
            raise c.ParameterError(f'live: cannot serve on {host}:{port} ({exc})') from None
        policy = lowest_priority()        # again: the server and DDS started threads
        self.get_logger().info(f'live view ({policy}) on ws://{host}:{self.view.port} '
                               f'(Foxglove: open connection → Foxglove WebSocket), loops {loops}')
        self.t_min: dict[str, float] = {}            # the loop's latest clock [min]
        self.timeline = {loop: live.SimTimeline() for loop in loops}
        self.wall0: dict[str, float] = {}
        self.bad = 0
        for loop in loops:
            self.watch(loop)
        self.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self.on_diagnostics,
                                 QOS_VIEW)
        self.create_timer(live.FLUSH_PERIOD_S, self.view.flush, clock=c.STEADY)

    def watch(self, loop: str) -> None:
        ns = '/' + loop
        sub = self.create_subscription
        sub(Clock, f'{ns}/clock', lambda m, info, lp=loop: self.on_clock(lp, m, info), QOS_VIEW)
        for rel in live.PUMP_TOPICS:
            sub(Float64, f'{ns}/{rel}', self.forward(loop, rel, self.scalar), QOS_VIEW)
        for rel in (*live.RECORD_TOPICS, graph.PLAN):
            convert = self.plan if rel == graph.PLAN else self.record
            sub(RECORDS[graph.TOPIC_BY_NAME[rel].type_name], f'{ns}/{rel}',
                self.forward(loop, rel, convert), QOS_VIEW)
        sub(TransitionEvent, f'{ns}/pump/transition_event',
            lambda m, lp=loop: self.on_transition(lp, m), QOS_VIEW)

    # ----- conversions (live.py does the arithmetic) -----
    def scalar(self, loop: str, rel: str, msg: Float64, info: dict) -> dict[str, Any]:
        return {'t_min': self.timeline[loop].at(info['source_timestamp']),
                'data': live.finite(msg.data)}

    def record(self, loop: str, rel: str, msg: Any, info: dict) -> dict[str, Any]:
        payload = live.record_payload(rel, msg)
        if rel == graph.STEP:
            self.on_step(loop, payload)
        for channel, field in live.FROM_RECORDS.get(rel, ()):
            self.view.publish(f'/{loop}/{channel}', {'t_min': payload['t_min'],
                                                     'data': payload.get(field)})
        return payload

    def plan(self, loop: str, rel: str, msg: Any, info: dict) -> dict[str, Any]:
        return live.plan_payload(msg)

    def forward(self, loop: str, rel: str,
                convert: Callable[..., dict[str, Any]]) -> Callable[[Any, dict], None]:
        channel = f'/{loop}/{rel}'

        def on_message(msg: Any, info: dict) -> None:
            try:
                payload = convert(loop, rel, msg, info)
            except (ValueError, TypeError, OverflowError) as exc:
                self.bad += 1
                if self.bad == 1:
                    self.get_logger().warning(f'{channel}: not shown ({exc})')
                return
            self.view.publish(channel, payload)
        return on_message

    # ----- derived channels -----
    def on_clock(self, loop: str, msg: Clock, info: dict) -> None:
        self.t_min[loop] = (msg.clock.sec + msg.clock.nanosec * 1e-9) / 60.0
        self.timeline[loop].note(info['source_timestamp'], self.t_min[loop])

    def on_step(self, loop: str, step: dict[str, Any]) -> None:
        t = step['t_min']
        wall0 = self.wall0.setdefault(loop, time.monotonic())
        k = int(round(t / self.period_min)) + 1 if t is not None else 0    # periods done
        self.view.publish(f'/{loop}/{live.PROGRESS}', {
            't_min': t, 'step': k, 'n_steps': self.n_steps,
            'percent': 100.0 * min(k, self.n_steps) / self.n_steps,
            'wall_s': time.monotonic() - wall0})
        self.view.publish(f'/{loop}/{live.BAND}', {
            't_min': t, 'target_bv_ml': self.target, 'lower_ml': self.target * (1 - BAND),
            'upper_ml': self.target * (1 + BAND)})

    def on_transition(self, loop: str, msg: TransitionEvent) -> None:
        self.view.publish(f'/{loop}/{live.PUMP_STATE}', {
            't_min': self.t_min.get(loop), 'state_id': float(msg.goal_state.id),
            'state': msg.goal_state.label, 'level': 0.0,
            'message': f'{msg.start_state.label} → {msg.goal_state.label}'})

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            level = float(st.level[0] if isinstance(st.level, bytes) else st.level)
            self.view.publish(graph.DIAGNOSTICS, {'name': st.name, 'level': level,
                                                  'message': st.message,
                                                  'hardware_id': st.hardware_id})
            loop, _, rest = st.name.partition('/')
            if rest.startswith(f'{graph.PUMP}:'):
                self.view.publish(f'/{loop}/{live.PUMP_STATE}', {
                    't_min': self.t_min.get(loop), 'state_id': None,
                    'state': st.message.split(':')[0], 'level': level, 'message': st.message})

    def last_words(self) -> None:
        self.view.flush()
        self.view.stop()


def lowest_priority() -> str:
    """Run every thread of this process only on otherwise idle CPU (and those started later).

    SCHED_IDLE where the OS has it, else nice 19: on a small machine the view competes with
    the loop's processes for the same cores, and must lose (bench/bench_graph.py measures it).
    Applied to each thread that exists (imports may have started some); new ones inherit it.
    """
    tids = [int(t) for t in os.listdir('/proc/self/task')] if os.path.isdir('/proc/self/task') \
        else [0]
    try:
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        return 'SCHED_IDLE'
    except (AttributeError, OSError):
        try:
            os.nice(19)
            return 'nice 19'
        except OSError:
            return 'normal'


def main(args: list[str] | None = None) -> int:
    """Entry point: ``ros2 run fluid_ros live``."""
    lowest_priority()               # before rclpy starts any thread
    return process.run(LiveNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
