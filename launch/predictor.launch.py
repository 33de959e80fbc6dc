"""Launch the predictor, and a map_publisher for a map_server YAML where ``map`` is given.

    ros2 launch octnet_ros predictor.launch.py                          # beside nav2 / a SLAM node's /map
    ros2 launch octnet_ros predictor.launch.py map:=/path/to/map.yaml   # with a map of its own
    ros2 launch octnet_ros predictor.launch.py params_file:=my.yaml model_path:=/path/to/model

Needs a full ROS 2 install (launch and launch_ros are not on PyPI for Jazzy): untested in this
project's CI, which checks only that colcon installs this file and that it compiles.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("octnet_ros")
    map_yaml = LaunchConfiguration("map")
    return LaunchDescription([
        DeclareLaunchArgument("map", default_value="",
                              description="map_server YAML to publish on map; empty: another node publishes map"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "predictor.yaml"),
                              description="the predictor's parameters (config/predictor.yaml lists them all)"),
        DeclareLaunchArgument("model_path", default_value="",
                              description="model JSON/safetensors path or stem; empty: the shipped default"),
        DeclareLaunchArgument("frame_id", default_value="map", description="frame of the published map"),
        Node(package="octnet_ros", executable="map_publisher", name="map_publisher", output="screen",
             parameters=[{"yaml_filename": map_yaml, "frame_id": LaunchConfiguration("frame_id")}],
             condition=IfCondition(PythonExpression(["'", map_yaml, "' != ''"]))),
        Node(package="octnet_ros", executable="predictor", name="predictor", output="screen",
             parameters=[LaunchConfiguration("params_file"), {"model_path": LaunchConfiguration("model_path")}]),
    ])
