"""A published baseline: the FDA's 2-DOF PI fluid controller on MAP, on the controller contract.

The law and its gains are those of the FDA-linked closed-loop evaluation code
(github.com/yekanth/Assessing_Predictive_Capaibility_Of_CL_Metrics_Using_Model_Based_
Virtual_Patient_Simulations, controller_discrete_time.m: "speed" settings 1-7, MAP in mmHg):

    u = clamp(K_P (b (r - y0) - (y - y0)) + m, 0, u_max)     [L/min; u_max 2000 mL/h]
    m <- max(m + dt K_I (r - y), 0)                           (after u: u uses the old m)

y the MAP [mmHg], y0 the MAP when the controller engages, r the target, dt the sample period.
Here dt is the loop's control period Δ and y the arterial line's sample
(sensor.kind: arterial-line). Target: fda_pi.target_map_mmhg, 0 = hold the MAP at
engagement. A NaN sample (a dropout) is answered with 0 mL/min, m untouched.
Imports only rclpy, std_msgs, fluid_ros_interfaces (the sample's type) and the example beside
it (msg_docs/controller_contract.md).
"""
import json
import math

from proportional_controller import main  # spin until SIGINT/SIGTERM (beside this file)
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import LivelinessPolicy, QoSProfile
from std_msgs.msg import Float64, String

from fluid_ros_interfaces.msg import SensorSample

GAINS = {1: (0.002338735164445, 0.000092624863973, 0.020141153348763),   # K_P, K_I, b
         2: (0.003308418154992, 0.000196180181788, 0.020141153408208),
         3: (0.004294277431407, 0.000330145648615, 0.020141154335581),
         4: (0.005304511765229, 0.000494095579380, 0.020141155433024),
         5: (0.006333556190336, 0.000688318914970, 0.020141156481125),
         6: (0.007375787172632, 0.000913107636208, 0.020141157419636),
         7: (0.008427216159598, 0.001168668833472, 0.020141158241748)}
PARAMETERS = {'pump.u_max_ml_min': 58.33, 'scenario.control_period_min': 1.0,
              'pump.volume_cap_enabled': False, 'pump.volume_cap_ml': 1750.0,
              'fda_pi.speed': 2, 'fda_pi.target_map_mmhg': 0.0, 'fda_pi.u_max_ml_h': 2000.0}


class FdaPi(Node):
    """The 2-DOF PI above, one command [mL/min] per arterial-line sample."""

    def __init__(self) -> None:
        super().__init__('fda_pi_controller')                # the launcher renames it
        self.p = {k: self.declare_parameter(k, v).value for k, v in PARAMETERS.items()}
        if self.p['fda_pi.speed'] not in GAINS:
            raise SystemExit(f"fda_pi.speed: {self.p['fda_pi.speed']} is not one of 1-7")
        self.reset()
        lease = QoSProfile(depth=100, liveliness=LivelinessPolicy.AUTOMATIC,
                           liveliness_lease_duration=Duration(seconds=0.5))
        self.pub = self.create_publisher(Float64, 'infusion_rate/command', lease)
        self.create_subscription(SensorSample, 'patient/sample', self.on_sample, 100)
        self.ready = self.create_publisher(Float64, 'controller/session_ready', 100)
        self.create_subscription(String, 'session/start', self.on_start, 100)

    def reset(self) -> None:
        self.m_l_min, self.y0, self.asked_ml = 0.0, None, 0.0   # "when the controller engages"

    def on_start(self, msg: String) -> None:
        start = json.loads(msg.data)           # a cohort's next patient: reset, then ready
        self.p.update({k: v for k, v in start['parameters'].items() if k in self.p})
        self.reset()
        self.ready.publish(Float64(data=float(start['session'])))

    def on_sample(self, msg: SensorSample) -> None:
        y, p = msg.value, self.p
        h = p['scenario.control_period_min']
        rate = 0.0                                           # NaN: never guess
        if math.isfinite(y):
            kp, ki, b = GAINS[p['fda_pi.speed']]
            self.y0 = y if self.y0 is None else self.y0
            r = p['fda_pi.target_map_mmhg'] or self.y0
            u_l_min = kp * (b * (r - self.y0) - (y - self.y0)) + self.m_l_min
            self.m_l_min = max(self.m_l_min + h * ki * (r - y), 0.0)
            u_max = min(p['fda_pi.u_max_ml_h'] / 60.0, p['pump.u_max_ml_min'])
            rate = min(max(1000.0 * u_l_min, 0.0), u_max)
        if p['pump.volume_cap_enabled']:
            rate = min(rate, max(0.0, p['pump.volume_cap_ml'] - self.asked_ml) / h)
        self.asked_ml += rate * h
        self.pub.publish(Float64(data=rate))


if __name__ == '__main__':
    raise SystemExit(main(FdaPi))
