"""Routes through a building from window-local paths, and a bounded, representative selection.

A model samples paths inside one window each. :func:`join_routes` chains them into routes that
run across windows: where a route leaves its window, a path of another window that passes within
``join_distance`` metres, heading on within ``max_turn`` radians, continues it from there (walked
either way; people walk both ways); no route grows past ``max_length`` metres.
:func:`representative` picks at most ``k`` paths that stand for all of them: the path nearest
each of ``k`` k-means centres of the paths' shapes (each path resampled at a few points by arc
length, in the orientation that starts nearer the map's lower left), so the selection keeps the
flows in proportion to how many paths follow them. :func:`lasting_representative` makes the
same choice last across predictions on a changing map (``stable_windows``).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.spatial import cKDTree

from . import streams
from .tracks import path_length, resample_all_by_length


def join_routes(paths: list[np.ndarray], join_distance: float, max_length: float,
                max_turn: float = np.pi / 4, min_piece: float = 1.0, window: np.ndarray | None = None,
                open_ends: np.ndarray | None = None) -> list[np.ndarray]:
    """Chain paths ``(T_i, 2)`` metres into routes that run across windows.

    Longest paths first, each becomes a route's seed; the route is then extended at its end (and,
    reversed, at its start): among the points of paths not used yet that lie within
    ``join_distance`` of the route's end, the nearest where that path, walked on from there in
    either direction, heads on within ``max_turn`` of the route, still has at least ``min_piece``
    metres to go and keeps the route within ``max_length``; that rest of it is appended. Every path is used
    once (the parts of a path before its joining point are dropped from the routes; callers
    that need every sample, such as the heat map, keep them). With ``window`` ``(N,)`` (each
    path's window) and ``open_ends`` ``(N, 2)`` bool (its start / end lies at its window's edge),
    a route is only extended where it leaves its window, and only by a path of another window.
    Returns the routes, longest first.
    """
    n = len(paths)
    if n < 2 or join_distance <= 0:
        return sorted(paths, key=path_length, reverse=True)
    window = np.arange(n) if window is None else np.asarray(window)  # default: every path a window of its own
    open_ends = np.ones((n, 2), bool) if open_ends is None else np.asarray(open_ends, bool)
    sizes = np.array([len(p) for p in paths])
    pts = np.concatenate(paths)
    owner = np.repeat(np.arange(n), sizes)
    index = np.arange(len(pts)) - np.repeat(np.cumsum(sizes) - sizes, sizes)  # each point's place in its path
    arc, own = _arc_lengths(paths, sizes)  # arc length at each point, per path; each path's length
    tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)  # built in half the time; the same neighbours
    used = np.zeros(n, bool)
    cos_max = np.cos(max_turn)
    closed = (~open_ends.any(axis=1)).tolist()  # per path: neither end leaves its window
    routes, lengths = [], []
    for k in np.argsort([-a[-1] for a in arc], kind="stable"):
        if used[k]:
            continue
        used[k] = True
        if closed[k]:  # the route ends inside its window both ways: the path alone (as the loop
            routes.append(paths[k][::-1].copy())  # below leaves it: reversed, to extend its start)
            lengths.append(own[k])
            continue
        route = [paths[k]]
        length = arc[k][-1]
        # each piece: (path, walked forward); its far end is that path's end (forward) or start
        pieces = [(k, True)]
        for side in range(2):  # extend the end, then (reversed) the start
            if side:
                route = [p[::-1] for p in route[::-1]]
                pieces = [(o, not f) for o, f in pieces[::-1]]
            while True:
                tail = route[-1]
                last, fwd = pieces[-1]
                if not open_ends[last, 1 if fwd else 0]:
                    break  # the route ends inside its window: nothing leaves it there
                heading = _unit(tail[-1] - tail[max(0, len(tail) - 4)])
                near = np.array(tree.query_ball_point(tail[-1], join_distance, return_sorted=True), dtype=np.intp)
                near = near[~used[owner[near]] & (window[owner[near]] != window[last])] if len(near) else near
                d = pts[near] - tail[-1]
                found = None
                # nearest first (ties by index, whatever the tree's build); usually the first fits
                for q in near[np.argsort(d[:, 0] ** 2 + d[:, 1] ** 2, kind="stable")]:
                    found = _continuation(paths[owner[q]], arc[owner[q]], index[q], heading, cos_max, min_piece,
                                          max_length - length)
                    if found is not None:
                        break
                if found is None:
                    break
                piece, rest, forward = found
                used[owner[q]] = True
                pieces.append((owner[q], forward))
                route.append(piece)
                length += rest + math.hypot(*(piece[0] - tail[-1]))
        routes.append(np.concatenate(route))
        lengths.append(own[k] if len(route) == 1 else path_length(routes[-1]))  # a path alone: its own
    return [routes[i] for i in np.argsort(-np.array(lengths), kind="stable")]


def _arc_lengths(paths: list[np.ndarray], sizes: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Return per path ``(T_i, 2)`` its arc length (metres) at each point ``(T_i,)``, and the lengths ``(N,)``.

    The lengths are summed as :func:`path_length` sums them. Paths of one length (a prediction's
    samples) at once; the same figures as path by path.
    """
    if len(paths) and (sizes == sizes[0]).all() and sizes[0] > 1:
        d = np.linalg.norm(np.diff(np.stack(paths), axis=1), axis=2)  # (N, T - 1)
        arc = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(d, axis=1)], axis=1)
        return list(arc), d.sum(axis=1)
    steps = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in paths]
    arcs = [np.concatenate([[0.0], np.cumsum(d)]) for d in steps]
    return arcs, np.array([d.sum() for d in steps])  # summed as path_length sums


def _continuation(path: np.ndarray, arc: np.ndarray, i: int, heading: np.ndarray, cos_max: float,
                  min_piece: float, room: float) -> tuple[np.ndarray, float, bool] | None:
    """Return the rest of ``path`` from its point ``i`` that continues a route heading ``heading``.

    Walked forward or backward from point ``i`` (arc lengths ``arc``, metres), the first way that
    heads within ``arccos(cos_max)`` of ``heading``, is at least ``min_piece`` and at most ``room``
    metres long: (its points, its length, forward), or None.
    """
    for forward in (True, False):
        j = min(i + 3, len(arc) - 1) if forward else max(i - 3, 0)
        rest = arc[-1] - arc[i] if forward else arc[i]
        if j != i and min_piece <= rest <= room and _unit(path[j] - path[i]) @ heading >= cos_max:
            return (path[i:] if forward else path[:i + 1][::-1]), rest, forward
    return None


def _unit(v: np.ndarray) -> np.ndarray:
    n = math.hypot(v[0], v[1])  # one 2-vector: math, not numpy's per-call overhead
    return v / n if n > 0 else v


def representative(paths: list[np.ndarray], k: int, seed: int = 0, points: int = 8) -> np.ndarray:
    """Return the indices of at most ``k`` paths standing for all of ``paths`` (see the module docstring)."""
    n = len(paths)
    if n <= k:
        return np.arange(n)
    pool = np.arange(n)
    if n > 20 * k:  # 20 k routes drawn at random stand for all of them in the clustering
        pool = np.sort(np.random.default_rng(seed).choice(n, 20 * k, replace=False))
    x = _shapes([paths[i] for i in pool], points)
    centres, label = kmeans2(x, k, iter=10, minit="++", seed=seed)
    return np.sort(pool[_nearest_members(x, centres, label)])


def lasting_representative(paths: list[np.ndarray], k: int, seed: int = 0, last: np.ndarray | None = None,
                           points: int = 8) -> tuple[np.ndarray, np.ndarray | None]:
    """As :func:`representative`, for predictions on a map that changes a little each time (``stable_windows``).

    The same clustering, made to last: where more than ``20 k`` paths are pooled, those pooled are
    the ``20 k`` whose ends and point counts hash lowest (a bottom-k sample: uniform, as the
    random draw is, and a path keeps its place in it whatever other paths come or go); the k-means starts
    from ``last`` (the previous prediction's centres ``(k, 2 points)``, where given) and runs
    until no path changes cluster (at most 50 iterations; a cluster left empty restarts at the
    path farthest from its centre), so clusters far from a change keep their centre and their
    member nearest it. Returns the indices and the centres, for the next.
    """
    n = len(paths)
    if n <= k:
        return np.arange(n), None
    pool = np.arange(n)
    if n > 20 * k:
        sizes = np.array([len(p) for p in paths])
        flat = np.concatenate(paths)
        ends = np.cumsum(sizes)
        key = np.concatenate([flat[ends - sizes], flat[ends - 1]], axis=1)  # (N, 4) each path's first and last point
        h = streams.mix(np.full(n, streams.mix(np.uint64(int(seed) % 2**64), np.uint64(0))), sizes)
        for column in np.ascontiguousarray(key).view(np.uint64).T:  # a hash of those points' bits
            h = streams.mix(h, column)
        pool = np.sort(np.argsort(h, kind="stable")[:20 * k])
    x = _shapes([paths[i] for i in pool], points)
    with warnings.catch_warnings():  # kmeans2 warns of a cluster left empty (one path fewer; restarted below)
        warnings.simplefilter("ignore")
        if last is None or last.shape != (k, x.shape[1]):
            centres, label = kmeans2(x, k, iter=10, minit="++", seed=seed)
        else:
            centres, label = last.copy(), None
            for _ in range(5):  # from the last centres until the clusters settle
                centres, new = kmeans2(x, centres, iter=10, minit="matrix")
                empty = np.setdiff1d(np.arange(k), new)
                if len(empty):  # a cluster whose paths are gone: moved to the paths farthest from their centres
                    far = np.argsort(-np.linalg.norm(x - centres[new], axis=1), kind="stable")[:len(empty)]
                    centres[empty] = x[far]
                elif label is not None and np.array_equal(new, label):
                    break
                label = new
    return np.sort(pool[_nearest_members(x, centres, label)]), centres


def _shapes(paths: list[np.ndarray], points: int) -> np.ndarray:
    """Return each path ``(T_i, 2)`` resampled at ``points`` by arc length -> ``(N, 2 points)``.

    Each starts at its end nearer the map's lower left (people walk both ways).
    """
    shapes = resample_all_by_length(paths, points)  # (N, points, 2)
    flip = shapes[:, 0].sum(axis=1) > shapes[:, -1].sum(axis=1)
    shapes[flip] = shapes[flip, ::-1]
    return shapes.reshape(len(paths), -1)


def _nearest_members(x: np.ndarray, centres: np.ndarray, label: np.ndarray) -> np.ndarray:
    """Return, per non-empty cluster, the row of ``x`` nearest its centre (ties by row)."""
    d = np.linalg.norm(x - centres[label], axis=1)
    order = np.lexsort((d, label))  # by cluster, nearest first
    return order[np.r_[True, label[order][1:] != label[order][:-1]]]
