"""The ROS type supports every node uses, loaded at import: the fork server's preload.

rclpy loads a type's support library at the first publisher, subscription or service of
that type in a process, and the very first load also imports ``rosidl_generator_py``
(about 45 ms on a 2-core machine). The fork server of ``fluid-ros launch``
(``graph.spawn.Spawner``) imports this module before it forks, so every node finds them
loaded. Only shared libraries load here: no rclpy context, no DDS participant, no thread.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    GetParameterTypes,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.type_support import check_for_type_support
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String
from type_description_interfaces.srv import GetTypeDescription

from fluid_ros import graph
from fluid_ros_interfaces.msg import (
    ControllerDecision,
    ControllerEstimate,
    ControllerPlan,
    PatientStep,
    SensorSample,
    SessionEnd,
)

# ours (nodes/*), then what every rclpy Node, a lifecycle node and use_sim_time create
TYPES = (Float64, String, PatientStep, SessionEnd, SensorSample, ControllerDecision,
         ControllerEstimate, ControllerPlan, DiagnosticArray, Clock, TransitionEvent, ChangeState,
         GetAvailableStates, GetAvailableTransitions, GetState, ParameterEvent,
         DescribeParameters, GetParameters, GetParameterTypes, ListParameters, SetParameters,
         SetParametersAtomically, GetTypeDescription)

# the records' classes by type name (graph.*_MSG)
RECORDS = {graph.STEP_MSG: PatientStep, graph.END_MSG: SessionEnd, graph.SAMPLE_MSG: SensorSample,
           graph.DECISION_MSG: ControllerDecision, graph.ESTIMATE_MSG: ControllerEstimate,
           graph.PLAN_MSG: ControllerPlan}

for _t in TYPES:
    check_for_type_support(_t)
