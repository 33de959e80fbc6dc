"""The predictor under abuse, over real DDS on this machine (localhost, a domain of its own).

1. Soak: ``--bad`` malformed or odd maps of every kind the node must refuse, at 20 Hz, with a
   good map (new content) after every ten; counts the good maps answered and the bad ones
   answered by clearing the markers, and checks that every pose lies on a free cell.
2. Flood: growing maps (100 -> 400 cells) with a moving origin at 100 Hz for ``--flood-s``
   seconds; prints how long after the flood's end the last map is answered, and whether any
   stale map was published after it.
3. SIGINT loop: ``--sigint`` runs of start, ~/regenerate and SetParameters calls, one SIGINT;
   prints the slowest stop.
Peak resident memory (VmHWM) of the predictor is printed after each phase.

    python bench/bench_hardening.py [--bad 1000] [--flood-s 60] [--sigint 20]
"""
from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def bad_map(i: int, good, stamp):
    """Return the i-th malformed map (kinds cycle), made from the example map's message."""
    from octnet_ros.conversions import map_to_grid

    m = map_to_grid(good, "map", stamp)
    kinds = 10
    k, j = i % kinds, i // kinds
    if k == 0:
        m.data = m.data[: -(1 + j % 7)]
    elif k == 1:
        m.info.resolution = (0.0, float("nan"), -0.5, float("inf"), 1e-45, 1e9)[j % 6]
    elif k == 2:
        m.info.origin.position.x = (float("nan"), float("inf"))[j % 2]
    elif k == 3:
        m.info.width, m.info.height, m.data = 0, 0, []
    elif k == 4:
        q = m.info.origin.orientation
        q.x = q.y = q.z = q.w = (0.0, float("nan"))[j % 2]
    elif k == 5:
        data = np.frombuffer(bytes(m.data), np.int8).copy()
        data[j % data.size] = (101, -2, 127, -128)[j % 4]
        m.data = data.tobytes()
    elif k == 6:
        m.info.width += 1
    elif k == 7:
        m.info.width = m.info.height = 6000  # over max_cells, data too short as well
    elif k == 8:
        m.data = bytes([100]) * (good.shape[0] * good.shape[1])  # nothing free
    else:
        m.data = bytes([0xFF]) * (good.shape[0] * good.shape[1])  # all unknown
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bad", type=int, default=1000, help="malformed maps in the soak")
    ap.add_argument("--flood-s", type=float, default=60.0, help="seconds of the 100 Hz flood")
    ap.add_argument("--sigint", type=int, default=20, help="runs of the SIGINT loop")
    args = ap.parse_args()
    from octnet_core.maps import OccupancyMap, read_map_server_yaml
    from octnet_ros.testing import peak_memory_mib, ros_session, start_node, stop_node

    with ros_session("bench_hardening") as (env, node):
        import rclpy
        from nav_msgs.msg import OccupancyGrid, Path as PathMsg
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        from octnet_ros.conversions import map_to_grid
        from octnet_ros.qos import MAP_QOS, MARKERS_QOS, PATHS_QOS

        markers: list[tuple[float, MarkerArray]] = []
        paths: list[PathMsg] = []
        node.create_subscription(MarkerArray, "predicted_paths/markers",
                                 lambda ma: markers.append((time.perf_counter(), ma)), MARKERS_QOS)
        node.create_subscription(PathMsg, "predicted_paths", paths.append, PATHS_QOS)
        pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)

        def spin(seconds: float, until=lambda: False) -> bool:
            end = time.perf_counter() + seconds
            while time.perf_counter() < end:
                if until():
                    return True
                rclpy.spin_once(node, timeout_sec=0.005)
            return until()

        def wait_up(proc) -> None:
            end = time.time() + 60
            while node.count_subscribers("/map") < 1 or node.count_publishers("/predicted_paths/markers") < 1:
                rclpy.spin_once(node, timeout_sec=0.1)
                if time.time() > end or proc.poll() is not None:
                    raise SystemExit("predictor did not come up")

        good = read_map_server_yaml(ROOT / "octnet_core/data/example_office.yaml")
        pred = start_node("octnet_ros.predictor", env, "max_cells:=1000000", "model_cell_size:=0.5")
        wait_up(pred)
        # --- 1. soak --------------------------------------------------------------------------
        cleared = answered_good = off_cells = 0
        t0 = time.perf_counter()
        for i in range(args.bad):
            markers.clear()
            pub.publish(bad_map(i, good, node.get_clock().now().to_msg()))
            cleared += spin(0.05, lambda: any(len(ma.markers) == 1 for _, ma in markers))
            spin(max(0.0, t0 + (i + 1) / 20 - time.perf_counter()))  # 20 Hz
            if i % 10 == 9:
                data = good.data.copy()
                for r, c in ((0, (i // 10) % good.shape[1]), (1, (i // 400) % good.shape[1])):
                    data[r, c] = 0 if data[r, c] else 100  # new content, every value valid
                m = OccupancyMap(data, good.resolution, good.origin)
                markers.clear()
                paths.clear()
                pub.publish(map_to_grid(m, "map", node.get_clock().now().to_msg()))
                if spin(20, lambda: any(len(ma.markers) > 1 for _, ma in markers)):
                    answered_good += 1
                    spin(0.1)
                    for p in paths:
                        xy = np.array([[q.pose.position.x, q.pose.position.y] for q in p.poses])
                        off_cells += int(m.cells_blocked(m.world_to_grid(xy)).sum())
        soak_s = time.perf_counter() - t0
        alive = pred.poll() is None
        print(f"soak: {args.bad} malformed maps of 10 kinds at 20 Hz with {args.bad // 10} good ones in "
              f"{soak_s:.0f} s; "
              f"good maps answered {answered_good}/{args.bad // 10}, poses off free cells {off_cells}, "
              f"bad maps answered by clearing within 50 ms {cleared}/{args.bad}; node alive: {alive}; "
              f"peak memory {peak_memory_mib(pred.pid):.0f} MiB")
        # --- 2. flood ---------------------------------------------------------------------------
        n_maps = int(100 * args.flood_s)
        t_end = 0.0
        t0 = time.perf_counter()
        for i in range(n_maps):
            n = 100 + (300 * i) // max(1, n_maps - 1)
            data = np.full((n, n), 100, np.int8)
            for k in range(5, n - 20, 30):
                data[k:k + 15, 5:n - 5] = 0
                data[5:n - 5, k:k + 15] = 0
            data[0, i % n] = 0  # every map new
            m = OccupancyMap(data, 0.1, (-0.01 * i, 0.007 * i, 0.0))
            pub.publish(map_to_grid(m, "map", node.get_clock().now().to_msg()))
            t_end = time.perf_counter()
            spin(max(0.0, t0 + (i + 1) / 100 - time.perf_counter()))
        last = m
        got = spin(30, lambda: markers and markers[-1][0] > t_end and len(markers[-1][1].markers) > 1)
        first_after = next((t for t, ma in markers if t > t_end and len(ma.markers) > 1), float("nan"))
        spin(3)
        after = [t for t, ma in markers if t > t_end and len(ma.markers) > 1]
        peak_flood = peak_memory_mib(pred.pid)
        log = stop_node(pred)
        sizes = re.findall(r"prediction: map (\d+)x(\d+)", log)
        last_ok = bool(sizes) and sizes[-1] == (str(last.shape[1]), str(last.shape[0]))
        print(f"flood: {n_maps} maps at 100 Hz ({args.flood_s:g} s, 100 -> {last.shape[0]} cells, moving origin); "
              f"{len(sizes)} predictions published in all; the last map answered {1000 * (first_after - t_end):.0f} ms "
              f"after the flood's end ({'yes' if got and last_ok else 'NO'}; predictions after the flood: "
              f"{len(after)}); peak memory {peak_flood:.0f} MiB")
        # --- 3. SIGINT loop -----------------------------------------------------------------------
        setp = node.create_client(SetParameters, "/predictor/set_parameters")
        regen = node.create_client(Trigger, "/predictor/regenerate")
        pub.publish(map_to_grid(good, "map", node.get_clock().now().to_msg()))
        stops, failed = [], 0
        for run in range(args.sigint):
            proc = start_node("octnet_ros.predictor", env)
            spin(60, lambda: setp.service_is_ready() and regen.service_is_ready())
            value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=3 + run % 5)
            calls = [regen.call_async(Trigger.Request()),
                     setp.call_async(SetParameters.Request(parameters=[Parameter(name="trajectories_per_window",
                                                                                 value=value)]))]
            spin(10, lambda: all(c.done() for c in calls))
            t = time.perf_counter()
            proc.send_signal(2)
            try:
                proc.wait(timeout=10)
                stops.append(time.perf_counter() - t)
                if proc.returncode != 0:
                    failed += 1
                    print(f"run {run}: exit status {proc.returncode}; its output ends:\n{stop_node(proc)[-1500:]}")
            except subprocess.TimeoutExpired:  # ignored the signal for 10 s
                stops.append(math.inf)
            stop_node(proc)
        print(f"SIGINT loop: {args.sigint} runs with ~/regenerate and SetParameters before the signal; "
              f"slowest stop {1000 * max(stops):.0f} ms, median {1000 * float(np.median(stops)):.0f} ms, "
              f"{sum(s < 2 for s in stops)}/{args.sigint} within 2 s, {failed} non-zero exit statuses")


if __name__ == "__main__":
    main()
