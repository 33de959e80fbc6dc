"""Trajectory embedding: squared-exponential RBFs over normalised time tau in [0, 1].

``x(tau) = w_x . k(tau)``, ``y(tau) = w_y . k(tau)`` with ``k_m(tau) = exp(-(tau - c_m)^2 / (2 l_b))``
(the paper's formula, with the exp it lacks). Centres are evenly spaced with spacing ``s`` from
``-s`` to ``1 + s`` (one beyond each end keeps the endpoints accurate). A trajectory is first
resampled by linear interpolation at ``fit_points`` evenly spaced tau (tau = waypoint index /
(T - 1)), so one ridge solve fits a whole batch of trajectories of different lengths.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class RBFEmbedding:
    """RBF basis over tau with a ridge fit.

    RBF basis and ridge fit. ``n_basis`` = M, ``length_scale`` = l_b in tau^2 (None: s^2),
    ``ridge`` = lambda, ``fit_points`` = resampling resolution used for the fit.
    """

    n_basis: int = 20
    length_scale: float | None = None
    ridge: float = 1e-3
    fit_points: int = 100

    def __post_init__(self) -> None:
        if self.n_basis < 3:
            raise ValueError(f"n_basis must be >= 3, got {self.n_basis}")
        if self.ridge < 0 or self.fit_points < 2:
            raise ValueError("ridge must be >= 0 and fit_points >= 2")

    @property
    def spacing(self) -> float:
        return 1.0 / (self.n_basis - 3)

    @property
    def centres(self) -> np.ndarray:
        """``(M,)`` centres from -s to 1 + s."""
        s = self.spacing
        return np.linspace(-s, 1.0 + s, self.n_basis)

    @property
    def lb(self) -> float:
        return self.spacing ** 2 if self.length_scale is None else float(self.length_scale)

    def basis(self, tau: np.ndarray) -> np.ndarray:
        """``(T,)`` tau -> ``(T, M)`` basis values."""
        t = np.asarray(tau, dtype=np.float64)[:, None]
        return np.exp(-np.square(t - self.centres[None, :]) / (2.0 * self.lb))

    def fit(self, trajectories: list[np.ndarray]) -> np.ndarray:
        """Fit RBF weights to a batch of trajectories.

        Ridge-fit a batch of trajectories (each ``(T_i, 2)``, T_i >= 2) -> ``(B, 2M)`` weights
        ``[w_x, w_y]``.
        """
        pts = resample(trajectories, self.fit_points)  # (B, F, 2)
        k = self.basis(np.linspace(0.0, 1.0, self.fit_points))  # (F, M)
        a = k.T @ k + self.ridge * np.eye(self.n_basis)
        rhs = np.einsum("fm,bfd->mbd", k, pts).reshape(self.n_basis, -1)  # (M, B*2)
        w = np.linalg.solve(a, rhs).reshape(self.n_basis, len(pts), 2)  # (M, B, 2)
        return np.concatenate([w[:, :, 0].T, w[:, :, 1].T], axis=1)

    def evaluate(self, weights: np.ndarray, n_points: int | np.ndarray) -> np.ndarray:
        """Evaluate curves from their weights.

        ``(B, 2M)`` weights -> ``(B, P, 2)`` points at ``n_points`` evenly spaced tau, at the
        given tau array ``(P,)``, or at each curve's own tau ``(B, P)``.
        """
        tau = np.linspace(0.0, 1.0, n_points) if np.isscalar(n_points) else np.asarray(n_points, dtype=np.float64)
        w = np.asarray(weights, dtype=np.float64)
        m = self.n_basis
        if tau.ndim == 2:  # a tau row per curve; many curves share theirs (a whole curve's): the basis once per row
            rows, which = _distinct_rows(tau)
            k = self.basis(rows.reshape(-1)).reshape(len(rows), tau.shape[1], m)[which.reshape(-1)]  # (B, P, M)
            return np.einsum("bpm,bcm->bpc", k, w.reshape(len(w), 2, m))  # the x block, then the y block
        k = self.basis(tau)  # (P, M)
        return np.stack([w[:, :m] @ k.T, w[:, m:] @ k.T], axis=-1)

    def to_dict(self) -> dict:
        return asdict(self)


def _distinct_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``a``'s distinct rows ``(U, P)`` and each row's place among them ``(B,)``: ``a == rows[which]``.

    As ``np.unique(a, axis=0, return_inverse=True)`` but for the order of the rows, faster where a
    batch has few distinct rows (a sampler's tau, thousands of rows, a handful distinct): rows are
    grouped by one number each (a fixed weighted sum), checked equal within each group, and
    ``np.unique`` (whose row sort took 60 % of the curves' evaluation) is the fallback where two
    rows share a number and differ.
    """
    key = a @ np.linspace(1.0, 2.0, a.shape[1])
    _, first, which = np.unique(key, return_index=True, return_inverse=True)
    rows = a[first]
    if np.array_equal(rows[which], a, equal_nan=True):
        return rows, which
    return np.unique(a, axis=0, return_inverse=True)


def resample(trajectories: list[np.ndarray], n_points: int) -> np.ndarray:
    """Resample trajectories linearly at evenly spaced tau.

    Linear resampling of trajectories of different lengths at ``n_points`` evenly spaced tau
    (tau = index / (T - 1)) -> ``(B, n_points, 2)``; vectorised over the padded batch.
    """
    lengths = np.array([len(t) for t in trajectories])
    if lengths.size == 0:
        return np.zeros((0, n_points, 2))
    if lengths.min() < 2:
        raise ValueError("every trajectory needs at least 2 points")
    padded = np.zeros((len(trajectories), lengths.max(), 2))
    for i, t in enumerate(trajectories):  # copy into the batch; the arithmetic below is vectorised
        padded[i, : len(t)] = t
    u = np.linspace(0.0, 1.0, n_points)[None, :] * (lengths[:, None] - 1)  # (B, P) fractional index
    i0 = np.minimum(np.floor(u).astype(np.intp), lengths[:, None] - 2)
    f = (u - i0)[..., None]
    rows = np.arange(len(trajectories))[:, None]
    return (1.0 - f) * padded[rows, i0] + f * padded[rows, i0 + 1]
