"""The nodes in separate processes over real DDS on localhost, in a domain of their own."""
from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest

from conftest import ROOT, complete_predictions

rclpy = pytest.importorskip("rclpy")
from nav_msgs.msg import Path  # noqa: E402
from octnet_ros.qos import MARKERS_QOS  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from octnet_core.cli import main as cli_main  # noqa: E402
from octnet_core.maps import read_map_server_yaml  # noqa: E402
from octnet_ros.testing import start_node, stop_node  # noqa: E402

EXAMPLE = ROOT / "octnet_core/data/example_office.yaml"

# No reruns: the node's outputs are transient_local, so a subscription matched after a prediction
# went out still receives it (the race that made these tests flaky).


_start, _stop = start_node, stop_node


def test_latched_map_is_predicted_on_and_paths_lie_in_free_space(ros_env, listener, tmp_path):
    node, executor = listener.node, listener.executor
    paths, markers = listener.outputs()
    pub = _start("octnet_ros.map_publisher", ros_env, f"yaml_filename:={EXAMPLE}")
    pred = None
    try:
        listener.spin_until(lambda: node.count_publishers("/map") >= 1, 20, 0.1)
        assert node.count_publishers("/map") == 1, "map_publisher did not come up"
        # the map is latched before the predictor exists; the paths are latched for us in turn,
        # however late our subscription is matched
        # one tiling (no coarse one), so the map is one window and its 12 samples are the prediction
        pred = _start("octnet_ros.predictor", ros_env, "model_cell_size:=0.5", "trajectories_per_window:=12",
                      "coarse_scale:=0.0", params_file=str(ROOT / "config/predictor.yaml"))
        assert listener.spin_until(lambda: markers and len(markers[-1].markers) > 1 and len(paths) >= 12, 40), \
            "no prediction arrived"
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
        m = read_map_server_yaml(EXAMPLE)
        stamps = {(p.header.stamp.sec, p.header.stamp.nanosec) for p in paths}
        last = max(stamps)
        batch = [p for p in paths if (p.header.stamp.sec, p.header.stamp.nanosec) == last]
        assert len(batch) == 12
        for p in batch:
            assert p.header.frame_id == "map" and len(p.poses) == 50
            xy = np.array([[q.pose.position.x, q.pose.position.y] for q in p.poses])
            assert not m.cells_blocked(m.world_to_grid(xy)).any()  # metres, map frame, free cells
            q = p.poses[0].pose.orientation
            d = xy[1] - xy[0]
            assert np.isclose(np.arctan2(2 * q.w * q.z, 1 - 2 * q.z ** 2), np.arctan2(d[1], d[0]), atol=1e-6)
        ma = markers[-1]
        assert ma.markers[0].action == ma.markers[0].DELETEALL
        assert sum(mk.type == mk.LINE_STRIP for mk in ma.markers) == 12
        assert pred.poll() is None and pub.poll() is None
    finally:
        log = _stop(pred) if pred else ""
        _stop(pub)
    assert "prediction: map 40x40" in log
    # the CLI gives the very same paths for this map, model and seed (tiled as the node tiles it:
    # one window at 0.5 m and no coarse tiling, so its 12 samples are the routes, longest first)
    seed = int(re.findall(r"prediction: map 40x40 .*? seed (\d+),", log)[-1])
    out = tmp_path / "cli.json"
    assert cli_main(["generate", "--map", str(EXAMPLE), "--cell-size", "0.5", "--per-window", "12", "--points", "50",
                     "--coarse-scale", "0", "--seed", str(seed), "--out", str(out)]) == 0
    cli = np.array(json.loads(out.read_text())["maps"]["example_office.yaml"]["trajectories"])
    node_xy = np.array([[[q.pose.position.x, q.pose.position.y] for q in p.poses] for p in batch])
    assert cli.shape == node_xy.shape == (12, 50, 2)
    assert np.abs(cli - node_xy).max() < 1e-4  # the CLI's JSON holds 4 decimals


def test_bad_maps_never_kill_the_node_and_the_next_good_map_is_served(ros_env, listener):
    from nav_msgs.msg import OccupancyGrid

    from octnet_ros.conversions import map_to_grid
    from octnet_ros.qos import MAP_QOS

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    markers: list[MarkerArray] = []
    node.create_subscription(MarkerArray, "predicted_paths/markers", markers.append, MARKERS_QOS)
    pred = _start("octnet_ros.predictor", ros_env, "model_cell_size:=0.5", "max_cells:=1000000")
    good = read_map_server_yaml(EXAMPLE)
    try:
        listener.wait_for_predictor()
        stamp = node.get_clock().now().to_msg()
        bad = []
        m = map_to_grid(good, "map", stamp)
        m.data = m.data[:-3]
        bad.append(m)  # data length != width*height
        for res in (0.0, float("nan"), -1.0):
            m = map_to_grid(good, "map", stamp)
            m.info.resolution = res
            bad.append(m)
        m = map_to_grid(good, "map", stamp)
        m.info.width = m.info.height = 0
        m.data = []
        bad.append(m)  # zero size
        m = map_to_grid(good, "map", stamp)
        m.info.origin.position.x = float("inf")
        bad.append(m)
        m = OccupancyGrid()
        m.header.frame_id = "map"
        m.info.width = m.info.height = 2000
        m.info.resolution = 0.05
        m.data = bytes(2000 * 2000)
        bad.append(m)  # over max_cells
        for fill in (100, -1):  # all occupied, all unknown: no window with free space
            m = map_to_grid(good, "map", stamp)
            m.data = bytes([fill & 0xFF]) * (good.shape[0] * good.shape[1])
            bad.append(m)
        # a first good map, answered, proves publisher and subscriptions are matched both ways
        map_pub.publish(map_to_grid(good, "map", stamp))
        assert listener.spin_until(lambda: any(len(ma.markers) > 1 for ma in markers), 20), \
            "no prediction for the first good map"
        for b in bad:  # each bad map is answered by clearing the markers; wait for that before the next
            markers.clear()
            map_pub.publish(b)
            assert listener.spin_until(lambda: any(len(ma.markers) == 1 for ma in markers), 10), \
                "no marker clearing for a bad map"
        assert pred.poll() is None, "the predictor died on a bad map"
        markers.clear()
        changed = good.data.copy()
        changed[0, 0] = 100 - changed[0, 0]  # new content: an identical map would not be predicted again
        from octnet_core.maps import OccupancyMap

        map_pub.publish(map_to_grid(OccupancyMap(changed, good.resolution, good.origin), "map",
                                    node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: any(len(ma.markers) > 1 for ma in markers), 20, 0.1), \
            "no prediction for the good map after bad ones"
    finally:
        log = _stop(pred)
    for text in ("data has", "resolution must be", "map size is 0x0", "non-finite", "more than max_cells",
                 "no 40x40-cell window"):
        assert text in log, f"{text!r} missing from the predictor's log:\n{log}"


def test_unchanged_republish_is_ignored_regenerate_resamples_and_growing_maps_are_handled(ros_env, listener):
    from nav_msgs.msg import OccupancyGrid

    from octnet_core.maps import OccupancyMap
    from octnet_ros.conversions import map_to_grid
    from octnet_ros.qos import MAP_QOS

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    paths, markers = listener.outputs()
    regen = node.create_client(Trigger, "/predictor/regenerate")
    pred = _start("octnet_ros.predictor", ros_env, "model_cell_size:=0.5")
    good = read_map_server_yaml(EXAMPLE)

    seen: set = set()

    def wait_prediction(timeout=20.0):
        """Tell whether a prediction not seen before (by stamp) has arrived whole."""
        def new() -> bool:
            fresh = set(complete_predictions(paths, markers)) - seen
            seen.update(fresh)
            return bool(fresh)

        return listener.spin_until(new, timeout)

    def last_batch():
        return max(complete_predictions(paths, markers).items())[1]

    try:
        listener.wait_for_predictor("/predicted_paths")
        map_pub.publish(map_to_grid(good, "map", node.get_clock().now().to_msg()))
        assert wait_prediction(), "no prediction for the first map"
        first = [[(q.pose.position.x, q.pose.position.y) for q in p.poses] for p in last_batch()]
        markers.clear()
        map_pub.publish(map_to_grid(good, "map", node.get_clock().now().to_msg()))  # same content
        assert not wait_prediction(3.0), "an unchanged map was predicted on again"
        assert regen.wait_for_service(timeout_sec=5)
        fut = regen.call_async(Trigger.Request())
        assert wait_prediction(), "regenerate did not predict"
        assert fut.done() and fut.result().success
        second = [[(q.pose.position.x, q.pose.position.y) for q in p.poses] for p in last_batch()]
        assert first != second  # a fresh sample set
        # the map grows and its origin moves, as under slam_toolbox
        big = np.full((60, 70), 100, np.int8)
        big[10:50, 20:60] = good.data
        grown = OccupancyMap(big, 0.5, (-20.0, -15.0, 0.0))
        markers.clear()
        map_pub.publish(map_to_grid(grown, "map", node.get_clock().now().to_msg()))
        assert wait_prediction(), "no prediction for the grown map"
        for p in last_batch():
            xy = np.array([[q.pose.position.x, q.pose.position.y] for q in p.poses])
            assert not grown.cells_blocked(grown.world_to_grid(xy)).any()
        assert pred.poll() is None
    finally:
        _stop(pred)


def test_a_hundred_malformed_maps_interleaved_with_good_ones(ros_env, listener):
    from nav_msgs.msg import OccupancyGrid

    from octnet_core.maps import OccupancyMap
    from octnet_ros.conversions import map_to_grid
    from octnet_ros.qos import MAP_QOS

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    markers: list[MarkerArray] = []
    node.create_subscription(MarkerArray, "predicted_paths/markers", markers.append, MARKERS_QOS)
    pred = _start("octnet_ros.predictor", ros_env, "model_cell_size:=0.5", "max_cells:=1000000",
                  "trajectories_per_window:=3")
    good = read_map_server_yaml(EXAMPLE)

    def answered(kind, timeout=15.0) -> bool:
        """Spin until a MarkerArray arrives: a clearing one (1 marker) or a prediction (> 1)."""
        return listener.spin_until(lambda: any((len(ma.markers) == 1) == (kind == "clear") for ma in markers),
                                   timeout, 0.02)

    def malformed(i):
        m = map_to_grid(good, "map", node.get_clock().now().to_msg())
        k = i % 8
        if k == 0:
            m.data = m.data[: -(1 + i % 7)]
        elif k == 1:  # zero, NaN, negative, infinite, denormal (float32 1e-45) and absurdly coarse
            m.info.resolution = (0.0, float("nan"), -0.5, float("inf"), 1e-45, 1e9)[i % 6]
        elif k == 2:
            m.info.origin.position.y = float("nan")
        elif k == 3:
            m.info.width, m.info.height, m.data = 0, 0, []
        elif k == 4:  # an origin orientation that is no rotation
            q = m.info.origin.orientation
            q.x = q.y = q.z = q.w = 0.0 if (i // 8) % 2 == 0 else float("nan")
        elif k == 5:  # cell values outside -1..100 (int8 101..127, -2..-128)
            data = np.frombuffer(bytes(m.data), np.int8).copy()
            data[i % data.size] = (101, -2, 127, -128)[(i // 8) % 4]
            m.data = data.tobytes()
        elif k == 6:  # width x height that disagrees with the data
            m.info.width += 1
        else:  # no free window: all occupied or all unknown, alternately (an unchanged map is ignored)
            m.data = bytes([100 if (i // 8) % 2 == 0 else 0xFF]) * (good.shape[0] * good.shape[1])
        return m

    try:
        listener.wait_for_predictor()
        served = 0
        for i in range(100):
            markers.clear()
            map_pub.publish(malformed(i))
            assert answered("clear"), f"malformed map {i} was not answered by clearing the markers"
            if i % 10 == 9:  # a good map (new content each time) after every ten bad ones
                data = good.data.copy()
                data[0, i // 10] = 0 if data[0, i // 10] else 100
                markers.clear()
                map_pub.publish(map_to_grid(OccupancyMap(data, good.resolution, good.origin), "map",
                                            node.get_clock().now().to_msg()))
                assert answered("prediction"), f"good map after {i + 1} bad ones was not predicted on"
                served += 1
        assert served == 10 and pred.poll() is None
    finally:
        log = _stop(pred)
    # a map still pending when a newer one arrives is replaced (keep only the latest), so not every
    # one of the hundred need be logged; every kind must be, and each with its reason
    for text in ("data has", "resolution must be", "non-finite", "map size is 0x0", "no 40x40-cell window",
                 "is not a rotation", "outside -1..100"):
        assert text in log, text
    assert "Traceback" not in log, log[log.find("Traceback") - 300:][:3000]


def test_a_large_rotated_map_is_tiled_and_every_pose_is_free(ros_env, listener):
    from nav_msgs.msg import OccupancyGrid

    from octnet_core.maps import OccupancyMap
    from octnet_ros.conversions import map_to_grid
    from octnet_ros.qos import MAP_QOS

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    paths, markers = listener.outputs()
    shallow: list[Path] = []  # an ordinary subscription: reliable, volatile, depth 100
    node.create_subscription(Path, "predicted_paths", shallow.append, 100)
    # 2000 x 2000 cells at 0.05 m: 2 m corridors every 6 m, an unknown strip, a rotated origin
    data = np.full((2000, 2000), 100, np.int8)
    for k in range(60, 2000, 120):
        data[k:k + 40, :] = 0
        data[:, k:k + 40] = 0
    data[:100] = -1
    big = OccupancyMap(data, 0.05, (12.0, -30.0, 0.3))
    pred = _start("octnet_ros.predictor", ros_env, "max_cells:=5000000", "trajectories_per_window:=2")
    try:
        listener.wait_for_predictor("/predicted_paths")
        map_pub.publish(map_to_grid(big, "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: complete_predictions(paths, markers), 90), "no prediction"
        # more routes than max_paths: the default 100 go out, and a subscriber of depth 100 gets them all
        assert len(paths) == 100
        assert listener.spin_until(lambda: len(shallow) >= 100, 10) and len(shallow) == 100
        xy = np.array([[q.pose.position.x, q.pose.position.y] for p in paths for q in p.poses])
        assert not big.cells_blocked(big.world_to_grid(xy)).any()  # metres, rotated frame, free cells
        assert all(p.header.frame_id == "map" for p in paths)
    finally:
        log = _stop(pred)
    found = re.search(r"map 2000x2000 at 0.05 m, (\d+) windows of 0.25 m cells(?: and \d+ of 0.5 m)?, (\d+) valid "
                      r"samples joined into "
                      r"(\d+) routes, 100 published", log)
    assert found and int(found[3]) > 100, log


def test_parameters_are_checked_by_their_descriptors_and_one_sigint_stops_the_node(ros_env, listener):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    node = listener.node
    setp = node.create_client(SetParameters, "/predictor/set_parameters")
    regen = node.create_client(Trigger, "/predictor/regenerate")
    pred = _start("octnet_ros.predictor", ros_env)
    try:
        assert listener.spin_until(lambda: setp.service_is_ready() and regen.service_is_ready(), 30, 0.1), \
            "predictor did not come up"

        def value(v) -> ParameterValue:
            if isinstance(v, bool):
                return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
            if isinstance(v, int):
                return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
            if isinstance(v, float):
                return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
            return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)

        def set_one(name, v):
            answer = listener.call(setp, SetParameters.Request(parameters=[Parameter(name=name, value=value(v))]))
            assert answer is not None, "no answer from set_parameters"
            return answer.results[0]

        for name, v in [("window_stride", 0), ("window_stride", 41), ("window_stride", 2.5), ("window_stride", True),
                        ("model_cell_size", -0.1), ("model_cell_size", float("nan")), ("temperature", 11.0),
                        ("min_free_fraction", "lots"), ("seed", -2), ("model_path", "/elsewhere"),
                        ("map_durability", "volatile")]:
            r = set_one(name, v)
            assert not r.successful and r.reason, (name, v)
        assert set_one("window_stride", 10).successful and set_one("model_cell_size", 0.3).successful
        assert listener.call(regen, Trigger.Request()) is not None
        t = time.perf_counter()
        pred.send_signal(2)  # one SIGINT
        pred.wait(timeout=5)
        assert time.perf_counter() - t < 2.0 and pred.returncode == 0
    finally:
        _stop(pred)
