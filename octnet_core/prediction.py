"""Trajectory prediction on a real map: tile it into model windows, encode and sample every
window in one batch, keep the curves that stay in free space, return them in metres."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .errors import OctnetError
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .sampler import curves_valid_in_grids
from .windows import matched_cell_size, window_to_world, windows_for_map


ROUND_CANDIDATES = 32768  # candidates drawn in one round over all windows at most
PROBE_RATE = 0.05  # acceptance assumed for sizing the first round


class NoFreeSpaceError(OctnetError):
    """No window of the map has enough free space to predict in."""


@dataclass(frozen=True)
class PredictionSettings:
    """How a map is predicted on. ``cell_size``: metres per model cell (0: matched to the map, see
    :func:`~octnet_core.windows.matched_cell_size`); ``stride``: window step in
    model cells; ``per_window``: trajectories wanted in each window; ``max_attempts``: candidates
    drawn per window at most."""

    cell_size: float = 0.0  # matched, as the node
    stride: int = 20
    min_free_fraction: float = 0.05  # as the node
    per_window: int = 10
    n_points: int = 50
    max_attempts: int = 2000
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
    temperature: float | None = None


@dataclass(frozen=True)
class Prediction:
    """Trajectories ``(K, P, 2)`` metres in the map frame, the window of each ``(K,)``, candidates
    drawn and valid, number of windows, milliseconds, metres per model cell used."""

    trajectories: np.ndarray
    window: np.ndarray
    attempts: int
    valid: int
    n_windows: int
    ms: float
    cell_size: float


def predict(model, m: OccupancyMap, s: PredictionSettings = PredictionSettings(),
            seed: int | None = 0) -> Prediction:
    """Sample trajectories over the whole of ``m`` (any size, resolution and origin) with any model
    that has a ``windows_drawer`` (OCTNet, GAN, CVAE)."""
    t0 = time.perf_counter()
    if not hasattr(model, "windows_drawer"):
        raise OctnetError(f"a {type(model).__name__} cannot predict on maps (it has no per-window sampler)")
    size = model.window_shape[0]
    cell = s.cell_size
    if cell == 0:
        ref = getattr(model, "reference_clearance", float("nan"))
        if not ref > 0:
            raise OctnetError("this model records no reference clearance: set a cell size instead of 0 (matched)")
        try:
            cell = matched_cell_size(m, ref, s.occupied_threshold)
        except ValueError:
            raise NoFreeSpaceError("the map has no free space (not one free cell)") from None
    win = windows_for_map(m, cell, size, s.stride, s.min_free_fraction, s.occupied_threshold)
    k = len(win.offsets)
    if k == 0:
        raise NoFreeSpaceError(f"no {size}x{size}-cell window of {cell:g} m cells has at least "
                               f"{100 * s.min_free_fraction:.0f} % free space")
    # unknown and padding count as occupied
    draw = model.windows_drawer(win.blocked, seed, s.temperature)
    have = np.zeros(k, dtype=np.intp)  # accepted so far, per window
    drawn = np.zeros(k, dtype=np.intp)  # candidates drawn so far, per window
    kept_w: list[np.ndarray] = []
    kept_k: list[np.ndarray] = []
    valid = 0
    while True:
        # a window draws until it has per_window curves or its attempts run out; one that has
        # yielded nothing after a quarter of them stops early (it is almost surely hopeless)
        active = np.nonzero((have < s.per_window) & (drawn < s.max_attempts)
                            & ~((have == 0) & (4 * drawn >= s.max_attempts)))[0]
        if len(active) == 0:
            break
        # round size from the pooled acceptance so far: few large rounds, not many small ones
        # (the first round is a probe: PROBE_RATE assumed, so a window of a familiar map finishes in it)
        rate = max(valid / drawn.sum(), 1.0 / s.max_attempts) if drawn.sum() else PROBE_RATE
        need = int((s.per_window - have[active]).max())
        b = int(min(int(s.max_attempts - drawn[active].min()), max(32, min(512, np.ceil(1.3 * need / rate)))))
        b = max(1, min(b, ROUND_CANDIDATES // len(active)))  # bounds the memory of one round
        w = draw(active, b)  # (A, b, D) cells
        # a window near its budget uses only the draws it still has
        left = np.minimum(s.max_attempts - drawn[active], b)
        ok = curves_valid_in_grids(model.embedding, w, win.blocked[active], output_points=s.n_points)
        ok &= np.arange(b)[None] < left[:, None]
        drawn[active] += left
        valid += int(ok.sum())
        # keep, per window, as many as it still needs (in draw order)
        rank = np.cumsum(ok, axis=1) - 1
        take = ok & (rank < (s.per_window - have[active])[:, None])
        aa, bb = np.nonzero(take)
        kept_w.append(w[aa, bb])
        kept_k.append(active[aa])
        have[active] += take.sum(axis=1)
    attempts = int(drawn.sum())
    weights = np.concatenate(kept_w) if kept_w else np.zeros((0, 2 * model.embedding.n_basis))
    which = np.concatenate(kept_k) if kept_k else np.zeros(0, dtype=np.intp)
    pts = model.embedding.evaluate(weights, s.n_points) if len(weights) else np.zeros((0, s.n_points, 2))
    world = window_to_world(m, win, which, pts) if len(pts) else pts
    return Prediction(world, which, attempts, valid, k, 1000 * (time.perf_counter() - t0), cell)
