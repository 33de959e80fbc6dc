"""Trajectory distances and the scores built on them.

Trajectory distances (Hausdorff, discrete Frechet, DTW) batched over all pairs, and the scores
built on them: MTD (min trajectory distance of each generated trajectory to the true set, averaged)
and coverage (min distance of each true trajectory to the generated set, averaged).

Trajectories are ``(T, 2)`` arrays of points (any unit; results are in that unit). Sets of
trajectories of different lengths are padded internally; padding never enters a result.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

METRICS = ("hausdorff", "frechet", "dtw")
_CHUNK_ELEMENTS = 16_000_000  # pair-distance elements per chunk: bounds memory at ~64 MB a buffer (float32)


def pad(trajectories: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """List of ``(T_i, 2)`` -> (``(n, T_max, 2)`` zero-padded, ``(n,)`` lengths)."""
    lengths = np.array([len(t) for t in trajectories], dtype=np.intp)
    if lengths.size == 0 or lengths.min() < 1:
        raise ValueError("need at least one trajectory, each with at least one point")
    out = np.zeros((len(trajectories), lengths.max(), 2))
    for i, t in enumerate(trajectories):
        out[i, : len(t)] = t
    return out, lengths


def _point_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Compute all pairwise point distances of two trajectory batches.

    ``(G, Ta, 2)``, ``(R, Tb, 2)`` -> ``(Ta, Tb, G, R)`` Euclidean distances (pairs last, so the
    recursions below read contiguous vectors).
    """
    diff = a.transpose(1, 0, 2)[:, None, :, None, :] - b.transpose(1, 0, 2)[None, :, None, :, :]
    return np.sqrt(np.einsum("...k,...k->...", diff, diff)).astype(np.float32)


def _hausdorff(d: np.ndarray, la: np.ndarray, lb: np.ndarray) -> np.ndarray:
    ta, tb = d.shape[:2]
    va = (np.arange(ta)[:, None] < la[None, :])[:, None, :, None]  # (Ta,1,G,1)
    vb = (np.arange(tb)[:, None] < lb[None, :])[None, :, None, :]  # (1,Tb,1,R)
    a_to_b = np.where(va[:, 0], np.where(vb, d, np.inf).min(axis=1), -np.inf).max(axis=0)
    b_to_a = np.where(vb[0], np.where(va, d, np.inf).min(axis=0), -np.inf).max(axis=0)
    return np.maximum(a_to_b, b_to_a)


def _dynamic_programme(d: np.ndarray, la: np.ndarray, lb: np.ndarray,
                       step: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """Run a coupling recursion (Frechet, DTW) over all pairs at once.

    Generic coupling recursion ``F[i,j] = step(d[i,j], min(F[i-1,j], F[i,j-1], F[i-1,j-1]))``,
    one grid row at a time and vectorised over all pairs; read off at each pair's (la-1, lb-1).
    """
    ta, tb, g, r = d.shape
    f = np.full((ta + 1, tb + 1, g, r), np.inf, dtype=np.float32)
    f[0, 0] = 0.0
    for i in range(ta):
        prev_row = np.minimum(f[i, 1:], f[i, :-1])  # min(F[i-1, j], F[i-1, j-1]) for all j
        row = f[i + 1]
        for j in range(tb):
            row[j + 1] = step(d[i, j], np.minimum(prev_row[j], row[j]))
    return f[la[:, None], lb[None, :], np.arange(g)[:, None], np.arange(r)[None, :]]


def _frechet(d, la, lb):
    return _dynamic_programme(d, la, lb, np.maximum)


def _dtw(d, la, lb):
    return _dynamic_programme(d, la, lb, np.add)


_KERNELS = {"hausdorff": _hausdorff, "frechet": _frechet, "dtw": _dtw}


def distance_matrix(a: Sequence[np.ndarray], b: Sequence[np.ndarray], metric: str) -> np.ndarray:
    """``(len(a), len(b))`` distances between every trajectory of ``a`` and every one of ``b``.

    metric: 'hausdorff' (symmetric: max of the two directed), 'frechet' (discrete), 'dtw' (sum of
    Euclidean point distances along the optimal warping path).
    """
    if metric not in _KERNELS:
        raise ValueError(f"unknown metric '{metric}'; choose from {', '.join(METRICS)}")
    pa, la = pad(a)
    pb, lb = pad(b)
    per_row = pa.shape[1] * pb.shape[1] * len(pb)
    chunk = max(1, _CHUNK_ELEMENTS // per_row)
    out = np.empty((len(pa), len(pb)))
    for s in range(0, len(pa), chunk):
        d = _point_distances(pa[s:s + chunk], pb)
        out[s:s + chunk] = _KERNELS[metric](d, la[s:s + chunk], lb)
    return out


def mtd(d: np.ndarray) -> float:
    """Mean over generated trajectories (rows) of the min distance to any true one (columns)."""
    return float(d.min(axis=1).mean())


def coverage(d: np.ndarray) -> float:
    """Mean over true trajectories (columns) of the min distance to any generated one (rows)."""
    return float(d.min(axis=0).mean())


def score(generated: Sequence[np.ndarray], truth: Sequence[np.ndarray],
          metrics: Sequence[str] = METRICS) -> dict[str, float]:
    """``{'mtd_<metric>': ..., 'coverage_<metric>': ...}`` for one map."""
    out: dict[str, float] = {}
    for m in metrics:
        d = distance_matrix(generated, truth, m)
        out[f"mtd_{m}"] = mtd(d)
        out[f"coverage_{m}"] = coverage(d)
    return out


def paired_hausdorff(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> np.ndarray:
    """Compute Hausdorff distances of paired trajectories.

    ``(n,)`` Hausdorff distances between ``a[i]`` and ``b[i]`` (e.g. trajectories and their
    reconstructions).
    """
    if len(a) != len(b):
        raise ValueError(f"need equally many trajectories, got {len(a)} and {len(b)}")
    pa, la = pad(a)
    pb, lb = pad(b)
    out = np.empty(len(pa))
    chunk = max(1, _CHUNK_ELEMENTS // (pa.shape[1] * pb.shape[1]))
    for s in range(0, len(pa), chunk):
        x, y = pa[s:s + chunk], pb[s:s + chunk]
        d = np.linalg.norm(x[:, :, None, :] - y[:, None, :, :], axis=-1)  # (c, Ta, Tb)
        va = np.arange(pa.shape[1])[None, :] < la[s:s + chunk, None]
        vb = np.arange(pb.shape[1])[None, :] < lb[s:s + chunk, None]
        a_to_b = np.where(va, np.where(vb[:, None, :], d, np.inf).min(axis=2), -np.inf).max(axis=1)
        b_to_a = np.where(vb, np.where(va[:, :, None], d, np.inf).min(axis=1), -np.inf).max(axis=1)
        out[s:s + chunk] = np.maximum(a_to_b, b_to_a)
    return out
