"""Spinning a node until SIGINT/SIGTERM, shared by the package's nodes."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from octnet_core.errors import OctnetError


def run(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Run a node until it is shut down.

    Init rclpy, build the node, spin it in a single-threaded executor until SIGINT/SIGTERM
    (a node's own work threads are its business: it stops them in ``destroy_node``).
    A user's mistake (bad parameter, missing file) prints one line and returns 2.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except OctnetError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
