"""ros2 launch fluid_ros testbed.launch.py [scenario:=paper] [rhc:=true] [pid:=true] [out:=DIR].

The same graph as ``fluid-ros launch``: per controller one loop (patient, controller,
pump, recorder) in its own namespace with its own sim clock, all nodes reading
``share/fluid_ros/config/<scenario>.yaml``. DDS stays on this machine unless the user
set ROS_AUTOMATIC_DISCOVERY_RANGE. The launch ends when every patient has ended its
session.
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

LOOPS = (('rhc', 'controller'), ('pid', 'pid_controller'))


def _loops(context, *args, **kwargs):
    params = PathJoinSubstitution([FindPackageShare('fluid_ros'), 'config',
                                   [LaunchConfiguration('scenario'), '.yaml']])
    out = LaunchConfiguration('out').perform(context)
    actions, patients = [], []
    for ns, controller in LOOPS:
        if LaunchConfiguration(ns).perform(context).lower() not in ('true', '1'):
            continue
        remap = [('/clock', f'/{ns}/clock')]
        sim = [params, {'use_sim_time': True}]
        actions += [
            Node(package='fluid_ros', executable='recorder', namespace=ns,
                 parameters=[{'use_sim_time': True, 'recorder.output_dir': f'{out}/{ns}/bag'}],
                 remappings=remap),
            Node(package='fluid_ros', executable='pump', namespace=ns,
                 parameters=sim, remappings=remap),
            Node(package='fluid_ros', executable=controller, namespace=ns,
                 parameters=sim, remappings=remap),
        ]
        patient = Node(package='fluid_ros', executable='patient', namespace=ns,
                       remappings=remap,
                       parameters=[params, {'graph.expect_recorder': True}])
        actions.append(patient)
        patients.append(patient)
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
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                               EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                   default_value='LOCALHOST')),
        OpaqueFunction(function=_loops),
    ])
