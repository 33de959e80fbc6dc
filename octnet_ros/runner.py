"""Spinning a node until SIGINT/SIGTERM, shared by the package's nodes."""
from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from octnet_core.errors import OctnetError


def run(make_node: Callable[[], Node], name: str, args: list[str] | None = None, threads: int = 1) -> int:
    """Init rclpy, build the node, spin it (multi-threaded with ``threads`` > 1) until shut down.
    A user's mistake (bad parameter, missing file) prints one line and returns 2."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    try:
        node = make_node()
        if threads > 1:
            executor = MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except OctnetError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            getattr(node, "shutdown", lambda: None)()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
