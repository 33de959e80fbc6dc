"""The ``predictor`` node: occupancy maps in, predicted trajectories out.

The ``predictor`` node: OccupancyGrid on ``map`` -> predicted trajectories on
``predicted_paths`` (nav_msgs/Path, one message per trajectory, all of one prediction sharing
one stamp) and ``predicted_paths/markers`` (visualization_msgs/MarkerArray).

People it is told about: each ``observed_tracks`` message (nav_msgs/Path, one person's track so
far) gets ``conditioned_per_track`` completions on ``predicted_paths/conditioned`` (stamped with
the observation's stamp) and one MarkerArray on ``predicted_paths/conditioned/markers``; finished
tracks on ``observed_tracks/complete`` are kept while the map stays the same building and make the
next predictions learn from them (re-predicted every ``relearn_every`` tracks).

The subscription callbacks only validate and store; a prediction worker thread predicts on the
latest map (a newer map replaces a pending one and cuts short the running prediction, unless it is
the same map republished or the last prediction was cut short already) and a completion worker
thread completes observed tracks, so a long prediction never holds up a completion.
``~/regenerate`` (std_srvs/Trigger) asks for a fresh sample set on the current map.
"""
from __future__ import annotations

import dataclasses
import sys
import threading
import time
import traceback
import typing
from dataclasses import dataclass

import numpy as np
import torch
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from octnet_core.completion import CompletionSettings, History, MapFrame, complete, warm_up
from octnet_core.errors import OctnetError
from octnet_core.heatmap import no_prior_grid
from octnet_core.maps import same_building
from octnet_core.methods import default_model_path, load_model
from octnet_core.prediction import (TILED_SYMMETRY_SEARCH, PredictionSettings, predict, predicted_map,
                                    prediction_grid, prediction_warning, setting, takes_keys)
from octnet_core.window_cache import WindowCache
from octnet_core.windows import DEFAULT_CELL_SIZE

from .cdr import encoding_matches, markers_cdr, path_cdr
from .conversions import (clear_markers, completion_markers, density_to_grid, grid_to_map, headings, marker_parts,
                          message_digest, path_points, path_to_observation, timed_path, trajectories_to_markers,
                          trajectory_to_path)
from .qos import (CONDITIONED_MARKERS_QOS, CONDITIONED_QOS, HEATMAP_QOS, MARKERS_QOS, OBSERVED_QOS, PATHS_QOS,
                  map_qos)
from .runner import run, run_process


@dataclass(frozen=True)
class NodeSettings:
    """The node's own parameters; with :class:`PredictionSettings`' they are all of them."""

    model_path: str = setting("", description="model JSON/safetensors stem; empty: the shipped default model",
                              read_only=True)
    symmetry_search: bool = setting(TILED_SYMMETRY_SEARCH,
                                    description="draw for each window in whichever of its 8 symmetries is "
                                    "most like a reference, for every model that can (OCTNet, nearest map), "
                                    "where symmetry_average is 0 (whatever the model's own setting); false with "
                                    "symmetry_average 0: 2-3x faster predictions", read_only=True)
    map_durability: str = setting("transient_local", description="QoS durability of the map subscription: "
                                  "transient_local (map_server, slam_toolbox) or volatile", read_only=True)
    seed: int = setting(0, -1, 2**31 - 1, "random seed of the predictions (-1: one drawn at start-up): "
                        "with stable_windows (the default) every prediction draws from it until ~/regenerate asks "
                        "for the next; without, the first prediction draws from it and each later one adds 1")
    max_cells: int = setting(25_000_000, 1, 2**31 - 1, "maps with more cells than this are rejected")
    heatmap_resolution: float = setting(0.25, 0.0, 100.0, "metres per cell of predicted_paths/heatmap; 0: the "
                                        "map's own resolution (slow on large maps: 1.3 s for 2000x2000 cells)")
    heatmap_blur: float = setting(0.5, 0.0, 100.0, "Gaussian blur (sigma, metres) of the paths' density in "
                                  "predicted_paths/heatmap (the model's samples' grows in open space: "
                                  "blur_per_clearance)")
    filter_type: int = setting(1, 0, 255, "CostmapFilterInfo.type published for predicted_paths/heatmap when "
                               "nav2_msgs is importable (nav2: 1 = speed limit in percent)", read_only=True)
    filter_base: float = setting(100.0, -1e6, 1e6, "CostmapFilterInfo.base (nav2 speed filter: limit = base + "
                                 "multiplier x heat value)", read_only=True)
    filter_multiplier: float = setting(-0.5, -1e6, 1e6, "CostmapFilterInfo.multiplier (-0.5: half speed where "
                                       "the prior is densest)", read_only=True)
    max_observed_tracks: int = setting(1000, 0, 1_000_000, "finished tracks (observed_tracks/complete) kept for "
                                       "the current building at most (the oldest go first)")
    relearn_every: int = setting(10, 1, 1_000_000, "predict again after this many new finished tracks")


#: every parameter of the node, in declaration order
PARAMETER_SETTINGS = (NodeSettings, PredictionSettings, CompletionSettings)
#: parameters whose change makes the node predict again on the current map
_REPREDICT = {f.name for f in dataclasses.fields(PredictionSettings)} | {"seed", "heatmap_resolution", "heatmap_blur"}


def descriptor(f: dataclasses.Field, kind: type) -> ParameterDescriptor:
    """Build the ROS parameter descriptor of a settings field.

    The ROS parameter descriptor of a settings field: its description, read-only flag and
    range (rclpy then rejects out-of-range and wrongly typed values itself).
    """
    d = ParameterDescriptor(description=f.metadata.get("description", ""), read_only=f.metadata.get("read_only", False))
    lo, hi = f.metadata.get("range", (None, None))
    if lo is not None and kind is int:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif lo is not None and kind is float:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


class Predictor(Node):
    def __init__(self) -> None:
        super().__init__("predictor")
        for cls in PARAMETER_SETTINGS:
            hints = typing.get_type_hints(cls)
            for f in dataclasses.fields(cls):
                self.declare_parameter(f.name, f.default, descriptor(f, hints[f.name]))

        path = self.get_parameter("model_path").value or str(default_model_path())
        # one torch thread: the sampler's batches are too small for intra-op threads to pay on two
        # cores (a 2000x2000 map: 590 ms with one thread, 600-1100 ms with two, in-process)
        torch.set_num_threads(1)
        self.model = load_model(path)
        # what the first completion would load (0.4-0.8 s), here, before the node serves: not on the
        # completion worker, where a SIGINT during the import would wait for it to finish
        warm_up()
        if hasattr(self.model.config, "symmetry_search"):
            self.model.config = dataclasses.replace(self.model.config,
                                                    symmetry_search=self.get_parameter("symmetry_search").value)
        self._fit_stable_windows()  # before the parameter callbacks: this setting is not a change to act on
        self.add_on_set_parameters_callback(self._check_parameters)
        durability = self.get_parameter("map_durability").value
        try:
            qos = map_qos(durability)
        except ValueError as e:
            raise OctnetError(str(e)) from None
        # One executor thread runs every callback (the default mutually exclusive group): they
        # only store a map or a request and notify the worker thread, which does the predicting.
        self.paths_pub = self.create_publisher(Path, "predicted_paths", PATHS_QOS)
        self.markers_pub = self.create_publisher(MarkerArray, "predicted_paths/markers", MARKERS_QOS)
        self.heatmap_pub = self.create_publisher(OccupancyGrid, "predicted_paths/heatmap", HEATMAP_QOS)
        self.create_subscription(OccupancyGrid, "map", self._on_map, qos)
        self.conditioned_pub = self.create_publisher(Path, "predicted_paths/conditioned", CONDITIONED_QOS)
        self.conditioned_markers_pub = self.create_publisher(MarkerArray, "predicted_paths/conditioned/markers",
                                                             CONDITIONED_MARKERS_QOS)
        self.create_subscription(Path, "observed_tracks", self._on_observed, OBSERVED_QOS)
        self.create_subscription(Path, "observed_tracks/complete", self._on_finished, OBSERVED_QOS)
        self.create_service(Trigger, "~/regenerate", self._on_regenerate)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._cond = threading.Condition()
        self._pending: OccupancyGrid | None = None
        self._received = 0.0  # perf_counter() when the pending map arrived
        self._current: OccupancyGrid | None = None
        self._last_digest: bytes | None = None
        self._force = False
        self._superseded = False  # a newer map or changed parameters: the running prediction is stale
        self._pending_digest: bytes | None = None  # message_digest of the pending map
        self._running_digest: bytes | None = None  # ... and of the map being predicted (None: none is)
        self._cut_last = False  # the last prediction was cut short by a newer map: the next one runs to its end
        self._by_map = False  # the running prediction was superseded by a newer map (not a changed parameter)
        self._current_digest: bytes | None = None  # message_digest of _current
        self._count = 0
        self._stable_seed = int(np.random.SeedSequence().entropy % 2**31)  # seed -1 with stable_windows
        self._regenerations = 0  # ~/regenerate calls answered: with stable_windows, added to the seed
        self._window_cache = WindowCache()  # with stable_windows: the last map's windows, not drawn again
        self._stop = False
        # completions: observed tracks queue here for their own worker; finished tracks are kept
        self._obs_cond = threading.Condition()
        self._obs_queue: list = []  # (header stamp, Observation, perf_counter at arrival)
        self._obs_map: OccupancyGrid | None = None  # the latest map, for the completion worker
        self._frame: tuple | None = None  # (map message, frame id, MapFrame) completions use
        self._marker_id = 0
        self._finished: list[np.ndarray] = []  # finished tracks of this building, (T, 2) metres
        self._finished_new = 0
        self._finished_version = 0  # changes with the finished tracks; the completions' History follows it
        self._history: tuple[int, History] | None = None
        self._building = None  # the OccupancyMap the finished tracks belong to
        # paths and markers go out as CDR bytes built with numpy when that encoding is right for this RMW
        self._raw_paths = encoding_matches()
        self._filter_info_pub = self._publish_filter_info()
        self._filter_info_frame = "map"  # the frame of the CostmapFilterInfo last published
        self._worker = threading.Thread(target=self._work, name="predictor-worker")
        self._worker.start()
        self._completer = threading.Thread(target=self._complete_work, name="completion-worker")
        self._completer.start()
        encoding = "from numpy" if self._raw_paths else "by rclpy (numpy encoding does not match this RMW)"
        self.get_logger().info(f"predictor ready: model {path} ({self.model.method}), "
                               f"map QoS durability {durability}, paths and markers encoded {encoding}")

    def _fit_stable_windows(self) -> None:
        """Turn ``stable_windows`` off, with one warning, if the model's windows cannot draw from streams of their own.

        Every shipped model's can; a model added without ``keys`` in its ``draws`` (README, "Adding
        a method") still predicts, from one stream, instead of being refused on every map.
        """
        if self.get_parameter("stable_windows").value and not takes_keys(self.model):
            self.set_parameters([Parameter("stable_windows", value=False)])
            self.get_logger().warning(f"the {self.model.method} model's windows draw from one stream (its draws take "
                                      "no keys): stable_windows is false, so every map update draws the whole prior "
                                      "again")

    def _check_parameters(self, params) -> SetParametersResult:
        """Refuse ``stable_windows`` true for a model whose windows cannot draw from streams of their own."""
        for p in params:
            if p.name == "stable_windows" and p.value and not takes_keys(self.model):
                return SetParametersResult(successful=False, reason=f"stable_windows needs a model whose draws take "
                                           f"keys; the {self.model.method} model draws from one stream")
        return SetParametersResult(successful=True)

    def _publish_filter_info(self, frame: str = "map", pub=None):
        """Publish nav2's CostmapFilterInfo for the heat map (latched) in ``frame``, if nav2_msgs is importable.

        At start-up (``pub`` None: the publisher is made) in "map", before any map has come; again
        on ``pub`` when a map's frame is another (the heat map's own). Returns the publisher (None:
        nav2_msgs is not importable). nav2_msgs has no PyPI wheel for Jazzy, so only a full ROS
        install takes this path over DDS; ``test/test_filter_info.py`` checks it with a stand-in
        module of the message's fields.
        """
        try:
            from nav2_msgs.msg import CostmapFilterInfo
        except ImportError:
            if pub is None:
                self.get_logger().info("nav2_msgs is not importable here: predicted_paths/heatmap is published "
                                       "without a CostmapFilterInfo")
            return None
        if pub is None:
            pub = self.create_publisher(CostmapFilterInfo, "predicted_paths/costmap_filter_info", HEATMAP_QOS)
        info = CostmapFilterInfo()
        info.header.frame_id = frame
        info.header.stamp = self.get_clock().now().to_msg()
        info.type = int(self.get_parameter("filter_type").value)
        info.filter_mask_topic = self.resolve_topic_name("predicted_paths/heatmap")
        info.base = float(self.get_parameter("filter_base").value)
        info.multiplier = float(self.get_parameter("filter_multiplier").value)
        pub.publish(info)
        self.get_logger().info(f"published a CostmapFilterInfo (type {info.type}) for {info.filter_mask_topic} on "
                               f"predicted_paths/costmap_filter_info, frame '{frame}'")
        return pub

    def _settings(self) -> PredictionSettings:
        return PredictionSettings(**{f.name: self.get_parameter(f.name).value
                                     for f in dataclasses.fields(PredictionSettings)})

    def _completion_settings(self) -> CompletionSettings:
        return CompletionSettings(**{f.name: self.get_parameter(f.name).value
                                     for f in dataclasses.fields(CompletionSettings)})

    # --- callbacks: store and notify only ---------------------------------------------------
    def _on_map(self, msg: OccupancyGrid) -> None:
        digest = message_digest(msg)  # about 5 ms for 4 million cells
        with self._cond:
            self._pending, self._pending_digest = msg, digest  # a newer map replaces one not yet started...
            # ...and cuts short the prediction of an older one: not of the same map republished (map_server
            # latching again, a SLAM node's periodic update of an unchanged map), and not twice in a row (maps
            # coming faster than predictions end: every other one runs to its end, so paths keep coming)
            if digest != self._running_digest and not self._cut_last:
                self._superseded = self._by_map = True
            self._received = time.perf_counter()
            self._cond.notify()
        with self._obs_cond:
            self._obs_map = msg
            self._obs_cond.notify()

    def _map_frame_id(self) -> str | None:
        """Return the frame of the latest map, or None before any map."""
        with self._obs_cond:
            return None if self._obs_map is None else (self._obs_map.header.frame_id or "map")

    def _validated(self, msg: Path, convert, what: str):
        """Convert a track message against the latest map's frame; None, and one warning, if it is bad."""
        frame = self._map_frame_id()
        if frame is None:
            self.get_logger().warning(f"ignoring {what}: no map has been received yet")
            return None
        try:
            return convert(msg, frame)
        except ValueError as e:
            self.get_logger().warning(f"ignoring {what}: {e}")
            return None

    def _on_observed(self, msg: Path) -> None:
        """Validate one person's track so far and queue it for the completion worker."""
        obs = self._validated(msg, path_to_observation, "an observed track")
        if obs is None:
            return
        with self._obs_cond:
            self._obs_queue.append((msg.header.stamp, obs, time.perf_counter()))
            self._obs_cond.notify()

    def _on_finished(self, msg: Path) -> None:
        """Keep a finished track of this building; predict again every ``relearn_every`` of them."""
        xy = self._validated(msg, path_points, "a finished track")
        if xy is None:
            return
        keep = self.get_parameter("max_observed_tracks").value
        with self._cond:
            self._finished = (self._finished + [xy])[-keep:] if keep else []
            self._finished_new += 1
            self._finished_version += 1
            relearn = self._finished_new >= self.get_parameter("relearn_every").value
            if relearn:
                self._finished_new = 0
        if relearn:
            self._repredict(supersede=False)

    def _on_regenerate(self, request, response):
        self._regenerations += 1  # with stable_windows, a fresh sample set is the next seed's
        if not self._repredict(supersede=False):
            self._regenerations -= 1
            response.success, response.message = False, "no map received yet"
            return response
        response.success, response.message = True, "a fresh sample set was requested"
        return response

    def _on_parameters_set(self, params) -> None:
        """Predict again when a parameter that shapes the prediction was changed."""
        if any(p.name in _REPREDICT for p in params):
            self._repredict(supersede=True)
        if any(p.name in ("model_cell_size", "align_to_walls", "occupied_threshold", "max_cells", "min_obstacle_area",
                          "unknown_hole_area") for p in params):
            with self._obs_cond:  # the completions' map frame is built again with them
                self._frame = None
                self._obs_cond.notify()

    def _repredict(self, supersede: bool) -> bool:
        """Ask for a fresh prediction on the current map (False: there is none yet)."""
        with self._cond:
            if self._current is None and self._pending is None:
                return False
            if self._pending is None:
                self._pending, self._pending_digest = self._current, self._current_digest
            self._force = True
            self._superseded = self._superseded or supersede
            self._received = time.perf_counter()
            self._cond.notify()
        return True

    # --- worker -----------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                msg, force, received = self._pending, self._force, self._received
                self._running_digest = self._pending_digest
                self._pending, self._force, self._superseded = None, False, False
                self._by_map = False
            cut = False
            try:
                cut = self._predict(msg, force, received)
            except Exception:  # a bug, not a bad map (those are warnings): log it whole, keep serving
                if not self.context.ok():  # SIGINT shut the context down under a running prediction: no bug
                    return
                self.get_logger().error(f"prediction failed with an unexpected error:\n{traceback.format_exc()}")
            finally:
                with self._cond:
                    self._running_digest = None
                    self._cut_last = cut and self._by_map  # a changed parameter's cut does not count

    def _predict(self, msg: OccupancyGrid, force: bool, received: float) -> bool:
        """Predict on ``msg`` and publish; return True if a newer map or a change cut it short (nothing published)."""
        frame = msg.header.frame_id or "map"
        stamp = self.get_clock().now().to_msg()
        try:
            m = grid_to_map(msg, self.get_parameter("max_cells").value)
        except OctnetError as e:
            self.get_logger().warning(f"ignoring map: {e}")
            self.markers_pub.publish(clear_markers(frame, stamp))
            return False
        i = msg.info
        digest = self._running_digest or message_digest(msg)  # taken as the map arrived
        if digest == self._last_digest and not force:
            return False  # republished map with unchanged content
        self._current, self._current_digest = msg, self._running_digest
        self._last_digest = None  # set once this map's prediction is out
        with self._cond:  # finished tracks belong to a building: another building drops them
            if self._building is not None and self._finished and not same_building(self._building, m):
                self.get_logger().info(f"the map is another building: {len(self._finished)} finished tracks dropped")
                self._finished, self._finished_new = [], 0
                self._finished_version += 1
            self._building = m
            observed = list(self._finished)
        seed = self.get_parameter("seed").value
        settings = self._settings()
        if settings.stable_windows:  # one seed for every map: the windows a map update leaves alone keep their draws
            seed = (self._stable_seed if seed < 0 else seed) + self._regenerations
        else:
            seed = None if seed < 0 else seed + self._count
        self._count += 1
        try:
            p = predict(self.model, m, settings, seed, cancelled=lambda: self._stop or self._superseded,
                        observed=observed, cache=self._window_cache)
        except OctnetError as e:
            self.get_logger().warning(f"no prediction for the {i.width}x{i.height} map: {e}")
            self.markers_pub.publish(clear_markers(frame, stamp))
            # no earlier building's prior stays latched for this map: -1, no information, everywhere
            data, res = no_prior_grid(m, self.get_parameter("heatmap_resolution").value)
            self.heatmap_pub.publish(density_to_grid(data, res, m.origin, frame, stamp))
            self._last_digest = digest
            return False
        if self._stop or self._superseded:  # cut short by shutdown or a newer map: publish nothing partial
            self.get_logger().debug("prediction superseded before it was complete")
            return True
        warning = prediction_warning(p, settings)
        if warning:
            self.get_logger().warning(f"the {i.width}x{i.height} map: {warning}")
        self._publish_paths(p.paths, frame, stamp)
        width = max(2 * float(i.resolution), 0.02)
        if self._raw_paths:
            self.markers_pub.publish(markers_cdr(marker_parts(p.paths, frame, stamp, width)))
        else:
            self.markers_pub.publish(trajectories_to_markers(p.paths, frame, stamp, width))
        data, res = prediction_grid(p, settings, self.get_parameter("heatmap_resolution").value,
                                    self.get_parameter("heatmap_blur").value)
        self.heatmap_pub.publish(density_to_grid(data, res, m.origin, frame, stamp))
        if self._filter_info_pub is not None and frame != self._filter_info_frame:  # the mask's frame, as nav2 reads it
            self._publish_filter_info(frame, self._filter_info_pub)
            self._filter_info_frame = frame
        self._last_digest = digest
        self.get_logger().info(
            f"prediction: map {i.width}x{i.height} at {i.resolution:g} m, {p.n_windows - p.n_coarse_windows} "
            f"windows of {p.cell_size:g} m cells"
            + (f" and {p.n_coarse_windows} of {p.coarse_cell_size:g} m" if p.n_coarse_windows else "") + ", "
            f"{len(p.trajectories)} valid samples joined into {p.n_routes} routes, {len(p.paths)} published, "
            f"{p.valid}/{p.attempts} accepted/attempted, {len(observed)} finished tracks learnt from, "
            f"{p.n_read_both} windows with unknown cells read both ways, seed {seed}, "
            f"{p.ms:.0f} ms "
            f"(received -> published {1000 * (time.perf_counter() - received):.0f} ms), "
            f"{p.n_cut} samples cut at unknown space"
            + (f", {p.n_cached} of {p.n_windows} windows kept from the last map" if settings.stable_windows else "")
            + (f", {p.n_specks} occupied specks read as free" if p.n_specks else "")
            + (f", {p.n_holes} holes of unknown read as free" if p.n_holes else ""))
        return False

    def _publish_paths(self, trajs: list[np.ndarray], frame: str, stamp) -> None:
        """One nav_msgs/Path per ``(P_i, 2)`` trajectory (metres), all with ``stamp``."""
        if not self._raw_paths:
            for t in trajs:
                self.paths_pub.publish(trajectory_to_path(t, frame, stamp))
            return
        for t in trajs:
            half = headings(t) / 2
            self.paths_pub.publish(path_cdr(t, np.sin(half), np.cos(half), frame, stamp.sec, stamp.nanosec))

    # --- completion worker ------------------------------------------------------------------
    def _complete_work(self) -> None:
        while True:
            with self._obs_cond:  # wake for tracks, and for a new map (its frame is built before any track needs it)
                while not self._obs_queue and not self._stop and (self._obs_map is None or self._frame_is_current()):
                    self._obs_cond.wait()
                if self._stop:
                    return
                batch, self._obs_queue = self._obs_queue, []
                map_msg = self._obs_map
            try:
                if not self._frame_is_current():
                    self._build_frame(map_msg)
                if batch:
                    self._complete(batch)
            except Exception:  # a bug, not a bad track (those are warnings): log it whole, keep serving
                if not self.context.ok():
                    return
                self.get_logger().error(f"completion failed with an unexpected error:\n{traceback.format_exc()}")

    def _frame_is_current(self) -> bool:
        """Tell whether the completions' map frame is built from the latest map (or that map was unusable)."""
        return self._frame is not None and self._frame[0] is self._obs_map

    def _build_frame(self, map_msg: OccupancyGrid) -> None:
        """Prepare the latest map for completions (its grid along the walls at the model's cell size)."""
        ps = self._settings()
        try:
            m = predicted_map(grid_to_map(map_msg, self.get_parameter("max_cells").value), ps)[0]
            frame = MapFrame.build(m, ps.model_cell_size or DEFAULT_CELL_SIZE, ps.align_to_walls,
                                   ps.occupied_threshold)
            frame.clearance  # computed here, once per map, before a track waits for it
        except OctnetError:  # the prediction worker warns about a bad map
            frame = None
        self._frame = (map_msg, map_msg.header.frame_id or "map", frame)

    def _complete(self, batch: list) -> None:
        """Complete a batch of observed tracks on the latest map and publish each one's completions."""
        s = self._completion_settings()
        map_msg, frame_id, frame = self._frame
        if frame is None:
            self.get_logger().warning(f"cannot complete {len(batch)} observed track(s): the latest map is unusable")
            return
        seed = self.get_parameter("seed").value
        width = max(2 * float(map_msg.info.resolution), 0.02)
        with self._cond:
            version, finished = self._finished_version, list(self._finished)
        if self._history is None or self._history[0] != version:  # the finished tracks changed: index them again
            # (the tracks kept from the last History keep the map cells they walked through)
            self._history = (version, History(finished, previous=self._history[1] if self._history else None))
        history = self._history[1]
        for stamp, obs, received in batch:  # one at a time: each person's completions go out as soon as ready
            began = time.perf_counter()
            try:
                c = complete(self.model, frame, [obs], s, None if seed < 0 else seed + self._marker_id,
                             history=history)[0]
            except OctnetError as e:  # a model that cannot condition (not a mixture): say so, keep serving
                self.get_logger().warning(f"cannot complete {len(batch)} observed track(s): {e}")
                return
            done = time.perf_counter()
            self._publish_completions(c, frame_id, stamp)
            now = time.perf_counter()  # the last figure is the total (bench/bench_completion.py reads it)
            self.get_logger().debug(f"observed track completed: waited {1000 * (began - received):.2f} ms, "
                                    f"completed in {1000 * (done - began):.2f} ms, published in "
                                    f"{1000 * (now - done):.2f} ms; received -> {len(c.paths)} paths published "
                                    f"{1000 * (now - received):.2f} ms")
            self.conditioned_markers_pub.publish(completion_markers(c.paths, frame_id, stamp, width, self._marker_id,
                                                                    float(c.times[-1])))
            self._marker_id = (self._marker_id + len(c.paths)) % 1_000_000

    def _publish_completions(self, c, frame_id: str, stamp) -> None:
        """One nav_msgs/Path per completion, header ``stamp``, pose j stamped ``stamp + c.times[j]``."""
        if not self._raw_paths:
            for traj in c.paths:
                self.conditioned_pub.publish(timed_path(traj, c.times, frame_id, stamp))
            return
        ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) + np.round(c.times * 1e9).astype(np.int64)
        stamps = np.stack([ns // 1_000_000_000, ns % 1_000_000_000], axis=1)
        half = headings(c.paths) / 2  # (K, P)
        qz, qw = np.sin(half), np.cos(half)
        for traj, z, w in zip(c.paths, qz, qw):
            self.conditioned_pub.publish(path_cdr(traj, z, w, frame_id, stamp.sec, stamp.nanosec, stamps))

    def destroy_node(self) -> None:
        """Stop the workers (a prediction in progress stops at its next round) and join them."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        with self._obs_cond:
            self._obs_cond.notify()
        self._worker.join(timeout=10.0)
        self._completer.join(timeout=10.0)
        self._window_cache.clear()  # the last map's samples
        super().destroy_node()


#: seconds a Python thread holds the GIL before another waiting one may take it (Python's default is
#: 5 ms): a track arrives on the executor thread and is completed on a worker, so each hand-over
#: between them can wait that long; 0.5 ms cut one person's completion latency by 2.6-10 ms in
#: four paired runs of bench/bench_completion.py, the prediction time unchanged (docs/RESULTS.md)
SWITCH_INTERVAL_S = 0.0005


def main(args: list[str] | None = None) -> int:
    sys.setswitchinterval(SWITCH_INTERVAL_S)  # this process runs the node alone
    return run(Predictor, "predictor", args)


def console_main() -> typing.NoReturn:
    """Run :func:`main` as the whole process (``ros2 run octnet_ros predictor``, ``python -m``), then exit at once."""
    run_process(main)


if __name__ == "__main__":
    console_main()
