"""Messages encoded from numpy straight into CDR bytes.

nav_msgs/Path and visualization_msgs/MarkerArray encoded from numpy into the CDR bytes that
``Publisher.publish`` accepts.

Why not the message classes: building one ``PoseStamped`` (four Python message objects with
checked setters) and converting it for the RMW costs ~30 us, so a prediction of 30 paths of 50
poses spends ~50 ms in message plumbing on this machine, more than the prediction itself. Here the
poses of a path are laid out as one numpy array (~0.1 ms); a MarkerArray's markers are encoded
field by field from their message objects (primitive, string, sequence and nested-message fields:
what Marker has), their points from numpy (2,250 LINE_STRIPs of ``Point`` objects: ~0.7 s). The
encoding is plain little-endian CDR (XCDR1, what rmw_fastrtps and rmw_cyclonedds use for ROS 2
messages); :func:`encoding_matches` checks it against ``rclpy.serialization`` on the running RMW,
and the node falls back to the message classes if it differs.
"""
from __future__ import annotations

import struct

import numpy as np

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: CDR, little endian, no options
_PRIMITIVES = {"boolean": "?", "octet": "B", "uint8": "B", "int8": "b", "char": "B", "int16": "h", "uint16": "H",
               "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float": "f", "double": "d"}


class _Writer:
    """Little-endian CDR with alignment counted from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.parts: list[bytes] = [_CDR_LE]
        self.pos = 0

    def raw(self, b: bytes, align: int = 1) -> None:
        pad = -self.pos % align
        if pad:
            self.parts.append(b"\x00" * pad)
        self.parts.append(b)
        self.pos += pad + len(b)

    def value(self, code: str, v) -> None:
        self.raw(struct.pack("<" + code, v), struct.calcsize(code))

    def string(self, text: str) -> None:
        b = text.encode() + b"\x00"
        self.value("I", len(b))
        self.raw(b)

    def field(self, typ: str, v) -> None:
        if typ in _PRIMITIVES:
            self.value(_PRIMITIVES[typ], v)
        elif typ == "string":
            self.string(v)
        elif typ.startswith("sequence<"):
            inner = typ[len("sequence<"):-1].split(",")[0]
            self.value("I", len(v))
            if inner in _PRIMITIVES and len(v):
                code = _PRIMITIVES[inner]
                self.raw(np.asarray(v, dtype="<" + code).tobytes(), struct.calcsize(code))
            else:
                for e in v:
                    self.field(inner, e)
        else:  # a nested message
            self.message(v)

    def message(self, msg, points: np.ndarray | None = None) -> None:
        for name, typ in msg.get_fields_and_field_types().items():
            if name == "points" and points is not None:  # sequence<geometry_msgs/Point> from numpy
                self.value("I", len(points))
                if len(points):
                    self.raw(np.ascontiguousarray(points, "<f8").tobytes(), 8)
            else:
                self.field(typ, getattr(msg, name))

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def markers_cdr(parts) -> bytes:
    """Encode a MarkerArray from its parts.

    A visualization_msgs/MarkerArray of ``(marker without points, id or None, points (N, 3)
    or None)`` (:func:`~octnet_ros.conversions.marker_parts`). A marker object that appears again
    (the LINE_STRIPs' shared template) reuses its encoding with the id patched in: encoding every
    field of 2,000 markers in Python is slow.
    """
    w = _Writer()
    w.value("I", len(parts))
    cache: dict = {}  # (marker object, before/after points, phase) -> (bytes, id offset)
    for mk, mid, pts in parts:
        if mid is None:
            w.message(mk, pts)
            continue
        names = list(mk.get_fields_and_field_types())
        cut = names.index("points")
        key = (id(mk), 0, w.pos % 8)
        if key not in cache:
            cache[key] = _encoded(mk, names[:cut], w.pos % 8)
        prefix, id_at = cache[key]
        head = bytearray(prefix)
        struct.pack_into("<i", head, id_at, mid)
        w.raw(bytes(head))
        n = 0 if pts is None else len(pts)
        w.value("I", n)
        if n:
            w.raw(np.ascontiguousarray(pts, "<f8").tobytes(), 8)
        key = (id(mk), 1, w.pos % 8)
        if key not in cache:
            cache[key] = _encoded(mk, names[cut + 1:], w.pos % 8)
        w.raw(cache[key][0])
    return w.bytes()


def _encoded(mk, names: list[str], phase: int) -> tuple[bytes, int]:
    """Encode a marker's fields once for an alignment phase.

    The fields ``names`` of ``mk`` encoded from ``phase`` (position mod 8), and the offset in
    them at which ``id`` is (or -1).
    """
    types = mk.get_fields_and_field_types()
    w = _Writer()
    w.parts, w.pos = [], phase
    id_at = -1
    for name in names:
        if name == "id":
            w.raw(b"", 4)
            id_at = w.pos - phase
        w.field(types[name], getattr(mk, name))
    return b"".join(w.parts), id_at


def _align(pos: int, n: int) -> int:
    return (pos + n - 1) // n * n


def path_cdr(xy: np.ndarray, qz: np.ndarray, qw: np.ndarray, frame_id: str, sec: int, nanosec: int,
             pose_stamps: np.ndarray | None = None) -> bytes:
    """Encode one nav_msgs/Path.

    One nav_msgs/Path: positions ``xy`` ``(P, 2)`` metres, orientations ``(0, 0, qz, qw)``
    ``(P,)``, the path stamped ``(sec, nanosec)`` in ``frame_id``, and every pose too, or pose i
    ``pose_stamps[i]`` = (sec, nanosec) ``(P, 2)`` int.
    """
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
    if pose_stamps is not None:  # each pose's header starts with its stamp: int32 sec, uint32 nanosec
        st = np.empty((n_poses, 2), "<u4")
        st[:, 0] = np.asarray(pose_stamps[:, 0], np.int64).astype("<i4").view("<u4")
        st[:, 1] = np.asarray(pose_stamps[:, 1], np.int64)
        first = st[0].tobytes() + first[8:]
        rest[:, :8] = st[1:].view(np.uint8).reshape(n_poses - 1, 8)
    return _CDR_LE + head + first + rest.tobytes()


def encoding_matches() -> bool:
    """Tell whether the numpy encoding matches this RMW.

    True if, on this RMW, :func:`path_cdr` and :func:`markers_cdr` give as many bytes as ``rclpy.serialization``
    and they deserialize to the very message the classes build (checked for frame ids of every
    length modulo 8). Bytes are not compared: the RMW leaves alignment padding uninitialised.
    """
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message

    from visualization_msgs.msg import MarkerArray

    from .conversions import headings, marker_parts, trajectories_to_markers, trajectory_to_path

    xy = np.array([[0.5, -1.25], [1.5, 2.0], [3.0, 2.5]])
    yaw = headings(xy)
    for frame in ("", "m", "ma", "map", "odom", "world", "map_abc", "map_abcd"):
        stamp = Time(sec=1234, nanosec=5678)
        # the reference is rclpy's own round trip (it rounds float32 fields such as colours)
        ref = serialize_message(trajectory_to_path(xy, frame, stamp))
        ours = path_cdr(xy, np.sin(yaw / 2), np.cos(yaw / 2), frame, 1234, 5678)
        if len(ours) != len(ref) or deserialize_message(ours, Path) != deserialize_message(ref, Path):
            return False
        trajs = np.stack([xy, xy[::-1] + 0.5, xy * 2])
        ref = serialize_message(trajectories_to_markers(trajs, frame, stamp, 0.1))
        ours = markers_cdr(marker_parts(trajs, frame, stamp, 0.1))
        if len(ours) != len(ref) or deserialize_message(ours, MarkerArray) != deserialize_message(ref, MarkerArray):
            return False
    return True
