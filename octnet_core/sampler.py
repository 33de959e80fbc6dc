"""Batched rejection sampling of trajectories that stay in free space.

A candidate (RBF weights in grid cells) is evaluated on the curve itself at tau fine enough that
consecutive checked points are at most ``check_spacing`` cells apart; the candidate is rejected if
any checked point is outside the map or in an occupied or unknown cell.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .embedding import RBFEmbedding
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap

#: ``draw(k) -> (weights (k, 2M) in grid cells, component (k,) int)``
MAX_SUBDIVISION = 64  # checked points per dense step at most (a curve moving faster is rejected)
Drawer = Callable[[int], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class SampleResult:
    """Accepted trajectories ``(K, P, 2)`` in grid cells, their mixture component ``(K,)``,
    their weights ``(K, 2M)``, how many candidates were drawn and how many of those were valid
    (valid may exceed K: the last batch can overshoot and the surplus is dropped)."""

    trajectories: np.ndarray
    components: np.ndarray
    weights: np.ndarray
    attempts: int
    valid: int

    @property
    def accept_rate(self) -> float:
        """Valid / drawn candidates."""
        return self.valid / self.attempts if self.attempts else 0.0


def checked_points(embedding: RBFEmbedding, weights: np.ndarray, check_spacing: float = 0.1,
                   dense_points: int = 200):
    """``(B, 2M)`` weights -> groups ``(indices (G,), points (G, C, 2))`` covering the batch:
    points on each curve at tau fine enough that consecutive points are at most
    ``check_spacing`` cells apart (the spacing is set from each curve's longest step at
    ``dense_points`` tau, and curves are grouped by it, so one fast curve does not make every
    curve's check dense). Non-finite curves, and curves that move more than ``MAX_SUBDIVISION``
    x ``check_spacing`` cells between dense points (no trajectory does), give NaN points: they
    count as outside the map."""
    dense = embedding.evaluate(weights, dense_points)  # (B, T, 2)
    longest = np.linalg.norm(np.diff(dense, axis=1), axis=-1).max(axis=1)  # NaN for non-finite curves
    wild = ~(longest <= MAX_SUBDIVISION * check_spacing)
    n_sub = np.ceil(np.where(wild, 0.0, longest) / check_spacing).astype(np.int64)
    n_sub = 2 ** np.ceil(np.log2(np.maximum(1, n_sub))).astype(np.int64)  # few distinct groups: powers of two
    groups = []
    for s in np.unique(n_sub[~wild]):  # a handful of values, not a loop over curves
        idx = np.nonzero((n_sub == s) & ~wild)[0]
        groups.append((idx, embedding.evaluate(weights[idx], (dense_points - 1) * int(s) + 1)))
    if wild.any():
        groups.append((np.nonzero(wild)[0], np.full((int(wild.sum()), 1, 2), np.nan)))
    return groups


def curve_valid(embedding: RBFEmbedding, weights: np.ndarray, blocked_map: OccupancyMap,
                check_spacing: float = 0.1, dense_points: int = 200,
                occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD, output_points: int = 32) -> np.ndarray:
    """``(B, 2M)`` weights -> ``(B,)`` bool: the whole curve lies in free cells of the map
    (grid-cell coordinates), checked at sub-cell spacing and exactly at ``output_points``
    evenly spaced tau (the points a caller will output)."""
    if len(weights) == 0:
        return np.zeros(0, dtype=bool)
    # cheap first pass at the points that will be output (so those are checked exactly); only its
    # survivors get the sub-cell check
    ok = ~blocked_map.cells_blocked(embedding.evaluate(weights, output_points), occupied_threshold).any(axis=1)
    if ok.any():
        idx = np.nonzero(ok)[0]
        for sub, pts in checked_points(embedding, weights[idx], check_spacing, dense_points):
            ok[idx[sub]] = ~blocked_map.cells_blocked(pts, occupied_threshold).any(axis=1)
    return ok


def curves_valid_in_grids(embedding: RBFEmbedding, weights: np.ndarray, blocked: np.ndarray,
                          check_spacing: float = 0.1, dense_points: int = 200, output_points: int = 32) -> np.ndarray:
    """Weights ``(K, B, 2M)`` of curves in K grids ``(K, H, W)`` bool blocked -> ``(K, B)`` bool:
    curve b of grid k lies wholly in free cells of grid k (one vectorised check for all grids)."""
    k, b, d = weights.shape
    flat = weights.reshape(k * b, d)
    owner = np.repeat(np.arange(k), b)
    padded = np.pad(blocked, ((0, 0), (1, 1), (1, 1)), constant_values=True)  # outside = blocked
    # cheap first pass at the points that will be output (checked exactly so): most rejected
    # candidates fail there; survivors get the full check
    ok = ~_blocked_any(embedding.evaluate(flat, output_points), owner, padded)
    if ok.any():
        idx = np.nonzero(ok)[0]
        for sub, pts in checked_points(embedding, flat[idx], check_spacing, dense_points):
            ok[idx[sub]] = ~_blocked_any(pts, owner[idx[sub]], padded)
    return ok.reshape(k, b)


def _blocked_any(pts: np.ndarray, owner: np.ndarray, padded: np.ndarray) -> np.ndarray:
    """Points ``(B, C, 2)`` (cells; overwritten) of curves in grids ``padded[owner]`` (each grid
    with a one-cell blocked border) -> ``(B,)``: any point blocked or outside its grid."""
    hp, wp = padded.shape[1:]
    np.nan_to_num(pts, copy=False, nan=-1.0, posinf=-1.0, neginf=-1.0)  # non-finite: outside
    np.floor(pts, out=pts)
    col = np.clip(pts[..., 0], -1, wp - 2).astype(np.intp) + 1  # anything outside lands on the border
    row = np.clip(pts[..., 1], -1, hp - 2).astype(np.intp) + 1
    return padded.reshape(-1)[(owner[:, None] * hp + row) * wp + col].any(axis=1)


def rejection_sample(draw: Drawer, embedding: RBFEmbedding, grid_map: OccupancyMap, n: int,
                     n_points: int = 50, max_attempts: int = 20000, batch_size: int = 512,
                     check_spacing: float = 0.1,
                     occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> SampleResult:
    """Draw candidates in batches until ``n`` are valid or ``max_attempts`` were drawn.

    ``grid_map`` is the map in the model's grid frame (cells); trajectories come back at
    ``n_points`` evenly spaced tau, in cells. Fewer than ``n`` are returned if attempts run out.
    """
    if n < 0 or n_points < 2 or max_attempts < 1:
        raise ValueError("need n >= 0, n_points >= 2, max_attempts >= 1")
    kept_w, kept_c = [], []
    attempts = 0
    have = 0
    while have < n and attempts < max_attempts:
        rate = max(have / attempts, 0.02) if attempts else 0.3
        k = int(min(max_attempts - attempts, max(batch_size, 1.3 * (n - have) / rate)))
        w, comp = draw(k)
        if len(w) == 0:  # a finite source (the nearest-map baseline) ran out
            break
        attempts += len(w)
        ok = curve_valid(embedding, w, grid_map, check_spacing, occupied_threshold=occupied_threshold,
                         output_points=n_points)
        kept_w.append(w[ok])
        kept_c.append(comp[ok])
        have += int(ok.sum())
    w = np.concatenate(kept_w)[:n] if kept_w else np.zeros((0, 2 * embedding.n_basis))
    c = np.concatenate(kept_c)[:n] if kept_c else np.zeros(0, dtype=np.int64)
    return SampleResult(embedding.evaluate(w, n_points) if len(w) else np.zeros((0, n_points, 2)),
                        c, w, attempts, have)


def overlap_fraction(embedding: RBFEmbedding, weights: np.ndarray, grid_map: OccupancyMap,
                     check_spacing: float = 0.1, dense_points: int = 200,
                     occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> np.ndarray:
    """``(B, 2M)`` weights -> ``(B,)`` fraction of each curve's length (checked points at most
    ``check_spacing`` cells apart) in blocked, unknown or out-of-map cells; 1 for non-finite curves."""
    if len(weights) == 0:
        return np.zeros(0)
    frac = np.ones(len(weights))
    for sub, pts in checked_points(embedding, weights, check_spacing, dense_points):
        frac[sub] = grid_map.cells_blocked(pts, occupied_threshold).mean(axis=1)
    return frac


def sample_with_fallback(draw: Drawer, embedding: RBFEmbedding, grid_map: OccupancyMap, n: int,
                         n_points: int = 50, max_attempts: int = 20000, fallback_draws: int = 3000,
                         occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> tuple[SampleResult, int]:
    """:func:`rejection_sample`, then the paper's fallback for the GAN and CVAE baselines: if fewer
    than ``n`` were valid, draw ``fallback_draws`` more and fill the gap with the ones of least
    overlap with blocked cells (:func:`overlap_fraction`). Returns the result (valid ones first)
    and how many of its trajectories came from the fallback."""
    res = rejection_sample(draw, embedding, grid_map, n, n_points, max_attempts, occupied_threshold=occupied_threshold)
    gap = n - len(res.trajectories)
    if gap <= 0 or fallback_draws <= 0:
        return res, 0
    w, comp = draw(fallback_draws)
    frac = overlap_fraction(embedding, w, grid_map, occupied_threshold=occupied_threshold)
    pick = np.argsort(frac, kind="stable")[:gap]
    weights = np.concatenate([res.weights, w[pick]])
    return SampleResult(embedding.evaluate(weights, n_points) if len(weights) else np.zeros((0, n_points, 2)),
                        np.concatenate([res.components, comp[pick]]), weights, res.attempts, res.valid), len(pick)
