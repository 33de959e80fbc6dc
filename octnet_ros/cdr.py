"""nav_msgs/Path encoded straight from numpy into the CDR bytes that ``Publisher.publish`` accepts.

Why not the message classes: building one ``PoseStamped`` (four Python message objects with
checked setters) and converting it for the RMW costs ~30 us, so a prediction of 30 paths of 50
poses spends ~50 ms in message plumbing on this machine, more than the prediction itself. Here the
poses of a path are laid out as one numpy array (~0.1 ms). The encoding is plain little-endian
CDR (XCDR1, what rmw_fastrtps and rmw_cyclonedds use for ROS 2 messages); :func:`encoding_matches`
checks it against ``rclpy.serialization`` on the running RMW, and the node falls back to the
message classes if it differs.
"""
from __future__ import annotations

import struct

import numpy as np

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: CDR, little endian, no options


def _align(pos: int, n: int) -> int:
    return (pos + n - 1) // n * n


def path_cdr(xy: np.ndarray, qz: np.ndarray, qw: np.ndarray, frame_id: str, sec: int, nanosec: int) -> bytes:
    """One nav_msgs/Path: positions ``xy`` ``(P, 2)`` metres, orientations ``(0, 0, qz, qw)``
    ``(P,)``, every pose and the path stamped ``(sec, nanosec)`` in ``frame_id``."""
    frame = frame_id.encode() + b"\x00"
    header = struct.pack("<iII", sec, nanosec, len(frame)) + frame  # stamp, frame_id
    n_poses = len(xy)
    head = header + b"\x00" * (_align(len(header), 4) - len(header)) + struct.pack("<I", n_poses)
    if n_poses == 0:
        return _CDR_LE + head
    doubles = np.zeros((n_poses, 7))  # position x y z, orientation x y z w
    doubles[:, :2] = xy
    doubles[:, 5] = qz
    doubles[:, 6] = qw
    # each PoseStamped: header (4-aligned), padding to 8, seven doubles; the first starts right
    # after the sequence length, every later one at an 8-aligned offset (its predecessor ends so)
    start = len(head)
    pad0 = _align(start + len(header), 8) - (start + len(header))
    first = header + b"\x00" * pad0 + doubles[0].tobytes()
    pad = _align(len(header), 8) - len(header)
    size = len(header) + pad + 56
    rest = np.zeros((n_poses - 1, size), np.uint8)
    rest[:, :len(header)] = np.frombuffer(header, np.uint8)
    rest[:, len(header) + pad:] = doubles[1:].view(np.uint8).reshape(n_poses - 1, 56)
    return _CDR_LE + head + first + rest.tobytes()


def encoding_matches() -> bool:
    """True if, on this RMW, :func:`path_cdr` gives as many bytes as ``rclpy.serialization``
    and they deserialize to the very message the classes build (checked for frame ids of every
    length modulo 8). Bytes are not compared: the RMW leaves alignment padding uninitialised."""
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message

    from .conversions import headings, trajectory_to_path

    xy = np.array([[0.5, -1.25], [1.5, 2.0], [3.0, 2.5]])
    yaw = headings(xy)
    for frame in ("", "m", "ma", "map", "odom", "world", "map_abc", "map_abcd"):
        stamp = Time(sec=1234, nanosec=5678)
        msg = trajectory_to_path(xy, frame, stamp)
        ours = path_cdr(xy, np.sin(yaw / 2), np.cos(yaw / 2), frame, 1234, 5678)
        if len(ours) != len(serialize_message(msg)) or deserialize_message(ours, Path) != msg:
            return False
    return True
