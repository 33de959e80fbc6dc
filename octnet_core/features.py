"""Hausdorff similarity features (OCTNet's phi) via Euclidean distance transforms.

A binary map is the set of its occupied cell centres. For sets A, B the one-sided Hausdorff
distance is ``max_{a in A} dist(a, B)``, i.e. the maximum of B's distance transform over A's cells:
no pairwise point loops. ``delta_H = (h(A,B) + h(B,A)) / 2`` and ``S_H = exp(-delta_H^2 / (2 l_H))``.
Distances are in cells.
"""
from __future__ import annotations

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


FEW_QUERIES = 16  # hausdorff_matrix: up to this many query grids, each is gathered on its own


def hausdorff_matrix(query_occ: np.ndarray, query_dt: np.ndarray,
                     ref_occ: np.ndarray, ref_dt: np.ndarray, max_elements: int = 16_000_000) -> np.ndarray:
    """Compute symmetrised Hausdorff distances between query and reference grids.

    Symmetrised (mean of the two one-sided) Hausdorff distances ``(K, N)`` between K query grids and
    N reference grids, all ``(H, W)`` of one shape, cells. Distance to an empty map is the grid's
    diagonal (the largest possible), 0 between two empty maps.

    One-sided ``h(Q -> R) = max over Q's occupied cells of R's distance transform``; as distance
    transforms are >= 0 this is ``max(mask_Q * DT_R)``, computed for blocks of (query, reference)
    pairs bounded by ``max_elements`` cells at a time; for a few query grids, per query: the
    reference distance transforms gathered at the query's occupied cells, and each reference's
    first occupied cell in the order of the query's distance transform, largest first.
    """
    k, n = query_occ.shape[0], ref_occ.shape[0]
    h, w = query_occ.shape[1:]
    diag = np.float32(np.hypot(h, w))
    qd = np.minimum(query_dt.reshape(k, -1), diag)  # empty maps' inf -> diag, overridden below
    out = np.empty((k, n), dtype=np.float64)
    cells = h * w
    if k <= FEW_QUERIES:  # one window (a completion): gathers instead of (K, N, H*W) products, ~3x faster
        ref_bool, ref_flat = ref_occ.reshape(n, -1), ref_dt.reshape(n, -1)  # views: nothing per reference cell
        for i in range(k):
            occ = np.flatnonzero(query_occ[i].reshape(-1))
            q_to_r = np.minimum(ref_flat[:, occ].max(axis=1), diag) if len(occ) else np.zeros(n, np.float32)
            order = np.argsort(-qd[i], kind="stable")  # the query's distances, largest first
            r_to_q = qd[i][order][ref_bool[:, order].argmax(axis=1)]  # at each reference's farthest cell
            out[i] = 0.5 * (q_to_r + r_to_q)
    else:
        qo = query_occ.reshape(k, -1).astype(np.float32)
        ro = ref_occ.reshape(n, -1).astype(np.float32)
        rd = np.minimum(ref_dt.reshape(n, -1), diag)
        rb = max(1, min(n, max_elements // cells))
        qb = max(1, max_elements // (rb * cells))
        for qs in range(0, k, qb):
            for rs in range(0, n, rb):
                q_to_r = (qo[qs:qs + qb, None, :] * rd[None, rs:rs + rb, :]).max(axis=-1)
                r_to_q = (ro[None, rs:rs + rb, :] * qd[qs:qs + qb, None, :]).max(axis=-1)
                out[qs:qs + qb, rs:rs + rb] = 0.5 * (q_to_r + r_to_q)
    q_empty = ~query_occ.reshape(k, -1).any(axis=1)[:, None]
    r_empty = ~ref_occ.reshape(n, -1).any(axis=1)[None, :]
    out = np.where(q_empty | r_empty, diag, out)
    return np.where(q_empty & r_empty, 0.0, out)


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

    def distances(self, occupied: np.ndarray) -> np.ndarray:
        """``(K, H, W)`` or ``(H, W)`` bool -> ``(K, N)`` symmetrised Hausdorff distances, cells."""
        q = np.asarray(occupied, dtype=bool)
        if q.ndim == 2:
            q = q[None]
        if q.shape[1:] != self.shape:
            raise ValueError(f"query maps are {q.shape[1]}x{q.shape[2]} cells; the reference maps are "
                             f"{self.shape[0]}x{self.shape[1]}")
        return hausdorff_matrix(q, distance_transforms(q), self.reference, self._ref_dt)

    def encode(self, occupied: np.ndarray) -> np.ndarray:
        """``(K, H, W)`` or ``(H, W)`` bool -> ``(K, N)`` float32 features phi."""
        return similarity(self.distances(occupied), self.length_scale).astype(np.float32)
