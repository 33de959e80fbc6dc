"""The predictor under odd input, floods, parameter changes and signals (separate processes, DDS)."""
from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT, complete_predictions

rclpy = pytest.importorskip("rclpy")
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from octnet_core.maps import OccupancyMap, read_map_server_yaml  # noqa: E402
from octnet_ros.conversions import map_to_grid, track_to_path  # noqa: E402
from octnet_ros.qos import CONDITIONED_QOS, MAP_QOS, MARKERS_QOS, OBSERVED_QOS, PATHS_QOS  # noqa: E402
from octnet_ros.testing import start_node, stop_node  # noqa: E402

EXAMPLE = ROOT / "octnet_core/data/example_office.yaml"


def _room(n: int = 100, res: float = 0.1) -> np.ndarray:
    data = np.full((n, n), 100, np.int8)
    data[5:n - 5, 5:n - 5] = 0
    data[n // 2 - 2:n // 2 + 2, 5:n // 2] = 100  # a wall into the room
    return data


def _batches(paths: list[Path]) -> dict:
    out: dict = {}
    for p in paths:
        out.setdefault((p.header.stamp.sec, p.header.stamp.nanosec), []).append(p)
    return out


def test_origin_quaternions_of_any_length_are_normalised_and_zero_is_refused(ros_env, listener):
    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    paths, markers = listener.outputs()
    pred = start_node("octnet_ros.predictor", ros_env, "model_cell_size:=0.1", "trajectories_per_window:=5")
    try:
        listener.wait_for_predictor()
        yaw = 0.7
        for i, k in enumerate((1e-3, 0.5, 2.0, 10.0)):
            data = _room()
            data[0, i] = 0  # new content each time
            m = OccupancyMap(data, 0.1, (1.0, -2.0, yaw))
            msg = map_to_grid(m, "map", node.get_clock().now().to_msg())
            q = msg.info.origin.orientation
            q.z, q.w = k * math.sin(yaw / 2), k * math.cos(yaw / 2)
            markers.clear()
            paths.clear()
            map_pub.publish(msg)
            assert listener.spin_until(lambda: complete_predictions(paths, markers), 20), f"no prediction, k={k}"
            batch = max(complete_predictions(paths, markers).items())[1]
            xy = np.array([[q.pose.position.x, q.pose.position.y] for p in batch for q in p.poses])
            assert len(batch) > 0 and not m.cells_blocked(m.world_to_grid(xy)).any(), f"poses off free cells, k={k}"
        msg = map_to_grid(OccupancyMap(_room(), 0.1), "map", node.get_clock().now().to_msg())
        msg.info.origin.orientation.w = 0.0
        markers.clear()
        map_pub.publish(msg)
        assert listener.spin_until(lambda: any(len(ma.markers) == 1 for ma in markers), 10), "no clearing"
    finally:
        log = stop_node(pred)
    assert "is not a rotation" in log


def test_one_sigint_stops_the_node_twenty_times_in_a_row(ros_env, listener):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_srvs.srv import Trigger

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    map_pub.publish(map_to_grid(read_map_server_yaml(EXAMPLE), "map", node.get_clock().now().to_msg()))
    setp = node.create_client(SetParameters, "/predictor/set_parameters")
    regen = node.create_client(Trigger, "/predictor/regenerate")
    times = []
    for run in range(20):
        pred = start_node("octnet_ros.predictor", ros_env)
        try:
            assert listener.spin_until(lambda: setp.service_is_ready() and regen.service_is_ready(), 30, 0.05), \
                f"run {run}: predictor did not come up"
            value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=3 + run % 5)
            answers = [listener.call(regen, Trigger.Request()),
                       listener.call(setp, SetParameters.Request(
                           parameters=[Parameter(name="trajectories_per_window", value=value)])),
                       listener.call(regen, Trigger.Request())]
            assert all(a is not None for a in answers), f"run {run}: no answers"
            t = time.perf_counter()
            pred.send_signal(2)  # one SIGINT, while predictions are requested or running
            try:
                pred.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pytest.fail(f"run {run}: the predictor ignored SIGINT for 10 s; its output and stacks:\n"
                            f"{stop_node(pred, timeout=0.1)[-6000:]}")
            times.append(time.perf_counter() - t)
            if pred.returncode != 0:
                pytest.fail(f"run {run}: exit status {pred.returncode}; its output:\n{stop_node(pred)[-3000:]}")
        finally:
            stop_node(pred)
    assert max(times) < 2.0, f"SIGINT to exit took up to {max(times):.2f} s: {np.round(times, 2)}"


def test_sigusr1_prints_every_threads_stack_and_the_node_goes_on(ros_env, listener):
    """What a hung node is doing: ``kill -USR1 PID`` dumps its threads' stacks; it keeps serving and stops on SIGINT."""
    from std_srvs.srv import Trigger

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    map_pub.publish(map_to_grid(read_map_server_yaml(EXAMPLE), "map", node.get_clock().now().to_msg()))
    markers: list[MarkerArray] = []
    node.create_subscription(MarkerArray, "predicted_paths/markers", markers.append, MARKERS_QOS)
    regen = node.create_client(Trigger, "/predictor/regenerate")
    pred = start_node("octnet_ros.predictor", ros_env)
    try:
        assert listener.spin_until(regen.service_is_ready, 30, 0.05), "predictor did not come up"
        # the map is in once its first prediction is out: regenerate succeeds from then on (before
        # it, "no map received yet" is a correct answer; the latched map's discovery takes its time)
        assert listener.spin_until(lambda: any(len(m.markers) > 1 for m in markers), 30, 0.05), "no prediction"
        # an answer comes from the spinning executor: the node's __init__ is over, its workers started
        # (the service is visible from its creation in __init__, before them)
        answer = listener.call(regen, Trigger.Request())
        assert answer is not None and answer.success, f"before SIGUSR1: {answer}"
        pred.send_signal(signal.SIGUSR1)
        listener.spin_until(lambda: False, 1.0, 0.05)
        assert pred.poll() is None, "SIGUSR1 stopped the node"
        answer = listener.call(regen, Trigger.Request())
        assert answer is not None, "no answer after SIGUSR1"
        assert answer.success, f"after SIGUSR1: {answer.message}"
    finally:
        log = stop_node(pred)
    assert pred.returncode == 0, log[-3000:]
    assert log.count("most recent call first") >= 3, log[-3000:]  # the executor's thread and the two workers
    assert "in _work" in log and "in _complete_work" in log, log[-3000:]


def test_the_newest_map_of_a_flood_wins(ros_env, listener):
    """100 Hz of growing maps with a moving origin: the last one is answered soon after the flood."""
    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    markers: list[tuple[float, MarkerArray]] = []
    node.create_subscription(MarkerArray, "predicted_paths/markers",
                             lambda ma: markers.append((time.perf_counter(), ma)), MARKERS_QOS)
    pred = start_node("octnet_ros.predictor", ros_env, "max_cells:=1000000")
    try:
        listener.wait_for_predictor()
        n_maps = 300
        t_end = 0.0
        for i in range(n_maps):
            n = 100 + i  # growing, 100 -> 399 cells
            data = np.full((n, n), 100, np.int8)
            for k in range(5, n - 20, 30):
                data[k:k + 15, 5:n - 5] = 0
                data[5:n - 5, k:k + 15] = 0
            m = OccupancyMap(data, 0.1, (-0.05 * i, 0.03 * i, 0.0))
            map_pub.publish(map_to_grid(m, "map", node.get_clock().now().to_msg()))
            t_end = time.perf_counter()
            listener.spin_until(lambda: False, 0.01, 0.005)  # ~100 Hz, and take what arrives
        # the last map is answered; then nothing more comes (no stale map after it)
        assert listener.spin_until(lambda: markers and markers[-1][0] > t_end and len(markers[-1][1].markers) > 1,
                                   15), "the last map was not answered"
        first_after = next(t for t, ma in markers if t > t_end and len(ma.markers) > 1)
        listener.spin_until(lambda: False, 1.5)
        assert pred.poll() is None
    finally:
        log = stop_node(pred)
    sizes = re.findall(r"prediction: map (\d+)x(\d+)", log)
    assert sizes and sizes[-1] == (str(99 + n_maps), str(99 + n_maps)), f"last prediction was for {sizes[-1:]}"
    assert len(sizes) < n_maps / 2  # stale maps were skipped or cut short, not all predicted
    latency = first_after - t_end
    assert latency < 5.0, f"the last map was answered {latency:.2f} s after the flood"  # bench: < 1 s idle


def _slam_like(n: int, hole: int) -> OccupancyMap:
    """Return an ``n`` x ``n`` corridor map at 0.05 m with one more obstacle cell at ``hole`` (a SLAM update)."""
    data = np.full((n, n), 100, np.int8)
    for k in range(10, n - 40, 60):
        data[k:k + 30, 10:n - 10] = 0
        data[10:n - 10, k:k + 30] = 0
    data[20, 20 + hole % (n - 40)] = 100
    return OccupancyMap(data, 0.05, (0.0, 0.0, 0.0))


@pytest.mark.parametrize("changing", [True, False])
def test_maps_faster_than_predictions_still_get_predictions(ros_env, listener, changing):
    """A SLAM node's map every 0.25 s, each taking longer to predict: paths keep coming while it streams.

    A newer map cuts the running prediction short, but not twice in a row, and never the same map
    republished (then only one prediction runs: the copies are recognised as the same map). One
    stream: with stable_windows (the default) an update that moves one wall cell keeps the other
    windows and takes about 0.25 s, as long as the maps' interval, so none would come during one.
    """
    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    markers: list[float] = []
    node.create_subscription(MarkerArray, "predicted_paths/markers",
                             lambda ma: len(ma.markers) > 1 and markers.append(time.perf_counter()), MARKERS_QOS)
    pred = start_node("octnet_ros.predictor", ros_env, "stable_windows:=false")
    try:
        listener.wait_for_predictor()
        t0 = time.perf_counter()
        i = 0
        while time.perf_counter() - t0 < 14.0:
            map_pub.publish(map_to_grid(_slam_like(1000, i if changing else 0), "map", node.get_clock().now().to_msg()))
            i += 1
            listener.spin_until(lambda: False, 0.25, 0.01)
        t_end = time.perf_counter()
        during = [t for t in markers if t < t_end]
    finally:
        log = stop_node(pred)
    times = [int(t) for t in re.findall(r"prediction: map 1000x1000 .*?, (\d+) ms \(received", log)]
    assert times and min(times) > 250, f"a prediction took {times} ms: no map came during one ({i} maps sent)"
    if changing:
        assert len(during) >= 2, f"{len(during)} predictions published while {i} maps came; log: {log[-2000:]}"
    else:
        assert len(during) >= 1 and len(times) == 1, f"{len(during)} published, {len(times)} predicted, {i} sent"


def test_a_changed_parameter_predicts_again(ros_env, listener):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    paths: list[Path] = []
    node.create_subscription(Path, "predicted_paths", paths.append, PATHS_QOS)
    setp = node.create_client(SetParameters, "/predictor/set_parameters")
    # one tiling (no coarse one): the example map is one window, so a prediction has as many paths as it has samples
    pred = start_node("octnet_ros.predictor", ros_env, "model_cell_size:=0.5", "trajectories_per_window:=8",
                      "coarse_scale:=0.0")
    try:
        listener.wait_for_predictor()
        map_pub.publish(map_to_grid(read_map_server_yaml(EXAMPLE), "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: len(_batches(paths)) == 1 and len(paths) == 8, 20), "no first prediction"
        assert listener.spin_until(setp.service_is_ready, 10)
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=3)
        answer = listener.call(setp, SetParameters.Request(parameters=[Parameter(name="trajectories_per_window",
                                                                                 value=value)]))
        assert answer is not None and answer.results[0].successful
        assert listener.spin_until(lambda: len(_batches(paths)) == 2 and len(max(_batches(paths).items())[1]) >= 3,
                                   20), "no prediction after the change"
        listener.spin_until(lambda: False, 0.5)
        assert len(_batches(paths)) == 2 and len(max(_batches(paths).items())[1]) == 3
    finally:
        stop_node(pred)


@pytest.mark.parametrize("args, text", [
    (["-p", "window_stride:=0"], "window_stride out of range"),
    (["-p", "window_stride:=abc"], "expecting type 'INTEGER'"),
    (["--params-file", "/nonexistent/predictor.yaml"], "no such readable file"),
    (["-p", "model_path:=/nonexistent/model"], "model not found"),
    (["-p", "map_durability:=sometimes"], "map_durability must be"),
    (["-p", "symmetry_search:=sideways"], "expecting type 'BOOL'"),
])
def test_startup_mistakes_give_one_line_and_exit_2(ros_env, args, text):
    r = subprocess.run([sys.executable, "-m", "octnet_ros.predictor", "--ros-args", *args], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and text in lines[0], (r.returncode, lines)


def test_a_map_with_no_prediction_replaces_the_last_heat_map_with_no_information(ros_env, listener):
    """No earlier building's prior stays latched: a map the model cannot predict on gets a heat map of -1."""
    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    heat: list[OccupancyGrid] = []
    node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heat.append, MAP_QOS)
    pred = start_node("octnet_ros.predictor", ros_env, "heatmap_resolution:=0.5")
    try:
        listener.wait_for_predictor("/predicted_paths/heatmap")
        good = read_map_server_yaml(EXAMPLE)
        map_pub.publish(map_to_grid(good, "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: heat, 20), "no heat map for the good map"
        assert np.frombuffer(bytes(heat[-1].data), np.int8).max() == 100
        walls = OccupancyMap(np.full((30, 24), 100, np.int8), 0.5, (1.0, 2.0, 0.0))  # no window with free space
        map_pub.publish(map_to_grid(walls, "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: heat[-1].info.width == 24, 20), "no heat map for the map of walls"
        h = heat[-1]
        assert (h.info.width, h.info.height) == (24, 30) and h.info.origin.position.x == pytest.approx(1.0)
        assert (np.frombuffer(bytes(h.data), np.int8) == -1).all()
        map_pub.publish(map_to_grid(good, "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: heat[-1].info.width == 40, 20), "no heat map for the good map again"
        assert np.frombuffer(bytes(heat[-1].data), np.int8).max() == 100
    finally:
        log = stop_node(pred)
    assert "no prediction for the 24x30 map" in log, log[-2000:]


def test_specks_and_holes_of_unknown_are_read_as_free_by_the_node(ros_env, listener):
    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    heat: list[OccupancyGrid] = []
    node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heat.append, MAP_QOS)
    office = read_map_server_yaml(EXAMPLE)  # 0.5 m cells: a one-cell speck is 0.25 m^2
    data = office.data.copy()
    specks = [(5, 6), (11, 25), (20, 8), (20, 31), (34, 6)]
    assert all((data[r - 1:r + 2, c - 1:c + 2] == 0).all() for r, c in specks)  # free all round: five specks
    for r, c in specks:
        data[r, c] = 100
    holes = [(5, 12), (11, 30), (25, 8), (28, 31)]  # and four one-cell holes of unknown (0.25 m^2 each)
    assert all((data[r - 1:r + 2, c - 1:c + 2] == 0).all() for r, c in holes)
    for r, c in holes:
        data[r, c] = -1
    got: list[Path] = []
    node.create_subscription(Path, "predicted_paths/conditioned", got.append, CONDITIONED_QOS)
    obs_pub = node.create_publisher(Path, "observed_tracks", OBSERVED_QOS)
    pred = start_node("octnet_ros.predictor", ros_env, "min_obstacle_area:=0.3", "unknown_hole_area:=0.3",
                      "heatmap_resolution:=0.5", "coarse_scale:=0.0")
    try:
        listener.wait_for_predictor("/predicted_paths/heatmap")
        # the map without them first: with stable_windows (the default) a window that reads the same keeps its samples
        for k, grid in enumerate((office.data, data)):
            map_pub.publish(map_to_grid(OccupancyMap(grid, office.resolution, office.origin), "map",
                                        node.get_clock().now().to_msg()))
            assert listener.spin_until(lambda: len(heat) > k, 30), "no heat map"
        # a person walking the corridor's centre line (y 0.25 m) at 1 m/s towards the speck at cell (20, 8)
        t = 100.0 + 0.4 * np.arange(8)
        track = track_to_path(np.stack([-9.0 + (t - 100.0), np.full(8, 0.25)], axis=1), t, "map")
        end = time.time() + 30
        while not got and time.time() < end:  # until the completions' map frame is built
            obs_pub.publish(track)
            listener.spin_until(lambda: got, 2)
        assert got, "no completions"
    finally:
        log = stop_node(pred)
    assert "5 occupied specks read as free" in log, log[-2000:]
    assert "4 holes of unknown read as free" in log, log[-2000:]
    # every window read the second map as the first, to the bit: the specks and holes are free cells to the model
    kept = re.findall(r"(\d+) of (\d+) windows kept from the last map", log)
    assert len(kept) == 2 and kept[1][0] == kept[1][1] != "0", kept
    clean, h = (np.frombuffer(bytes(g.data), np.int8).reshape(40, 40) for g in heat[:2])
    # and to the heat map: as walls the specks would be 0, as unknown the holes -1
    assert np.array_equal(h, clean), [(h[r, c], clean[r, c]) for r, c in specks + holes]
    assert (clean[tuple(np.array(holes).T)] >= 0).all() and (clean > 0).any()
    # the completions read it as free too: the one that walks on passes through its cell
    cells = {tuple(np.floor(office.world_to_grid(np.array([q.pose.position.x, q.pose.position.y])))[::-1].astype(int))
             for p in got for q in p.poses}
    assert (20, 8) in cells


def test_the_heat_map_is_latched_in_the_maps_frame_and_origin(ros_env, listener):
    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    paths, markers = listener.outputs()
    pred = start_node("octnet_ros.predictor", ros_env, "model_cell_size:=0.5", "heatmap_resolution:=1.0")
    try:
        listener.wait_for_predictor()
        good = read_map_server_yaml(EXAMPLE)
        m = OccupancyMap(good.data, good.resolution, (3.0, -4.0, 0.5))
        map_pub.publish(map_to_grid(m, "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: complete_predictions(paths, markers), 20), "no prediction"
        # a subscriber that starts after the prediction still gets the heat map
        heat: list[OccupancyGrid] = []
        node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heat.append, MAP_QOS)
        assert listener.spin_until(lambda: heat, 10), "no heat map for a late subscriber"
        h = heat[-1]
        assert h.header.frame_id == "map" and h.info.resolution == pytest.approx(1.0)
        assert (h.info.width, h.info.height) == (20, 20)  # 20 m at 1 m per cell
        assert h.info.origin.position.x == pytest.approx(3.0) and h.info.origin.position.y == pytest.approx(-4.0)
        assert h.info.origin.orientation.z == pytest.approx(math.sin(0.25))
        data = np.frombuffer(bytes(h.data), np.int8).reshape(20, 20)
        assert data.max() == 100 and data.min() >= -1
        batch = max(complete_predictions(paths, markers).items())[1]
        cells = OccupancyMap(np.zeros((20, 20), np.int8), 1.0, m.origin)
        xy = np.concatenate([[[q.pose.position.x, q.pose.position.y] for q in p.poses] for p in batch])
        g = np.floor(cells.world_to_grid(xy)).astype(int)
        assert (data[g[:, 1], g[:, 0]] > 0).all()  # every cell a path crosses has some density
    finally:
        log = stop_node(pred)
    assert "CostmapFilterInfo" in log


def test_with_stable_windows_a_grown_slam_map_keeps_its_heat_far_from_the_growth(ros_env, listener):
    from test_stable_windows import _halls

    node = listener.node
    map_pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    heat: list[OccupancyGrid] = []
    node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heat.append, MAP_QOS)
    m = _halls()  # unknown all round, as a SLAM map; first seen beyond x = 12 m, its origin 17.2 m further right
    after = OccupancyMap(np.pad(m.data, 37, constant_values=-1), 0.05, (m.origin[0] - 1.85, m.origin[1] - 1.85, 0.0))
    seen = after.data[:, 344:].copy()
    seen[:, :37] = -1
    before = OccupancyMap(seen, 0.05, (after.origin[0] + 344 * 0.05, after.origin[1], 0.0))
    pred = start_node("octnet_ros.predictor", ros_env, "stable_windows:=true", "heatmap_resolution:=0.05")
    try:
        listener.wait_for_predictor("/predicted_paths/heatmap")
        grids = []
        for g in (before, after):
            map_pub.publish(map_to_grid(g, "map", node.get_clock().now().to_msg()))
            assert listener.spin_until(lambda: heat and heat[-1].info.width == g.shape[1], 60), "no heat map"
            grids.append(np.frombuffer(bytes(heat[-1].data), np.int8).reshape(g.shape).astype(float))
        from std_srvs.srv import Trigger

        regen = node.create_client(Trigger, "/predictor/regenerate")
        assert regen.wait_for_service(timeout_sec=10)
        n = len(heat)
        fut = regen.call_async(Trigger.Request())  # once: each call moves the seed on
        assert listener.spin_until(fut.done, 20) and fut.result().success
        assert listener.spin_until(lambda: len(heat) > n, 60), "no heat map after ~/regenerate"
    finally:
        log = stop_node(pred)
    # the same ground, 40-55 m along the halls (28 m from where the map grew), in each grid's cells
    xx, yy = np.meshgrid(np.arange(40.0, 55.0, 0.05) + 0.025, np.arange(3.0, 13.0, 0.05) + 0.025)
    vals = [g[((yy - mm.origin[1]) / 0.05).astype(int), ((xx - mm.origin[0]) / 0.05).astype(int)]
            for g, mm in zip(grids, (before, after))]
    ok = (vals[0] >= 0) & (vals[1] >= 0)
    p, q = vals[0][ok] / vals[0][ok].sum(), vals[1][ok] / vals[1][ok].sum()
    assert ok.sum() > 50000
    # total variation: 0.013 measured in-process (0-100 rounding, the peak rescaled); seed + 1, one stream: 0.16
    assert 0.5 * np.abs(p - q).sum() < 0.05, log[-2000:]
    assert log.count("seed 0,") == 2, log[-2000:]  # every prediction from the same seed
    assert log.count("seed 1,") == 1, log[-2000:]  # until ~/regenerate asks for a fresh sample set
    # the window cache: the grown map's windows that read what the first map's did are not drawn again
    kept = [(int(a), int(b)) for a, b in re.findall(r"(\d+) of (\d+) windows kept from the last map", log)]
    assert len(kept) == 3 and kept[0][0] == 0 and kept[2][0] == 0, log[-2000:]  # the first map; a new seed
    assert 0 < kept[1][0] < kept[1][1], log[-2000:]
