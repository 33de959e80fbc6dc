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

:func:`bootstrap` says how much these scores move with the people who happened to be recorded:
intervals over draws of the held-out people with replacement, and of one prior's scores minus
another's on the same draws (:class:`PriorScores` computes both the scores and the draws);
:func:`summarise_bootstrap` pools the draws of several predictions (seeds, grid phases), so that
the intervals hold the prediction's own randomness too.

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

from .heatmap import clearance_grid, crossed_cells, heat_map, visits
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


@dataclass(frozen=True)
class HeldOut:
    """Held-out people on a map, ready to score any prior for any multiset of them (the bootstrap).

    ``walked``: the flat indices of the free cells some held-out track crosses ``(C,)``, and
    ``walkers`` ``(C,)`` how many people cross each; ``owner`` / ``slot``: each (person, walked
    cell) pair once, the cell as an index into ``walked``. ``free`` / ``inside``: flat indices of
    the map's free cells and of those inside the convex hull of all the held-out tracks (the
    tracked area, fixed under resampling). ``segments`` ``(S, 20, 2)`` metres: the tracks cut to
    ``segment_length``, ``segment_owner`` ``(S,)`` the person of each.
    """

    free: np.ndarray
    inside: np.ndarray
    walked: np.ndarray
    walkers: np.ndarray
    owner: np.ndarray
    slot: np.ndarray
    segments: np.ndarray
    segment_owner: np.ndarray
    n_people: int

    @classmethod
    def build(cls, m: OccupancyMap, held_out: list[np.ndarray], segment_length: float,
              occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> HeldOut:
        """Return the held-out tracks (list of ``(T, 2)`` metres) of map ``m``, cut to ``segment_length`` metres."""
        free = ~m.blocked(occupied_threshold)
        owner, cell = crossed_cells(m, held_out)
        on_free = free.ravel()[cell]
        owner, cell = owner[on_free], cell[on_free]
        walked, slot, walkers = np.unique(cell, return_inverse=True, return_counts=True)
        inside = hull_mask(m, np.concatenate(held_out)) & free if held_out else np.zeros(m.shape, bool)
        pieces = [cut_segments([t], segment_length, SEGMENT_POINTS) for t in held_out]
        segments = np.concatenate(pieces) if pieces else np.zeros((0, SEGMENT_POINTS, 2))
        return cls(np.flatnonzero(free), np.flatnonzero(inside), walked, walkers, owner, slot, segments,
                   np.repeat(np.arange(len(pieces)), [len(q) for q in pieces]).astype(np.int64), len(held_out))

    def cell_weights(self, counts: np.ndarray) -> np.ndarray:
        """Return ``(C,)`` each walked cell's weight when person ``i`` counts ``counts[i]`` times.

        The mean count of the people who cross it: 1 for every cell when each person counts once
        (the scores as defined), 0 where none of its walkers is drawn (the cell is then neither
        walked nor unwalked), and 1 on average over the bootstrap's draws.
        """
        return np.bincount(self.slot, weights=counts[self.owner], minlength=len(self.walked)) / self.walkers


@dataclass(frozen=True)
class _Scorer:
    """One prior's parts that do not depend on which held-out people are scored.

    For each walked cell: how many unwalked cells the prior ranks below it (ties count one half),
    over the free cells (``below_free``) and, for those inside the tracked area (``inside``),
    over that area's (``below_inside``), and whether it lies in the prior's top decile of free cells; the
    Hausdorff distances from each track segment to each piece of the prior's paths ``(S, P)``
    (None: no path). An AUC is then the weighted mean of ``below`` over the number of unwalked
    cells: the Mann-Whitney statistic.
    """

    below_free: np.ndarray  # (C,)
    n_unwalked_free: int
    inside: np.ndarray  # (I,) the walked cells (indices into HeldOut.walked) inside the tracked area
    below_inside: np.ndarray  # (I,)
    n_unwalked_inside: int
    top: np.ndarray  # (C,) bool
    distance: np.ndarray | None  # (S, P)
    nearest: np.ndarray | None  # (S,) each segment's distance to the nearest piece
    n_paths: int

    @classmethod
    def build(cls, m: OccupancyMap, prior: Prior, held: HeldOut, segment_length: float, blur: float,
              seed: int) -> _Scorer:
        if prior.heat is not None and prior.heat.shape != m.shape:
            raise ValueError(f"{prior.name}: a heat map of {prior.heat.shape} cells for a map of {m.shape}")
        heat = (prior.heat if prior.heat is not None else heat_map(m, prior.paths, blur)).ravel()
        is_walked = np.zeros(heat.size, bool)
        is_walked[held.walked] = True
        f = heat[held.free]
        order = np.lexsort((np.random.default_rng(seed).random(f.size), -f))  # highest first, ties at random
        top = np.zeros(heat.size, bool)
        top[held.free[order[:max(1, int(round(0.1 * f.size)))]]] = True
        neg_free = np.sort(heat[held.free[~is_walked[held.free]]])
        neg_inside = np.sort(heat[held.inside[~is_walked[held.inside]]])
        in_tracked = np.zeros(heat.size, bool)
        in_tracked[held.inside] = True
        inside = np.flatnonzero(in_tracked[held.walked])
        distance = nearest = None
        if prior.paths and len(held.segments):
            pieces = cut_segments(prior.paths, segment_length, SEGMENT_POINTS)
            pieces = pieces if len(pieces) else np.array([resample_by_length(p, SEGMENT_POINTS) for p in prior.paths])
            distance = _chunked_hausdorff(held.segments, pieces)
            nearest = distance.min(axis=1)
        return cls(_below(neg_free, heat[held.walked]), len(neg_free), inside,
                   _below(neg_inside, heat[held.walked[inside]]), len(neg_inside), top[held.walked], distance,
                   nearest, len(prior.paths))

    def score(self, held: HeldOut, counts: np.ndarray, weights: np.ndarray | None = None) -> dict[str, float]:
        """Return the prior's scores against the held-out people, person ``i`` counted ``counts[i]`` times.

        ``weights``: ``held.cell_weights(counts)``, where the caller has it already.
        """
        w = held.cell_weights(counts) if weights is None else weights
        out = {"auc_free": _weighted_auc(w, self.below_free, self.n_unwalked_free),
               "auc_tracked": _weighted_auc(w[self.inside], self.below_inside, self.n_unwalked_inside),
               "top10_share": float((w * self.top).sum() / w.sum()) if w.sum() > 0 else float("nan"),
               "paths": self.n_paths}
        weight = counts[held.segment_owner].astype(float)
        if self.distance is not None and weight.sum() > 0:
            out.update(recall_m=float((weight * self.nearest).sum() / weight.sum()),
                       recall_1m=float((weight * (self.nearest <= 1.0)).sum() / weight.sum()),
                       precision_m=float(self.distance[weight > 0].min(axis=0).mean()))
        else:
            out.update(recall_m=float("nan"), recall_1m=float("nan"), precision_m=float("nan"))
        return out


def _below(sorted_negatives: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """Return, for each of ``scores``, the number of ``sorted_negatives`` below it, ties counting one half."""
    lo = np.searchsorted(sorted_negatives, scores, "left")
    return lo + 0.5 * (np.searchsorted(sorted_negatives, scores, "right") - lo)


def _weighted_auc(weights: np.ndarray, below: np.ndarray, n_negative: int) -> float:
    """Return the ROC AUC of walked cells weighted ``weights`` with ``below`` unwalked cells ranked below each."""
    total = weights.sum()
    if total <= 0 or n_negative == 0:
        return float("nan")
    return float((weights * below).sum() / (total * n_negative))


class PriorScores:
    """Priors scored against held-out people on one map: the scores as defined, and draws of the people.

    The held-out people (list of ``(T, 2)`` metres, cut to ``segment_length`` metres) and each
    prior's ranks, top decile and distances to their segments are computed once, for
    :meth:`rows` and :meth:`draws` alike; every heat map must be of ``m``'s cells. ``seed`` breaks
    the top decile's ties and draws the people.
    """

    def __init__(self, m: OccupancyMap, priors: list[Prior], held_out: list[np.ndarray], segment_length: float,
                 blur: float = 0.5, seed: int = 0, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD):
        self.names = [pr.name for pr in priors]
        self.seed = seed
        self.held = HeldOut.build(m, held_out, segment_length, occupied_threshold)
        self._scorers = [_Scorer.build(m, pr, self.held, segment_length, blur, seed) for pr in priors]

    def rows(self) -> dict[str, dict[str, float]]:
        """Return each prior's scores, every held-out person counted once: ``{name: {score: value}}``."""
        ones = np.ones(self.held.n_people)
        weights = self.held.cell_weights(ones)
        return {name: sc.score(self.held, ones, weights) for name, sc in zip(self.names, self._scorers)}

    def draws(self, resamples: int = 200) -> np.ndarray:
        """Return every prior's :data:`SCORES` on ``resamples`` draws of the held-out people ``(B, R, K)``.

        The people are drawn with replacement, and every prior is scored on each draw: a walked
        cell weighs the mean count of its walkers (:meth:`HeldOut.cell_weights`), a segment its
        person's count; the tracked area and the unwalked cells stay those of all the people. The
        priors, their paths and heat maps are fixed: a model's own seed and the map's grid phase
        are not in it (draws of several predictions' scores can be pooled:
        :func:`summarise_bootstrap`).
        """
        if resamples < 1:
            raise ValueError(f"bootstrap needs resamples >= 1, got {resamples}")
        n = self.held.n_people
        people = np.random.default_rng([self.seed, 20261225]).multinomial(n, np.full(n, 1.0 / n), size=resamples)
        names = list(SCORES)
        values = np.empty((resamples, len(self._scorers), len(names)))  # (B, R, K)
        for b, counts in enumerate(people):
            weights = self.held.cell_weights(counts)
            for r, sc in enumerate(self._scorers):
                row = sc.score(self.held, counts, weights)
                values[b, r] = [row[k] for k in names]
        return values


def score_prior(m: OccupancyMap, prior: Prior, held_out: list[np.ndarray], segment_length: float,
                blur: float = 0.5, seed: int = 0,
                occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> dict[str, float]:
    """Score one prior against held-out tracks (list of ``(T, 2)`` metres) on map ``m`` (:class:`PriorScores`)."""
    return PriorScores(m, [prior], held_out, segment_length, blur, seed, occupied_threshold).rows()[prior.name]


#: the scores :func:`bootstrap` resamples, and whether a higher value is the better one. Not
#: ``precision_m``: a path's distance to the nearest segment of the people drawn can only grow when
#: some are not drawn, so its bootstrap would lean one way
SCORES = {"auc_free": True, "auc_tracked": True, "top10_share": True, "recall_m": False, "recall_1m": True}


def bootstrap(m: OccupancyMap, priors: list[Prior], held_out: list[np.ndarray], segment_length: float,
              resamples: int = 200, level: float = 0.95, blur: float = 0.5, seed: int = 0,
              occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> dict:
    """Return how much the scores move with the people who happened to be recorded: a paired bootstrap.

    :func:`summarise_bootstrap` of :meth:`PriorScores.draws`: ``{"resamples", "level", "intervals":
    {prior: {score: [lo, hi]}}, "differences": {prior: {score: {"interval": [lo, hi],
    "first_better": share}}}}``.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"bootstrap needs 0 < level < 1, got {level}")
    values = PriorScores(m, priors, held_out, segment_length, blur, seed, occupied_threshold).draws(resamples)
    return summarise_bootstrap([pr.name for pr in priors], values, level)


def summarise_bootstrap(names: list[str], values: np.ndarray, level: float = 0.95) -> dict:
    """Return percentile intervals of :meth:`PriorScores.draws` ``(B, R, K)`` of the priors ``names``.

    ``{"resamples": B, "level", "intervals": {prior: {score: [lo, hi]}}, "differences": {prior:
    {score: {"interval": [lo, hi], "first_better": share}}}}``: each score's interval, and that of
    the first prior's score minus each other prior's on the same draw, with the share of draws
    on which the first is the better (higher AUC and shares, lower metres; NaN where either has
    no value).
    """
    q = [50 * (1 - level), 50 * (1 + level)]

    def interval(v: np.ndarray) -> list[float]:
        return [float("nan")] * 2 if np.isnan(v).any() else [float(x) for x in np.percentile(v, q)]

    scores = list(SCORES)
    higher = np.array([SCORES[k] for k in scores])
    out = {"resamples": int(values.shape[0]), "level": level, "intervals": {}, "differences": {}}
    for r, name in enumerate(names):
        out["intervals"][name] = {k: interval(values[:, r, j]) for j, k in enumerate(scores)}
        if r == 0:
            continue
        diff = values[:, 0] - values[:, r]  # (B, K)
        better = np.where(higher, diff > 0, diff < 0)
        out["differences"][name] = {
            k: {"interval": interval(diff[:, j]),
                "first_better": float("nan") if np.isnan(diff[:, j]).any() else float(better[:, j].mean())}
            for j, k in enumerate(scores)}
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
