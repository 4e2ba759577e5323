"""Start the traction-control node graph on a full ROS 2 Jazzy install (launch_ros).

    ros2 launch traction_control traction_control.launch.py
    ros2 launch traction_control traction_control.launch.py configuration:=nmpc
    ros2 launch traction_control traction_control.launch.py simulate:=false   # on the vehicle
    ros2 launch traction_control traction_control.launch.py v2x:=true         # + v2x_bridge

Every node is started with the same parameter file as ``traction demo`` uses
(``share/traction_control/config/traction_control.yaml``, or ``params_file:=...``), plus the
launch arguments below. ``lockstep:=true`` makes the plant wait for each command and the other
nodes follow its ``/clock`` (use_sim_time); the default is wall-clock rates. With
``simulate:=false`` the plant simulator is not started: the stack then expects the vehicle's
own wheel-speed, IMU, powertrain and driver topics (``scenario:=''`` for no scenario).
``v2x:=true`` starts the ``v2x_bridge`` too (the friction cloud over Zenoh; its section of the
parameter file names the router, credentials and keys) and sets the map server's
``v2x_enabled``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = "traction_control"
PARAMS_FILE = "traction_control.yaml"
PLANT = "plant_simulator"
STACK = ("state_estimator", "friction_map_server", "state_predictor", "nmpc_controller")
BRIDGE = "v2x_bridge"
CONFIGURATIONS = ("passive", "nmpc", "preview", "preview-nocomp")


def generate_launch_description():
    """The five nodes (the plant only with simulate:=true), each with the parameter file."""
    default_params = os.path.join(get_package_share_directory(PACKAGE), "config", PARAMS_FILE)
    params_file = LaunchConfiguration("params_file")
    lockstep = ParameterValue(LaunchConfiguration("lockstep"), value_type=bool)
    shared = {
        "configuration": ParameterValue(LaunchConfiguration("configuration"), value_type=str),
        "scenario": ParameterValue(LaunchConfiguration("scenario"), value_type=str),
        "lockstep": lockstep}
    arguments = [
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="node parameter file (<node>: ros__parameters:)"),
        DeclareLaunchArgument("configuration", default_value="preview",
                              choices=list(CONFIGURATIONS), description="controller configuration"),
        DeclareLaunchArgument("scenario", default_value="step-mu",
                              description="scenario name or YAML path; '' on a vehicle"),
        DeclareLaunchArgument("lockstep", default_value="false", choices=["true", "false"],
                              description="plant waits for every command; nodes use /clock"),
        DeclareLaunchArgument("simulate", default_value="true", choices=["true", "false"],
                              description="start the plant simulator (false on the vehicle)"),
        DeclareLaunchArgument("v2x", default_value="false", choices=["true", "false"],
                              description="start the v2x_bridge (friction cloud over Zenoh)"),
    ]
    v2x = ParameterValue(LaunchConfiguration("v2x"), value_type=bool)
    plant = Node(package=PACKAGE, executable=PLANT, name=PLANT, output="screen",
                 emulate_tty=True, condition=IfCondition(LaunchConfiguration("simulate")),
                 parameters=[params_file, {**shared, "use_sim_time": False}])
    stack = [Node(package=PACKAGE, executable=name, name=name, output="screen", emulate_tty=True,
                  parameters=[params_file, {**shared, "use_sim_time": lockstep},
                              {"v2x_enabled": v2x} if name == "friction_map_server" else {}])
             for name in STACK]
    bridge = Node(package=PACKAGE, executable=BRIDGE, name=BRIDGE, output="screen",
                  emulate_tty=True, condition=IfCondition(LaunchConfiguration("v2x")),
                  parameters=[params_file, {**shared, "use_sim_time": lockstep}])
    return LaunchDescription(arguments + [plant] + stack + [bridge])
