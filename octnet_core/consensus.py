"""Consensus of windows: each sample weighed by how well it runs with the other windows' samples.

A window sees 10 m (or 20 m, in the coarse tiling) of the building and samples paths from what it
sees. Windows overlap, and the two tilings cover the same ground, so every stretch of floor has
several views. A path that the other windows' samples also run along, in the same direction (up
to sign), is supported by more than its own view; one that crosses their flow is more likely an
artefact of what its window cannot see (an open hall's far walls, a corridor's mouth beyond its
edge). This is tensor voting (Medioni, Lee, Tang 2000) over the samples.

For every window, the *other* windows' samples give a field of orientation tensors

    T(x) = sum over their segments j of  L_j d_j d_j^T  G_sigma(x - x_j)     (L metres, d unit heading)

and a segment of heading d at x agrees with it by ``a = d^T T d / tr T`` in [0, 1]: 1 along the
flow, 0 across it, 0.5 where the flow has no direction or there is none (``tr T`` below
``EMPTY`` of the field's largest). A sample's agreement is its segments' mean, and its weight
``(2 a) ** power``, normalised to mean 1 over the samples: 1 for a sample in a field with no
direction, more along the flow, less across it.

The fields are rasterised on a grid of ``sigma / CELLS_PER_SIGMA`` metres and blurred by
``scipy.ndimage.gaussian_filter``; a window's own contribution is the same rasterisation of its
samples alone (on a crop, the same cells), subtracted, so no sample votes for itself.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

CELLS_PER_SIGMA = 3  # grid cells per blur sigma (6 gave the same AUCs to three decimals, at 2.5x the time)
TRUNCATE = 4.0  # the Gaussian's reach, in sigmas (scipy's default)
EMPTY = 1e-3  # a field weaker than this share of its largest trace has no say (agreement 0.5)
CROP_BUDGET = 2 ** 21  # cells of window crops blurred at once (float64: two 16 MiB arrays at a time)


def consensus_weights(trajectories: np.ndarray, window: np.ndarray, blur: float, power: float,
                      support: list[np.ndarray] | None = None, support_weights: np.ndarray | None = None
                      ) -> np.ndarray:
    """Return ``(K,)`` weights, mean 1: each trajectory's agreement with the other windows' samples.

    ``trajectories`` ``(K, P, 2)`` metres (one frame), ``window`` ``(K,)`` int: the window each
    was sampled in; ``blur`` the field's Gaussian sigma (metres), ``power`` the exponent (0: all 1).
    ``support``: more polylines ``(T_i, 2)`` metres in every trajectory's field, own window or not
    (people seen walking: their headings are evidence, not a view of the model's), each weighing
    ``support_weights[i]`` (default 1) as one of the trajectories does.
    """
    pts = np.asarray(trajectories, float)
    k = len(pts)
    if power == 0 or k == 0 or pts.shape[1] < 2:
        return np.ones(k)
    if not blur > 0:
        raise ValueError(f"consensus blur must be a positive number of metres, got {blur}")
    window = np.asarray(window)
    if window.shape != (k,):
        raise ValueError(f"window must be ({k},), one per trajectory, got {window.shape}")
    support = [np.asarray(p, float) for p in (support or []) if len(p) >= 2]
    cell = blur / CELLS_PER_SIGMA
    reach = int(TRUNCATE * CELLS_PER_SIGMA + 0.5)  # cells the kernel reaches (scipy's radius)
    heading, comps, mid = _segments(pts)  # (K, P-1, 2), (3, K, P-1), (K, P-1, 2)
    if support:  # all polylines as one, without the segments that would join one to the next
        sw = np.ones(len(support)) if support_weights is None else np.asarray(support_weights, float)
        owner = np.repeat(np.arange(len(support)), [len(p) for p in support])
        _, c, s_mid = _segments(np.concatenate(support)[None])
        inner = owner[1:] == owner[:-1]
        s_comps, s_mid = c[:, 0, inner] * sw[owner[1:][inner]], s_mid[0, inner]  # (3, S), (S, 2)
    else:
        s_comps, s_mid = np.zeros((3, 0)), np.zeros((0, 2))
    low = np.vstack([mid.reshape(-1, 2), s_mid]).min(axis=0)
    ij = np.floor((mid - low) / cell).astype(np.intp) + reach  # (K, P-1, 2) x, y
    s_ij = np.floor((s_mid - low) / cell).astype(np.intp) + reach
    del mid
    shape = tuple(int(v) for v in np.vstack([ij.reshape(-1, 2), s_ij]).max(axis=0)[::-1] + reach + 1)  # (rows, cols)
    flat = np.concatenate([(ij[..., 1] * shape[1] + ij[..., 0]).ravel(), s_ij[:, 1] * shape[1] + s_ij[:, 0]])
    field = np.stack([_blurred(np.bincount(flat, np.concatenate([c.ravel(), sc]), shape[0] * shape[1])
                               .reshape(shape)) for c, sc in zip(comps, s_comps)])
    del flat
    agree = _agreement(field, ij, heading, comps, window, reach, EMPTY * (field[0] + field[2]).max())
    w = (2.0 * agree) ** power
    return w / w.mean() if w.mean() > 0 else np.ones(k)


def _agreement(field: np.ndarray, ij: np.ndarray, heading: np.ndarray, comps: np.ndarray, window: np.ndarray,
               reach: int, empty: float) -> np.ndarray:
    """Return ``(K,)``: each trajectory's mean agreement with the field less its own window's part.

    ``field`` ``(3, H, W)`` every segment's tensors, blurred; ``ij`` ``(K, P-1, 2)`` the segments'
    cells (x, y), ``heading`` ``(K, P-1, 2)``, ``comps`` ``(3, K, P-1)``. A window's own part is its
    segments rasterised on a crop reaching ``reach`` cells beyond them, so the crop's blur equals
    the whole grid's blur of that window alone at each of its segments. Windows go in batches of
    at most ``CROP_BUDGET`` crop cells (samples sorted by window), so memory follows the batch.
    """
    names, which = np.unique(window, return_inverse=True)
    order = np.argsort(which, kind="stable")  # the samples, window by window
    bounds = np.searchsorted(which[order], np.arange(len(names) + 1))  # window w: order[bounds[w]:bounds[w+1]]
    lo = np.full((len(names), 2), np.iinfo(np.intp).max)
    hi = np.full((len(names), 2), np.iinfo(np.intp).min)
    np.minimum.at(lo, which, ij.min(axis=1))
    np.maximum.at(hi, which, ij.max(axis=1))
    size = (hi - lo).max(axis=0)[::-1] + 2 * reach + 1  # (rows, cols) of every crop
    per = max(1, CROP_BUDGET // int(size[0] * size[1]))
    out = np.empty(len(which))
    for first in range(0, len(names), per):  # windows in batches, to bound memory
        last = min(first + per, len(names))
        rows = order[bounds[first]:bounds[last]]  # (n,) samples of these windows
        cells, h, c = ij[rows], heading[rows], comps[:, rows]  # (n, P-1, 2), (n, P-1, 2), (3, n, P-1)
        local = cells - lo[which[rows]][:, None, :] + reach  # x, y in the sample's window's crop
        idx = ((which[rows][:, None] - first) * size[0] + local[..., 1]) * size[1] + local[..., 0]  # (n, P-1)
        n = (last - first) * int(size[0] * size[1])
        t = field[:, cells[..., 1], cells[..., 0]]  # (3, n, P-1): every window's
        for k in range(3):  # less the own window's
            t[k] -= _blurred(np.bincount(idx.ravel(), c[k].ravel(), n).reshape(-1, *size)).reshape(-1)[idx]
        trace = t[0] + t[2]
        a = (h[..., 0] ** 2 * t[0] + 2 * h[..., 0] * h[..., 1] * t[1] + h[..., 1] ** 2 * t[2]) \
            / np.maximum(trace, 1e-300)
        out[rows] = np.where(trace <= empty, 0.5, np.clip(a, 0.0, 1.0)).mean(axis=1)
    return out


def _segments(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the segments of polylines ``(N, P, 2)``: headings, tensor components, midpoints.

    Unit headings ``(N, P-1, 2)``, length-weighted tensor components xx, xy, yy ``(3, N, P-1)``
    (metres) and midpoints ``(N, P-1, 2)``.
    """
    seg = np.diff(pts, axis=1)
    length = np.linalg.norm(seg, axis=-1)
    heading = seg / np.maximum(length, 1e-12)[..., None]
    comps = np.stack([heading[..., 0] ** 2, heading[..., 0] * heading[..., 1], heading[..., 1] ** 2]) * length
    return heading, comps, 0.5 * (pts[:, 1:] + pts[:, :-1])


def _blurred(a: np.ndarray) -> np.ndarray:
    """Gaussian blur of the last two axes by ``CELLS_PER_SIGMA`` cells (zero outside)."""
    sigma = (0,) * (a.ndim - 2) + (CELLS_PER_SIGMA, CELLS_PER_SIGMA)
    return ndimage.gaussian_filter(a, sigma, mode="constant", truncate=TRUNCATE)
