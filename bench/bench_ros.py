"""Predictor latency and memory over real DDS on this machine (localhost, a domain of its own).

Publishes maps repeatedly (one cell changed each time, so every one is predicted on). Reports, p50
and p95 over the repeats, the node's own figure from its log line (map received in the callback ->
last Path and the MarkerArray published; and the prediction alone within it) and the end-to-end
figure seen here (map published -> MarkerArray received, DDS both ways included), for a
40x40-cell map and a 2000x2000 map at 0.05 m; then the node's peak resident memory
(VmHWM, read from /proc before it stops).

With ``stable_windows`` (the node's default) a republished map keeps the samples of every window
the change does not touch, so the repeats time map updates, not first maps (the warm-up is one);
``--param stable_windows:=false`` draws every window of every map.

With ``--stream P``, the 2000x2000 map is then published every P seconds for ``--stream-for`` seconds,
one cell changed each time, as a SLAM node republishes a growing map (Cartographer every 1 s,
slam_toolbox every 5 s by default): how many predictions are published while it streams, and the
interval between them against the one-map latency above (the node cuts short a prediction for a
newer map, but not twice in a row).

With ``--boxes`` each map instead has one more 1 m box of wall than the last, at a random free
place: an update that changes a few windows.

    python bench/bench_ros.py [--repeats 10] [--param symmetry_search:=false ...] [--stream 1.0] [--boxes]
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def corridors(n: int, res: float):
    from octnet_core.maps import OccupancyMap

    data = np.full((n, n), 100, np.int8)
    step, width = int(6 / res), int(2 / res)
    for k in range(step // 2, n, step):
        data[k:k + width, :] = 0
        data[:, k:k + width] = 0
    return OccupancyMap(data, res, (-n * res / 2, -n * res / 2, 0.0), "big")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--log", action="store_true", help="also print the predictor's prediction log lines")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a predictor parameter (repeatable), e.g. symmetry_search:=false")
    ap.add_argument("--stream", type=float, metavar="P", help="then publish the 2000x2000 map every P seconds")
    ap.add_argument("--stream-for", type=float, default=60.0, metavar="S", help="for this many seconds (60)")
    ap.add_argument("--boxes", action="store_true",
                    help="change each map by one more 1 m box of wall at a random free place (an obstacle a "
                         "SLAM node saw), not one cell in a corner; with stable_windows the windows about it are "
                         "drawn again")
    args = ap.parse_args()
    from octnet_core.maps import read_map_server_yaml
    from octnet_ros.testing import peak_memory_mib, ros_session, start_node, stop_node

    with ros_session("bench_ros") as (env, node):
        import rclpy
        from nav_msgs.msg import OccupancyGrid
        from visualization_msgs.msg import MarkerArray

        from octnet_ros.conversions import map_to_grid
        from octnet_ros.qos import MAP_QOS

        got: list[tuple[float, MarkerArray]] = []
        node.create_subscription(MarkerArray, "predicted_paths/markers",
                                 lambda m: got.append((time.perf_counter(), m)), 10)
        pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
        pred = start_node("octnet_ros.predictor", env, "max_cells:=5000000", *args.param)
        deadline = time.time() + 60
        while node.count_subscribers("/map") < 1 or node.count_publishers("/predicted_paths/markers") < 1:
            rclpy.spin_once(node, timeout_sec=0.1)
            if time.time() > deadline:
                raise SystemExit("predictor did not come up")
        maps = {"40x40 cells (example map, 0.5 m)": read_map_server_yaml(ROOT / "octnet_core/data/example_office.yaml"),
                "2000x2000 cells at 0.05 m": corridors(2000, 0.05)}
        results = {}
        peaks = {"idle (model loaded)": peak_memory_mib(pred.pid)}
        rng = np.random.default_rng(0)
        for label, m in maps.items():
            lat = []
            boxed = m.data.copy()
            free = np.argwhere(boxed == 0)
            for r in range(args.repeats + 1):
                msg = map_to_grid(m, "map", node.get_clock().now().to_msg())
                data = np.frombuffer(bytes(msg.data), np.int8).copy()
                if args.boxes:  # one more box each time, in the message's row order (the grid's)
                    y, x = free[rng.integers(len(free))]
                    boxed[y:y + round(1 / m.resolution), x:x + round(1 / m.resolution)] = 100
                    data = boxed.reshape(-1).copy()
                else:
                    data[-1] = 100 if r % 2 else 0  # a changed cell: a new map each time
                msg.data = data.tobytes()
                got.clear()
                t = time.perf_counter()
                pub.publish(msg)
                end = time.time() + 180
                while not got and time.time() < end:
                    rclpy.spin_once(node, timeout_sec=0.01)
                if not got:
                    raise SystemExit(f"no prediction for {label}")
                if r:  # the first is a warm-up
                    lat.append(got[0][0] - t)
            results[label] = np.array(lat)
            peaks[label] = peak_memory_mib(pred.pid)  # VmHWM so far, read while the process runs
        stream = None
        if args.stream:
            m = maps["2000x2000 cells at 0.05 m"]
            msg = map_to_grid(m, "map", node.get_clock().now().to_msg())
            data = np.frombuffer(bytes(msg.data), np.int8).copy()
            got.clear()
            t0 = next_at = time.perf_counter()
            sent = 0
            while time.perf_counter() - t0 < args.stream_for:
                if time.perf_counter() >= next_at:
                    data[sent % 1000] = 100 if data[sent % 1000] == 0 else 0  # a changed cell: a new map
                    msg.data = data.tobytes()
                    pub.publish(msg)
                    sent, next_at = sent + 1, next_at + args.stream
                rclpy.spin_once(node, timeout_sec=0.01)
            stream = (sent, [t - t0 for t, ma in got if len(ma.markers) > 1])
        time.sleep(1.0)  # the node logs a prediction after publishing it: let the last line be written
        log = stop_node(pred)
    print("| map | in the node: map received -> last path and markers published, p50 | p95 | of which "
          "prediction, p50 | end to end: published here -> markers received here, p50 | p95 |\n"
          "|---|---|---|---|---|---|")
    first = {}
    for (label, lat), m in zip(results.items(), maps.values()):
        h, w = m.shape
        lines = re.findall(rf"map {w}x{h} .*? accepted/attempted, (?:.*?, )?seed \S+, (\d+) ms "
                           r"\(received -> published (\d+) ms\)", log)
        own = np.array(lines[1:], float).reshape(-1, 2)  # the first is the warm-up
        first[label] = lines[0][1] if lines else "n/a"
        pct = lambda a, q: f"{np.percentile(a, q):.0f} ms" if len(a) else "n/a"  # noqa: E731
        print(f"| {label} | {pct(own[:, 1], 50)} | {pct(own[:, 1], 95)} | {pct(own[:, 0], 50)} | "
              f"{pct(1000 * lat, 50)} | {pct(1000 * lat, 95)} |")
    # with stable_windows the repeats are updates (the windows they leave alone kept): the warm-up is the first map
    print("\nthe first map of each (the warm-up: nothing kept from a last one), received -> published in the node: "
          + ", ".join(f"{label} {ms} ms" for label, ms in first.items()))
    if stream is not None:
        sent, times = stream
        head = f"\nstream: the 2000x2000 map every {args.stream:g} s for {args.stream_for:g} s ({sent} maps): "
        if not times:
            print(head + "no prediction published while it streamed")
        else:
            one = np.percentile(results["2000x2000 cells at 0.05 m"], 50)  # s, end to end, one map alone
            gap = float(np.median(np.diff(times))) if len(times) > 1 else float("nan")
            print(head + f"{len(times)} predictions published while it streamed, the first {times[0]:.1f} s in, "
                  f"then every {gap:.1f} s (median); one map alone {one:.1f} s end to end (p50 above), "
                  f"ratio {gap / one:.2f}")
    if args.log:
        print("\n".join(ln for ln in log.splitlines() if "prediction:" in ln))
    print("\nnode peak resident memory (VmHWM) " + ", ".join(
        f"after {label}: {mib:.0f} MiB" if mib else f"after {label}: not readable" for label, mib in peaks.items()))


if __name__ == "__main__":
    main()
