"""Do all of a prediction's Paths reach a subscriber? Per max_paths and subscriber depth, over real DDS.

The predictor (its own process, localhost, a domain of its own) predicts on the 140 x 60 m mall
map (octnet_core.synthetic.mall_map: thousands of samples, so max_paths is what bounds the
output); subscribers with keep-last depths 10, 100 and 1000 (reliable; volatile and
transient_local) count the Paths of each prediction against its MarkerArray's LINE_STRIPs.

    python bench/bench_delivery.py [--max-paths 50,100,200,500,1000] [--repeats 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-paths", default="50,100,200,500,1000")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from octnet_core.synthetic import mall_map
    from octnet_ros.testing import ros_session, start_node, stop_node

    with ros_session("bench_delivery") as (env, node):
        import rclpy
        from nav_msgs.msg import OccupancyGrid, Path as PathMsg
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from visualization_msgs.msg import MarkerArray

        from octnet_ros.conversions import map_to_grid
        from octnet_ros.qos import MAP_QOS, MARKERS_QOS

        depths = (10, 100, 1000)
        got: dict[tuple[str, int], Counter] = {}
        for dur in ("volatile", "transient_local"):
            for d in depths:
                c = got[(dur, d)] = Counter()
                qos = QoSProfile(depth=d, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE if dur == "volatile"
                                 else DurabilityPolicy.TRANSIENT_LOCAL)
                node.create_subscription(PathMsg, "predicted_paths",
                                         lambda m, c=c: c.update([(m.header.stamp.sec, m.header.stamp.nanosec)]), qos)
        strips: dict = {}

        def on_markers(m):
            if m.markers:
                s = m.markers[0].header.stamp
                strips[(s.sec, s.nanosec)] = sum(mk.type == mk.LINE_STRIP for mk in m.markers)

        node.create_subscription(MarkerArray, "predicted_paths/markers", on_markers, MARKERS_QOS)
        pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
        client = node.create_client(SetParameters, "/predictor/set_parameters")
        pred = start_node("octnet_ros.predictor", env, "max_cells:=5000000")
        try:
            deadline = time.time() + 60
            while node.count_subscribers("/map") < 1 or not client.service_is_ready():
                rclpy.spin_once(node, timeout_sec=0.1)
                if time.time() > deadline:
                    raise SystemExit("predictor did not come up")
            pub.publish(map_to_grid(mall_map(), "map", node.get_clock().now().to_msg()))
            print("| max_paths | prediction | published | " + " | ".join(
                f"{dur} depth {d}" for dur in ("volatile", "transient_local") for d in depths) + " |")
            print("|---" * (3 + 2 * len(depths)) + "|")
            for k in [int(v) for v in args.max_paths.split(",")]:
                for r in range(args.repeats):
                    before = set(strips)
                    req = SetParameters.Request(parameters=[Parameter(name="max_paths", value=ParameterValue(
                        type=ParameterType.PARAMETER_INTEGER, integer_value=k))] if r == 0 else [])
                    if r:  # the same settings again: a fresh sample set
                        req = SetParameters.Request(parameters=[Parameter(name="seed", value=ParameterValue(
                            type=ParameterType.PARAMETER_INTEGER, integer_value=100 * k + r))])
                    client.call_async(req)
                    deadline = time.time() + 120
                    while set(strips) == before and time.time() < deadline:
                        rclpy.spin_once(node, timeout_sec=0.05)
                    end = time.time() + 3.0  # let the last Paths arrive
                    while time.time() < end:
                        rclpy.spin_once(node, timeout_sec=0.05)
                    new = [s for s in strips if s not in before]
                    if not new:
                        print(f"| {k} | {r} | no prediction |")
                        continue
                    s = new[-1]
                    print(f"| {k} | {r} | {strips[s]} | " + " | ".join(
                        str(got[(dur, d)][s]) for dur in ("volatile", "transient_local") for d in depths) + " |",
                        flush=True)
        finally:
            stop_node(pred)


if __name__ == "__main__":
    main()
