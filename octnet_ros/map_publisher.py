"""The ``map_publisher`` node: a map_server-like latched map publisher.

The ``map_publisher`` node: publishes a map_server YAML + image as nav_msgs/OccupancyGrid on
``map`` with map_server's QoS (reliable, transient_local, keep_last 1), once, latched.

    map_publisher --ros-args -p yaml_filename:=octnet_core/data/example_office.yaml [-p frame_id:=map]
"""
from __future__ import annotations

from typing import NoReturn

from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from octnet_core.errors import OctnetError
from octnet_core.maps import read_map_server_yaml

from .conversions import map_to_grid
from .qos import MAP_QOS
from .runner import run, run_process


class MapPublisher(Node):
    def __init__(self) -> None:
        super().__init__("map_publisher")
        self.declare_parameter("yaml_filename", "", ParameterDescriptor(description="map_server YAML to publish",
                                                                        read_only=True))
        self.declare_parameter("frame_id", "map", ParameterDescriptor(description="frame of the map", read_only=True))
        path = self.get_parameter("yaml_filename").value
        if not path:
            raise OctnetError("set the parameter yaml_filename (--ros-args -p yaml_filename:=FILE.yaml)")
        m = read_map_server_yaml(path)
        self.pub = self.create_publisher(OccupancyGrid, "map", MAP_QOS)
        self.pub.publish(map_to_grid(m, self.get_parameter("frame_id").value, self.get_clock().now().to_msg()))
        self.get_logger().info(f"published {path}: {m.shape[1]}x{m.shape[0]} cells at {m.resolution:g} m")


def main(args: list[str] | None = None) -> int:
    return run(MapPublisher, "map_publisher", args)


def console_main() -> NoReturn:
    """Run :func:`main` as the whole process (``ros2 run octnet_ros map_publisher``, ``python -m``); exit at once."""
    run_process(main)


if __name__ == "__main__":
    console_main()
