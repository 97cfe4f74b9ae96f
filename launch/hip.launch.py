"""One hip joint: plant_sim, angle_filter, controller and, with record:=true, a recorder.

    ros2 launch circhyd_ros hip.launch.py
    ros2 launch circhyd_ros hip.launch.py namespace:=/left_hip lockstep:=true record:=true \\
        record_path:=runs/left_hip.mcap params_file:=/path/to/my_params.yaml
    ros2 launch circhyd_ros hip.launch.py autostart:=false      # then: ros2 lifecycle set /controller configure

Arguments: namespace (the hip's topics and nodes move under it), params_file (default: the
installed config/defaults.yaml; its /**/<node> keys match in any namespace), lockstep (the plant
publishes /clock and the other nodes run on sim time, use_sim_time), record and record_path (the
recorder takes every topic of the namespace, plus /clock and /diagnostics; on sim time in
lock-step), autostart (the controller is a lifecycle node: true configures and activates it at
start-up; false leaves it unconfigured, armed with ``ros2 lifecycle set``; Jazzy's launch_ros
LifecycleNode has no autostart of its own, so the node's parameter does it; with record:=true
the recorder arms it instead, once it records every loop topic, so that the file holds the
control from its first sample). The launch's own lockstep, use_sim_time and autostart win over
the parameter file's.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import LifecycleNode, Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'circhyd_ros'


def generate_launch_description() -> LaunchDescription:
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    lockstep = LaunchConfiguration('lockstep')
    record = LaunchConfiguration('record')
    record_path = LaunchConfiguration('record_path')
    autostart = LaunchConfiguration('autostart')
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the hip (e.g. /left_hip); empty: none'),
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                                  'defaults.yaml']),
                              description='ROS parameter file of the three nodes'),
        DeclareLaunchArgument('lockstep', default_value='false', choices=['true', 'false'],
                              description='Lock-step simulated time (/clock from the plant) instead of real time'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='Also start a recorder'),
        DeclareLaunchArgument('record_path', default_value='run.mcap',
                              description='The recording (rosbag2-compatible MCAP) when record:=true'),
        DeclareLaunchArgument('autostart', default_value='true', choices=['true', 'false'],
                              description='Configure and activate the (lifecycle) controller at start-up; '
                                          'false: it waits unconfigured for ros2 lifecycle set'),
    ]
    # record:=true: the recorder arms the controller once the recording holds the loop.
    armed_by_recorder = PythonExpression(["'", autostart, "' == 'true' and '", record, "' == 'true'"])
    autostart_now = PythonExpression(["'", autostart, "' == 'true' and not ", armed_by_recorder])
    loop = [
        Node(package=PACKAGE, executable='plant_sim', name='plant_sim', namespace=namespace, output='screen',
             parameters=[params_file, {'lockstep': lockstep}]),
        Node(package=PACKAGE, executable='angle_filter', name='angle_filter', namespace=namespace, output='screen',
             parameters=[params_file, {'use_sim_time': lockstep}]),
        LifecycleNode(package=PACKAGE, executable='controller', name='controller', namespace=namespace,
                      output='screen',
                      parameters=[params_file, {'use_sim_time': lockstep, 'autostart': autostart_now}]),
    ]
    recorder = Node(
        package=PACKAGE, executable='recorder', name='recorder', namespace=namespace, output='screen',
        condition=IfCondition(record),
        parameters=[{'path': ParameterValue(record_path, value_type=str),
                     'namespace': ParameterValue(namespace, value_type=str), 'use_sim_time': lockstep,
                     'arm': ParameterValue(PythonExpression(["'controller' if ", armed_by_recorder, " else ''"]),
                                           value_type=str),
                     'clock': PythonExpression(["'ros' if '", lockstep, "' == 'true' else 'system'"])}])
    return LaunchDescription(arguments + loop + [recorder])
