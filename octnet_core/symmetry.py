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
from .features import distance_transforms
from .interface import Draws
from .streams import KeyedNoise, mix


def symmetric_windows(blocked: np.ndarray) -> np.ndarray:
    """``(K, H, W)`` bool square windows -> ``(8, K, H, W)``: each window in every symmetry."""
    g = np.asarray(blocked, dtype=bool)
    if g.shape[-1] != g.shape[-2]:
        raise ValueError(f"the symmetry search needs square windows, got {g.shape[-2]}x{g.shape[-1]} cells")
    return np.stack([transform_grid(g, s) for s in SYMMETRIES])


def chosen_windows(versions: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """``(8, K, ...)`` per-version arrays (grids, features) and ``(K,)`` symmetry indices -> ``(K, ...)``."""
    return versions[np.asarray(choice, dtype=np.intp), np.arange(versions.shape[1])]


def encode_versions(encode: Callable[..., np.ndarray], blocked: np.ndarray) -> np.ndarray:
    """Apply ``encode`` ``((K', H, W), dt=(K', H, W)) -> (K', N)`` to K square windows in all 8 symmetries.

    Returns ``(8, K, N)``.

    A symmetry of the grid keeps distances between cells, so each version's distance transform is
    the window's own, turned alike: computed once per window and passed on as ``dt`` (the same
    values to the bit as each version's own).
    """
    versions = symmetric_windows(blocked)
    dt = distance_transforms(np.asarray(blocked, dtype=bool))  # (K, H, W), once
    dts = np.stack([transform_grid(dt, s) for s in SYMMETRIES])  # (8, K, H, W)
    flat = versions.reshape(-1, *versions.shape[2:])
    return encode(flat, dt=dts.reshape(flat.shape)).reshape(8, versions.shape[1], -1)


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


def averaged_draws(draws_for: Callable[..., Draws], blocked: np.ndarray, seed: int | None,
                   embedding: RBFEmbedding, open_reading: np.ndarray | None = None,
                   keys: np.ndarray | None = None) -> Draws:
    """Draws from the even mixture of K square windows' 8 symmetries, for a model that cannot weigh them itself.

    ``draws_for(windows (K', H, W)) -> Draws`` is the model's own draws (without a search of its
    own). It is asked once for all the versions; each call for b candidates of a window takes
    ceil(b / V) from each of its V versions (stratified: every version equally), turns them back
    (:func:`weights_back`) and returns b of them in random order. NaN weights (a store run dry)
    stay NaN; a finite store's capacity is the sum of its versions'. Draws with a second proposal
    are refused (the model would lose it).

    ``open_reading`` ``(K, H, W)``: the same windows with their unknown cells read as open; a
    window whose two readings differ then takes the even mixture of both readings' 8 versions
    (V = 16), the others keep their 8 (the same mixture, encoded once).

    ``keys`` ``(K,)`` (:func:`~octnet_core.streams.window_keys`): each window draws from streams of
    its own. ``draws_for(windows, keys)`` is then asked with a key per version (the window's and the
    version's), and draw j of a window comes from version ``(j + o) mod V`` (``o`` the window's
    own, at random), each version's draws in turn from its stream: still every version equally,
    and nothing depends on the other windows or on how the calls are sized.
    """
    walls = symmetric_windows(blocked)  # (8, K, H, W)
    v, k = walls.shape[:2]
    differ = np.zeros(k, bool)
    if open_reading is not None:
        if np.shape(open_reading) != np.shape(blocked):
            raise ValueError(f"open_reading has shape {np.shape(open_reading)}, blocked {np.shape(blocked)}")
        differ = (np.asarray(open_reading, bool) != np.asarray(blocked, bool)).any(axis=(1, 2))
    opened = symmetric_windows(np.asarray(open_reading)[differ]) if differ.any() else walls[:, :0]  # (8, Kd, ...)
    kd = opened.shape[1]
    windows = np.concatenate([walls.reshape(v * k, *walls.shape[2:]), opened.reshape(v * kd, *walls.shape[2:])])
    if keys is None:
        inner = draws_for(windows)
    else:
        keys = np.asarray(keys, np.uint64)
        if len(keys) != k:
            raise ValueError(f"keys: {len(keys)} for {k} windows")
        own = [mix(keys[None, :], np.arange(v)[:, None]), mix(keys[differ][None, :], np.arange(v, 2 * v)[:, None])]
        inner = draws_for(windows, np.concatenate([o.reshape(-1) for o in own]))  # version s of a window: its own
    if inner.alternative is not None:
        raise ValueError("averaged_draws wraps draws with one proposal")
    size = walls.shape[-1]
    rng = np.random.default_rng(seed)
    at = np.cumsum(differ) - 1  # each differing window's place among them
    capacity = None
    if inner.capacity is not None:
        cap = np.asarray(inner.capacity)
        capacity = cap[:v * k].reshape(v, k).sum(axis=0)
        capacity[differ] += cap[v * k:].reshape(v, kd).sum(axis=0)

    def stratified(active: np.ndarray, b: int, n_versions: int) -> np.ndarray:  # (A, b, 2M)
        per = -(-b // n_versions)
        rows = [s * k + active if s < v else v * k + (s - v) * kd + at[active] for s in range(n_versions)]
        parts = [weights_back(inner(r, per), np.full(len(active), s % v), size, embedding) for s, r in enumerate(rows)]
        pool = np.concatenate(parts, axis=1)  # (A, V per, 2M), version-major
        pick = np.argsort(rng.random(pool.shape[:2]), axis=1)[:, :b]  # a random b of each row's V per
        return np.take_along_axis(pool, pick[..., None], axis=1)

    def draw(active: np.ndarray, b: int) -> np.ndarray:
        two = differ[active]
        if not two.any():
            return stratified(active, b, v)
        out = np.empty((len(active), b, 2 * embedding.n_basis))
        out[two] = stratified(active[two], b, 2 * v)
        if (~two).any():
            out[~two] = stratified(active[~two], b, v)
        return out

    if keys is None:
        return Draws(draw, capacity)
    offset = (KeyedNoise(keys).uniform(np.arange(k), 1, 1, "versions")[:, 0, 0] * 2 * v).astype(np.int64)
    count = np.zeros(k, np.int64)  # draws so far, per window

    def keyed(active: np.ndarray, b: int) -> np.ndarray:
        active = np.asarray(active, np.intp)
        n_versions = np.where(differ[active], 2 * v, v)
        version = (count[active][:, None] + offset[active][:, None] + np.arange(b)) % n_versions[:, None]  # (A, b)
        count[active] += b
        out = np.empty((len(active), b, 2 * embedding.n_basis))
        for s in range(2 * v):
            mine = version == s
            per = mine.sum(axis=1)  # (A,) this call's draws of version s, per window
            for n in np.unique(per[per > 0]):  # one or two sizes
                aa = np.flatnonzero(per == n)
                win = active[aa]
                rows = s * k + win if s < v else v * k + (s - v) * kd + at[win]
                w = weights_back(inner(rows, int(n)), np.full(len(win), s % v), size, embedding)
                out[aa[:, None], np.nonzero(mine[aa])[1].reshape(len(aa), n)] = w
        return out

    return Draws(keyed, capacity)
