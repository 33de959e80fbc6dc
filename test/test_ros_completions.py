"""People the robot sees, over real DDS: observed tracks completed, finished tracks learnt from."""
from __future__ import annotations

import re
import time

import numpy as np
import pytest

from conftest import ROOT

rclpy = pytest.importorskip("rclpy")
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402

from octnet_core.maps import read_map_server_yaml  # noqa: E402
from octnet_ros.conversions import track_to_path  # noqa: E402
from octnet_ros.qos import CONDITIONED_QOS, HEATMAP_QOS, OBSERVED_QOS  # noqa: E402
from octnet_ros.testing import start_node, stop_node  # noqa: E402

EXAMPLE = ROOT / "octnet_core/data/example_office.yaml"
# the example office's long corridor runs along y = 0.25 m, x from -9 to 8.75 m (free cells)
CORRIDOR_Y = 0.25


def track_msg(xy: np.ndarray, t: np.ndarray, frame: str = "map") -> Path:
    """Build one person's track message (the package's own helper)."""
    return track_to_path(xy, t, frame)


def walker(t0: float = 100.0, n: int = 8, x0: float = -6.0) -> tuple[np.ndarray, np.ndarray]:
    """Return a person walking along the corridor at 1 m/s, a pose every 0.4 s: (xy, t)."""
    t = t0 + 0.4 * np.arange(n)
    return np.stack([x0 + (t - t0), np.full(n, CORRIDOR_Y)], axis=1), t


def _stamp(s) -> int:
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _wait_map(listener, pred) -> None:
    assert listener.spin_until(lambda: listener.node.count_subscribers("/observed_tracks") >= 1
                               and listener.node.count_publishers("/map") >= 1, 30, 0.1), "nodes did not come up"


def test_an_observed_track_gets_k_completions_in_free_space_stamped_as_specified(ros_env, listener):
    node = listener.node
    got: list = []
    node.create_subscription(Path, "predicted_paths/conditioned", got.append, CONDITIONED_QOS)
    obs_pub = node.create_publisher(Path, "observed_tracks", OBSERVED_QOS)
    pub = start_node("octnet_ros.map_publisher", ros_env, f"yaml_filename:={EXAMPLE}")
    pred = start_node("octnet_ros.predictor", ros_env, "trajectories_per_window:=4")
    try:
        _wait_map(listener, pred)
        assert listener.spin_until(lambda: node.count_subscribers("/observed_tracks") >= 1
                                   and node.count_publishers("/predicted_paths/conditioned") >= 1, 30, 0.1)
        xy, t = walker()
        msg = track_msg(xy, t)
        # the map may still be on its way to the predictor: resend until completions come back
        end = time.time() + 60
        while not got and time.time() < end:
            obs_pub.publish(msg)
            listener.spin_until(lambda: len(got) > 0, 3.0)
        assert listener.spin_until(lambda: len(got) >= 20, 10), f"{len(got)} completions arrived"
        listener.spin_until(lambda: False, 0.5)
        mine = [p for p in got if _stamp(p.header.stamp) == _stamp(msg.header.stamp)]
        assert len(mine) % 20 == 0 and len(mine) >= 20  # K = 20 per message (resent messages: another 20 each)
        m = read_map_server_yaml(EXAMPLE)
        base = _stamp(msg.header.stamp)
        speeds = []
        for p in mine[:20]:
            assert p.header.frame_id == "map"
            pts = np.array([[q.pose.position.x, q.pose.position.y] for q in p.poses])
            assert len(pts) == 13  # 4.8 s every 0.4 s, and the start
            assert np.allclose(pts[0], xy[-1], atol=1e-9)  # starts at the last observed position
            assert not m.cells_blocked(m.world_to_grid(pts)).any()  # in free space
            dt = np.array([_stamp(q.header.stamp) - base for q in p.poses]) * 1e-9
            assert np.allclose(dt, 0.4 * np.arange(13), atol=1e-6)  # stamped at the predicted times
            speeds.append(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() / 4.8)
        # at the person's 1 m/s, give or take the speed noise (or less: stopped short of a wall)
        assert 0.7 < np.median(speeds) < 1.3 and max(speeds) < 3.0
        assert pred.poll() is None
    finally:
        log = stop_node(pred)
        stop_node(pub)
    assert "Traceback" not in log


def test_bad_observed_tracks_get_their_warnings_and_the_node_keeps_serving(ros_env, listener):
    node = listener.node
    got: list = []
    node.create_subscription(Path, "predicted_paths/conditioned", got.append, CONDITIONED_QOS)
    obs_pub = node.create_publisher(Path, "observed_tracks", OBSERVED_QOS)
    pred = start_node("octnet_ros.predictor", ros_env, "trajectories_per_window:=4")
    pub = None
    try:
        assert listener.spin_until(lambda: node.count_subscribers("/observed_tracks") >= 1, 30, 0.1)
        listener.spin_until(lambda: False, 1.0)
        xy, t = walker()
        obs_pub.publish(track_msg(xy, t))  # before any map
        pub = start_node("octnet_ros.map_publisher", ros_env, f"yaml_filename:={EXAMPLE}")
        _wait_map(listener, pred)
        listener.spin_until(lambda: False, 3.0)  # the latched map reaches the predictor
        bad = [track_msg(xy, t, frame="odom"),  # another frame
               track_msg(xy[:1], t[:1]),  # one pose
               track_msg(np.where(np.arange(8)[:, None] == 3, np.nan, xy), t),  # a non-finite position
               track_msg(xy, t[::-1]),  # stamps decreasing
               track_msg(xy, np.full(8, 100.0))]  # stamps all equal
        for b in bad:
            obs_pub.publish(b)
        listener.spin_until(lambda: False, 1.0)
        good = track_msg(xy, t + 50)
        end = time.time() + 30
        while not got and time.time() < end:
            obs_pub.publish(good)
            listener.spin_until(lambda: len(got) > 0, 3.0)
        assert got, "no completion after the bad tracks"
        assert all(_stamp(p.header.stamp) == _stamp(good.header.stamp) for p in got)  # none for a bad track
        assert pred.poll() is None
    finally:
        log = stop_node(pred)
        if pub:
            stop_node(pub)
    for text in ("no map has been received yet", "in frame 'odom', not the map's 'map'", "it has 1 pose",
                 "non-finite positions", "do not increase strictly"):
        assert text in log, text
    assert log.count("do not increase strictly") >= 2
    assert "Traceback" not in log


def _heat_on_corridor(grid: OccupancyGrid, m, y: float = CORRIDOR_Y) -> float:
    """Mean heat (0..100) of the heat map's cells along the line at ``y`` (m) over the mean of its free cells."""
    h, w = grid.info.height, grid.info.width
    data = np.array(grid.data, np.int16).reshape(h, w)
    res, ox, oy = grid.info.resolution, grid.info.origin.position.x, grid.info.origin.position.y
    rr, cc = np.mgrid[0:h, 0:w]
    centres = np.stack([ox + (cc + 0.5) * res, oy + (rr + 0.5) * res], -1)
    free = ~m.cells_blocked(m.world_to_grid(centres))
    line = free & (np.abs(centres[..., 1] - y) < 0.3) & (np.abs(centres[..., 0]) < 7.5)
    return float(data[line].mean() / max(data[free].mean(), 1e-9))


def test_finished_tracks_move_the_next_prediction_towards_them(ros_env, listener):
    node = listener.node
    heat: list = []
    node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heat.append, HEATMAP_QOS)
    done_pub = node.create_publisher(Path, "observed_tracks/complete", OBSERVED_QOS)
    pub = start_node("octnet_ros.map_publisher", ros_env, f"yaml_filename:={EXAMPLE}")
    pred = start_node("octnet_ros.predictor", ros_env, "trajectories_per_window:=8", "relearn_every:=5")
    try:
        assert listener.spin_until(lambda: len(heat) >= 1, 60), "no first prediction"
        m = read_map_server_yaml(EXAMPLE)
        # a lane 0.6 m from the corridor's lower wall, off its centre line where the prior (shaped by
        # clearance) already peaks
        lane = CORRIDOR_Y - 1.15
        before = _heat_on_corridor(heat[-1], m, lane)
        assert listener.spin_until(lambda: node.count_subscribers("/observed_tracks/complete") >= 1, 20, 0.1)
        for i in range(5):  # five people walked the corridor end to end
            xy, t = walker(200.0 + 30 * i, n=41, x0=-8.0)
            xy[:, 1] = lane + 0.1 * np.sin(np.arange(41) + i)
            done_pub.publish(track_msg(xy, t))
        assert listener.spin_until(lambda: len(heat) >= 2, 60), "no prediction after 5 finished tracks"
        after = _heat_on_corridor(heat[-1], m, lane)
        # the same building, grown (unknown all round it, as a SLAM map grows): the tracks are kept;
        # then another building (the map somewhere else): they are dropped
        from octnet_core.maps import OccupancyMap
        from octnet_ros.conversions import map_to_grid
        from octnet_ros.qos import MAP_QOS

        map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
        grown = OccupancyMap(np.pad(m.data, 10, constant_values=-1), m.resolution,
                             (m.origin[0] - 10 * m.resolution, m.origin[1] - 10 * m.resolution, 0.0))
        elsewhere = OccupancyMap(m.data, m.resolution, (m.origin[0] + 100.0, m.origin[1], 0.0))
        for other in (grown, elsewhere):
            n = len(heat)
            map_pub.publish(map_to_grid(other, "map", node.get_clock().now().to_msg()))
            assert listener.spin_until(lambda: len(heat) > n, 60), "no prediction on the new map"
        assert pred.poll() is None
    finally:
        log = stop_node(pred)
        stop_node(pub)
    lines = [ln for ln in log.splitlines() if "prediction: map" in ln]
    assert "5 finished tracks learnt from" in lines[1] and "5 finished tracks learnt from" in lines[2]  # grown: kept
    assert "another building: 5 finished tracks dropped" in log
    assert "0 finished tracks learnt from" in lines[3]
    assert after > 1.2 * before, (before, after)


def test_the_demo_draws_a_prediction_and_an_observed_tracks_completions(ros_env, tmp_path):
    import subprocess
    import sys

    a, b, c = tmp_path / "paths.png", tmp_path / "completions.png", tmp_path / "heat.png"
    r = subprocess.run([sys.executable, "-m", "octnet_ros.demo", "--out", str(a), "--completions-out", str(b),
                        "--heatmap-out", str(c)], env=ros_env, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "paths arrived on predicted_paths" in r.stdout and "20 completions of one observed track" in r.stdout
    heat = re.search(r"heat map on predicted_paths/heatmap: (\d+)x(\d+) cells at 0.25 m \(frame 'map'\), "
                     r"(\d+) of (\d+) known cells with density", r.stdout)
    assert heat, r.stdout
    assert (int(heat[1]), int(heat[2])) == (80, 80)  # the 20 m example map at heatmap_resolution 0.25 m
    assert 0 < int(heat[3]) <= int(heat[4])
    assert a.stat().st_size > 1000 and b.stat().st_size > 1000 and c.stat().st_size > 1000


def test_a_model_that_cannot_condition_says_so_and_the_node_keeps_serving(ros_env, listener):
    from octnet_core.methods import shipped_model_path

    node = listener.node
    obs_pub = node.create_publisher(Path, "observed_tracks", OBSERVED_QOS)
    pub = start_node("octnet_ros.map_publisher", ros_env, f"yaml_filename:={EXAMPLE}")
    pred = start_node("octnet_ros.predictor", ros_env, f"model_path:={shipped_model_path('cvae')}",
                      "trajectories_per_window:=4")
    heat: list = []
    node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heat.append, HEATMAP_QOS)
    try:
        assert listener.spin_until(lambda: len(heat) >= 1, 60), "no prediction"  # the map has arrived
        xy, t = walker()
        obs_pub.publish(track_msg(xy, t))
        listener.spin_until(lambda: False, 2.0)
        assert pred.poll() is None
    finally:
        log = stop_node(pred)
        stop_node(pub)
    assert "cannot complete 1 observed track(s): completions condition a Gaussian mixture" in log
    assert "Traceback" not in log
