"""Routes through a building from window-local paths, and a bounded, representative selection.

A model samples paths inside one window each. :func:`join_routes` chains them into routes that
run across windows: where one path ends and another (of any window) starts, or ends, within
``join_distance`` metres, heading on within ``max_turn`` radians, the two become one route (the
second reversed if need be; people walk both ways). Links are made greedily, closest first; each
path end is linked at most once, no route closes on itself and no route grows past ``max_length``
metres. :func:`representative` picks at most ``k`` paths that stand for all of them: the path
nearest each of ``k`` k-means centres of the paths' shapes (each path resampled at a few points
by arc length, in the orientation that starts nearer the map's lower left), so the selection
keeps the flows in proportion to how many paths follow them.
"""
from __future__ import annotations

import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.spatial import cKDTree

from .tracks import path_length, resample_by_length


def join_routes(paths: list[np.ndarray], join_distance: float, max_length: float,
                max_turn: float = np.pi / 4) -> list[np.ndarray]:
    """Chain paths ``(T_i, 2)`` metres into routes (a path no other continues stays as it is).

    Returns the routes, each ``(T, 2)`` metres, longest first.
    """
    n = len(paths)
    if n < 2 or join_distance <= 0:
        return sorted(paths, key=path_length, reverse=True)
    ends = np.array([[p[0], p[-1]] for p in paths]).reshape(2 * n, 2)  # node 2i: start of i, 2i+1: its end
    out = np.array([_outward(p) for p in paths]).reshape(2 * n, 2)  # unit direction leaving the path there
    lengths = np.array([path_length(p) for p in paths])
    pairs = cKDTree(ends).query_pairs(join_distance, output_type="ndarray")
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        # one path leaves where the other enters: opposite outward directions, not the same path
        ok = (a // 2 != b // 2) & (np.einsum("ij,ij->i", out[a], out[b]) <= -np.cos(max_turn))
        pairs = pairs[ok]
        pairs = pairs[np.argsort(np.linalg.norm(ends[pairs[:, 0]] - ends[pairs[:, 1]], axis=1), kind="stable")]
    link = np.full(2 * n, -1)  # the node each path end is linked to
    root = np.arange(n)  # union-find over paths: one root per route
    total = lengths.copy()  # route length, at its root

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    for u, v in pairs:  # a handful per path end: the loop is over candidate links, not points
        if link[u] >= 0 or link[v] >= 0:
            continue
        ru, rv = find(u // 2), find(v // 2)
        if ru == rv or total[ru] + total[rv] > max_length:
            continue
        link[u], link[v] = v, u
        root[rv] = ru
        total[ru] += total[rv]
    routes = []
    seen = np.zeros(n, bool)
    for i in range(n):  # walk each chain from a free end
        for start in (2 * i, 2 * i + 1):
            if seen[i] or link[start] >= 0:
                continue
            node, pieces = start, []
            while True:
                k = node // 2
                seen[k] = True
                p = paths[k] if node % 2 == 0 else paths[k][::-1]  # entered at its start: as it is
                pieces.append(p)
                far = node ^ 1
                if link[far] < 0:
                    break
                node = link[far]
            routes.append(np.concatenate(pieces))
    return sorted(routes, key=path_length, reverse=True)


def _outward(p: np.ndarray) -> np.ndarray:
    """Return the unit directions ``(2, 2)`` leaving a path at its start and at its end."""
    def unit(v: np.ndarray) -> np.ndarray:
        n = np.linalg.norm(v)
        return v / n if n > 0 else v

    k = max(1, min(3, len(p) - 1))  # over a few points: robust to a kink at the very end
    return np.array([unit(p[0] - p[k]), unit(p[-1] - p[-1 - k])])


def representative(paths: list[np.ndarray], k: int, seed: int = 0, points: int = 8) -> np.ndarray:
    """Return the indices of at most ``k`` paths standing for all of ``paths`` (see the module docstring)."""
    n = len(paths)
    if n <= k:
        return np.arange(n)
    shapes = np.array([resample_by_length(p, points) for p in paths])  # (N, points, 2)
    flip = shapes[:, 0].sum(axis=1) > shapes[:, -1].sum(axis=1)
    shapes[flip] = shapes[flip, ::-1]
    x = shapes.reshape(n, -1)
    centres, label = kmeans2(x, k, iter=10, minit="++", seed=seed)
    d = np.linalg.norm(x - centres[label], axis=1)
    chosen = []
    for c in np.unique(label):  # the member nearest each non-empty centre
        members = np.flatnonzero(label == c)
        chosen.append(members[np.argmin(d[members])])
    return np.sort(np.array(chosen))
