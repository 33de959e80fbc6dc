"""From a real map to model-sized windows and back.

A map of any size, resolution and origin is resampled conservatively to the model's cell size (a
model cell is blocked if any part of it covers a blocked, unknown or out-of-map source cell),
covered by overlapping square windows of the model's size (stride in model cells; a map smaller
than a window is padded as blocked), and trajectories sampled in a window's cells are mapped back
to metres in the map frame (origin position and yaw honoured, REP 103).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap

#: metres per model cell by default: a 40-cell window is 10 m, a one-cell corridor of the training
#: maps a quarter metre. People are people-sized in every building, so this does not depend on the
#: map (a scale matched to the map's clearance, ``model_cell_size 0``, fails on free exteriors:
#: a mall's free car park made it 3.4 m).
DEFAULT_CELL_SIZE = 0.25


def resample_blocked(m: OccupancyMap, cell_size: float,
                     occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD, unknown: bool = True,
                     outside: bool = True, before: tuple[int, int] = (0, 0)) -> np.ndarray:
    """Resample a map's blocked cells conservatively to another cell size.

    ``(h, w)`` bool blocked grid at ``cell_size`` metres per cell, same origin and axes as ``m``:
    True where any part of the cell is blocked or unknown in ``m`` or lies outside it
    (``unknown`` False: unknown cells count as free, occupied ones and the outside still block;
    ``outside`` False: the part of the last row and column beyond the map does not block).
    ``before`` (rows, cols): the grid starts this many of ``m``'s cells before its first row and
    column (outside the map, as ``outside`` says): its origin is ``m``'s moved back by them.
    """
    if not (math.isfinite(cell_size) and cell_size > 0):
        raise ValueError(f"cell size must be a positive number of metres, got {cell_size}")
    f = cell_size / m.resolution  # source cells per model cell
    blocked = m.blocked(occupied_threshold) if unknown else m.occupied(occupied_threshold)
    if any(before):
        blocked = np.pad(blocked, ((int(before[0]), 0), (int(before[1]), 0)), constant_values=outside)
    hs, ws = blocked.shape
    h, w = max(1, math.ceil(hs / f - 1e-6)), max(1, math.ceil(ws / f - 1e-6))
    k = round(f)
    if k >= 1 and abs(f - k) <= 1e-6 * max(1.0, f):  # a whole number of source cells per model cell
        return _blockwise_any(blocked, k, h, w, outside)
    return _summed_area_any(blocked, f, h, w, outside)


def _blockwise_any(blocked: np.ndarray, k: int, h: int, w: int, outside: bool = True) -> np.ndarray:
    """Return ``(h, w)``: any blocked cell in each k x k block (beyond the map counts as ``outside``)."""
    hs, ws = blocked.shape
    padded = np.full((h * k, w * k), outside, dtype=bool)
    padded[:hs, :ws] = blocked[:h * k, :w * k]
    return padded.reshape(h, k, w, k).any(axis=(1, 3))


def _summed_area_any(blocked: np.ndarray, f: float, h: int, w: int, outside: bool = True) -> np.ndarray:
    """Return ``(h, w)``: any blocked source cell under each cell of ``f`` source cells (any f; outside: as given)."""
    hs, ws = blocked.shape
    # summed-area table: blocked count of any source rectangle in O(1), vectorised over all cells
    sat = np.zeros((hs + 1, ws + 1), dtype=np.int32)  # counts < 2**31 up to max_cells
    np.cumsum(blocked, axis=0, dtype=np.int32, out=sat[1:, 1:])
    np.cumsum(sat[1:, 1:], axis=1, out=sat[1:, 1:])
    # cell edges in source cells; a relative tolerance keeps an edge that falls on a source edge
    # (0.3 m over 0.05 m cells, with either value rounded through float32) from spilling over it
    def lo(x: np.ndarray) -> np.ndarray:
        return np.floor(x + 1e-6 * np.maximum(1.0, x)).astype(np.intp)

    def hi(x: np.ndarray) -> np.ndarray:
        return np.ceil(x - 1e-6 * np.maximum(1.0, x)).astype(np.intp)

    r0, r1 = lo(np.arange(h) * f), hi(np.arange(1, h + 1) * f)
    c0, c1 = lo(np.arange(w) * f), hi(np.arange(1, w + 1) * f)
    outside_r = r1 > hs
    outside_c = c1 > ws
    r1c, c1c = np.minimum(r1, hs), np.minimum(c1, ws)
    count = sat[r1c][:, c1c] - sat[r0][:, c1c] - sat[r1c][:, c0] + sat[r0][:, c0]
    return (count > 0) | (outside & (outside_r[:, None] | outside_c[None, :]))


def median_clearance(blocked: np.ndarray) -> float:
    """Return the median clearance of free cells.

    Median over the free cells of a blocked grid ``(..., H, W)`` bool of the Euclidean distance
    to the nearest blocked cell, in cells (each grid separately, then the median of all); NaN if
    nothing is free.
    """
    grids = blocked.reshape(-1, *blocked.shape[-2:])
    d = [ndimage.distance_transform_edt(~g)[~g] for g in grids]
    d = np.concatenate(d) if d else np.zeros(0)
    return float(np.median(d)) if len(d) else float("nan")


def matched_cell_size(m: OccupancyMap, reference_clearance: float,
                      occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> float:
    """Return the cell size matched to the model's training maps.

    Metres per model cell that give ``m``'s free space the median clearance (cells) of the
    model's reference maps: a map's corridors then look as wide to the model as the ones it
    learned from, whatever the map's resolution. Never finer than the map's own cells; quantised
    to 1 cm so that a growing SLAM map keeps its scale. Maps over a million cells are measured on
    every f-th row and column (f = ceil(sqrt(cells / 1e6))).
    """
    blocked = m.blocked(occupied_threshold)
    f = max(1, math.ceil(math.sqrt(blocked.size / 1e6)))  # a statistic: a subsample of large maps does
    c = median_clearance(blocked[::f, ::f]) * m.resolution * f  # metres
    if not math.isfinite(c) or not reference_clearance > 0:
        raise ValueError("no free cell to measure clearance on")
    return max(m.resolution, round(c / reference_clearance, 2))


@dataclass(frozen=True)
class Windows:
    """Model-sized windows over a resampled map.

    Attributes:
        blocked: ``(K, S, S)`` bool, the windows' blocked cells (padding blocked).
        offsets: ``(K, 2)`` int, (col, row) of each window's corner in the resampled grid.
        cell_size: metres per model cell.
    """

    blocked: np.ndarray
    offsets: np.ndarray
    cell_size: float


def tile(blocked: np.ndarray, size: int, stride: int, min_free_fraction: float = 0.05,
         cell_size: float = 1.0, anchor: tuple[int, int] | None = None) -> Windows:
    """Cover a blocked grid with model-sized windows.

    Cover the free cells of a blocked grid ``(h, w)`` with ``size``-cell windows every ``stride``
    cells, from the first row and column with a free cell (the last window is aligned with the
    far edge of the free cells, so every free cell is covered; a free extent smaller than a window
    gets one window centred on it); pad a smaller grid as blocked; keep the windows whose free
    fraction is at least ``min_free_fraction``.

    ``anchor`` (col, row): the grid's first cell's place in a lattice fixed in the map's frame
    (whole cells). Along each axis the first and last windows are flush with the free cells'
    extent, as without it, and those between start where that lattice's column and row are
    multiples of ``stride``: a map that grows (SLAM) keeps its inner windows where they were, and
    only those at the side that grew move. A free extent smaller than a window gets one window,
    placed as without an anchor; beyond the grid is blocked, and offsets may be negative.
    """
    if size < 1 or stride < 1:
        raise ValueError("window size and stride must be >= 1")
    grid = _padded(blocked, size)
    ph, pw = grid.shape

    def starts(n: int, free: np.ndarray) -> np.ndarray:
        """Window starts along one axis of n cells, covering the free cells' extent ``free`` (bool, (n,))."""
        idx = np.flatnonzero(free)
        lo, hi = (int(idx[0]), int(idx[-1]) + 1) if len(idx) else (0, n)
        if hi - lo <= size:  # one window, centred on the free extent
            return np.array([min(max(lo - (size - (hi - lo)) // 2, 0), n - size)])
        s = list(range(lo, hi - size + 1, stride))
        if s[-1] != hi - size:
            s.append(hi - size)
        return np.clip(np.array(s), 0, n - size)

    def anchored(n: int, free: np.ndarray, at: int) -> np.ndarray:
        """Window starts covering ``free``: flush with its extent at both ends, on the lattice in between.

        ``at``: cell 0's place on the lattice. The windows between the two flush ones start on
        every multiple of ``stride`` of the lattice after the first and before the last (as
        without an anchor, one may start a few cells from a flush one).
        """
        idx = np.flatnonzero(free)
        lo, hi = (int(idx[0]), int(idx[-1]) + 1) if len(idx) else (0, n)
        if hi - lo <= size:  # one window, placed as without an anchor (it moves as the extent grows)
            return np.array([min(max(lo - (size - (hi - lo)) // 2, 0), max(n, size) - size)])
        first = lo + 1 + (-at - lo - 1) % stride  # the first multiple after lo
        return np.concatenate([[lo], np.arange(first, hi - size, stride), [hi - size]])

    if anchor is None:
        rows, cols = starts(ph, (~grid).any(axis=1)), starts(pw, (~grid).any(axis=0))
    else:
        rows = anchored(blocked.shape[0], (~blocked).any(axis=1), int(anchor[1]))
        cols = anchored(blocked.shape[1], (~blocked).any(axis=0), int(anchor[0]))
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    offsets = np.stack([cc.ravel(), rr.ravel()], axis=1)
    views = _cut_around(blocked, offsets, size, True) if anchor is not None else _cut(grid, offsets, size)
    free = 1.0 - views.reshape(len(views), -1).mean(axis=1)
    keep = free >= min_free_fraction
    return Windows(views[keep].copy(), offsets[keep], float(cell_size))


def _padded(blocked: np.ndarray, size: int, pad: bool = True) -> np.ndarray:
    """Return a blocked grid ``(h, w)`` padded with ``pad`` to at least ``size`` x ``size`` cells (far side)."""
    h, w = blocked.shape
    grid = np.full((max(h, size), max(w, size)), pad, dtype=bool)
    grid[:h, :w] = blocked
    return grid


def _cut_around(grid: np.ndarray, offsets: np.ndarray, size: int, pad: bool) -> np.ndarray:
    """As :func:`_cut`, the windows anywhere (offsets negative, or reaching past the grid): beyond it is ``pad``."""
    h, w = grid.shape
    before = np.maximum(0, -offsets.min(axis=0))  # (col, row)
    after = np.maximum(0, offsets.max(axis=0) + size - (w, h))
    if not (before.any() or after.any()):
        return _cut(grid, offsets, size)
    padded = np.pad(grid, ((before[1], after[1]), (before[0], after[0])), constant_values=pad)
    return _cut(padded, offsets + before, size)


def _cut(grid: np.ndarray, offsets: np.ndarray, size: int) -> np.ndarray:
    """Return the ``(K, size, size)`` views of ``grid`` at ``offsets`` ``(K, 2)`` (col, row), gathered at once."""
    from numpy.lib.stride_tricks import sliding_window_view

    return sliding_window_view(grid, (size, size))[offsets[:, 1], offsets[:, 0]]


def inflate(blocked: np.ndarray, radius: float, border: bool = True) -> np.ndarray:
    """Return a blocked grid ``(H, W)`` bool with every cell within ``radius`` cells of a blocked one blocked too.

    Within: centre to centre (a disk), so a radius below one cell changes nothing; beyond the
    grid counts as blocked (``border`` false: as free). nav2's inflation, as a hard limit: a
    person is not a point.
    """
    if radius < 1:
        return blocked
    return ndimage.binary_dilation(blocked, disc(radius), border_value=int(border))


def disc(radius: float) -> np.ndarray:
    """Return ``(2r + 1, 2r + 1)`` bool, r = floor(radius): the cells within ``radius`` cells of the centre one.

    Centre to centre; a radius below one cell is the centre alone.
    """
    r = max(0, int(math.floor(radius)))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return xx ** 2 + yy ** 2 <= max(radius, 0.0) ** 2


def windows_like(grid: np.ndarray, windows: Windows, pad: bool = True) -> np.ndarray:
    """Return ``(K, S, S)`` bool: another blocked grid ``(h, w)`` cut into the same windows as ``windows``.

    The grid has the same cells as the one ``windows`` was cut from; padded as :func:`tile` pads
    (beyond the grid blocked), or with ``pad``.
    """
    size = windows.blocked.shape[-1]
    if len(windows.offsets) == 0:
        return windows.blocked.copy() if pad else np.zeros_like(windows.blocked)
    return _cut_around(grid, windows.offsets, size, pad).copy()  # anchored windows may start before the grid


def free_shares(windows: Windows) -> np.ndarray:
    """Return ``(K,)``: each window's share of the free cells, a cell in n windows counting 1/n in each.

    They sum to the number of free cells covered (``windows.blocked`` with its ``offsets``): the
    windows' shares of the walkable area, overlaps counted once.
    """
    k, size = len(windows.offsets), windows.blocked.shape[-1]
    if k == 0:
        return np.zeros(0)
    cols, rows = (windows.offsets - windows.offsets.min(axis=0)).T  # anchored windows' offsets may be negative
    h, w = int(rows.max()) + size, int(cols.max()) + size
    cover = np.zeros((h + 1, w + 1), np.int32)  # windows over each cell, by a 2-D difference array
    np.add.at(cover, (rows, cols), 1)
    np.add.at(cover, (rows + size, cols), -1)
    np.add.at(cover, (rows, cols + size), -1)
    np.add.at(cover, (rows + size, cols + size), 1)
    cover = cover.cumsum(axis=0).cumsum(axis=1)[:h, :w]
    rr = rows[:, None, None] + np.arange(size)[None, :, None]
    cc = cols[:, None, None] + np.arange(size)[None, None, :]
    return ((~windows.blocked) / np.maximum(cover[rr, cc], 1)).sum(axis=(1, 2))


def windows_for_map(m: OccupancyMap, cell_size: float, size: int, stride: int,
                    min_free_fraction: float = 0.05,
                    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> Windows:
    """Resample ``m`` to ``cell_size`` and tile it (see :func:`resample_blocked`, :func:`tile`)."""
    return tile(resample_blocked(m, cell_size, occupied_threshold), size, stride, min_free_fraction, cell_size)


def window_to_world(m: OccupancyMap, windows: Windows, index: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Convert window cells to metres in the map frame.

    Points ``(..., 2)`` in the cells of window ``index`` (broadcast with points' leading shape)
    -> metres in ``m``'s map frame.
    """
    off = windows.offsets[index].astype(np.float64)
    model_cells = points + off[..., None, :] if points.ndim == off.ndim + 1 else points + off
    return m.grid_to_world(model_cells * (windows.cell_size / m.resolution))
