"""Trajectory prediction on a real map of any size.

Trajectory prediction on a real map: tile it into model windows, sample every window in one
batch with the sampler's loop, return the valid curves in metres.

:class:`PredictionSettings` is the one definition of these settings: their names, defaults,
ranges and descriptions are the ``predictor`` node's parameters (and ``config/predictor.yaml``'s).
"""
from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import ndimage

from . import streams
from .consensus import consensus_weights
from .errors import OctnetError
from .heatmap import density_grid, prior_heat
from .interface import Draws, TrajectoryModel
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap, shifted_grid, without_specks, without_unknown_holes
from .orientation import MIN_TURN, aligned, wall_angle
from .routes import join_routes, lasting_representative, representative
from .refine import DEFAULT_CLEARANCE, DEFAULT_REACH, DEFAULT_STEPS, refinement
from .sampler import sample_windows
from .symmetry import averaged_draws
from .window_cache import CachedWindow, WindowCache, window_rows
from .windows import (DEFAULT_CELL_SIZE, free_shares, inflate, matched_cell_size, resample_blocked, tile,
                      window_to_world, windows_like)


OBSERVED_MIN_CELLS = 4.0  # an observed track's run through a window counts if at least this long (model cells)
EDGE_CELLS = 3.0  # a path's end this close to its window's border (model cells) leaves the window there
#: on a map tiled as the node tiles it, where symmetry_average is 0: draw each window in the symmetry
#: most like a reference (a real map's windows have no canonical orientation). The node's
#: ``symmetry_search`` default and the CLI's on tiled maps; a model's own ``symmetry_search`` is for
#: windows drawn as its references are (Occ-Traj120's).
TILED_SYMMETRY_SEARCH = True


class StableWindowsError(OctnetError, ValueError):
    """``stable_windows`` asked of a model whose windows cannot draw from streams of their own."""


class NoFreeSpaceError(OctnetError):
    """No window of the map has enough free space to predict in."""


def setting(default, lo=None, hi=None, description: str = "", read_only: bool = False):
    """Declare a settings field with its range and description.

    A settings field with its allowed range ``[lo, hi]`` and description (also the ROS
    parameter's descriptor).
    """
    return dataclasses.field(default=default, metadata={"range": (lo, hi), "description": description,
                                                         "read_only": read_only})


def check_ranges(settings) -> None:
    """Raise ValueError naming the first field of a settings dataclass outside its range."""
    for f in dataclasses.fields(settings):
        lo, hi = f.metadata.get("range", (None, None))
        v = getattr(settings, f.name)
        if lo is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi):
            raise ValueError(f"{f.name} must be in [{lo}, {hi}], got {v!r}")


@dataclass(frozen=True)
class PredictionSettings:
    """How a map is predicted on (the node's parameters of the same names)."""

    model_cell_size: float = setting(
        DEFAULT_CELL_SIZE, 0.0, 10.0, f"metres per model cell (default {DEFAULT_CELL_SIZE}: people-sized, a window "
        "is 10 m); 0: matched to each map, so that its free space has the median clearance of the model's "
        "training maps (breaks on free exteriors and open halls)")
    min_cell_size: float = setting(0.1, 0.0, 10.0, "metres: where no window at model_cell_size gives a valid "
                                   "path (free space too small or narrow for people-sized windows, such as "
                                   "TurtleBot3's sandbox), the map is drawn again at half the cell size, halved "
                                   "again while none does, down to this; 0: never")
    coarse_scale: float = setting(2.0, 0.0, 10.0, "also tile the map at this multiple of the model cell size and "
                                  "pool those windows' samples with the others (a building's scale is unknown: an "
                                  "open hall wider than a window shows both its walls only in a coarser one); "
                                  "0 or 1: one scale only")
    parallel_tilings: bool = setting(True, description="sample the coarse tiling on a second thread while the "
                                     "first tiling is sampled (the same samples; on two cores 17-24 % off a "
                                     "2000 x 2000 map's time in the node); false: one after the other, one thread")
    stable_windows: bool = setting(True, description="each window draws from a random stream of its own, keyed "
                                   "by the seed and the window's place on a lattice fixed in the map frame, instead "
                                   "of one stream for all windows: a map update (a SLAM map growing) then re-draws "
                                   "only the windows it changes, not the whole prior, and the node keeps the other "
                                   "windows' samples from the last map instead of drawing them again (a small "
                                   "update: about a quarter of the time); false: one stream for all windows, on the "
                                   "map's own grid (the default before 2026-12-25)")
    window_stride: int = setting(20, 1, 40, "step between overlapping model windows, in model cells")
    min_free_fraction: float = setting(0.05, 0.0, 1.0, "windows with a smaller free fraction are skipped")
    trajectories_per_window: int = setting(20, 1, 1000, "trajectories sampled in each model window (on average, "
                                           "with samples_by_free_area)")
    samples_by_free_area: bool = setting(False, description="give each window samples in proportion to its share "
                                         "of the free area (measured worse on real scenes: off)")
    body_radius: float = setting(0.25, 0.0, 10.0, "metres every predicted path keeps from blocked and unknown "
                                 "cells (half a person's shoulder width; a person is not a point); 0: paths may "
                                 "touch them")
    refine_steps: int = setting(DEFAULT_STEPS, 0, 100, "nudge drawn paths off the walls in this many steps "
                                "before they are checked (points nearer than refine_clearance move away, the curve "
                                "is refit); 0: paths as the model draws them")
    refine_clearance: float = setting(DEFAULT_CLEARANCE, 0.0, 40.0, "model cells a nudged path's points should keep "
                                      "from walls (beyond body_radius; 0: no nudge)")
    refine_reach: float = setting(DEFAULT_REACH, -1.0, 40.0, "model cells a drawn path may reach into walls (or out "
                                  "of its window) and still be nudged; a deeper one is rejected as drawn (0: only "
                                  "paths in free space move); -1: every path is nudged")
    points_per_trajectory: int = setting(50, 2, 2000, "poses per published path")
    max_attempts: int = setting(2000, 1, 1_000_000, "candidates drawn per window at most")
    occupied_threshold: int = setting(DEFAULT_OCCUPIED_THRESHOLD, 1, 100, "a cell at or above this value is "
                                      "occupied (nav2: 65); -1 is never free")
    min_obstacle_area: float = setting(0.005, 0.0, 1e6, "m^2: occupied specks (8-connected groups of occupied "
                                       "cells) smaller than this are read as free for the prediction, its heat "
                                       "map and the completions (a SLAM map's noise; at the default cell size "
                                       "and body_radius each speck keeps paths out of about 0.75 m square); the "
                                       "default 0.005 reads single cells of a 0.05 m map as free, not the 2-4 "
                                       "cell pillars of nav2's depot map; 0: every occupied cell is an obstacle")
    unknown_hole_area: float = setting(0.1, 0.0, 1e6, "m^2: holes of unknown in free space (8-connected groups of "
                                       "unknown cells with free cells all round: no occupied neighbour, clear of the "
                                       "map's edge) smaller than this are read as free, for the prediction, its heat "
                                       "map and the completions (a SLAM map's floor far from the robot is stippled "
                                       "with them; at the default cell size each would block a 0.25 m model cell and "
                                       "cut the paths through it); 0: every unknown cell blocks")
    temperature: float = setting(0.0, 0.0, 10.0, "sampling temperature; 0 uses the model's default")
    rescue_components: bool = setting(False, description="OCTNet: a mixture component whose pilot draws in a "
                                      "window are all invalid is drawn there hotter, up to the model's "
                                      "rescue_temperature (symmetry-averaged mixtures are never piloted); off: on "
                                      "real maps it rescued almost nothing and, with symmetry_average 0, doubled "
                                      "the node's time")
    symmetry_average: float = setting(1.0, 0.0, 100.0, "draw each window from all 8 of its symmetries at once (a "
                                      "window of a real map has no canonical orientation): OCTNet weighs each "
                                      "version's mixture by its largest S_H to this power, other models take the "
                                      "8 equally; 0: off (the model's symmetry_search decides)")
    unknown_as_open: bool = setting(True, description="with symmetry_average, the prior also reads unknown cells "
                                    "as open space (where a sensor's view or the map ended, not a wall) and "
                                    "averages that reading with unknown-as-wall, each weighed as the symmetries "
                                    "are; paths never enter unknown cells either way; false: unknown reads as wall")
    cut_at_unknown: bool = setting(True, description="a sampled path may run on into unknown space or off the "
                                   "map (where the map's knowledge ends, not a wall): it is cut where it leaves the "
                                   "known free space, keeping at least a quarter of its curve, instead of rejected; "
                                   "paths still never enter unknown cells; false: rejected")
    align_to_walls: bool = setting(True, description="cut windows along the map's dominant wall direction "
                                   "(a building at any angle to the map axes); false: along the map axes")
    route_join_distance: float = setting(0.5, 0.0, 100.0, "metres: where a path leaves its window, a path of "
                                         "another window passing this close, heading on, continues it; 0: no routes")
    max_route_length: float = setting(200.0, 0.0, 1e6, "metres a route grows to at most")
    max_paths: int = setting(100, 1, 100_000, "paths published per prediction at most: the most representative "
                             "(one per k-means cluster of the routes' shapes); the heat map counts them all")
    consensus_power: float = setting(4.0, 0.0, 100.0, "the heat map weighs each sample by (2 a) to this power, a "
                                     "in [0, 1] its heading's agreement with the other windows' samples near it "
                                     "(0.5: their flow has no direction there; octnet_core/consensus.py), so paths "
                                     "that several views support count more; 0: every sample counts 1")
    consensus_blur: float = setting(8.0, 0.05, 100.0, "metres (Gaussian sigma): how far the other windows' samples "
                                    "reach a sample's agreement (consensus_power)")
    clearance_power: float = setting(1.0, 0.0, 10.0, "the heat map's density of the model's samples is multiplied "
                                     "by each cell's distance to the nearest wall or unknown cell to this power "
                                     "(people keep clear of walls; heatmap.prior_heat), its total kept; people seen "
                                     "are added as they are; 0: the samples' density alone")
    clearance_cap: float = setting(3.0, 0.0, 1e6, "metres: a cell's clearance counts at most this much in the heat "
                                   "map's shaping (clearance_power: walls matter near them; a free exterior's tens "
                                   "of metres do not draw the heat out of the building); 0: no cap")
    blur_per_clearance: float = setting(0.25, 0.0, 10.0, "the heat map's blur of the model's samples grows to this "
                                        "times each cell's clearance from walls and unknown cells where that is more "
                                        "than the node's heatmap_blur, up to 2 m (a sample's lane in open space is "
                                        "known only relative to walls that are far away; heatmap.grown_blur); "
                                        "people seen keep heatmap_blur; 0: heatmap_blur everywhere")
    observed_weight: float = setting(10.0, 0.0, 1e6, "how many observed people the model's prior is worth in a "
                                     "window: a window crossed by n observed tracks takes n / (observed_weight + n) "
                                     "of its density from them and its total grows as observed_weight + n (a "
                                     "gamma-process posterior)")

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class Prediction:
    """The trajectories predicted on one map.

    Trajectories ``(K, P, 2)`` metres in the map frame (window-local, all valid samples), the
    window of each ``(K,)``, candidates drawn and valid, number of windows, milliseconds, metres
    per model cell used; ``paths``: the routes joined from them, at most ``max_paths`` of them
    (list of ``(T_i, 2)`` metres; what the node publishes), out of ``n_routes``.
    """

    trajectories: np.ndarray
    window: np.ndarray
    attempts: int
    valid: int
    n_windows: int
    ms: float
    cell_size: float
    paths: list = dataclasses.field(default_factory=list)
    n_routes: int = 0
    weights: np.ndarray | None = None  # (K,) each trajectory's weight in the heat map (None: all 1)
    n_observed: int = 0  # of the trajectories, runs of observed tracks (the last ones)
    n_read_both: int = 0  # windows whose unknown cells were also read as open (unknown_as_open)
    n_cut: int = 0  # samples cut where they ran on into unknown space or off the map (cut_at_unknown)
    coarse_cell_size: float = 0.0  # metres per model cell of the coarse tiling (coarse_scale; 0: none)
    n_coarse_windows: int = 0  # of the n_windows, those of the coarse tiling (their indices come last)
    n_specks: int = 0  # occupied specks read as free (min_obstacle_area)
    n_holes: int = 0  # holes of unknown read as free (unknown_hole_area)
    map: OccupancyMap | None = None  # the map predicted on: the input, its specks and holes read as free
    # (predicted_map)
    n_cached: int = 0  # of the n_windows, those whose samples the window cache kept from the last prediction
    requested_cell_size: float = 0.0  # metres per model cell asked for, where nothing drew at it and the finer
    # cell_size did (min_cell_size); 0: cell_size was the one asked for


@dataclass(frozen=True)
class _Scale:
    """One tiling's samples.

    ``world`` ``(K, P, 2)`` metres (the model's samples, then the observed runs, ``n_obs`` of
    them), window ``(K,)``, weights ``(K,)`` or None, ends leaving their window ``(K, 2)``.
    """

    world: np.ndarray
    which: np.ndarray
    weights: np.ndarray | None
    open_ends: np.ndarray
    n_obs: int
    n_windows: int
    attempts: int
    valid: int
    n_read_both: int
    n_cut: int
    n_cached: int = 0  # windows whose samples were the window cache's


def prediction_heat(p: Prediction, s: PredictionSettings, blur: float = 0.5, resolution: float = 0.0) -> np.ndarray:
    """Return the heat map of prediction ``p`` (made with ``s``): what the node publishes, unencoded.

    :func:`~octnet_core.heatmap.prior_heat` of every sample with its weight, the observed runs
    unshaped, the model's samples shaped by ``s``'s clearance settings; ``(h, w)`` on a grid of
    ``resolution`` metres over the map predicted on (``p.map``; 0: its own cells), ``blur`` metres.
    """
    return prior_heat(p.map, list(p.trajectories), blur=blur, resolution=resolution, **_heat_settings(p, s))


def prediction_grid(p: Prediction, s: PredictionSettings, resolution: float = 0.0,
                    blur: float = 0.5) -> tuple[np.ndarray, float]:
    """Return :func:`prediction_heat` as the node publishes it: ``density_grid``'s values and resolution."""
    return density_grid(p.map, list(p.trajectories), resolution=resolution, blur=blur, **_heat_settings(p, s))


def _heat_settings(p: Prediction, s: PredictionSettings) -> dict:
    """Return the heat map's arguments that ``p`` and its settings ``s`` fix (prior_heat's and density_grid's)."""
    return dict(weights=p.weights, n_observed=p.n_observed, clearance_power=s.clearance_power,
                clearance_cap=s.clearance_cap, occupied_threshold=s.occupied_threshold,
                blur_per_clearance=s.blur_per_clearance)


def predicted_map(m: OccupancyMap, s: PredictionSettings) -> tuple[OccupancyMap, int, int]:
    """Return the map a prediction with ``s`` reads for ``m``, and how many specks and holes it read as free.

    ``m`` with its occupied specks under ``min_obstacle_area`` free (:func:`~octnet_core.maps.without_specks`),
    then its holes of unknown under ``unknown_hole_area`` free (:func:`~octnet_core.maps.without_unknown_holes`;
    a speck's cells read as free first, so a hole walled only by specks is one too).
    """
    m, specks = without_specks(m, s.min_obstacle_area, s.occupied_threshold)
    m, holes = without_unknown_holes(m, s.unknown_hole_area, s.occupied_threshold)
    return m, specks, holes


def no_paths_hint(p: Prediction, s: PredictionSettings) -> str:
    """Say why prediction ``p`` (made with ``s``) has no valid sample and what would draw some, for a warning."""
    windows = f"{p.n_windows} window" + ("s" if p.n_windows != 1 else "")
    finer = (f" (none at {p.requested_cell_size:g} m and each half of it down to min_cell_size either)"
             if p.requested_cell_size else "")
    return (f"no valid path: none of {p.attempts} candidates in {windows} of {p.cell_size:g} m cells{finer} kept "
            f"{s.body_radius:g} m (body_radius) clear of walls and unknown cells inside the map; its free space is "
            f"too small or narrow for people-sized windows: a smaller model cell size (model_cell_size, generate's "
            f"--cell-size; e.g. {p.cell_size / 2:g}) or body_radius draws in it")


def prediction_warning(p: Prediction, s: PredictionSettings) -> str:
    """Return the warning prediction ``p`` (made with ``s``) owes its user, "" if none.

    No valid sample: :func:`no_paths_hint`. Drawn at a finer cell size than asked for
    (``min_cell_size``): which sizes. Otherwise "".
    """
    if not len(p.trajectories):
        return no_paths_hint(p, s)
    if not p.requested_cell_size:
        return ""
    return (f"no valid path at {p.requested_cell_size:g} m model cells (its free space too small or narrow for "
            f"people-sized windows): drawn at {p.cell_size:g} m (min_cell_size)")


def samples_per_window(win, mean: int) -> np.ndarray:
    """Return ``(K,)`` samples per window: ``mean`` on average, in proportion to each window's free area.

    A window's free area counts a cell shared with other windows once in all of them together
    (:func:`~octnet_core.windows.free_shares`), so the prior spends the same number of samples on
    every square metre of walkable space; every window gets at least one, none more than 4 x ``mean``.
    """
    share = free_shares(win)
    if not share.sum() > 0:
        return np.full(len(share), mean, np.intp)
    return np.clip(np.round(mean * share / share.mean()), 1, 4 * mean).astype(np.intp)


def predict(model: TrajectoryModel, m: OccupancyMap, s: PredictionSettings = PredictionSettings(),
            seed: int | None = 0, cancelled: Callable[[], bool] | None = None,
            observed: list[np.ndarray] | None = None, cache: WindowCache | None = None) -> Prediction:
    """Predict trajectories over a whole map.

    Sample trajectories over the whole of ``m`` (any size, resolution and origin): tiled at the
    model cell size and, with ``coarse_scale`` > 1, tiled again at that multiple of it (a
    building's scale is unknown to the model), the samples of both tilings one set.
    ``cancelled()`` true stops the sampling early (see :func:`~octnet_core.sampler.sample_windows`).

    ``observed``: finished tracks of people seen in this map (``(T_i, 2)`` metres, its frame), past
    experience of *this* building. Each window's prior becomes the gamma-process (unnormalised
    Dirichlet-process) posterior ``a G0 + sum of the runs`` with the model as base measure
    ``G0``, ``a = observed_weight``: with n runs of observed tracks through a window, the model's
    share of its density is ``a / (a + n)``, the runs' (at most ``4 x trajectories_per_window`` of
    them, drawn at random, standing for all n) the rest, and its total mass is ``(a + n) / a``
    times a window nobody was seen in; the runs join the routes like samples.

    With ``consensus_power`` > 0, each model sample's heat-map weight (``Prediction.weights``) is
    also multiplied by its agreement with the other windows' samples and the observed runs
    (:func:`~octnet_core.consensus.consensus_weights`); the samples and routes are the same.

    ``cache``, with ``stable_windows``: windows that read what a window of the last prediction
    with this cache read (same model, settings, seed and place) keep its samples instead of
    drawing again, the map is turned by the last prediction's wall angle while the estimate
    stays near it, and the published paths are chosen from the last ones' clusters
    (:mod:`~octnet_core.window_cache`); the cache then holds this prediction's windows, angle
    and clusters, unless it was cut short. Ignored without ``stable_windows``.

    With ``min_cell_size`` > 0, a map on which no window gives a valid sample at the model cell
    size (or none has enough free space: :class:`NoFreeSpaceError`) is drawn again at half the cell
    size, and halved again while it still gives none and the next is at least ``min_cell_size``
    and ``m``'s resolution (free space too small or narrow for people-sized windows: a robot's
    test arena); ``Prediction.cell_size`` is the one that drew, ``requested_cell_size`` the
    first. Still nothing: the last prediction (no sample), or the first error if every size raised.
    Each size is a prediction of its own settings, so with ``cache`` a map drawn finer keeps none of
    its windows from the last map (the cache holds the last size tried).
    """
    t0, first_error = time.perf_counter(), None
    try:
        p = _predict_at(model, m, s, seed, cancelled, observed, cache)
    except NoFreeSpaceError as e:
        if not (s.model_cell_size > 0 and s.min_cell_size > 0):
            raise
        first_error, p = e, None
    requested = s.model_cell_size if p is None else p.cell_size
    cell, floor = requested, max(s.min_cell_size, m.resolution)  # never finer than the map's own cells
    while (p is None or not len(p.trajectories)) and s.min_cell_size > 0 \
            and cell / 2 >= floor * (1 - 1e-9) and not (cancelled is not None and cancelled()):
        cell /= 2
        try:
            p = _predict_at(model, m, dataclasses.replace(s, model_cell_size=cell), seed, cancelled, observed,
                            cache)
        except NoFreeSpaceError:
            continue
    if p is None:
        raise NoFreeSpaceError(f"{first_error}; nor at a finer cell size down to {floor:g} m "
                               "(min_cell_size, or the map's resolution)") from None
    if cell == requested:
        return p
    return dataclasses.replace(p, requested_cell_size=requested, ms=1000 * (time.perf_counter() - t0))  # every try


def _predict_at(model: TrajectoryModel, m: OccupancyMap, s: PredictionSettings, seed: int | None,
                cancelled: Callable[[], bool] | None, observed: list[np.ndarray] | None,
                cache: WindowCache | None) -> Prediction:
    """Return :func:`predict`'s prediction at ``s.model_cell_size`` alone (no finer try)."""
    t0 = time.perf_counter()
    cache = cache if s.stable_windows else None
    if cache is not None:
        cache.begin((model, s))
    m, n_specks, n_holes = predicted_map(m, s)
    read = m  # before any turn: the map the samples' metres and the heat map refer to
    if s.align_to_walls:
        turn = wall_angle(m, s.occupied_threshold)
        if cache is not None:  # a growing map's estimate moves a little: the last one's, while it is near
            turn = cache.held_angle(turn)
        if abs(turn) >= MIN_TURN:  # the same map, on a grid along its walls (same map frame)
            m = aligned(m, turn)
    cell = s.model_cell_size
    if cell == 0:
        ref = model.reference_clearance
        if not ref > 0:
            raise OctnetError("this model records no reference clearance: set a cell size instead of 0 (matched)")
        try:
            cell = matched_cell_size(m, ref, s.occupied_threshold)
        except ValueError:
            raise NoFreeSpaceError("the map has no free space (not one free cell)") from None
    coarse = cell * s.coarse_scale if s.coarse_scale > 1 else 0.0
    parts, coarse = _sample_tilings(model, m, cell, coarse, s, seed, cancelled, observed, cache)
    # one set: every tiling's model samples, then every tiling's observed runs; the windows numbered on
    first = np.cumsum([0] + [q.n_windows for q in parts])[:-1]
    model_rows = [np.arange(len(q.world) - q.n_obs) for q in parts]
    run_rows = [np.arange(len(q.world) - q.n_obs, len(q.world)) for q in parts]
    pieces = [(q, f, r) for rows in (model_rows, run_rows) for q, f, r in zip(parts, first, rows)]
    world = np.concatenate([q.world[r] for q, _, r in pieces])
    which = np.concatenate([q.which[r] + f for q, f, r in pieces]).astype(np.intp)
    open_ends = np.concatenate([q.open_ends[r] for q, _, r in pieces])
    weights = None if all(q.weights is None for q in parts) else np.concatenate(
        [(q.weights if q.weights is not None else np.ones(len(q.world)))[r] for q, _, r in pieces])
    if s.consensus_power > 0:  # the model's samples weighed by the other windows' flow and the people seen
        n_model = sum(len(r) for r in model_rows)
        agree = np.ones(len(world))
        agree[:n_model] = consensus_weights(world[:n_model], which[:n_model], s.consensus_blur, s.consensus_power,
                                            support=list(world[n_model:]),
                                            support_weights=None if weights is None else weights[n_model:])
        weights = agree if weights is None else weights * agree  # the observed runs keep theirs
    routes = join_routes(list(world), s.route_join_distance, s.max_route_length, window=which,
                         open_ends=open_ends)
    if not s.stable_windows:
        keep = representative(routes, s.max_paths, seed=0 if seed is None else seed)
    else:  # chosen to last: with the cache, the paths far from a map update's change are published again
        keep, centres = lasting_representative(routes, s.max_paths, 0 if seed is None else seed,
                                               None if cache is None else cache.centres())
        if cache is not None:
            cache.keep_centres(centres)
    if cache is not None and not (cancelled is not None and cancelled()):
        cache.commit()  # what this prediction drew and chose, for the next (none of a prediction cut short)
    n_windows = sum(q.n_windows for q in parts)
    return Prediction(world, which, sum(q.attempts for q in parts), sum(q.valid for q in parts), n_windows,
                      1000 * (time.perf_counter() - t0), cell, [routes[i] for i in keep], len(routes), weights,
                      sum(q.n_obs for q in parts), sum(q.n_read_both for q in parts), sum(q.n_cut for q in parts),
                      coarse, n_windows - parts[0].n_windows, n_specks, n_holes, read,
                      sum(q.n_cached for q in parts))


def _sample_tilings(model: TrajectoryModel, m: OccupancyMap, cell: float, coarse: float, s: PredictionSettings,
                    seed: int | None, cancelled: Callable[[], bool] | None, observed: list[np.ndarray] | None,
                    cache: WindowCache | None = None) -> tuple[list[_Scale], float]:
    """Sample the tiling at ``cell`` metres and, if ``coarse`` > 0, the one at ``coarse`` -> (parts, coarse used).

    Each tiling draws from its own random stream (``seed``, ``seed + 1``) and changes nothing the
    other reads but the model's reference features (kept under a lock, the same whoever computes
    them), so with ``parallel_tilings`` the coarse one runs on a second thread while the first
    is sampled (torch and numpy release the GIL in their kernels) and gives the same samples as
    when it runs after it. Either way the coarse tiling counts only if the prediction was not cut
    short (``cancelled()``) before the first tiling was done, and is dropped (``coarse`` 0) where
    the map is too small for one coarse window.
    """
    def coarse_part(stop: Callable[[], bool] | None) -> _Scale | None:
        try:
            return _sample_scale(model, m, coarse, s, None if seed is None else seed + 1, stop, observed, cache)
        except NoFreeSpaceError:  # too small a map for one coarse window: the model's cell size alone
            return None

    def cut_short() -> bool:
        return cancelled is not None and cancelled()

    if not coarse or not s.parallel_tilings:
        parts = [_sample_scale(model, m, cell, s, seed, cancelled, observed, cache)]
        extra = coarse_part(cancelled) if coarse and not cut_short() else None  # a prediction cut short stops here
    else:
        failed = threading.Event()  # the first tiling failed: the coarse one need not finish
        with ThreadPoolExecutor(1, thread_name_prefix="octnet-coarse") as pool:
            pending = pool.submit(coarse_part, lambda: failed.is_set() or cut_short())
            try:
                parts = [_sample_scale(model, m, cell, s, seed, cancelled, observed, cache)]
            except BaseException:
                failed.set()
                raise
            stopped = cut_short()  # as one after the other: cut short here, the coarse tiling would not have run
            extra = pending.result()
        extra = None if stopped else extra
    return (parts + [extra], coarse) if extra is not None else (parts, 0.0)


def _sample_scale(model: TrajectoryModel, m: OccupancyMap, cell: float, s: PredictionSettings, seed: int | None,
                  cancelled: Callable[[], bool] | None, observed: list[np.ndarray] | None,
                  cache: WindowCache | None = None) -> _Scale:
    """Tile ``m`` (already along its walls) into windows of ``cell``-metre model cells and sample them all.

    With ``stable_windows`` the samples come window by window, each window's in draw order; with
    ``cache`` too, windows it holds are not drawn again (:mod:`~octnet_core.window_cache`).
    """
    size = model.window_shape[0]
    before, anchor, geo = (0, 0), None, m  # geo: the map whose cells the model grid starts at
    if s.stable_windows:
        before, anchor, geo = _on_lattice(m, cell)
    grid = resample_blocked(m, cell, s.occupied_threshold, before=before)
    win = tile(grid, size, s.window_stride, s.min_free_fraction, cell, anchor=anchor)
    if len(win.offsets) == 0:
        free = float((~grid).sum()) * cell ** 2  # m^2 of free space at the model's cells
        need = size * size * cell ** 2 * s.min_free_fraction
        raise NoFreeSpaceError(f"no {size}x{size}-cell window of {cell:g} m cells ({size * cell:g} m square) has at "
                               f"least {100 * s.min_free_fraction:.0f} % free space (min_free_fraction): the map has "
                               f"{free:.3g} m^2 of free space at that cell size, {need:.3g} m^2 needed in one window")
    # unknown and padding count as occupied; with unknown_as_open the features also read unknown as open
    open_reading, n_read_both = None, 0
    if s.unknown_as_open and _averaging(model, s):
        opened = resample_blocked(m, cell, s.occupied_threshold, unknown=False, before=before)
        if (opened != grid).any():
            open_reading = windows_like(opened, win)
            n_read_both = int((open_reading != win.blocked).any(axis=(1, 2)).sum())
            open_reading = open_reading if n_read_both else None
    keys = window_keys(seed, 0, np.asarray(anchor) + win.offsets) if s.stable_windows else None  # lattice corners
    per_window = samples_per_window(win, s.trajectories_per_window) if s.samples_by_free_area \
        else s.trajectories_per_window
    # a sample must keep body_radius clear of blocked cells; the features see the map itself
    walkable = windows_like(inflate(grid, s.body_radius / cell), win) if s.body_radius > 0 else win.blocked
    soft = _leavable(m, win, walkable, cell, s, before) if s.cut_at_unknown else None
    n = s.points_per_trajectory
    k = len(win.offsets)
    n_cached = 0
    if keys is None:
        pts, which, cut, drawn, valid = _sample_windows(model, win.blocked, walkable, soft, open_reading, None,
                                                        per_window, seed, s, cancelled)
    else:
        pts, which, cut, drawn, valid, n_cached = _keyed_samples(model, win, walkable, soft, open_reading, keys,
                                                                 per_window, seed, s, cancelled, cache, cell)
    weights, n_obs = None, 0
    if observed:
        pts, which, weights, n_obs = _with_observed(pts, which, win, geo, observed, s, seed, keys)
    world = window_to_world(geo, win, which, pts) if len(pts) else pts
    edge = np.minimum(pts, size - pts).min(axis=-1) if len(pts) else np.zeros((0, n))  # (K, P) cells to the border
    open_ends = edge[:, [0, -1]] < EDGE_CELLS  # a path leaves its window there
    return _Scale(world, np.asarray(which, np.intp), weights, open_ends, n_obs, k, int(np.sum(drawn)),
                  int(np.sum(valid)), n_read_both, int(cut.sum()), n_cached)


def _keyed_samples(model: TrajectoryModel, win, walkable: np.ndarray, soft: np.ndarray | None,
                   open_reading: np.ndarray | None, keys: np.ndarray, per_window, seed: int | None,
                   s: PredictionSettings, cancelled: Callable[[], bool] | None, cache: WindowCache | None,
                   tiling: float):
    """As :func:`_sample_windows` for windows with keys (``stable_windows``), window by window.

    With ``cache``, the windows it holds for ``tiling`` (read the same, to the bit) keep their
    samples and the others are drawn; every window is then kept for the next prediction.
    Returns points, window, cut, drawn, valid (as :func:`_sample_windows`) and how many windows
    were the cache's.
    """
    k, n = len(keys), s.points_per_trajectory
    per_window = np.broadcast_to(np.asarray(per_window, np.intp), (k,))
    rows = found = None
    todo = np.arange(k)
    if cache is not None:  # everything a window's draws read; unknown read as open, where it is the same
        rows = window_rows(keys, per_window, win.blocked, win.blocked if open_reading is None else open_reading,
                           walkable, soft)
        found = cache.find(tiling, rows)
        todo = np.array([i for i, f in enumerate(found) if f is None], np.intp)
    if len(todo):
        pts, which, cut, drawn, valid = _sample_windows(
            model, win.blocked[todo], walkable[todo], None if soft is None else soft[todo],
            None if open_reading is None else open_reading[todo], keys[todo], per_window[todo], seed, s, cancelled)
    else:
        pts, which, cut = np.zeros((0, n, 2)), np.zeros(0, np.intp), np.zeros(0, bool)
        drawn = valid = np.zeros(0, np.intp)
    which = todo[which]
    order = np.argsort(which, kind="stable")  # window by window, each window's samples in draw order
    pts, which, cut = pts[order], which[order], cut[order]
    if cache is None:
        return pts, which, cut, drawn, valid, 0
    ends = np.cumsum(np.bincount(which, minlength=k))
    drawn_all, valid_all = np.zeros(k, np.intp), np.zeros(k, np.intp)
    drawn_all[todo], valid_all[todo] = drawn, valid
    # each window's own copy: a view would keep the whole batch it was drawn in alive for as long as any one
    # of its windows stays in the cache (over a long SLAM session, a batch per update)
    windows = [f if f is not None else CachedWindow(pts[a:e].copy(), cut[a:e].copy(), int(drawn_all[i]),
                                                    int(valid_all[i]))
               for i, (f, a, e) in enumerate(zip(found, np.r_[0, ends[:-1]], ends))]
    cache.keep(tiling, rows, windows)
    return (np.concatenate([w.points for w in windows]), np.repeat(np.arange(k), [len(w.points) for w in windows]),
            np.concatenate([w.cut for w in windows]), np.array([w.drawn for w in windows], np.intp),
            np.array([w.valid for w in windows], np.intp), k - len(todo))


def _sample_windows(model: TrajectoryModel, blocked: np.ndarray, walkable: np.ndarray, soft: np.ndarray | None,
                    open_reading: np.ndarray | None, keys: np.ndarray | None, per_window, seed: int | None,
                    s: PredictionSettings, cancelled: Callable[[], bool] | None):
    """Draw and sample windows ``(K, S, S)``: the model's draws, the sampler's loop.

    Returns points ``(N, P, 2)`` model cells, window ``(N,)``, cut at unknown space ``(N,)`` bool,
    and per window drawn and valid ``(K,)``; the samples in the sampler's order.
    """
    draws = _draws(model, blocked, seed, s, open_reading, keys)
    refine = refinement(s.refine_steps, s.refine_clearance, s.refine_reach)
    r = sample_windows(draws, model.embedding, walkable, per_window, s.points_per_trajectory,
                       s.max_attempts, cancelled=cancelled, soft=soft, refine=refine)
    n = s.points_per_trajectory
    pts = r.evaluate(model.embedding, n) if len(r.weights) else np.zeros((0, n, 2))
    cut = np.zeros(len(pts), bool) if r.spans is None else (r.spans[:, 0] > 0) | (r.spans[:, 1] < 1)
    return pts, np.asarray(r.window, np.intp), cut, r.drawn, r.valid


def _leavable(m: OccupancyMap, win, walkable: np.ndarray, cell: float, s: PredictionSettings,
              before: tuple[int, int] = (0, 0)) -> np.ndarray | None:
    """Return ``(K, S, S)`` bool: the windows' blocked cells a path may run on into (None: there are none).

    Unknown cells and beyond the map, with the body radius about them; not the cells near an
    occupied one. None also where no such cell touches a free one (a closed map): a curve cannot
    reach them without touching a wall first, so the whole-curve check says the same, faster.
    """
    occupied = resample_blocked(m, cell, s.occupied_threshold, unknown=False, outside=False, before=before)
    walls = inflate(occupied, s.body_radius / cell, border=False) if s.body_radius > 0 else occupied
    soft = walkable & ~windows_like(walls, win, pad=False)
    near_free = ndimage.binary_dilation(~walkable, np.ones((1, 3, 3), bool))  # (K, S, S): free or next to it
    return soft if (soft & near_free).any() else None


def _averaging(model: TrajectoryModel, s: PredictionSettings) -> str | None:
    """How ``model`` averages a window's symmetries under ``s``: "weighted", "even" or None (it does not).

    OCTNet says with ``averages_symmetries`` whether it can weigh the versions itself (not
    low-rank or unconditional ones: they draw as they are); a model without that attribute
    (nearest map, CVAE, GAN) takes the even mixture (:func:`~octnet_core.symmetry.averaged_draws`).
    """
    if not s.symmetry_average > 0:
        return None
    weighs = getattr(model, "averages_symmetries", None)
    return "even" if weighs is None else ("weighted" if weighs else None)


def _on_lattice(m: OccupancyMap, cell: float) -> tuple[tuple[int, int], tuple[int, int], OccupancyMap]:
    """Put ``m``'s model grid on a lattice of ``cell``-metre cells fixed in its frame (``stable_windows``).

    Returns (rows, cols) of ``m``'s cells the grid starts before the map (under one model cell),
    so that its first cell's corner falls on the lattice (to half a map cell where the cell size
    is not a whole number of map cells); that corner's (col, row) on the lattice, for
    :func:`~octnet_core.windows.tile`'s anchor; and the map padded so (unknown cells, for its
    geometry only: the grid's cells before the map are read as outside it).
    """
    c, sn = math.cos(m.origin[2]), math.sin(m.origin[2])
    ox, oy = m.origin[0], m.origin[1]
    along = np.array([c * ox + sn * oy, -sn * ox + c * oy]) / cell  # the origin along the grid's axes, in cells
    f = cell / m.resolution
    pad = [int(round(f * (v - math.floor(v)))) for v in along]  # map cells back to the lattice line
    pad = [0 if p >= round(f) else p for p in pad]
    geo = shifted_grid(m, pad[0], pad[1])
    corner = np.round(along - np.array(pad) / f).astype(np.int64)  # a window's lattice corner: this + its offset
    return (pad[1], pad[0]), (int(corner[0]), int(corner[1])), geo


def takes_keys(model: TrajectoryModel) -> bool:
    """Tell whether ``model``'s windows can draw from streams of their own (its ``draws`` takes ``keys``).

    Every shipped model's can; ``stable_windows`` is refused for a model whose cannot.
    """
    return "keys" in inspect.signature(model.draws).parameters


def window_keys(seed: int | None, tiling: int, corners: np.ndarray) -> np.ndarray:
    """:func:`~octnet_core.streams.window_keys`, with ``seed`` None a fresh random one."""
    return streams.window_keys(int(np.random.SeedSequence().entropy % 2**63) if seed is None else seed, tiling,
                               corners)


def _draws(model: TrajectoryModel, blocked: np.ndarray, seed: int | None, s: PredictionSettings,
           open_reading: np.ndarray | None = None, keys: np.ndarray | None = None) -> Draws:
    """Return the model's draws for windows ``(K, H, W)``, averaged over their 8 symmetries if ``symmetry_average``.

    A real map's windows have no canonical orientation (:func:`_averaging` says how the model
    averages them; with the even mixture its own search is off). ``open_reading``: the windows
    with unknown read as open, averaged in beside ``blocked`` (both readings' 8 versions).
    ``keys`` ``(K,)``: each window's own stream (``stable_windows``), for models that take them.
    """
    temperature = s.temperature or None
    how = _averaging(model, s)
    # OCTNet's rescue: models whose config has it take rescue_temperature (None: the model's own, 0: off)
    rescue = {"rescue_temperature": None if s.rescue_components else 0.0} \
        if hasattr(model.config, "rescue_temperature") else {}
    extra = dict(rescue)  # and the windows' streams, for models that take them
    if keys is not None:
        if not takes_keys(model):
            raise StableWindowsError(f"stable_windows needs a model whose windows draw from streams of their own; "
                                     f"the {model.method} model draws from one stream: turn stable_windows off")
        extra["keys"] = keys
    if how == "weighted":
        return model.draws(blocked, seed, temperature, symmetry_average=s.symmetry_average,
                           open_reading=open_reading, **extra)
    if how == "even":
        plain = copy.copy(model)  # the same arrays, its own config: no search within the versions
        if hasattr(plain.config, "symmetry_search"):
            plain.config = dataclasses.replace(plain.config, symmetry_search=False)
        def draws_for(g: np.ndarray, k: np.ndarray | None = None) -> Draws:
            return plain.draws(g, seed, temperature, **({} if k is None else {"keys": k}))

        return averaged_draws(draws_for, blocked, seed, model.embedding, open_reading, keys)
    return model.draws(blocked, seed, temperature, **extra)


def _with_observed(pts: np.ndarray, which: np.ndarray, win, m: OccupancyMap, observed: list[np.ndarray],
                   s: PredictionSettings, seed: int | None, keys: np.ndarray | None = None):
    """Add the observed tracks' runs to a window's samples (cells), with the posterior's weights.

    Where a window has more runs than it keeps, they are drawn at random: from ``seed``'s one
    stream, or with ``keys`` (``stable_windows``) from each window's own, so that the runs another
    window keeps do not change with this one's.

    -> (points ``(K', P, 2)`` window cells, window of each ``(K',)``, weights ``(K',)``, runs added).
    """
    from .scenes import window_runs
    from .tracks import resample_by_length

    k = len(win.offsets)
    runs = window_runs(m, win, observed, min_length=OBSERVED_MIN_CELLS, min_points=2)
    n_runs = np.array([len(x) for x in runs], float)
    a = s.observed_weight
    rng = np.random.default_rng(seed)
    cap = 4 * s.trajectories_per_window
    if keys is None:
        used = [rng.permutation(len(x))[:cap] for x in runs]  # a handful of windows x runs
    else:  # each window's runs ranked by its own stream (run j's number the same whatever runs follow)
        noise = streams.KeyedNoise(keys)
        used = [np.argsort(noise.uniform(np.array([i]), len(x), 1, "observed runs")[0, :, 0], kind="stable")[:cap]
                if len(x) > cap else np.arange(len(x)) for i, x in enumerate(runs)]
    run_pts = [resample_by_length(runs[i][j], pts.shape[1]) for i in range(k) for j in used[i]]
    run_win = np.concatenate([np.full(len(u), i) for i, u in enumerate(used)]).astype(np.intp)
    n_used = np.array([len(u) for u in used], float)
    # the posterior measure a G0 + sum of the runs, in units of one model sample (a / T): each model
    # sample weighs 1, each observed person T / a (the runs kept stand for all n of a window)
    t = s.trajectories_per_window
    if a > 0:
        w_model = np.ones(len(pts))
        w_runs = (t / a * n_runs / np.maximum(n_used, 1.0))[run_win]
    else:  # a -> 0: the runs alone, and the model only while nobody has been seen anywhere
        w_model = np.full(len(pts), 0.0 if n_runs.any() else 1.0)
        w_runs = (n_runs / np.maximum(n_used, 1.0))[run_win]
    if not run_pts:
        return pts, which, np.ones(len(pts)), 0
    return (np.concatenate([pts, np.array(run_pts)]), np.concatenate([which, run_win]),
            np.concatenate([w_model, w_runs]), len(run_pts))
