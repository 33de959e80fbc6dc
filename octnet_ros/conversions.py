"""OccupancyGrid <-> OccupancyMap, and trajectories -> nav_msgs/Path and MarkerArray (numpy in bulk)."""
from __future__ import annotations

import hashlib
import math

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from visualization_msgs.msg import Marker, MarkerArray

from octnet_core.errors import MapFormatError
from octnet_core.maps import MAX_RESOLUTION, MIN_RESOLUTION, OccupancyMap


def yaw_of(q) -> float:
    """Return the yaw (rad) of a quaternion message (x, y, z, w), normalised first.

    Raises MapFormatError for a quaternion that is no rotation (zero or non-finite length).
    """
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 1e-9):
        raise MapFormatError(f"origin orientation ({x:g}, {y:g}, {z:g}, {w:g}) is not a rotation (quaternion "
                             "of zero or non-finite length)")
    x, y, z, w = x / n, y / n, z / n, w / n
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def grid_to_map(msg: OccupancyGrid, max_cells: int) -> OccupancyMap:
    """Validate and convert an OccupancyGrid; raises MapFormatError naming what is wrong."""
    info = msg.info
    w, h = int(info.width), int(info.height)
    if w <= 0 or h <= 0:
        raise MapFormatError(f"map size is {w}x{h} cells")
    if w * h > max_cells:
        raise MapFormatError(f"map has {w}x{h} = {w * h} cells, more than max_cells = {max_cells}")
    data = np.asarray(msg.data, dtype=np.int8)
    if data.size != w * h:
        raise MapFormatError(f"data has {data.size} values, expected width*height = {w * h}")
    res = float(info.resolution)
    if not (math.isfinite(res) and MIN_RESOLUTION <= res <= MAX_RESOLUTION):
        raise MapFormatError(f"resolution must be a finite number of metres in [{MIN_RESOLUTION:g}, "
                             f"{MAX_RESOLUTION:g}], got {res:g}")
    # the message carries float32: 0.05 arrives as 0.0500000007; take the decimal it was written as
    res = float(np.format_float_positional(np.float32(res), unique=True))
    p, q = info.origin.position, info.origin.orientation
    vals = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in vals):
        raise MapFormatError("origin pose has non-finite values")
    bad = (data < -1) | (data > 100)
    if bad.any():
        raise MapFormatError(f"{int(bad.sum())} cell values outside -1..100")
    return OccupancyMap(data.reshape(h, w), res, (p.x, p.y, yaw_of(q)), "map")


def message_digest(msg: OccupancyGrid) -> bytes:
    """Return a 16-byte digest of a map message's content: its cells, size, resolution, origin and frame.

    Not its stamp: the same map republished (map_server latching again, a SLAM node's periodic
    update of an unchanged map) has the same digest. Any message hashes, valid or not (the cells'
    bytes as they came; about 5 ms for 4 million cells on a 2-core machine).
    """
    info, o = msg.info, msg.info.origin
    h = hashlib.blake2b(digest_size=16)
    try:
        h.update(memoryview(msg.data).cast("B"))
    except TypeError:  # not a buffer (a message built from a list): its values
        h.update(np.asarray(msg.data, dtype=np.int64).tobytes())
    h.update(repr((info.width, info.height, info.resolution, o.position.x, o.position.y, o.position.z,
                   o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w,
                   msg.header.frame_id)).encode())
    return h.digest()


def map_to_grid(m: OccupancyMap, frame_id: str, stamp) -> OccupancyGrid:
    """Return an OccupancyGrid of ``m`` (data filled from the int8 array in bulk)."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(m.resolution)
    msg.info.height, msg.info.width = m.shape
    ox, oy, yaw = m.origin
    msg.info.origin.position.x, msg.info.origin.position.y = ox, oy
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.data = m.data.ravel().tobytes()  # array('b') accepts bytes in bulk
    return msg


def density_to_grid(data: np.ndarray, resolution: float, origin: tuple[float, float, float], frame_id: str,
                    stamp) -> OccupancyGrid:
    """Return an OccupancyGrid of density values ``(h, w)`` int8 (0..100, -1 unknown) on a map's origin."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = data.shape
    ox, oy, yaw = origin
    msg.info.origin.position.x, msg.info.origin.position.y = ox, oy
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.data = np.ascontiguousarray(data, np.int8).tobytes()
    return msg


def headings(traj: np.ndarray) -> np.ndarray:
    """Return the heading along each trajectory.

    ``(..., P, 2)`` -> ``(..., P)`` yaw along the direction of travel (the last point keeps
    the last segment's).
    """
    d = np.diff(traj, axis=-2)
    yaw = np.arctan2(d[..., 1], d[..., 0])
    return np.concatenate([yaw, yaw[..., -1:]], axis=-1) if yaw.shape[-1] else np.zeros(traj.shape[:-1])


def trajectory_to_path(traj: np.ndarray, frame_id: str, stamp) -> Path:
    """One ``(P, 2)`` trajectory (metres) -> nav_msgs/Path with orientations along the motion."""
    path = Path()
    path.header.frame_id = frame_id
    path.header.stamp = stamp
    yaw = headings(traj)
    qz, qw = np.sin(yaw / 2), np.cos(yaw / 2)
    poses = []
    for (x, y), z, w in zip(traj.tolist(), qz.tolist(), qw.tolist()):
        ps = PoseStamped()
        ps.header = path.header
        ps.pose = Pose()
        ps.pose.position.x, ps.pose.position.y = x, y
        ps.pose.orientation.z, ps.pose.orientation.w = z, w
        poses.append(ps)
    path.poses = poses
    return path


MAX_MARKERS = 10000  # LINE_STRIPs per MarkerArray at most: far below RViz's limits


def marker_parts(trajs, frame_id: str, stamp, width: float
                 ) -> list[tuple[Marker, int | None, np.ndarray | None]]:
    """Return the parts of a prediction's MarkerArray.

    The markers of :func:`trajectories_to_markers` (trajectories: ``(K, P, 2)`` or a list of
    ``(P_i, 2)`` metres) as ``(marker without points, id or None, points (N, 3) metres or
    None)``: DELETEALL, a LINE_STRIP per trajectory, SPHERE_LISTs of starts and ends. The
    LINE_STRIPs share one marker object and carry their own id: building 2,000 Marker objects
    costs ~0.1 s.
    """
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    clear.action = Marker.DELETEALL
    parts: list[tuple[Marker, int | None, np.ndarray | None]] = [(clear, None, None)]
    trajs = [np.asarray(t, dtype=np.float64) for t in trajs[:MAX_MARKERS]]
    if not len(trajs):
        return parts
    xyz = [np.concatenate([t, np.zeros((len(t), 1))], axis=1) for t in trajs]
    line = Marker()
    line.header = clear.header
    line.ns, line.type, line.action = "predicted_paths", Marker.LINE_STRIP, Marker.ADD
    line.pose.orientation.w = 1.0
    line.scale.x = width
    line.color.r, line.color.g, line.color.b, line.color.a = 0.9, 0.3, 0.1, 0.8
    parts += [(line, i, t) for i, t in enumerate(xyz)]
    for name, idx, rgb in (("starts", 0, (0.1, 0.8, 0.1)), ("ends", -1, (0.8, 0.1, 0.1))):
        mk = Marker()
        mk.header = clear.header
        mk.ns, mk.id, mk.type, mk.action = name, 0, Marker.SPHERE_LIST, Marker.ADD
        mk.pose.orientation.w = 1.0
        mk.scale.x = mk.scale.y = mk.scale.z = 3 * width
        mk.color.r, mk.color.g, mk.color.b = rgb
        mk.color.a = 0.9
        parts.append((mk, None, np.array([t[idx] for t in xyz])))
    return parts


def trajectories_to_markers(trajs, frame_id: str, stamp, width: float) -> MarkerArray:
    """DELETEALL first, then a LINE_STRIP per trajectory and SPHERE_LISTs of starts and ends."""
    out = MarkerArray()
    for mk, mid, pts in marker_parts(trajs, frame_id, stamp, width):
        if mid is not None:  # a marker of its own, not the shared template
            own = Marker()
            for f in mk.get_fields_and_field_types():
                setattr(own, f, getattr(mk, f))
            own.id, mk = mid, own
        if pts is not None:
            mk.points = [Point(x=x, y=y, z=z) for x, y, z in pts.tolist()]
        out.markers.append(mk)
    return out


def clear_markers(frame_id: str, stamp) -> MarkerArray:
    return trajectories_to_markers(np.zeros((0, 2, 2)), frame_id, stamp, 0.05)


def path_to_observation(msg: Path, map_frame: str):
    """Validate an observed track (nav_msgs/Path, one person, each pose stamped) -> core Observation.

    Raises ValueError naming what is wrong: another frame than the map's, fewer than 2 poses, a
    pose in another frame, non-finite positions or stamps, stamps that do not increase strictly.
    """
    from octnet_core.completion import Observation

    xy = path_points(msg, map_frame)
    t = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in msg.poses])
    if not (np.diff(t) > 0).all():
        raise ValueError("its pose stamps do not increase strictly (each pose needs its own time stamp)")
    return Observation(t, xy)


def path_points(msg: Path, map_frame: str) -> np.ndarray:
    """Validate a track (nav_msgs/Path) -> ``(T, 2)`` metres; ValueError naming what is wrong.

    Wrong: another frame than the map's (the path's or a pose's), fewer than 2 poses, non-finite positions.
    """
    frame = msg.header.frame_id
    if frame != map_frame:
        raise ValueError(f"it is in frame '{frame}', not the map's '{map_frame}'")
    n = len(msg.poses)
    if n < 2:
        raise ValueError(f"it has {n} pose{'s' if n != 1 else ''}; a track needs at least 2")
    others = {p.header.frame_id for p in msg.poses} - {"", map_frame}
    if others:
        raise ValueError(f"poses in frame(s) {', '.join(sorted(others))}, not the map's '{map_frame}'")
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses], dtype=np.float64)
    if not np.isfinite(xy).all():
        raise ValueError("it has non-finite positions")
    return xy


def timed_path(traj: np.ndarray, times: np.ndarray, frame_id: str, stamp) -> Path:
    """Convert a completion ``(P, 2)`` metres to a Path: header ``stamp``, pose j stamped ``stamp + times[j]`` s."""
    path = trajectory_to_path(traj, frame_id, stamp)
    base = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    for ps, dt in zip(path.poses, times.tolist()):
        t = base + int(round(dt * 1e9))
        ps.header = type(path.header)()
        ps.header.frame_id = frame_id
        ps.header.stamp.sec, ps.header.stamp.nanosec = t // 1_000_000_000, t % 1_000_000_000
    return path


def completion_markers(paths: np.ndarray, frame_id: str, stamp, width: float, first_id: int,
                       lifetime_s: float) -> MarkerArray:
    """One observed track's completions ``(K, P, 2)`` as LINE_STRIPs (ns ``conditioned``, ids from ``first_id``).

    No DELETEALL (other people's completions stay); each marker expires after ``lifetime_s``.
    """
    out = MarkerArray()
    life_ns = int(lifetime_s * 1e9)
    for i, t in enumerate(np.asarray(paths, dtype=np.float64)):
        mk = Marker()
        mk.header.frame_id, mk.header.stamp = frame_id, stamp
        mk.ns, mk.id, mk.type, mk.action = "conditioned", int(first_id + i), Marker.LINE_STRIP, Marker.ADD
        mk.pose.orientation.w = 1.0
        mk.scale.x = width
        mk.color.r, mk.color.g, mk.color.b, mk.color.a = 0.1, 0.4, 0.9, 0.8
        mk.lifetime.sec, mk.lifetime.nanosec = life_ns // 1_000_000_000, life_ns % 1_000_000_000
        mk.points = [Point(x=x, y=y, z=0.0) for x, y in t.tolist()]
        out.markers.append(mk)
    return out


def track_to_path(xy: np.ndarray, t: np.ndarray, frame_id: str = "map") -> Path:
    """Build an ``observed_tracks`` message: poses at ``xy`` ``(n, 2)`` metres, pose i stamped ``t[i]`` s.

    ``header.stamp`` is the last pose's, as the predictor expects of a person's track so far.
    """
    msg = Path()
    msg.header.frame_id = frame_id
    for (x, y), s in zip(np.asarray(xy, float).tolist(), np.asarray(t, float).tolist()):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ns = int(round(s * 1e9))
        ps.header.stamp.sec, ps.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        ps.pose.position.x, ps.pose.position.y = x, y
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    if msg.poses:
        msg.header.stamp = msg.poses[-1].header.stamp
    return msg
