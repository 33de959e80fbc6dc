"""The main job, end to end over ROS 2 on this machine only.

The main job, end to end over ROS 2 on this machine only: start ``map_publisher`` with the
example map and ``predictor`` with the shipped model (separate processes), collect one
prediction's paths here, write a PNG of the map with them, print how many arrived and the latency;
draw that prediction's heat map from ``predicted_paths/heatmap`` (what a nav2 costmap filter
reads); then publish one person's track so far on ``observed_tracks``, collect its completions
from ``predicted_paths/conditioned`` and draw them too.

    python -m octnet_ros.demo [--map FILE.yaml] [--out demo_out/ros_paths.png]
                              [--heatmap-out demo_out/ros_heatmap.png]
                              [--completions-out demo_out/ros_completions.png]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path as FsPath

import numpy as np

from .testing import ROOT, complete_predictions, ros_session, start_node, stop_node

EXAMPLE = ROOT / "octnet_core" / "data" / "example_office.yaml"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(EXAMPLE), help="map_server YAML to publish")
    ap.add_argument("--out", default="demo_out/ros_paths.png", help="PNG to write")
    ap.add_argument("--cell-size",
                    help="predictor model_cell_size (m; default: the node's, 0.25; 0: matched to the map)")
    ap.add_argument("--heatmap-out", default="demo_out/ros_heatmap.png",
                    help="PNG of the prediction's heat map (predicted_paths/heatmap) over the map")
    ap.add_argument("--completions-out", default="demo_out/ros_completions.png",
                    help="PNG of an observed track and its completions")
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args(argv)

    with ros_session("demo_collector") as (env, node):
        import rclpy
        from nav_msgs.msg import OccupancyGrid, Path
        from visualization_msgs.msg import MarkerArray

        from octnet_core.maps import read_map_server_yaml
        from octnet_core.plotting import plot_heatmap, plot_map
        from octnet_core.tracks import path_length

        from octnet_core.completion_eval import straight_walkers

        from .conversions import grid_to_map, track_to_path
        from .qos import CONDITIONED_QOS, HEATMAP_QOS, MARKERS_QOS, OBSERVED_QOS, PATHS_QOS

        paths, markers, completions, heatmaps = [], [], [], []
        node.create_subscription(OccupancyGrid, "predicted_paths/heatmap", heatmaps.append, HEATMAP_QOS)
        node.create_subscription(Path, "predicted_paths/conditioned",
                                 lambda m: completions.append((time.perf_counter(), m)), CONDITIONED_QOS)
        obs_pub = node.create_publisher(Path, "observed_tracks", OBSERVED_QOS)
        walker = None
        node.create_subscription(Path, "predicted_paths", lambda m: paths.append((time.perf_counter(), m)),
                                 PATHS_QOS)
        node.create_subscription(MarkerArray, "predicted_paths/markers", markers.append, MARKERS_QOS)
        t0 = time.perf_counter()
        pred = start_node("octnet_ros.predictor", env,
                          *([f"model_cell_size:={float(args.cell_size)}"] if args.cell_size else []))
        pub = None
        log = ""
        try:
            deadline = time.time() + args.timeout
            # start the map once predictor and collector see each other, so no path is missed
            while node.count_publishers("/predicted_paths") < 1 and time.time() < deadline and pred.poll() is None:
                rclpy.spin_once(node, timeout_sec=0.1)
            t_map = time.perf_counter()
            pub = start_node("octnet_ros.map_publisher", env, f"yaml_filename:={args.map}")
            # the outputs are latched, so a late match still gets them; wait until one prediction is whole
            while not complete_predictions([p for _, p in paths], markers) and time.time() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
                if pred.poll() is not None or pub.poll() is not None:
                    break
            whole = complete_predictions([p for _, p in paths], markers)
            # the heat map is published with the prediction's stamp, after its paths and markers
            while whole and not _stamped(heatmaps, max(whole)) and time.time() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
            # a person the robot sees: their track so far, completed by the node
            found = straight_walkers(read_map_server_yaml(args.map), 1, seed=0, speed=1.0)
            walker = found[0] if found else None
            t_obs = None
            while walker is not None and obs_pub.get_subscription_count() < 1 and time.time() < deadline:
                rclpy.spin_once(node, timeout_sec=0.01)  # matched first: the time printed is the node's
            while walker is not None and len(completions) < 20 and time.time() < deadline:
                if t_obs is None or time.perf_counter() - t_obs > 2.0:  # resent until it is matched
                    completions.clear()
                    t_obs = time.perf_counter()
                    obs_pub.publish(track_to_path(walker.xy, walker.t))
                rclpy.spin_once(node, timeout_sec=0.01)
        finally:
            log = stop_node(pred)
            if pub is not None:
                stop_node(pub)
    lines = [ln for ln in log.splitlines() if "prediction:" in ln]
    whole = complete_predictions([p for _, p in paths], markers)
    if not whole:
        print("demo: no whole prediction arrived; predictor log:\n" + log, file=sys.stderr)
        return 1
    last = max(whole)
    batch = [(t, p) for t, p in paths if (p.header.stamp.sec, p.header.stamp.nanosec) == last]
    trajs = [np.array([[q.pose.position.x, q.pose.position.y] for q in p.poses]) for _, p in batch]
    m = read_map_server_yaml(args.map)
    plot_map(m, trajs, args.out, title=f"{FsPath(args.map).name}: {len(trajs)} paths from the predictor node")
    print(f"{len(trajs)} paths arrived on predicted_paths (frame '{batch[0][1].header.frame_id}', "
          f"{min(len(t) for t in trajs)}-{max(len(t) for t in trajs)} poses, routes up to "
          f"{max(path_length(t) for t in trajs):.1f} m), {len(markers[-1].markers) if markers else 0} markers")
    if lines:
        print("predictor: " + lines[-1].split("prediction: ", 1)[1])
    print(f"predictor ready {t_map - t0:.1f} s after its start (loading the model); from starting map_publisher "
          f"to the last path received: {batch[-1][0] - t_map:.2f} s (includes that process's start-up)")
    print(f"wrote {args.out}")
    heat = _stamped(heatmaps, last)
    if heat is None:
        print("demo: the prediction's heat map did not arrive on predicted_paths/heatmap", file=sys.stderr)
        return 1
    grid = grid_to_map(heat, heat.info.width * heat.info.height)
    plot_heatmap(m, grid, args.heatmap_out, title=f"{FsPath(args.map).name}: the prior's heat map from the node")
    free = int((grid.data >= 0).sum())
    print(f"heat map on predicted_paths/heatmap: {grid.shape[1]}x{grid.shape[0]} cells at {grid.resolution:g} m "
          f"(frame '{heat.header.frame_id}'), {int((grid.data > 0).sum())} of {free} known cells with density "
          f"(1-100), {int((grid.data >= 50).sum())} at 50 or more, {int((grid.data < 0).sum())} unknown (-1)")
    print(f"wrote {args.heatmap_out}")
    if walker is not None and len(completions) >= 20:
        futures = [np.array([[q.pose.position.x, q.pose.position.y] for q in p.poses]) for _, p in completions[:20]]
        plot_map(m, futures, args.completions_out, truth=[walker.xy],
                 title="an observed track (blue) and its 20 completions")
        span = (completions[19][1].poses[-1].header.stamp.sec - completions[19][1].header.stamp.sec
                + 1e-9 * (completions[19][1].poses[-1].header.stamp.nanosec - completions[19][1].header.stamp.nanosec))
        print(f"20 completions of one observed track arrived on predicted_paths/conditioned "
              f"{1000 * (completions[19][0] - t_obs):.0f} ms after it was published, each "
              f"{len(futures[0])} poses over {span:.1f} s")
        print(f"wrote {args.completions_out}")
    else:
        print("demo: no completions arrived for the observed track", file=sys.stderr)
        return 1
    return 0


def _stamped(msgs: list, stamp: tuple[int, int]):
    """Return the last of ``msgs`` whose ``header.stamp`` is ``stamp`` ``(sec, nanosec)``, or None."""
    hits = [g for g in msgs if (g.header.stamp.sec, g.header.stamp.nanosec) == stamp]
    return hits[-1] if hits else None


if __name__ == "__main__":
    sys.exit(main())
