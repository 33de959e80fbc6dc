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
TABLE_BATCH = 128  # query grids whose row tables are built at once (2.5 MB of uint16 for 40 x 40 grids)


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


def row_maxima(sq: np.ndarray, h: int, w: int) -> np.ndarray:
    """Per-row sparse tables of maxima: ``(..., H*W)`` values of ``(H, W)`` grids -> ``(L, ..., H*W)``.

    Level l at a cell holds the largest value of the 2**l cells starting there along its row
    (fewer at the row's end), L = floor(log2 W) + 1; level 0 is the grid itself. The largest value
    over any run of n cells of a row is then the larger of two entries of level floor(log2 n)
    (:func:`run_lookups`): exact, as a maximum over overlapping halves is.
    """
    levels = [np.asarray(sq).reshape(*np.shape(sq)[:-1], h, w)]
    for lv in range(1, int(w).bit_length()):
        prev, step = levels[-1], 1 << (lv - 1)
        nxt = prev.copy()
        np.maximum(prev[..., :w - step], prev[..., step:], out=nxt[..., :w - step])
        levels.append(nxt)
    return np.stack(levels).reshape(len(levels), *np.shape(sq))


def row_runs(occupied: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Find the runs of True along the rows: flat (first cell, one past the last) of each.

    ``(H*W,)`` bool, rows of ``w`` cells; ``(K, H*W)`` grids give the runs of all of them, grid by
    grid, with flat indices into ``(K * H*W,)``.
    """
    g = np.zeros((occupied.size // w, w + 2), np.int8)
    g[:, 1:-1] = occupied.reshape(-1, w)
    d = np.diff(g, axis=1)
    rs, cs = np.nonzero(d == 1)
    re, ce = np.nonzero(d == -1)  # row-major, so the i-th end closes the i-th start
    return rs * w + cs, re * w + ce


def run_lookups(first: np.ndarray, end: np.ndarray, hw: int) -> np.ndarray:
    """Return where to read the maximum over row runs ``[first, end)`` in a :func:`row_maxima` table.

    ``(2 * runs,)`` entries of the table flattened ``(L * H*W,)``: each run's two overlapping halves,
    run by run (so the runs of one grid among many stay one slice).
    """
    level = (np.frexp((end - first).astype(np.float64))[1] - 1).astype(np.intp)  # floor(log2 n), exact
    return np.stack([level * hw + first, level * hw + end - (np.intp(1) << level)], axis=1).reshape(-1)


def grid_run_lookups(flat_occ: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Row runs of K grids ``(K, H*W)`` bool, rows of ``w`` cells, as :func:`run_lookups` of each grid's own table.

    Returns the lookups ``(2 * runs,)``, grid by grid, and ``(K + 1,)`` bounds: grid i's are
    ``lookups[bounds[i]:bounds[i + 1]]``.
    """
    k, hw = flat_occ.shape
    first, end = row_runs(flat_occ, w)  # flat indices into (K * H*W,), grid by grid
    grid = first // hw
    return run_lookups(first - grid * hw, end - grid * hw, hw), 2 * np.searchsorted(first, np.arange(k + 1) * hw)


@dataclass(frozen=True)
class ReferenceCells:
    """The reference grids laid out for gathers (built once per reference set, reused per query).

    ``sq_by_cell`` ``(H*W, N)``: the references' squared distance transforms
    (:func:`squared_cells`), cell-major, so that a query's occupied cells gather whole rows;
    ``row_max`` ``(L * H*W, N)``: their per-row sparse tables of maxima (:func:`row_maxima`), the
    same layout (level-major; level 0 is ``sq_by_cell``), so that a query's row runs of occupied
    cells gather two rows each; ``cells`` ``(C,)`` the flat indices of every occupied reference
    cell, reference by reference; ``starts`` where the run of each reference *with* an occupied
    cell begins (strictly rising, so that ``np.maximum.reduceat`` gives exactly each run's
    maximum); ``empty`` ``(N,)`` bool, the references with no occupied cell; ``lookups`` and
    ``lookup_starts`` the same for the references' row runs (:func:`run_lookups`): where in a
    query's own table, and from where each reference's entries begin.
    """

    sq_by_cell: np.ndarray
    cells: np.ndarray
    starts: np.ndarray
    empty: np.ndarray
    row_max: np.ndarray
    lookups: np.ndarray
    lookup_starts: np.ndarray

    @classmethod
    def of(cls, ref_occ: np.ndarray, ref_dt: np.ndarray) -> "ReferenceCells":
        """``(N, H, W)`` bool occupied grids and their ``(N, H, W)`` distance transforms."""
        n, h, w = ref_occ.shape
        flat = ref_occ.reshape(n, -1)
        counts = flat.sum(axis=1)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)[counts > 0]
        cells = (np.flatnonzero(flat) % flat.shape[1]).astype(np.intp)
        sq = squared_cells(ref_dt.reshape(n, -1), float(np.hypot(h, w)))
        row_max = np.ascontiguousarray(row_maxima(sq, h, w).transpose(0, 2, 1)).reshape(-1, n)  # (L*HW, N)
        lookups, bounds = grid_run_lookups(flat[counts > 0], w)  # every reference with a cell has a run
        return cls(row_max[:h * w], cells, starts, counts == 0, row_max, lookups, bounds[:-1])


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
    half the bytes: :func:`squared_cells`). Occupied cells come in runs along the rows (walls), and
    the maximum over a run is the larger of two entries of a per-row sparse table
    (:func:`row_maxima`): the references' tables at the ends of the query's runs give ``h(Q -> R)``;
    the query's table at the ends of every reference's runs, maxima taken per reference
    (``np.maximum.reduceat``), give ``h(R -> Q)``: two gathers per run instead of one per cell,
    the same figures to the bit. Where runs are short (scattered cells), a side gathers at the
    cells themselves, level 0 of the tables: the references' where their run ends are not under
    half their cells, a query's where its run ends are not under two thirds of its cells (the
    higher levels lie outside the cache more often). The queries' runs and their tables are found
    in batches (``TABLE_BATCH`` tables at once). Memory per query: its runs (or cells) x N.
    ``reference_cells``: the references laid out for this (:class:`ReferenceCells`), built here
    when not given. (Masked products over whole (query, reference, cell) blocks of float32
    distances, the first way, and one gather per occupied cell, the second, give the same figures;
    ``bench/bench_core.py`` times all three.)
    """
    k, n = query_occ.shape[0], ref_occ.shape[0]
    h, w = query_occ.shape[1:]
    diag = float(np.hypot(h, w))
    qsq = squared_cells(query_dt.reshape(k, -1), diag)  # empty maps' inf -> diag^2
    rc = reference_cells if reference_cells is not None else ReferenceCells.of(ref_occ, ref_dt)
    out = np.empty((k, n), dtype=np.float64)
    flat_occ = query_occ.reshape(k, -1)
    by_runs = 2 * len(rc.lookups) < len(rc.cells)  # wall-like references: run ends well fewer than cells
    looks, bounds = grid_run_lookups(flat_occ, w)  # every query's runs at once, each query's one slice
    n_occ = flat_occ.sum(axis=1)
    for i in range(k):  # K C-level gathers, each over all N references
        a, b = bounds[i], bounds[i + 1]
        at = looks[a:b] if 1.5 * (b - a) < n_occ[i] else np.flatnonzero(flat_occ[i])  # short runs: the cells
        q_to_r = _root(rc.row_max[at].max(axis=0)) if len(at) else np.zeros(n, np.float32)
        r_to_q = np.zeros(n, np.float32)  # empty references: overridden below
        if len(rc.starts):  # at each reference's farthest cell
            if by_runs:
                if i % TABLE_BATCH == 0:  # the queries' own tables, a batch at a time: (batch, L * H*W)
                    tables = np.ascontiguousarray(np.moveaxis(row_maxima(qsq[i:i + TABLE_BATCH], h, w), 0, 1))
                    tables = tables.reshape(len(tables), -1)
                table = tables[i % TABLE_BATCH]
                r_to_q[~rc.empty] = _root(np.maximum.reduceat(table[rc.lookups], rc.lookup_starts))
            else:
                r_to_q[~rc.empty] = _root(np.maximum.reduceat(qsq[i][rc.cells], rc.starts))
        out[i] = 0.5 * (q_to_r + r_to_q)
    q_empty = (n_occ == 0)[:, None]
    out = np.where(q_empty | rc.empty[None, :], np.float32(diag), out)
    return np.where(q_empty & rc.empty[None, :], 0.0, out)


def feature_blocks(regions: int) -> int:
    """How many blocks of N features phi has with ``regions`` per side: 1 (the whole window), or 1 + R^2."""
    return 1 if regions == 1 else 1 + regions ** 2


def region_labels(shape: tuple[int, int], regions: int) -> np.ndarray:
    """``(H*W,)`` int: the block of a ``regions`` x ``regions`` partition of an ``(H, W)`` grid each cell lies in.

    Blocks are numbered row-major (``row_block * regions + col_block``); cell-major flat order.
    """
    h, w = shape
    rr, cc = np.mgrid[0:h, 0:w]
    return ((rr * regions // h) * regions + cc * regions // w).reshape(-1).astype(np.intp)


@dataclass(frozen=True)
class RegionCells:
    """The reference grids' occupied cells sorted by (reference, region), for per-region maxima.

    ``cells`` ``(C,)`` flat cell indices, grouped by reference then region; ``starts`` where each
    non-empty (reference, region) group begins (strictly rising, as :class:`ReferenceCells`');
    ``empty`` ``(N, R)`` bool, the groups with no cell; ``labels`` ``(H*W,)`` each cell's region
    (:func:`region_labels`).
    """

    cells: np.ndarray
    starts: np.ndarray
    empty: np.ndarray
    labels: np.ndarray

    @classmethod
    def of(cls, ref_occ: np.ndarray, regions: int) -> "RegionCells":
        n, h, w = ref_occ.shape
        labels = region_labels((h, w), regions)
        ref, cell = np.nonzero(ref_occ.reshape(n, -1))
        group = ref * regions * regions + labels[cell]
        order = np.argsort(group, kind="stable")
        counts = np.bincount(group, minlength=n * regions * regions)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)[counts > 0]
        return cls(cell[order].astype(np.intp), starts, (counts == 0).reshape(n, -1), labels)


def regional_hausdorff(query_occ: np.ndarray, query_dt: np.ndarray, reference_cells: ReferenceCells,
                       region_cells: RegionCells) -> np.ndarray:
    """Symmetrised Hausdorff distances between K query grids and N references, region by region ``(K, R, N)``, cells.

    For region r of a partition of the grid (:func:`region_labels`), ``h_r(Q -> R)`` is the
    largest of R's distance transform over Q's occupied cells *in r*, and ``h_r(R -> Q)`` the
    largest of Q's over R's occupied cells in r (both grids' whole distance transforms: a wall
    just outside r still counts); a side with no occupied cell in r gives 0. ``delta_r`` is their
    mean. Each is at most the whole grids' one-sided distance, which is their largest over r.
    Gathers as :func:`hausdorff_matrix`; memory per query: its occupied cells x N.
    """
    k = query_occ.shape[0]
    h, w = query_occ.shape[1:]
    rc, gc = reference_cells, region_cells
    n, r = gc.empty.shape
    qsq = squared_cells(query_dt.reshape(k, -1), float(np.hypot(h, w)))
    out = np.empty((k, r, n), dtype=np.float64)
    for i in range(k):  # K C-level gathers, each over all N references and R regions
        occ = np.flatnonzero(query_occ[i].reshape(-1))
        lab = gc.labels[occ]
        order = np.argsort(lab, kind="stable")
        occ, lab = occ[order], lab[order]
        q_to_r = np.zeros((r, n), np.float32)
        if len(occ):
            present, first = np.unique(lab, return_index=True)
            q_to_r[present] = _root(np.maximum.reduceat(rc.sq_by_cell[occ], first, axis=0))
        r_to_q = np.zeros((n, r), np.float32)
        if len(gc.starts):
            r_to_q[~gc.empty] = _root(np.maximum.reduceat(qsq[i][gc.cells], gc.starts))
        out[i] = 0.5 * (q_to_r + r_to_q.T)
    return out


def similarity(delta: np.ndarray, length_scale: float = DEFAULT_LENGTH_SCALE) -> np.ndarray:
    """``S_H = exp(-delta^2 / (2 l_H))`` elementwise."""
    return np.exp(-np.square(delta) / (2.0 * length_scale))


class HausdorffEncoder:
    """Encodes binary maps as their S_H similarities to a fixed set of reference maps.

    Reference distance transforms are computed once; :meth:`encode` is batched over query maps.
    With ``regions`` R > 1, :meth:`encode` also gives the S_H of each block of an R x R partition
    of the grid (:func:`regional_hausdorff`): phi is then ``(K, N * (1 + R^2))``, the whole grids'
    S_H first, then one block of N per region, row-major (:attr:`blocks` blocks of N).
    """

    def __init__(self, reference_occupied: np.ndarray, length_scale: float = DEFAULT_LENGTH_SCALE,
                 regions: int = 1):
        ref = np.asarray(reference_occupied, dtype=bool)
        if ref.ndim != 3 or ref.shape[0] < 1:
            raise ValueError(f"reference maps must be (N, H, W) with N >= 1, got {ref.shape}")
        if not (isinstance(regions, (int, np.integer)) and 1 <= regions <= min(ref.shape[1:])):
            raise ValueError(f"regions must be a whole number from 1 to the grid's side, got {regions!r}")
        self.reference = ref
        self.length_scale = float(length_scale)
        self.regions = int(regions)
        self._ref_dt = distance_transforms(ref)

    @property
    def blocks(self) -> int:
        """How many blocks of N features :meth:`encode` gives: 1, or 1 + R^2 with regions."""
        return feature_blocks(self.regions)

    @functools.cached_property
    def _region_cells(self) -> RegionCells:
        return RegionCells.of(self.reference, self.regions)

    @property
    def shape(self) -> tuple[int, int]:
        return self.reference.shape[1:]  # type: ignore[return-value]

    @functools.cached_property
    def _reference_cells(self) -> ReferenceCells:
        """The references laid out for the gathers (built on first use, kept: as large as their distance transforms)."""
        return ReferenceCells.of(self.reference, self._ref_dt)

    def _queries(self, occupied: np.ndarray) -> np.ndarray:
        q = np.asarray(occupied, dtype=bool)
        if q.ndim == 2:
            q = q[None]
        if q.shape[1:] != self.shape:
            raise ValueError(f"query maps are {q.shape[1]}x{q.shape[2]} cells; the reference maps are "
                             f"{self.shape[0]}x{self.shape[1]}")
        return q

    @staticmethod
    def _transforms(q: np.ndarray, dt: np.ndarray | None) -> np.ndarray:
        """Return the queries' distance transforms: ``dt`` where given, else computed (:func:`distance_transforms`)."""
        if dt is None:
            return distance_transforms(q)
        dt = np.asarray(dt, dtype=np.float32).reshape(-1, *q.shape[1:])
        if dt.shape != q.shape:
            raise ValueError(f"{len(dt)} distance transforms for {len(q)} query maps")
        return dt

    def distances(self, occupied: np.ndarray, dt: np.ndarray | None = None) -> np.ndarray:
        """``(K, H, W)`` or ``(H, W)`` bool -> ``(K, N)`` symmetrised Hausdorff distances, cells.

        ``dt``: the queries' distance transforms, where the caller has them (a window's symmetries
        are its transform's: :func:`~octnet_core.symmetry.encode_versions`).
        """
        q = self._queries(occupied)
        return hausdorff_matrix(q, self._transforms(q, dt), self.reference, self._ref_dt, self._reference_cells)

    def encode(self, occupied: np.ndarray, dt: np.ndarray | None = None) -> np.ndarray:
        """``(K, H, W)`` or ``(H, W)`` bool -> ``(K, N * blocks)`` float32 features phi (``(K, N)`` without regions).

        ``dt`` as :meth:`distances`.
        """
        q = self._queries(occupied)
        dt = self._transforms(q, dt)
        phi = similarity(hausdorff_matrix(q, dt, self.reference, self._ref_dt, self._reference_cells),
                         self.length_scale).astype(np.float32)
        if self.regions == 1:
            return phi
        regional = regional_hausdorff(q, dt, self._reference_cells, self._region_cells)  # (K, R, N)
        local = similarity(regional, self.length_scale).astype(np.float32).reshape(len(q), -1)
        return np.concatenate([phi, local], axis=1)
