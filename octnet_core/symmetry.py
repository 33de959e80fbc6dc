"""Windows seen in the symmetry that best matches a model's references (test-time symmetry search).

A square window can be turned by multiples of 90 degrees and mirrored (the 8 symmetries of
:data:`octnet_core.datasets.SYMMETRIES`) without changing what it is. A model that encodes a window
by its similarity to stored reference maps (OCTNet's S_H, the nearest-map baseline's distances)
sees a stored layout only in the orientation it was stored in; searching the 8 versions of the
window for the one most like a reference lets every reference serve in every orientation,
without training on 8 times as many maps. The model draws in that version's frame, and the
draws are turned back here, as RBF weights, before the sampler checks them against the window.
"""
from __future__ import annotations

import functools
from typing import Callable

import numpy as np

from .datasets import SYMMETRIES, transform_grid, transform_points
from .embedding import RBFEmbedding
from .interface import Draws


def symmetric_windows(blocked: np.ndarray) -> np.ndarray:
    """``(K, H, W)`` bool square windows -> ``(8, K, H, W)``: each window in every symmetry."""
    g = np.asarray(blocked, dtype=bool)
    if g.shape[-1] != g.shape[-2]:
        raise ValueError(f"the symmetry search needs square windows, got {g.shape[-2]}x{g.shape[-1]} cells")
    return np.stack([transform_grid(g, s) for s in SYMMETRIES])


def chosen_windows(versions: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """``(8, K, ...)`` per-version arrays (grids, features) and ``(K,)`` symmetry indices -> ``(K, ...)``."""
    return versions[np.asarray(choice, dtype=np.intp), np.arange(versions.shape[1])]


def encode_versions(encode: Callable[[np.ndarray], np.ndarray], blocked: np.ndarray) -> np.ndarray:
    """``encode`` ``(K', H, W) -> (K', N)`` applied to K square windows in all 8 symmetries -> ``(8, K, N)``."""
    versions = symmetric_windows(blocked)
    return encode(versions.reshape(-1, *versions.shape[2:])).reshape(8, versions.shape[1], -1)


@functools.lru_cache(maxsize=8)
def _inverse_affine(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Per symmetry, the affine map ``p = A p' + c`` from its frame back to the window's, cells.

    ``(8, 2, 2)`` A and ``(8, 2)`` c for a ``size`` x ``size`` window; found from where the
    symmetry sends three points, so it agrees with :func:`transform_points` by construction.
    """
    base = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    a, c = np.zeros((len(SYMMETRIES), 2, 2)), np.zeros((len(SYMMETRIES), 2))
    for k, s in enumerate(SYMMETRIES):  # 8 fixed maps, computed once per window size
        p = transform_points(base, s, (size, size))  # forward: p' = F p + d
        f = np.stack([p[1] - p[0], p[2] - p[0]], axis=1)
        inv = np.linalg.inv(f)
        a[k], c[k] = inv, -inv @ p[0]
    return a, c


@functools.lru_cache(maxsize=8)
def _constant_weights(embedding: RBFEmbedding) -> np.ndarray:
    """``(M,)`` weights of the constant curve 1 (least squares on a dense tau grid, max error ~2e-3)."""
    tau = np.linspace(0.0, 1.0, 400)
    return np.linalg.lstsq(embedding.basis(tau), np.ones_like(tau), rcond=None)[0]


def weights_back(weights: np.ndarray, choice: np.ndarray, size: int, embedding: RBFEmbedding,
                 shift: bool = True) -> np.ndarray:
    """Turn RBF weights drawn in each window's chosen symmetry back into the window's frame.

    ``(A, b, 2M)`` weights (cells, in the frame of symmetry ``choice`` ``(A,)``) -> ``(A, b, 2M)``.
    The curves are affine images of each other, so the weights are: ``w = A w' + c k`` per
    coordinate, k the weights of the constant curve. NaN weights (a store run dry) stay NaN.
    ``shift`` False applies A alone (for spreads rather than positions).
    """
    a, c = _inverse_affine(int(size))
    a, c = a[choice], c[choice]  # (A, 2, 2), (A, 2)
    m = embedding.n_basis
    w = np.asarray(weights, dtype=np.float64)
    wx, wy = w[..., :m], w[..., m:]  # (A, b, M)
    k = _constant_weights(embedding) if shift else np.zeros(m)
    out_x = a[:, 0, 0, None, None] * wx + a[:, 0, 1, None, None] * wy + c[:, 0, None, None] * k
    out_y = a[:, 1, 0, None, None] * wx + a[:, 1, 1, None, None] * wy + c[:, 1, None, None] * k
    return np.concatenate([out_x, out_y], axis=-1)


def turned_back(draws: Draws, choice: np.ndarray, size: int, embedding: RBFEmbedding) -> Draws:
    """Wrap ``draws`` made on the chosen versions of K windows so that they come in the windows' frames.

    For draws with one proposal (a model with an alternative turns its proposals back itself).
    """
    if draws.alternative is not None:
        raise ValueError("turned_back wraps draws with one proposal")
    choice = np.asarray(choice, dtype=np.intp)

    def draw(active: np.ndarray, b: int) -> np.ndarray:
        return weights_back(draws(active, b), choice[active], size, embedding)

    return Draws(draw, draws.capacity)


def averaged_draws(draws_for: Callable[[np.ndarray], Draws], blocked: np.ndarray, seed: int | None,
                   embedding: RBFEmbedding, open_reading: np.ndarray | None = None) -> Draws:
    """Draws from the even mixture of K square windows' 8 symmetries, for a model that cannot weigh them itself.

    ``draws_for(windows (K', H, W)) -> Draws`` is the model's own draws (without a search of its
    own). It is asked once for all 8 K versions; each call for b candidates of a window takes
    ceil(b / 8) from each of its 8 versions (stratified: every version equally), turns them back
    (:func:`weights_back`) and returns b of them in random order. NaN weights (a store run dry)
    stay NaN; a finite store's capacity is the sum of its versions'. Draws with a second proposal
    are refused (the model would lose it).

    ``open_reading`` ``(K, H, W)``: the same windows with their unknown cells read as open; the
    even mixture then runs over both readings' 8 versions (16).
    """
    versions = symmetric_windows(blocked)  # (8, K, H, W)
    if open_reading is not None:
        if np.shape(open_reading) != np.shape(blocked):
            raise ValueError(f"open_reading has shape {np.shape(open_reading)}, blocked {np.shape(blocked)}")
        versions = np.concatenate([versions, symmetric_windows(open_reading)])  # (16, K, H, W)
    v, k = versions.shape[:2]
    inner = draws_for(versions.reshape(v * k, *versions.shape[2:]))
    if inner.alternative is not None:
        raise ValueError("averaged_draws wraps draws with one proposal")
    size = versions.shape[-1]
    rng = np.random.default_rng(seed)
    capacity = None if inner.capacity is None else np.asarray(inner.capacity).reshape(v, k).sum(axis=0)

    def draw(active: np.ndarray, b: int) -> np.ndarray:
        per = -(-b // v)
        parts = [weights_back(inner(s * k + active, per), np.full(len(active), s % 8), size, embedding)
                 for s in range(v)]
        pool = np.concatenate(parts, axis=1)  # (A, v per, 2M), version-major
        pick = np.argsort(rng.random(pool.shape[:2]), axis=1)[:, :b]  # a random b of each row's v per
        return np.take_along_axis(pool, pick[..., None], axis=1)

    return Draws(draw, capacity)
