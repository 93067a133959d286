"""ROS 2 launch file: the monopod graph, controller + robot (+ recorder).

Usage on a ROS 2 Jazzy install (colcon build; source install/setup.bash):
    ros2 launch monopod monopod.launch.py                      # Mars, simulator, recording
    ros2 launch monopod monopod.launch.py hardware:=mock params_file:=.../config/moon.yaml
    ros2 launch monopod monopod.launch.py record:=false bag:=/tmp/run1 foxglove:=true
Arguments (all have defaults): ``hardware`` sim (the simulator node plays the robot) or mock
(the template hardware driver on its mock robot); ``params_file`` a params file with a section
per node (default ``share/monopod/config/mars.yaml``; ``monopod launch SCENARIO --out DIR``
writes per-node files for any scenario); ``record`` true/false; ``bag`` the bag directory
(default: a timestamped one); ``foxglove`` true/false (the Foxglove bridge). The nodes, their
sections and their wiring are ``monopod_bringup.graph_nodes``, the description ``monopod
launch`` is made from too (tested without ROS); the run ends when the robot's node exits.
"""
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from monopod_bringup.graph_nodes import HARDWARE_CHOICES, default_params_file, graph_nodes


def _nodes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)   # noqa: E731
    params_file = arg("params_file")
    actions = []
    for spec in graph_nodes(arg("hardware"), arg("record").lower() == "true", arg("bag"),
                            foxglove=arg("foxglove").lower() == "true",
                            viz_params_file=params_file):
        parameters = ([params_file] if spec.uses_params_file else []) + [spec.parameters]
        node = Node(package="monopod", executable=spec.executable, name=spec.name,
                    parameters=parameters, output="screen")
        actions.append(node)
        if spec.ends_run:
            # The run ends with the robot's node; launch then SIGINTs the others (bag closes).
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node, on_exit=[EmitEvent(event=Shutdown())])))
    return actions


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("monopod")
    return LaunchDescription([
        DeclareLaunchArgument("hardware", default_value="sim", choices=list(HARDWARE_CHOICES),
                              description="sim: simulator node; mock: template driver, mock robot"),
        DeclareLaunchArgument("params_file", default_value=default_params_file(share),
                              description="params file with a section per node"),
        DeclareLaunchArgument("record", default_value="true", description="record a bag"),
        DeclareLaunchArgument("bag", default_value="", description="bag directory"),
        DeclareLaunchArgument("foxglove", default_value="false",
                              description="serve every topic to Foxglove (ws://127.0.0.1:8765)"),
        OpaqueFunction(function=_nodes),
    ])
