"""Heat maps of paths: how many paths pass through each cell, as a field or as a costmap grid.

:func:`visits` counts, per cell of a map, the paths through it (each path counts a cell once);
:func:`heat_map` blurs those counts; :func:`prior_heat` is a prediction's heat map, the model's
samples' density shaped by the clearance from walls (people keep clear of them) and the observed
people's runs added as they are; :func:`density_grid` gives it on a grid of any resolution over
the map, as OccupancyGrid values (0..100, -1 where the map is unknown), for a nav2 costmap
filter or layer.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .windows import resample_blocked

#: metres: the heat map's blur grown with a cell's clearance (``blur_per_clearance``) stops here: a
#: free exterior's tens of metres would smear a building's heat over its car park
MAX_GROWN_BLUR = 2.0


def visits(m: OccupancyMap, polylines: list[np.ndarray], weights: np.ndarray | None = None) -> np.ndarray:
    """Return ``(H, W)`` counts: how many polylines (metres) pass through each cell, each once.

    With ``weights`` ``(len(polylines),)``, a polyline counts its weight instead of 1 (the cells
    of :func:`crossed_cells`).
    """
    h, w = m.shape
    owner, cell = crossed_cells(m, polylines)
    wk = None if weights is None else np.asarray(weights, float)[owner]
    return np.bincount(cell, weights=wk, minlength=h * w).astype(float).reshape(h, w)


def crossed_cells(m: OccupancyMap, polylines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Return the cells of ``m`` each polyline (metres) passes through: (polyline ``(K,)``, flat cell ``(K,)``).

    Flat cells are ``row * W + col``; each (polyline, cell) pair once, sorted by polyline (indices
    into ``polylines``; empty ones have none). Every segment is sampled every half cell, the
    vertices too; all polylines in one batch.
    """
    h, w = m.shape
    keep = [i for i, p in enumerate(polylines) if len(p)]
    if not keep:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    polylines = [np.asarray(polylines[i], float).reshape(-1, 2) for i in keep]
    lens = np.array([len(p) for p in polylines])
    g = m.world_to_grid(np.concatenate(polylines))  # (N, 2) cells
    pid = np.repeat(np.asarray(keep), lens)
    seg = g[1:] - g[:-1]
    inner = pid[1:] == pid[:-1]  # segments within one polyline
    n = np.where(inner, np.maximum(1, np.ceil(2 * np.linalg.norm(seg, axis=1))).astype(np.int64), 0)
    start = np.repeat(np.arange(len(seg)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(np.maximum(n, 1), n)
    pts = np.concatenate([g[start] + seg[start] * frac[:, None], g])  # the vertices themselves too
    owner = np.concatenate([pid[start], pid])
    c, r = np.floor(pts[:, 0]).astype(np.int64), np.floor(pts[:, 1]).astype(np.int64)
    ok = (c >= 0) & (c < w) & (r >= 0) & (r < h)
    keys = np.sort(owner[ok] * (h * w) + r[ok] * w + c[ok])
    # each polyline's cell once. Not np.unique: numpy 2.4's hash table takes about 40 times a sort's
    # time on these millions of keys (1 s against 0.03 s on the 2000 x 2000 benchmark map)
    keys = keys[np.r_[True, keys[1:] != keys[:-1]]] if len(keys) else keys
    return keys // (h * w), keys % (h * w)


def heat_map(m: OccupancyMap, polylines: list[np.ndarray], blur: float = 0.5,
             weights: np.ndarray | None = None) -> np.ndarray:
    """Return the blurred (weighted) visit counts of ``polylines`` on ``m`` ``(H, W)`` (``blur`` metres, sigma)."""
    return ndimage.gaussian_filter(visits(m, polylines, weights), sigma=max(blur / m.resolution, 1e-6),
                                   mode="constant")


def clearance_grid(m: OccupancyMap, resolution: float = 0.0,
                   occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> np.ndarray:
    """Return ``(h, w)`` metres from each cell of a grid over ``m`` to the nearest blocked cell (0 in those).

    The grid is :func:`grid_shape`'s (``resolution`` 0: ``m``'s own cells); a grid cell is
    blocked where any part of it is occupied, unknown or off the map (``resample_blocked``), so
    on ``m``'s own cells this is the distance transform of ``m``'s free space.
    """
    res, (h, w) = grid_shape(m, resolution)
    blocked = np.ones((h, w), bool)
    got = resample_blocked(m, res, occupied_threshold)[:h, :w]
    blocked[:got.shape[0], :got.shape[1]] = got
    return ndimage.distance_transform_edt(~blocked) * res


def prior_heat(m: OccupancyMap, polylines: list[np.ndarray], blur: float = 0.5, weights: np.ndarray | None = None,
               n_observed: int = 0, clearance_power: float = 0.0, resolution: float = 0.0,
               occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD, clearance_cap: float = 0.0,
               blur_per_clearance: float = 0.0) -> np.ndarray:
    """Return a prediction's heat map ``(h, w)`` on a grid over ``m`` (``resolution`` metres; 0: ``m``'s cells).

    ``polylines`` (metres) the prediction's samples, the last ``n_observed`` of them runs of
    observed people, with their heat-map ``weights`` (None: all 1). The model's samples' visits
    are blurred by ``blur`` metres, or, with ``blur_per_clearance`` k > 0, by ``k`` times each
    cell's clearance where that is more (at most ``MAX_GROWN_BLUR``; :func:`grown_blur`: a
    sample's lane in open space is known only relative to walls that are far away). They are
    then multiplied by :func:`clearance_grid` (at least half a cell), capped at
    ``clearance_cap`` metres (0: no cap), to ``clearance_power`` (people keep clear of walls: a
    product of the model's density and that of a geometric expert; the cap keeps a free
    exterior's tens of metres from drawing the heat out of the building) and rescaled to their
    total before; the observed runs' blurred
    visits are added as they are, so what people were seen doing is not reshaped and keeps its
    share of the mass. ``clearance_power`` and ``blur_per_clearance`` 0: the plain sum, :func:`heat_map`'s.
    """
    if not clearance_power >= 0:
        raise ValueError(f"clearance power must be a number >= 0, got {clearance_power}")
    if not clearance_cap >= 0:
        raise ValueError(f"clearance cap must be a number of metres >= 0, got {clearance_cap}")
    if not blur_per_clearance >= 0:
        raise ValueError(f"blur per clearance must be a number >= 0, got {blur_per_clearance}")
    res, (h, w) = grid_shape(m, resolution)
    grid = m if (h, w) == m.shape and res == m.resolution else OccupancyMap(np.zeros((h, w), np.int8), res,
                                                                          m.origin, m.name)
    polylines = list(polylines)
    n = len(polylines) - int(n_observed)
    if not 0 <= n <= len(polylines):
        raise ValueError(f"n_observed must be in [0, {len(polylines)}], got {n_observed}")
    weights = None if weights is None else np.asarray(weights, float)
    clear = clearance_grid(m, res, occupied_threshold) if clearance_power > 0 or blur_per_clearance > 0 else None
    if blur_per_clearance > 0:
        heat = grown_blur(visits(grid, polylines[:n], None if weights is None else weights[:n]), clear, blur,
                          blur_per_clearance, res)
    else:
        heat = heat_map(grid, polylines[:n], blur, None if weights is None else weights[:n])
    if clearance_power > 0 and heat.any():
        # a cell any part of which is blocked counts half a cell: people walk in the rest of it (a coarse
        # cell that a thin wall crosses keeps its density); on the map's own cells those are its walls
        clear = np.maximum(clear, 0.5 * res)
        shaped = heat * (np.minimum(clear, clearance_cap) if clearance_cap > 0 else clear) ** clearance_power
        total = shaped.sum()
        if total > 0:  # else every sample lies where nothing is clear: kept as it is
            heat = shaped * (heat.sum() / total)
    if n < len(polylines):
        heat = heat + heat_map(grid, polylines[n:], blur, None if weights is None else weights[n:])
    return heat


def grown_blur(counts: np.ndarray, clear: np.ndarray, blur: float, per_clearance: float, res: float,
               max_blur: float = MAX_GROWN_BLUR) -> np.ndarray:
    """Return ``counts`` ``(h, w)`` blurred at each cell by ``max(blur, per_clearance x clear)`` metres (sigma).

    ``clear`` ``(h, w)`` metres, each cell's clearance; the blur stops growing at ``max_blur``
    (never under ``blur``). A balloon estimator: the Gaussian blur at each cell is its own,
    interpolated in log sigma between blurs of the whole grid at ``blur`` x 1, 2, 4, ... and the
    top one (a few ``gaussian_filter`` passes, not one per cell; two grids held at a time). Where
    the grown blur is ``blur`` (near walls), the cells are :func:`heat_map`'s to rounding. ``res``
    metres per cell.
    """
    top = max(blur, min(max_blur, per_clearance * float(clear.max()) if clear.size else 0.0))
    if not (blur > 0 and top > blur):
        return ndimage.gaussian_filter(counts, sigma=max(blur / res, 1e-6), mode="constant")
    n = 1 + math.ceil(math.log2(top / blur) - 1e-9)
    levels = np.minimum(blur * 2.0 ** np.arange(n), top)  # blur, 2 blur, ..., top
    want = np.clip(per_clearance * clear, blur, top)
    pos = np.interp(np.log(want), np.log(levels), np.arange(n, dtype=float))  # (h, w) place among the levels
    lo = np.minimum(np.floor(pos).astype(np.intp), n - 2)
    t = pos - lo
    out = np.empty(counts.shape)
    below = ndimage.gaussian_filter(counts, sigma=levels[0] / res, mode="constant")
    for i in range(n - 1):  # two blurred grids at a time, not all n: a big map's heat map at its own cells
        above = ndimage.gaussian_filter(counts, sigma=levels[i + 1] / res, mode="constant")
        here = lo == i
        out[here] = (1.0 - t[here]) * below[here] + t[here] * above[here]
        below = above
    return out


def grid_shape(m: OccupancyMap, resolution: float = 0.0) -> tuple[float, tuple[int, int]]:
    """Return the resolution (metres; 0: ``m``'s own) and ``(h, w)`` of a grid over ``m`` on its origin."""
    res = float(resolution) or m.resolution
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"heat map resolution must be a positive number of metres, got {resolution}")
    hs, ws = m.shape
    return res, (max(1, math.ceil(hs * m.resolution / res - 1e-9)), max(1, math.ceil(ws * m.resolution / res - 1e-9)))


def no_prior_grid(m: OccupancyMap, resolution: float = 0.0) -> tuple[np.ndarray, float]:
    """Return :func:`density_grid`'s grid for a map with no prior at all: -1 (no information) everywhere."""
    res, shape = grid_shape(m, resolution)
    return np.full(shape, -1, np.int8), res


def density_grid(m: OccupancyMap, polylines: list[np.ndarray], resolution: float = 0.0, blur: float = 0.5,
                 weights: np.ndarray | None = None, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD,
                 n_observed: int = 0, clearance_power: float = 0.0, clearance_cap: float = 0.0,
                 blur_per_clearance: float = 0.0) -> tuple[np.ndarray, float]:
    """Return a prior's density of people as OccupancyGrid values, and the grid's resolution.

    The grid has ``m``'s origin and axes and cells of ``resolution`` metres (0: ``m``'s own);
    values ``(h, w)`` int8: 0..100, :func:`prior_heat` (``n_observed``, ``clearance_*``, ``blur_per_clearance``) scaled
    so the densest cell is 100, and at least 1 wherever it is above 0, so a cell that any path's blur reaches is never
    read as no people (0: none within the blur's reach; all 0 without paths); -1 where ``m`` is
    unknown at the cell's centre; 0 in walls, so the blur puts no people there: where ``m`` is
    occupied (value >= ``occupied_threshold``) at the cell's centre and at the centre of every cell
    of ``m`` that lies in it (a coarse cell that a thin wall crosses keeps its density: people walk
    in the rest of it).
    """
    res, (h, w) = grid_shape(m, resolution)
    hs, ws = m.shape
    heat = prior_heat(m, polylines, blur, weights, n_observed, clearance_power, res, occupied_threshold,
                      clearance_cap, blur_per_clearance)
    # the source cell under each heat cell's centre decides what is a wall and what is unknown
    rr, cc = np.mgrid[0:h, 0:w]
    src = ((np.stack([cc, rr], -1) + 0.5) * (res / m.resolution)).astype(np.intp)
    col, row = np.minimum(src[..., 0], ws - 1), np.minimum(src[..., 1], hs - 1)
    under = m.data[row, col]
    heat[(under >= occupied_threshold) & (_open_centres(m, h, w, res, occupied_threshold) == 0)] = 0.0
    peak = heat.max()
    data = np.where(heat > 0, np.maximum(1.0, np.rint(100.0 * heat / peak)), 0.0).astype(np.int8) if peak > 0 \
        else np.zeros((h, w), np.int8)
    data[under < 0] = -1
    return data, res


def _open_centres(m: OccupancyMap, h: int, w: int, res: float, occupied_threshold: int) -> np.ndarray:
    """Return ``(h, w)``: how many cells of ``m`` that are not occupied have their centre in each grid cell.

    The grid has ``m``'s origin and cells of ``res`` metres; sums by row and column blocks
    (``np.add.reduceat``), so a map of 25 million cells costs one pass.
    """
    hs, ws = m.shape
    open_ = (m.data < occupied_threshold).astype(np.int32)  # free or unknown
    out = np.zeros((h, w), np.int64)
    rows = np.minimum(((np.arange(hs) + 0.5) * (m.resolution / res)).astype(np.intp), h - 1)
    cols = np.minimum(((np.arange(ws) + 0.5) * (m.resolution / res)).astype(np.intp), w - 1)
    r0 = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])  # each block's first map row
    c0 = np.flatnonzero(np.r_[True, cols[1:] != cols[:-1]])
    by_row = np.add.reduceat(open_, r0, axis=0)  # (distinct grid rows, ws)
    out[np.ix_(rows[r0], cols[c0])] = np.add.reduceat(by_row, c0, axis=1)
    return out
