"""Hausdorff similarity features (OCTNet's phi) via Euclidean distance transforms.

A binary map is the set of its occupied cell centres. For sets A, B the one-sided Hausdorff
distance is ``max_{a in A} dist(a, B)``, i.e. the maximum of B's distance transform over A's cells:
no pairwise point loops. ``delta_H = (h(A,B) + h(B,A)) / 2`` and ``S_H = exp(-delta_H^2 / (2 l_H))``.
Distances are in cells.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

DEFAULT_LENGTH_SCALE = 50.0  # l_H, cells^2, as in the paper


def distance_transforms(occupied: np.ndarray) -> np.ndarray:
    """Compute Euclidean distance transforms of occupied grids.

    ``(N, H, W)`` bool occupied grids -> ``(N, H, W)`` float32 distance (cells) from every cell to
    the nearest occupied cell of the same grid. A grid with no occupied cell gets +inf everywhere.
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim == 2:
        occ = occ[None]
    out = np.empty(occ.shape, dtype=np.float32)
    for i, g in enumerate(occ):  # scipy's EDT is per grid; this loop is O(N) C calls, not per pixel
        out[i] = ndimage.distance_transform_edt(~g) if g.any() else np.inf
    return out


def squared_cells(dt: np.ndarray, diag: float) -> np.ndarray:
    """Euclidean distance transforms (cells; +inf for an empty grid) -> their squares, whole numbers.

    Squared distances between cell centres are integers: stored as uint16 (uint32 for grids whose
    squared diagonal passes 65,535), half the bytes of the float32 distances, and exact (the
    distances come back to the bit as ``sqrt`` of them in float64, cast to float32, as scipy's
    are). Clipped to the squared ``diag`` (the empty grid's +inf).
    """
    top = int(round(diag * diag))
    sq = np.rint(np.square(np.minimum(dt.astype(np.float64), diag)))
    return sq.astype(np.uint16 if top <= np.iinfo(np.uint16).max else np.uint32)


def _root(sq: np.ndarray) -> np.ndarray:
    """Squared distances (whole numbers) -> the distances, float32, as scipy's distance transform gives them."""
    return np.sqrt(sq.astype(np.float64)).astype(np.float32)


@dataclass(frozen=True)
class ReferenceCells:
    """The reference grids laid out for gathers (built once per reference set, reused per query).

    ``sq_by_cell`` ``(H*W, N)``: the references' squared distance transforms
    (:func:`squared_cells`), cell-major, so that a query's occupied cells gather whole rows;
    ``cells`` ``(C,)`` the flat indices of every occupied reference cell, reference by reference;
    ``starts`` ``(N,)`` where each reference's run begins; ``empty`` ``(N,)`` bool, the
    references with no occupied cell.
    """

    sq_by_cell: np.ndarray
    cells: np.ndarray
    starts: np.ndarray
    empty: np.ndarray

    @classmethod
    def of(cls, ref_occ: np.ndarray, ref_dt: np.ndarray) -> "ReferenceCells":
        """``(N, H, W)`` bool occupied grids and their ``(N, H, W)`` distance transforms."""
        n, h, w = ref_occ.shape
        flat = ref_occ.reshape(n, -1)
        counts = flat.sum(axis=1)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
        cells = (np.flatnonzero(flat) % flat.shape[1]).astype(np.intp)
        if len(cells) == 0:  # no reference has an occupied cell: reduceat needs one element
            cells = np.zeros(1, np.intp)
        starts = np.minimum(starts, len(cells) - 1)  # empty references at the end (overridden anyway)
        sq = squared_cells(ref_dt.reshape(n, -1), float(np.hypot(h, w)))
        return cls(np.ascontiguousarray(sq.T), cells, starts, counts == 0)


def hausdorff_matrix(query_occ: np.ndarray, query_dt: np.ndarray,
                     ref_occ: np.ndarray, ref_dt: np.ndarray,
                     reference_cells: ReferenceCells | None = None) -> np.ndarray:
    """Compute symmetrised Hausdorff distances between query and reference grids.

    Symmetrised (mean of the two one-sided) Hausdorff distances ``(K, N)`` between K query grids and
    N reference grids, all ``(H, W)`` of one shape, cells. Distance to an empty map is the grid's
    diagonal (the largest possible), 0 between two empty maps. The distance transforms are
    Euclidean ones of the grids (:func:`distance_transforms`).

    One-sided ``h(Q -> R) = max over Q's occupied cells of R's distance transform``. Per query
    grid, vectorised over the references by gathers, on squared distances (whole numbers, exact,
    half the bytes: :func:`squared_cells`): the references' at the query's occupied cells give
    ``h(Q -> R)``; the query's at every occupied reference cell, maxima taken per reference
    (``np.maximum.reduceat``), give ``h(R -> Q)``. Memory per query: its occupied cells x N.
    ``reference_cells``: the references laid out for this (:class:`ReferenceCells`), built here
    when not given. (Masked products over whole (query, reference, cell) blocks of float32
    distances, the earlier way, give the same figures 1.6-2.8x slower: ``bench/bench_core.py``.)
    """
    k, n = query_occ.shape[0], ref_occ.shape[0]
    h, w = query_occ.shape[1:]
    diag = float(np.hypot(h, w))
    qsq = squared_cells(query_dt.reshape(k, -1), diag)  # empty maps' inf -> diag^2
    rc = reference_cells if reference_cells is not None else ReferenceCells.of(ref_occ, ref_dt)
    out = np.empty((k, n), dtype=np.float64)
    for i in range(k):  # K C-level gathers, each over all N references
        occ = np.flatnonzero(query_occ[i].reshape(-1))
        q_to_r = _root(rc.sq_by_cell[occ].max(axis=0)) if len(occ) else np.zeros(n, np.float32)
        r_to_q = _root(np.maximum.reduceat(qsq[i][rc.cells], rc.starts))  # at each reference's farthest cell
        out[i] = 0.5 * (q_to_r + r_to_q)
    q_empty = ~query_occ.reshape(k, -1).any(axis=1)[:, None]
    out = np.where(q_empty | rc.empty[None, :], np.float32(diag), out)
    return np.where(q_empty & rc.empty[None, :], 0.0, out)


def similarity(delta: np.ndarray, length_scale: float = DEFAULT_LENGTH_SCALE) -> np.ndarray:
    """``S_H = exp(-delta^2 / (2 l_H))`` elementwise."""
    return np.exp(-np.square(delta) / (2.0 * length_scale))


class HausdorffEncoder:
    """Encodes binary maps as their S_H similarities to a fixed set of reference maps.

    Reference distance transforms are computed once; :meth:`encode` is batched over query maps.
    """

    def __init__(self, reference_occupied: np.ndarray, length_scale: float = DEFAULT_LENGTH_SCALE):
        ref = np.asarray(reference_occupied, dtype=bool)
        if ref.ndim != 3 or ref.shape[0] < 1:
            raise ValueError(f"reference maps must be (N, H, W) with N >= 1, got {ref.shape}")
        self.reference = ref
        self.length_scale = float(length_scale)
        self._ref_dt = distance_transforms(ref)

    @property
    def shape(self) -> tuple[int, int]:
        return self.reference.shape[1:]  # type: ignore[return-value]

    @functools.cached_property
    def _reference_cells(self) -> ReferenceCells:
        """The references laid out for the gathers (built on first use, kept: as large as their distance transforms)."""
        return ReferenceCells.of(self.reference, self._ref_dt)

    def distances(self, occupied: np.ndarray) -> np.ndarray:
        """``(K, H, W)`` or ``(H, W)`` bool -> ``(K, N)`` symmetrised Hausdorff distances, cells."""
        q = np.asarray(occupied, dtype=bool)
        if q.ndim == 2:
            q = q[None]
        if q.shape[1:] != self.shape:
            raise ValueError(f"query maps are {q.shape[1]}x{q.shape[2]} cells; the reference maps are "
                             f"{self.shape[0]}x{self.shape[1]}")
        return hausdorff_matrix(q, distance_transforms(q), self.reference, self._ref_dt, self._reference_cells)

    def encode(self, occupied: np.ndarray) -> np.ndarray:
        """``(K, H, W)`` or ``(H, W)`` bool -> ``(K, N)`` float32 features phi."""
        return similarity(self.distances(occupied), self.length_scale).astype(np.float32)
