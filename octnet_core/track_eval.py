"""How good is a prior in a building where people were recorded: scores against real tracks.

A prior is a set of paths in metres (a model's prediction, or a baseline's). Its heat map is the
number of paths through each map cell (each path counts a cell once), blurred by a Gaussian of
``blur`` metres; it is scored against held-out tracks of real people:

- ``auc_free`` / ``auc_tracked``: the ROC AUC of the heat map separating walked free cells (a
  held-out track passes through them) from the other free cells, over all known free cells /
  over the free cells inside the convex hull of the held-out tracks (0.5: no information);
- ``top10_share``: the share of walked cells inside the 10 % of free area the prior ranks
  highest (ties broken at random; 0.10 for no information);
- ``recall_m``: the mean over held-out track segments (cut to the prior's median path length,
  resampled at 20 points) of the Hausdorff distance to the nearest path of the prior, metres;
  ``recall_1m``: the share of segments with a path within 1 m; ``precision_m``: the mean over the
  prior's paths of the distance to the nearest segment.

Baselines on the same map and free space (:func:`baselines`): uniform; mid-corridor clearance
(the heat map: the distance to the nearest blocked cell; the paths, for recall: clearance-following
routes between random free points, as many and as long as the model's); random shortest paths
between free points, as many as the model's paths and as long; and as the upper reference, the
other half of the people.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import ConvexHull, QhullError
from scipy.stats import rankdata

from .heatmap import clearance_grid, heat_map, visits
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .metrics import distance_matrix
from .tracks import cut_segments, path_length, resample_by_length

SEGMENT_POINTS = 20


@dataclass(frozen=True)
class Prior:
    """A prior to score.

    Its paths (list of ``(T, 2)`` metres, possibly empty) and, for priors that are a field rather
    than paths (clearance, uniform), the heat map itself ``(H, W)``.
    """

    name: str
    paths: list[np.ndarray]
    heat: np.ndarray | None = None


def clearance(m: OccupancyMap, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> np.ndarray:
    """Return the distance (metres) of every free cell to the nearest blocked (or unknown) cell."""
    return clearance_grid(m, 0.0, occupied_threshold)


def random_shortest_paths(m: OccupancyMap, lengths: np.ndarray, seed: int = 0, cell: float = 0.25,
                          occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> list[np.ndarray]:
    """Return one shortest path through free space per entry of ``lengths`` (metres).

    Each runs from a random free point to a free point about that far along the shortest path
    (8-connected, on cells of ``cell`` metres, blocked where any part is blocked).
    """
    rng = np.random.default_rng(seed)
    blocked, cell, free = _coarse(m, cell, occupied_threshold)
    w = blocked.shape[1]
    if len(free) < 2 or len(lengths) == 0:
        return []
    graph = _grid_graph(blocked, cell)
    out = []
    for target in lengths:
        src = int(rng.choice(free))
        dist, pred = dijkstra(graph, indices=src, return_predecessors=True, limit=1.25 * float(target) + cell)
        reach = np.flatnonzero(np.isfinite(dist))
        if len(reach) < 2:
            continue
        near = reach[np.abs(dist[reach] - target) <= 0.1 * target + cell]
        end = int(rng.choice(near)) if len(near) else int(reach[np.argmax(dist[reach])])
        out.append(_walk_back(m, pred, src, end, w, cell))
    return out


def clearance_paths(m: OccupancyMap, lengths: np.ndarray, seed: int = 0, cell: float = 0.25,
                    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD, keep_off: float | None = None
                    ) -> list[np.ndarray]:
    """Return one mid-corridor path per entry of ``lengths`` (metres): clearance-following routes.

    Each runs between a random free point and a free point about that far away in a straight
    line, along the path that is shortest when every metre costs ``1 / clearance`` (clearance in
    metres, at least one cell): the route that keeps to the middle of corridors and open space.
    ``keep_off`` a: a metre costs ``1 + a / clearance`` instead (0: the shortest route; the more,
    the more it keeps off walls).
    """
    rng = np.random.default_rng(seed)
    blocked, cell, free = _coarse(m, cell, occupied_threshold)
    w = blocked.shape[1]
    if len(free) < 2 or len(lengths) == 0:
        return []
    clear = np.maximum(ndimage.distance_transform_edt(~blocked) * cell, cell).ravel()
    graph = _grid_graph(blocked, cell, 1.0 / clear if keep_off is None else 1.0 + keep_off / clear)
    xy = np.stack([free % w, free // w], axis=1) * cell
    out = []
    for target in lengths:
        src = int(rng.choice(free))
        dist, pred = dijkstra(graph, indices=src, return_predecessors=True)
        reach = free[np.isfinite(dist[free])]  # the free points connected to src
        if len(reach) < 2:
            continue
        d = np.linalg.norm(xy[np.searchsorted(free, reach)] - xy[np.searchsorted(free, src)], axis=1)
        near = reach[np.abs(d - target) <= 0.1 * target + cell]
        end = int(rng.choice(near)) if len(near) else int(reach[np.argmax(d)])
        out.append(_walk_back(m, pred, src, end, w, cell))
    return out


def _coarse(m: OccupancyMap, cell: float, occupied_threshold: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Return ``m`` blocked at ``cell`` metres (never finer than its own), the cell size, its free cell indices."""
    from .windows import resample_blocked

    cell = max(cell, m.resolution)
    blocked = resample_blocked(m, cell, occupied_threshold)
    return blocked, cell, np.flatnonzero(~blocked.ravel())


def _walk_back(m: OccupancyMap, pred: np.ndarray, src: int, end: int, w: int, cell: float) -> np.ndarray:
    """Return the path ``(T, 2)`` metres from ``src`` to ``end`` along Dijkstra's predecessors (grid ``w`` wide)."""
    nodes = [end]
    while nodes[-1] != src:  # one step per cell of one path
        nodes.append(int(pred[nodes[-1]]))
    nodes = np.array(nodes[::-1])
    return m.grid_to_world(np.stack([nodes % w + 0.5, nodes // w + 0.5], axis=1) * (cell / m.resolution))


def _grid_graph(blocked: np.ndarray, cell: float, cost: np.ndarray | None = None) -> sparse.csr_matrix:
    """Return the 8-connected graph of the free cells of a grid.

    Edge weights in metres, or with ``cost`` ``(H*W,)`` per cell, metres times the mean cost of
    the edge's two cells.
    """
    h, w = blocked.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):  # each undirected edge once: (r, c) -> (r + dr, c + dc)
        a = idx[0:h - dr, max(0, -dc):w - max(0, dc)]
        b = idx[dr:h, max(0, dc):w - max(0, -dc)]
        ok = ~blocked.ravel()[a.ravel()] & ~blocked.ravel()[b.ravel()]
        rows.append(a.ravel()[ok])
        cols.append(b.ravel()[ok])
        step = np.full(ok.sum(), cell * np.hypot(dr, dc))
        vals.append(step if cost is None else step * 0.5 * (cost[a.ravel()[ok]] + cost[b.ravel()[ok]]))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    return sparse.csr_matrix((np.concatenate([v, v]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                             shape=(h * w, h * w))


def drawn_buildings(envs, cell: float = 0.5, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD):
    """Yield Occ-Traj120 environments drawn as buildings: ``(map, free, walked)`` per environment.

    The map at ``cell`` metres per cell (0.5: a 40-cell map is a 20 m building), its free cells
    and the free cells its own (simulated) trajectories cross, ``(H, W)`` bool each: the building
    check of ``scripts/consensus_probe.py`` and ``scripts/clearance_probe.py``.
    """
    for e in envs:
        m = OccupancyMap(e.map.data, cell)
        free = ~m.blocked(occupied_threshold)
        yield m, free, (visits(m, [np.asarray(t) * cell for t in e.trajectories]) > 0) & free


def auc(score: np.ndarray, positive: np.ndarray) -> float:
    """Return the ROC AUC of ``score`` for ``positive`` (1-D arrays; ties count one half)."""
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(score)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def hull_mask(m: OccupancyMap, points: np.ndarray) -> np.ndarray:
    """Return ``(H, W)`` bool: cells whose centre lies inside the convex hull of ``points`` (metres)."""
    from matplotlib.path import Path as PolyPath

    h, w = m.shape
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return np.zeros((h, w), bool)
    rr, cc = np.mgrid[0:h, 0:w]
    centres = m.grid_to_world(np.stack([cc.ravel() + 0.5, rr.ravel() + 0.5], axis=1))
    return PolyPath(points[hull.vertices]).contains_points(centres).reshape(h, w)


def segment_length(paths: list[np.ndarray], default: float = 10.0) -> float:
    """Return the metres ``evaluate-tracks`` cuts tracks into: the median length of ``paths`` (none: ``default``)."""
    return float(np.median([path_length(q) for q in paths])) if len(paths) else default


def score_prior(m: OccupancyMap, prior: Prior, held_out: list[np.ndarray], segment_length: float,
                blur: float = 0.5, seed: int = 0,
                occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> dict[str, float]:
    """Score one prior against held-out tracks (list of ``(T, 2)`` metres) on map ``m``."""
    free = ~m.blocked(occupied_threshold)
    heat = prior.heat if prior.heat is not None else heat_map(m, prior.paths, blur)
    walked = (visits(m, held_out) > 0) & free
    inside = hull_mask(m, np.concatenate(held_out)) & free
    rng = np.random.default_rng(seed)
    f = heat[free]
    order = np.lexsort((rng.random(f.size), -f))  # highest first, ties at random
    top = np.zeros(f.size, bool)
    top[order[:max(1, int(round(0.1 * f.size)))]] = True
    w = walked[free]
    out = {"auc_free": auc(f, w), "auc_tracked": auc(heat[inside], walked[inside]),
           "top10_share": float(top[w].mean()) if w.any() else float("nan"), "paths": len(prior.paths)}
    segments = cut_segments(held_out, segment_length, SEGMENT_POINTS)
    if prior.paths and len(segments):
        pieces = cut_segments(prior.paths, segment_length, SEGMENT_POINTS)
        pieces = pieces if len(pieces) else np.array([resample_by_length(p, SEGMENT_POINTS) for p in prior.paths])
        d = _chunked_hausdorff(segments, pieces)  # (S, P)
        out.update(recall_m=float(d.min(axis=1).mean()), recall_1m=float((d.min(axis=1) <= 1.0).mean()),
                   precision_m=float(d.min(axis=0).mean()))
    else:
        out.update(recall_m=float("nan"), recall_1m=float("nan"), precision_m=float("nan"))
    return out


def _chunked_hausdorff(a: np.ndarray, b: np.ndarray, budget: float = 5e7) -> np.ndarray:
    """Return the ``(len(a), len(b))`` Hausdorff distances, in chunks of ``a`` that bound memory."""
    step = max(1, int(budget // max(1, len(b) * a.shape[1] * b.shape[1])))
    return np.concatenate([distance_matrix(list(a[i:i + step]), list(b), "hausdorff")
                           for i in range(0, len(a), step)])


def baselines(m: OccupancyMap, model_paths: list[np.ndarray], reference: list[np.ndarray] | None,
              seed: int = 0, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD, max_paths: int = 1000
              ) -> list[Prior]:
    """Return the baseline priors for ``m``.

    Uniform, clearance, random shortest paths (as many as ``model_paths``, at most ``max_paths``,
    with their lengths; 50 of 10 m without a model path) and, if given, the reference tracks (the
    upper reference).
    """
    lengths = np.array([path_length(p) for p in model_paths]) if model_paths else np.full(50, 10.0)
    if len(lengths) > max_paths:
        lengths = np.random.default_rng(seed).choice(lengths, max_paths, replace=False)
    out = [Prior("uniform", [], np.zeros(m.shape)),
           Prior("clearance", clearance_paths(m, lengths, seed, occupied_threshold=occupied_threshold),
                 clearance(m, occupied_threshold)),
           Prior("random shortest paths",
                 random_shortest_paths(m, lengths, seed, occupied_threshold=occupied_threshold))]
    if reference:
        out.append(Prior("other half of the people (upper reference)", reference))
    return out
