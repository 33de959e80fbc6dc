"""Trajectory prediction on a real map: tile it into model windows, encode and sample every
window in one batch, keep the curves that stay in free space, return them in metres."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from .errors import OctnetError
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .model import OCTNet
from .sampler import curves_valid_in_grids
from .windows import window_to_world, windows_for_map


class NoFreeSpaceError(OctnetError):
    """No window of the map has enough free space to predict in."""


@dataclass(frozen=True)
class PredictionSettings:
    """How a map is predicted on. ``cell_size``: metres per model cell; ``stride``: window step in
    model cells; ``per_window``: trajectories wanted in each window; ``max_attempts``: candidates
    drawn per window at most."""

    cell_size: float = 0.5
    stride: int = 20
    min_free_fraction: float = 0.1
    per_window: int = 10
    n_points: int = 50
    max_attempts: int = 2000
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
    temperature: float | None = None


@dataclass(frozen=True)
class Prediction:
    """Trajectories ``(K, P, 2)`` metres in the map frame, the window of each ``(K,)``, candidates
    drawn and valid, number of windows, milliseconds."""

    trajectories: np.ndarray
    window: np.ndarray
    attempts: int
    valid: int
    n_windows: int
    ms: float


def predict(model: OCTNet, m: OccupancyMap, s: PredictionSettings = PredictionSettings(),
            seed: int | None = 0) -> Prediction:
    """Sample trajectories over the whole of ``m`` (any size, resolution and origin)."""
    t0 = time.perf_counter()
    size = model.window_shape[0]
    win = windows_for_map(m, s.cell_size, size, s.stride, s.min_free_fraction, s.occupied_threshold)
    k = len(win.offsets)
    if k == 0:
        raise NoFreeSpaceError(f"no {size}x{size}-cell window of {s.cell_size:g} m cells has at least "
                               f"{100 * s.min_free_fraction:.0f} % free space")
    phi = torch.from_numpy(model.encoder.encode(win.blocked))  # unknown and padding count as occupied
    gen = torch.Generator().manual_seed(int(seed) if seed is not None else int(torch.seed() % 2**63))
    temp = model.config.temperature if s.temperature is None else s.temperature
    have = np.zeros(k, dtype=np.intp)
    kept_w: list[np.ndarray] = []
    kept_k: list[np.ndarray] = []
    attempts = valid = 0
    per_round = max(32, 2 * s.per_window)
    drawn = 0
    while (have < s.per_window).any() and drawn < s.max_attempts:
        b = min(per_round, s.max_attempts - drawn)
        z, _ = model.network.sample(phi, b, generator=gen, temperature=temp)  # (K, b, D)
        w = z.double().numpy() * model.w_std + model.w_mean
        ok = curves_valid_in_grids(model.embedding, w, win.blocked)
        need = have < s.per_window
        attempts += int(b * need.sum())
        valid += int(ok[need].sum())
        # keep, per window, as many as it still needs (in draw order)
        rank = np.cumsum(ok, axis=1) - 1
        take = ok & (rank < (s.per_window - have)[:, None])
        kk, bb = np.nonzero(take)
        kept_w.append(w[kk, bb])
        kept_k.append(kk)
        have += take.sum(axis=1)
        drawn += b
    weights = np.concatenate(kept_w) if kept_w else np.zeros((0, 2 * model.config.n_basis))
    which = np.concatenate(kept_k) if kept_k else np.zeros(0, dtype=np.intp)
    pts = model.embedding.evaluate(weights, s.n_points) if len(weights) else np.zeros((0, s.n_points, 2))
    world = window_to_world(m, win, which, pts) if len(pts) else pts
    return Prediction(world, which, attempts, valid, k, 1000 * (time.perf_counter() - t0))
