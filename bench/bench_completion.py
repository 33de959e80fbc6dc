"""Completion latency: one observed track, and 50 people at once, in-process and over real DDS.

In-process (the core): ``complete`` for one track and for 50 tracks in one call, beside the
network pass alone on one window (the baseline, same process), p50/p95 over the repeats.

Over DDS (localhost, a domain of its own): a map_server-like publisher and the predictor in
processes of their own; this process publishes ``observed_tracks`` messages and times each one
from publishing to the arrival here of the last of its ``conditioned_per_track`` Paths on
``predicted_paths/conditioned``: 1 person at a time, 50 people published at once, and 1 person
while finished tracks keep the node re-predicting (learning must not block completions).

    python bench/bench_completion.py [--repeats 30] [--map YAML] [--param NAME:=VALUE ...]
"""
from __future__ import annotations

import argparse
import struct
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
ETH = ROOT.parent / "shared/datasets/realtracks-dev/eth"


def pct(v) -> str:
    v = np.asarray(v) * 1000
    return f"p50 {np.percentile(v, 50):7.1f} ms   p95 {np.percentile(v, 95):7.1f} ms   (n = {len(v)})"


def in_process(m, repeats: int) -> None:
    import torch

    from octnet_core.completion import CompletionSettings, MapFrame, _prepare, complete
    from octnet_core.completion_eval import straight_walkers
    from octnet_core.methods import default_model_path, load_model

    torch.set_num_threads(1)
    model = load_model(default_model_path())
    frame = MapFrame.build(m)
    obs = straight_walkers(m, 50)
    s = CompletionSettings()
    complete(model, frame, obs[:2], s)  # warm up
    one, fifty, net = [], [], []
    for r in range(repeats):
        t = time.perf_counter()
        complete(model, frame, [obs[r % 50]], s, seed=r)
        one.append(time.perf_counter() - t)
        win = _prepare(frame, [obs[r % 50]], model.window_shape[0], s).windows
        t = time.perf_counter()
        model.mixture(win, search=s.conditioned_symmetry_search)  # as complete() runs it
        net.append(time.perf_counter() - t)
    for r in range(max(3, repeats // 10)):
        t = time.perf_counter()
        complete(model, frame, obs, s, seed=r)
        fifty.append(time.perf_counter() - t)
    print("in-process (core, one torch thread):")
    print(f"  network pass on one window (baseline)  {pct(net)}")
    ratio = np.median(one) / np.median(net)
    print(f"  complete 1 track, K = 20               {pct(one)}   ratio to baseline {ratio:.1f}")
    print(f"  complete 50 tracks in one call         {pct(fifty)}   per track {1000 * np.median(fifty) / 50:.1f} ms")


def over_dds(yaml: Path, repeats: int, params: list[str] = ()) -> None:
    from octnet_core.completion_eval import straight_walkers
    from octnet_core.maps import read_map_server_yaml
    from octnet_ros.testing import ros_session, start_node, stop_node

    m = read_map_server_yaml(yaml)
    with ros_session("bench_completion") as (env, node):
        import rclpy
        from nav_msgs.msg import Path as PathMsg

        from octnet_ros.qos import CONDITIONED_QOS, OBSERVED_QOS
        from octnet_ros.conversions import track_to_path as track_msg

        arrived: dict[int, list[float]] = {}

        def on_path(raw: bytes) -> None:  # serialized: this process's own deserializing is not timed
            sec, nanosec = struct.unpack_from("<iI", raw, 4)  # after the CDR encapsulation: header.stamp
            arrived.setdefault(sec * 1_000_000_000 + nanosec, []).append(time.perf_counter())

        node.create_subscription(PathMsg, "predicted_paths/conditioned", on_path, CONDITIONED_QOS, raw=True)
        obs_pub = node.create_publisher(PathMsg, "observed_tracks", OBSERVED_QOS)
        done_pub = node.create_publisher(PathMsg, "observed_tracks/complete", OBSERVED_QOS)
        pub = start_node("octnet_ros.map_publisher", env, f"yaml_filename:={yaml}")
        pred = start_node("octnet_ros.predictor", env, "relearn_every:=1", *params,
                          ros_args=("--log-level", "predictor:=debug"))
        try:
            end = time.time() + 60
            while node.count_subscribers("/observed_tracks") < 1 or node.count_publishers("/map") < 1:
                rclpy.spin_once(node, timeout_sec=0.1)
                if time.time() > end:
                    raise SystemExit("nodes did not come up")
            obs = straight_walkers(m, 50, seed=1)
            counter = [0]

            def send(batch) -> list[tuple[int, float]]:
                sent = []
                for o in batch:
                    counter[0] += 1
                    msg = track_msg(o.xy, o.t + 10.0 * counter[0])
                    key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                    sent.append((key, time.perf_counter()))
                    obs_pub.publish(msg)
                return sent

            def wait(sent, k: int = 20, timeout: float = 30.0) -> list[float]:
                end = time.time() + timeout
                while time.time() < end and not all(len(arrived.get(key, [])) >= k for key, _ in sent):
                    rclpy.spin_once(node, timeout_sec=0.001)
                return [arrived[key][k - 1] - t for key, t in sent if len(arrived.get(key, [])) >= k]

            while not arrived:  # the map reaches the predictor; the first completion builds its map frame
                wait(send(obs[:1]), 1, 3.0)
            time.sleep(1.0)
            rclpy.spin_once(node, timeout_sec=0.1)
            single = []
            for r in range(repeats):
                single += wait(send([obs[r % 50]]))
            crowd = []
            for r in range(max(3, repeats // 10)):
                crowd += wait(send(obs))
            # learning: every finished track makes the node predict again while we ask for completions
            busy = []
            for r in range(repeats):
                done_pub.publish(track_msg(obs[r % 50].xy, obs[r % 50].t))
                time.sleep(0.05)
                busy += wait(send([obs[(r + 7) % 50]]))
            print(f"over DDS ({yaml.name}, {m.shape[1]}x{m.shape[0]} cells at {m.resolution:g} m; published here -> "
                  "20th completion received here):")
            print(f"  1 person                                {pct(single)}")
            print(f"  50 people published at once (each)      {pct(crowd)}")
            print(f"  1 person while re-predicting on finished tracks {pct(busy)}")
            lost = 2 * repeats + 50 * max(3, repeats // 10) - len(single) - len(crowd) - len(busy)
            print(f"  tracks without their 20 completions within 30 s: {lost}")
        finally:
            log = stop_node(pred)
            stop_node(pub)
        # the node's own figure per track: observed_tracks callback -> its last Path published
        own = [float(ln.rsplit(" ", 2)[-2]) / 1000 for ln in log.splitlines()
               if "observed track completed: " in ln and "received -> " in ln]
        n1, n50 = repeats, 50 * max(3, repeats // 10)
        if len(own) >= n1 + n50 + repeats:
            own = own[-(n1 + n50 + repeats):]
            print("  in the node (callback -> last Path published):")
            print(f"    1 person                              {pct(own[:n1])}")
            print(f"    50 people at once (each)              {pct(own[n1:n1 + n50])}")
            print(f"    1 person while re-predicting          {pct(own[n1 + n50:])}")
        parts = np.array([[float(ln.split(w)[1].split()[0]) for w in ("waited ", "completed in ", "published in ")]
                          for ln in log.splitlines() if "observed track completed: waited" in ln])
        if len(parts) >= n1 + n50 + repeats:
            one = np.median(parts[-(n1 + n50 + repeats):][:n1], axis=0)
            print(f"    1 person, p50 of its parts: waited {one[0]:.1f} ms, completed in {one[1]:.1f} ms, "
                  f"published in {one[2]:.1f} ms")
        learnt = [line for line in log.splitlines() if "finished tracks learnt from" in line]
        print(f"  predictions during the run: {len(learnt)}; the last: ...{learnt[-1][-160:] if learnt else ''}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a predictor parameter (repeatable), e.g. parallel_tilings:=false")
    ap.add_argument("--map", type=Path, default=ETH / "map.yaml" if ETH.exists()
                    else ROOT / "octnet_core/data/example_office.yaml")
    args = ap.parse_args()
    from octnet_core.maps import read_map_server_yaml

    in_process(read_map_server_yaml(args.map), args.repeats)
    over_dds(args.map, args.repeats, args.param)


if __name__ == "__main__":
    main()
