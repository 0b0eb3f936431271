"""ros2 launch fluid_ros testbed.launch.py [scenario:=paper] [rhc:=true] [pid:=true] [live:=false].

Further arguments: ``out:=DIR`` (the bags), ``live_port:=8765``.

The same graph as ``fluid-ros launch`` (the node table is ``fluid_ros.graph``): per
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


def _loops(context, *args, **kwargs):
    params = PathJoinSubstitution([FindPackageShare('fluid_ros'), 'config',
                                   [LaunchConfiguration('scenario'), '.yaml']])
    out = LaunchConfiguration('out').perform(context)
    actions, patients = [], []
    for ns in graph.CONTROLLER_NODE:
        if LaunchConfiguration(ns).perform(context).lower() not in ('true', '1'):
            continue
        remap = [(graph.CLOCK, f'/{ns}{graph.CLOCK}')]
        sim = {'use_sim_time': True}
        extra = {graph.RECORDER: [{'recorder.output_dir': f'{out}/{ns}/bag',
                                   'recorder.params_file': params.perform(context)}],
                 graph.PUMP: [params, {'pump.command_source': graph.CONTROLLER_NODE[ns]}],
                 graph.PATIENT: [params, {'graph.expect_recorder': True}]}
        for name, exe in graph.loop_processes(ns, record=True):
            node = Node(package='fluid_ros', executable=exe, namespace=ns, remappings=remap,
                        parameters=extra.get(name, [params]) + ([] if name == graph.PATIENT
                                                                else [sim]))
            actions.append(node)
            if name == graph.PATIENT:
                patients.append(node)
    loops = [ns for ns in graph.CONTROLLER_NODE
             if LaunchConfiguration(ns).perform(context).lower() in ('true', '1')]
    if LaunchConfiguration('live').perform(context).lower() in ('true', '1') and loops:
        actions.append(Node(package='fluid_ros', executable=graph.LIVE, parameters=[
            params, {'live.loops': loops,
                     'live.port': int(LaunchConfiguration('live_port').perform(context))}]))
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
                              description='live: WebSocket port on 127.0.0.1'),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                               EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                   default_value='LOCALHOST')),
        SetEnvironmentVariable('FASTDDS_DEFAULT_PROFILES_FILE',
                               EnvironmentVariable('FASTDDS_DEFAULT_PROFILES_FILE',
                                                   default_value=str(graph.FASTDDS_PROFILE))),
        OpaqueFunction(function=_loops),
    ])
