"""The ``predictor`` node: OccupancyGrid on ``map`` -> predicted trajectories on
``predicted_paths`` (nav_msgs/Path, one message per trajectory, all of one prediction sharing
one stamp) and ``predicted_paths/markers`` (visualization_msgs/MarkerArray).

The subscription callback only stores the latest map; a worker thread predicts on it, so the node
stays responsive and a newer map replaces a pending one. ``~/regenerate`` (std_srvs/Trigger)
asks for a fresh sample set on the current map.
"""
from __future__ import annotations

import hashlib
import sys
import threading
import time

import numpy as np
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from octnet_core.errors import OctnetError
from octnet_core.methods import default_model_path, load_model, method_of
from octnet_core.prediction import PredictionSettings, predict

from .cdr import encoding_matches, markers_cdr, path_cdr
from .conversions import (clear_markers, grid_to_map, headings, marker_parts, trajectories_to_markers,
                          trajectory_to_path)
from .runner import run

PATH_QUEUE = 1000  # publisher/subscriber depth for predicted_paths: one prediction's paths all fit

_INT = {  # name: (default, min, max, description)
    "trajectories_per_window": (10, 1, 1000, "trajectories sampled in each model window"),
    "points_per_trajectory": (50, 2, 2000, "poses per published path"),
    "seed": (0, -1, 2**31 - 1, "random seed of the first prediction (-1: random); regenerate adds 1"),
    "max_attempts": (2000, 1, 1_000_000, "candidates drawn per window at most"),
    "occupied_threshold": (65, 1, 100, "a cell at or above this value is occupied (nav2: 65); -1 is never free"),
    "window_stride": (20, 1, 40, "step between overlapping model windows, in model cells"),
    "max_cells": (25_000_000, 1, 2**31 - 1, "maps with more cells than this are rejected"),
}
_FLOAT = {
    "model_cell_size": (0.0, 0.0, 10.0, "metres per model cell; 0 (default): matched to each map, so that its "
                        "free space has the median clearance of the model's training maps"),
    "min_free_fraction": (0.05, 0.0, 1.0, "windows with a smaller free fraction are skipped"),
    "temperature": (0.0, 0.0, 10.0, "sampling temperature; 0 uses the model's default"),
}


class Predictor(Node):
    def __init__(self) -> None:
        super().__init__("predictor")
        for name, (default, lo, hi, desc) in _INT.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=desc, integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)]))
        for name, (default, lo, hi, desc) in _FLOAT.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=desc, floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]))
        self.declare_parameter("model_path", "", ParameterDescriptor(
            description="model JSON/safetensors stem; empty: the shipped model", read_only=True))
        self.declare_parameter("map_durability", "transient_local", ParameterDescriptor(
            description="QoS durability of the map subscription: transient_local (map_server, "
                        "slam_toolbox) or volatile", read_only=True))
        self.add_on_set_parameters_callback(self._check_parameters)

        path = self.get_parameter("model_path").value or str(default_model_path())
        self.model = load_model(path)
        if not hasattr(self.model, "windows_drawer"):
            raise OctnetError(f"model_path {path}: a {method_of(self.model)} model cannot predict on maps; "
                              "use an OCTNet, GAN or CVAE model")
        durability = self.get_parameter("map_durability").value
        if durability not in ("transient_local", "volatile"):
            raise OctnetError(f"map_durability must be transient_local or volatile, got '{durability}'")
        map_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                             else DurabilityPolicy.VOLATILE)
        out_qos = QoSProfile(depth=PATH_QUEUE, reliability=ReliabilityPolicy.RELIABLE)
        self.paths_pub = self.create_publisher(Path, "predicted_paths", out_qos)
        self.markers_pub = self.create_publisher(MarkerArray, "predicted_paths/markers", QoSProfile(depth=10))
        self.create_subscription(OccupancyGrid, "map", self._on_map, map_qos)
        self.create_service(Trigger, "~/regenerate", self._on_regenerate)

        self._cond = threading.Condition()
        self._pending: OccupancyGrid | None = None
        self._received = 0.0  # perf_counter() when the pending map arrived
        self._current: OccupancyGrid | None = None
        self._last_digest: bytes | None = None
        self._force = False
        self._count = 0
        self._stop = False
        # paths and markers go out as CDR bytes built with numpy when that encoding is right for this RMW
        self._raw_paths = encoding_matches()
        self._worker = threading.Thread(target=self._work, daemon=True)
        self._worker.start()
        self.get_logger().info(f"predictor ready: model {path} ({method_of(self.model)}), "
                               f"map QoS durability {durability}, paths and markers encoded "
                               f"{'from numpy' if self._raw_paths else 'by rclpy (numpy encoding does not match this RMW)'}")

    # --- parameters -----------------------------------------------------------------------
    def _check_parameters(self, params) -> SetParametersResult:
        for p in params:
            spec = _INT.get(p.name) or _FLOAT.get(p.name)
            if spec is None:
                continue
            _, lo, hi, _ = spec
            v = p.value
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not lo <= v <= hi:
                return SetParametersResult(successful=False, reason=f"{p.name} must be in [{lo}, {hi}], got {v!r}")
        return SetParametersResult(successful=True)

    def _settings(self) -> PredictionSettings:
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        return PredictionSettings(cell_size=g("model_cell_size"), stride=g("window_stride"),
                                  min_free_fraction=g("min_free_fraction"), per_window=g("trajectories_per_window"),
                                  n_points=g("points_per_trajectory"), max_attempts=g("max_attempts"),
                                  occupied_threshold=g("occupied_threshold"),
                                  temperature=g("temperature") or None)

    # --- callbacks: store and notify only ---------------------------------------------------
    def _on_map(self, msg: OccupancyGrid) -> None:
        with self._cond:
            self._pending = msg  # a newer map replaces one not yet started
            self._received = time.perf_counter()
            self._cond.notify()

    def _on_regenerate(self, request, response):
        with self._cond:
            if self._current is None and self._pending is None:
                response.success, response.message = False, "no map received yet"
                return response
            if self._pending is None:
                self._pending = self._current
            self._force = True
            self._received = time.perf_counter()
            self._cond.notify()
        response.success, response.message = True, "a fresh sample set was requested"
        return response

    # --- worker -----------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                msg, force, received = self._pending, self._force, self._received
                self._pending, self._force = None, False
            try:
                self._predict(msg, force, received)
            except Exception as e:  # never let a bad map or a bug kill the node
                self.get_logger().error(f"prediction failed: {type(e).__name__}: {e}")

    def _predict(self, msg: OccupancyGrid, force: bool, received: float) -> None:
        frame = msg.header.frame_id or "map"
        stamp = self.get_clock().now().to_msg()
        try:
            m = grid_to_map(msg, self.get_parameter("max_cells").value)
        except OctnetError as e:
            self.get_logger().warning(f"ignoring map: {e}")
            self.markers_pub.publish(clear_markers(frame, stamp))
            return
        i = msg.info
        digest = hashlib.blake2b(bytes(memoryview(m.data)), digest_size=16)
        digest.update(repr((i.width, i.height, i.resolution, m.origin, frame)).encode())
        digest = digest.digest()
        if digest == self._last_digest and not force:
            return  # republished map with unchanged content
        self._current = msg
        self._last_digest = digest
        seed = self.get_parameter("seed").value
        seed = None if seed < 0 else seed + self._count
        self._count += 1
        try:
            p = predict(self.model, m, self._settings(), seed)
        except OctnetError as e:
            self.get_logger().warning(f"no prediction for the {i.width}x{i.height} map: {e}")
            self.markers_pub.publish(clear_markers(frame, stamp))
            return
        self._publish_paths(p.trajectories, frame, stamp)
        width = max(2 * float(i.resolution), 0.02)
        if self._raw_paths:
            self.markers_pub.publish(markers_cdr(marker_parts(p.trajectories, frame, stamp, width)))
        else:
            self.markers_pub.publish(trajectories_to_markers(p.trajectories, frame, stamp, width))
        self.get_logger().info(
            f"prediction: map {i.width}x{i.height} at {i.resolution:g} m, {p.n_windows} windows of "
            f"{p.cell_size:g} m cells, "
            f"{len(p.trajectories)} paths, {p.valid}/{p.attempts} accepted/attempted, {p.ms:.0f} ms "
            f"(received -> published {1000 * (time.perf_counter() - received):.0f} ms)")

    def _publish_paths(self, trajs: np.ndarray, frame: str, stamp) -> None:
        """One nav_msgs/Path per ``(K, P, 2)`` trajectory, all with ``stamp``."""
        if not self._raw_paths:
            for t in trajs:
                self.paths_pub.publish(trajectory_to_path(t, frame, stamp))
            return
        half = headings(trajs) / 2
        qz, qw = np.sin(half), np.cos(half)
        for t, z, w in zip(trajs, qz, qw):
            self.paths_pub.publish(path_cdr(t, z, w, frame, stamp.sec, stamp.nanosec))

    def shutdown(self) -> None:
        try:  # peak resident memory, for the benchmark and for operators
            hwm = next(ln.split()[1] for ln in open("/proc/self/status") if ln.startswith("VmHWM"))
            # printed, not logged: after SIGINT the context (and /rosout) is already shut down
            print(f"predictor stopping; peak memory {hwm} kB", file=sys.stderr, flush=True)
        except (OSError, StopIteration):
            pass
        with self._cond:
            self._stop = True
            self._cond.notify()


def main(args: list[str] | None = None) -> int:
    return run(Predictor, "predictor", args, threads=2)


if __name__ == "__main__":
    sys.exit(main())
