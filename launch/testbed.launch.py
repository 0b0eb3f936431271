"""ros2 launch fluid_ros testbed.launch.py [scenario:=paper] [rhc:=true] [pid:=true] [live:=false].

Further arguments: ``out:=DIR`` (the bags), ``live_port:=8765``, ``live_host:=127.0.0.1``.

The same graph as ``fluid-ros launch``: both start the nodes of ``fluid_ros.graph.loop_launch``
(executables, namespaces, remappings, parameters; a test compares the two). Per
controller one loop (recorder, pump with its supervisor in one process, controller,
patient) in its own namespace with its own sim clock, all nodes reading
``share/fluid_ros/config/<scenario>.yaml``. DDS stays on this machine unless the user
set ROS_AUTOMATIC_DISCOVERY_RANGE (and UDP on 127.0.0.1 only unless they named a Fast DDS
profile: fluid_ros/graph/loopback.fastdds.xml). The launch ends when every patient has ended its
session. ``live:=true`` adds the Foxglove live view of every loop on 127.0.0.1:live_port
(msg_docs/live.md).
"""

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from fluid_ros import graph


def _on(context, name: str) -> bool:
    return LaunchConfiguration(name).perform(context).lower() in ('true', '1')


def _node(spec: graph.NodeLaunch, params_file: str) -> Node:
    """One node of graph.loop_launch / graph.live_launch: the same as fluid-ros launch's."""
    return Node(package='fluid_ros', executable=spec.executable,
                namespace=spec.namespace or None, remappings=list(spec.remappings),
                parameters=[params_file, dict(spec.parameters)])


def _loops(context, *args, **kwargs):
    params = PathJoinSubstitution([FindPackageShare('fluid_ros'), 'config',
                                   [LaunchConfiguration('scenario'), '.yaml']]).perform(context)
    out = LaunchConfiguration('out').perform(context)
    loops = tuple(ns for ns in graph.CONTROLLER_NODE if _on(context, ns))
    actions, patients = [], []
    if _on(context, 'live') and loops:         # first: a client sees every loop from its start
        actions.append(_node(graph.live_launch(
            loops, LaunchConfiguration('live_host').perform(context),
            int(LaunchConfiguration('live_port').perform(context))), params))
    for ns in loops:
        for spec in graph.loop_launch(ns, True, f'{out}/{ns}/bag', params):
            node = _node(spec, params)
            actions.append(node)
            if spec.name == graph.PATIENT:
                patients.append(node)
    finished = set()

    def on_exit(event, _context):
        finished.add(id(event.action))
        if len(finished) >= len(patients):
            return [EmitEvent(event=Shutdown(reason='session complete'))]
        return []
    for pt in patients:
        actions.append(RegisterEventHandler(OnProcessExit(target_action=pt, on_exit=on_exit)))
    return actions


def generate_launch_description() -> LaunchDescription:
    """The testbed graph."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='paper',
                              description='scenario file in share/fluid_ros/config'),
        DeclareLaunchArgument('rhc', default_value='true', description='run the RHC loop'),
        DeclareLaunchArgument('pid', default_value='true', description='run the PID loop'),
        DeclareLaunchArgument('out', default_value='fluid_ros_run',
                              description='directory for the bags'),
        DeclareLaunchArgument('live', default_value='false',
                              description='serve the loops to Foxglove (msg_docs/live.md)'),
        DeclareLaunchArgument('live_port', default_value='8765',
                              description='live: WebSocket port'),
        DeclareLaunchArgument('live_host', default_value='127.0.0.1',
                              description='live: address to bind (this machine only)'),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                               EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                   default_value='LOCALHOST')),
        SetEnvironmentVariable('FASTDDS_DEFAULT_PROFILES_FILE',
                               EnvironmentVariable('FASTDDS_DEFAULT_PROFILES_FILE',
                                                   default_value=str(graph.FASTDDS_PROFILE))),
        OpaqueFunction(function=_loops),
    ])
