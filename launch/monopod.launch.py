"""ROS 2 launch file: simulator + controller + viz node (+ recorder, + Foxglove bridge).

Usage on a ROS 2 Jazzy install (colcon build; source install/setup.bash):
    ros2 launch monopod monopod.launch.py sim_params:=/path/monopod_sim.params.yaml \
        control_params:=/path/monopod_control.params.yaml viz_params:=/path/monopod_viz.params.yaml \
        record:=true bag:=/path/bag foxglove:=false
Generate both params files from a scenario with ``monopod launch SCENARIO --out DIR``
(it writes them before starting the nodes) so that the graph and the headless runner share one
configuration. Without them the nodes use their defaults (fig4-mars-rough, lockstep).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    sim_params = LaunchConfiguration("sim_params")
    control_params = LaunchConfiguration("control_params")
    simulator = Node(package="monopod", executable="monopod_sim", name="monopod_sim",
                     parameters=[sim_params], output="screen")
    return LaunchDescription([
        DeclareLaunchArgument("sim_params", description="monopod_sim params file"),
        DeclareLaunchArgument("control_params", description="monopod_control params file"),
        DeclareLaunchArgument("record", default_value="true", description="record a bag"),
        DeclareLaunchArgument("bag", default_value="", description="bag directory"),
        DeclareLaunchArgument("viz_params", description="monopod_viz params file"),
        DeclareLaunchArgument("foxglove", default_value="false",
                              description="serve every topic on ws://127.0.0.1:8765"),
        Node(package="monopod", executable="monopod_viz", name="monopod_viz",
             parameters=[LaunchConfiguration("viz_params")], output="screen"),
        Node(package="monopod", executable="monopod_foxglove", name="monopod_foxglove",
             output="screen", condition=IfCondition(LaunchConfiguration("foxglove"))),
        Node(package="monopod", executable="monopod_record", name="monopod_recorder",
             parameters=[{"output": LaunchConfiguration("bag")}], output="screen",
             condition=IfCondition(LaunchConfiguration("record"))),
        Node(package="monopod", executable="monopod_control", name="monopod_control",
             parameters=[control_params], output="screen"),
        simulator,
        # The run ends with the simulator; launch then SIGINTs the others (the bag closes).
        RegisterEventHandler(OnProcessExit(target_action=simulator,
                                           on_exit=[EmitEvent(event=Shutdown())])),
    ])
