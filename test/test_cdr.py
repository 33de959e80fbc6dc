"""The numpy CDR encoding of nav_msgs/Path against rclpy's own (de)serialization."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
from builtin_interfaces.msg import Time  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from octnet_ros.cdr import encoding_matches, path_cdr  # noqa: E402
from octnet_ros.conversions import headings, trajectory_to_path  # noqa: E402


def test_encoding_matches_this_rmw():
    assert encoding_matches()


@pytest.mark.parametrize("n_poses", [1, 2, 50, 333])
@pytest.mark.parametrize("frame", ["map", "a_longer_frame_id", "x"])
def test_path_bytes_deserialize_to_the_message_the_classes_build(n_poses, frame):
    rng = np.random.default_rng(n_poses)
    xy = rng.normal(0, 50, (n_poses, 2))
    half = headings(xy) / 2
    ours = path_cdr(xy, np.sin(half), np.cos(half), frame, 1765432100, 999_999_999)
    ref = trajectory_to_path(xy, frame, Time(sec=1765432100, nanosec=999_999_999))
    assert len(ours) == len(serialize_message(ref))
    assert deserialize_message(ours, Path) == ref


def test_headings_are_batched():
    trajs = np.random.default_rng(0).normal(size=(4, 7, 2))
    assert np.array_equal(headings(trajs), np.stack([headings(t) for t in trajs]))


@pytest.mark.parametrize("n_paths", [0, 1, 3, 40])
@pytest.mark.parametrize("frame", ["map", "x", "a_longer_frame_id"])
def test_marker_bytes_deserialize_to_what_rclpy_round_trips(n_paths, frame):
    from visualization_msgs.msg import MarkerArray

    from octnet_ros.cdr import markers_cdr
    from octnet_ros.conversions import marker_parts, trajectories_to_markers

    trajs = np.random.default_rng(n_paths).normal(0, 20, (n_paths, 17, 2))
    stamp = Time(sec=7, nanosec=11)
    ours = markers_cdr(marker_parts(trajs, frame, stamp, 0.1))
    ref = serialize_message(trajectories_to_markers(trajs, frame, stamp, 0.1))
    assert len(ours) == len(ref)
    got, want = deserialize_message(ours, MarkerArray), deserialize_message(ref, MarkerArray)
    assert got == want and len(got.markers) == (n_paths + 3 if n_paths else 1)


@pytest.mark.parametrize("frame", ["map", "a_longer_frame_id"])
def test_timed_path_bytes_carry_each_pose_stamp(frame):
    from octnet_ros.conversions import timed_path

    xy = np.random.default_rng(3).normal(0, 5, (13, 2))
    times = 0.4 * np.arange(13)
    stamp = Time(sec=1765432100, nanosec=900_000_000)
    ref = timed_path(xy, times, frame, stamp)
    ns = 1765432100 * 1_000_000_000 + 900_000_000 + np.round(times * 1e9).astype(np.int64)
    half = headings(xy) / 2
    ours = path_cdr(xy, np.sin(half), np.cos(half), frame, stamp.sec, stamp.nanosec,
                    np.stack([ns // 1_000_000_000, ns % 1_000_000_000], axis=1))
    assert deserialize_message(ours, Path) == ref
    assert ref.poses[3].header.stamp.sec == 1765432102 and ref.poses[3].header.stamp.nanosec == 100_000_000
