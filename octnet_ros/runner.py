"""Spinning a node until SIGINT/SIGTERM, shared by the package's nodes."""
from __future__ import annotations

import os
import sys
from typing import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from octnet_core.errors import OctnetError


def run(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Run a node until it is shut down.

    Init rclpy, build the node, spin it in a single-threaded executor until SIGINT/SIGTERM
    (a node's own work threads are its business: it stops them in ``destroy_node``).
    A user's mistake (a parameter out of range or of the wrong type, a params file that cannot
    be read, a missing model file) prints one line and returns 2.
    """
    argv = list(args if args is not None else sys.argv)
    for flag, path in zip(argv, argv[1:]):
        if flag == "--params-file" and not os.access(path, os.R_OK):
            print(f"{name}: error: --params-file {path}: no such readable file", file=sys.stderr)
            return 2
    try:
        rclpy.init(args=argv)
    except RCLError as e:  # e.g. --params-file that does not exist or does not parse
        first = str(e).split(", at ")[0]
        print(f"{name}: error: {first}", file=sys.stderr)
        return 2
    try:
        return _spin(make_node, name)
    except KeyboardInterrupt:  # the SIGINT that ended the spin, delivered again by Python (see _shut_down)
        return 0


def _spin(make_node: Callable[[], Node], name: str) -> int:
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (OctnetError, ParameterException) as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    finally:
        _shut_down(node)
    return 0


def _shut_down(node: Node | None) -> None:
    """Destroy ``node`` (if any) and shut rclpy down, even if a KeyboardInterrupt lands meanwhile.

    If a SIGINT can end the spin both through rclpy's handler (ExternalShutdownException) and
    through Python's (KeyboardInterrupt), the second may arrive a moment later, inside this
    cleanup (suspected, not confirmed, behind a rare exit status 1 in CI): then the cleanup runs
    once more (``destroy_node`` and ``try_shutdown`` may be called twice), so one SIGINT still
    stops the node with status 0.
    """
    for attempt in range(2):
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            return
        except KeyboardInterrupt:
            if attempt:
                raise
