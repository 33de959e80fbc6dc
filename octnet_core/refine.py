"""Candidates nudged off the walls before the validity check (the sampler's default, every model).

A drawn curve that grazes a wall is rejected whole, though a small push would make it a valid
and likely path: people keep off walls. :func:`refined` wraps a model's :class:`~.interface.Draws`
so that each candidate first takes a few steps: every point of the curve nearer than
``clearance`` cells to a wall's face (or outside its window) is moved towards free space by what
it lacks (at most ``max_step`` cells a step), and the curve's RBF weights are refit to the moved
points by the embedding's own ridge fit, so the curve moves smoothly and stays a curve of the
basis. Points with enough clearance do not move. The validity check that follows is unchanged:
a refined curve still has to pass it.

``reach`` says which candidates are nudged at all: those whose deepest point lies at most that
far inside a wall's face (or beyond the window). With ``reach`` 0 only curves already in free
space move (towards the middle of their corridor), and a curve through a wall is rejected as the
paper's sampler rejects it; a larger reach also rescues curves that cross walls, which weakens
what the rejection tells about the map (docs/RESULTS.md measures both).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .embedding import RBFEmbedding
from .interface import Draws

#: the sampler's default: valid curves moved 2 cells off walls, none rescued (chosen on Occ-Traj120's
#: development split, level on the real scenes' reference halves: docs/RESULTS.md)
DEFAULT_STEPS, DEFAULT_CLEARANCE, DEFAULT_REACH = 5, 2.0, 0.0
MAX_STEPS = 100
FAR = 1e4  # the spacing between windows stacked for one distance transform (cells; far beyond any window)


@dataclass(frozen=True)
class Refinement:
    """How candidates are nudged off walls (the defaults are the sampler's): ``steps`` (0: none), cells, points."""

    steps: int = DEFAULT_STEPS
    clearance: float = DEFAULT_CLEARANCE  # cells from a blocked cell's face a point should keep
    max_step: float = 1.0  # cells a point moves at most in one step
    points: int = 32  # points per curve at which the walls are read (and which are moved)
    #: cells a candidate's deepest point may lie inside a blocked cell's face (or beyond its window)
    #: for it to be nudged; a deeper one stays as drawn (so is rejected). 0: only candidates in free
    #: space move (none is rescued); inf: every candidate
    reach: float = DEFAULT_REACH

    def __post_init__(self) -> None:
        if self.steps < 0 or not self.clearance > 0 or not self.max_step > 0 or self.points < 2 or \
                not self.reach >= 0:
            raise ValueError("refinement needs steps >= 0, clearance > 0, max_step > 0, points >= 2 and reach >= 0")

    @property
    def active(self) -> bool:
        return self.steps > 0


#: what the sampler does unless told otherwise (the CLI's and the node's default)
DEFAULT_REFINEMENT = Refinement()


def refinement(steps: int, clearance: float, reach: float) -> Refinement | None:
    """Return the nudge of the node's and the CLI's settings (model cells; ``reach`` < 0: every one; None: off)."""
    if not (steps and clearance):
        return None
    return Refinement(steps, clearance, reach=float("inf") if reach < 0 else reach)


def signed_distance(blocked: np.ndarray) -> np.ndarray:
    """Return the signed distance of every cell's centre to the walls' faces.

    ``(K, H, W)`` bool blocked -> ``(K, H, W)`` float, cells: distance to the nearest face
    between free and blocked cells, positive in free cells, negative in blocked ones.

    One Euclidean distance transform over the stacked windows (windows ``FAR`` apart, so each
    cell's nearest feature is in its own window); a window with no blocked cell (or no free one)
    reads about ``FAR`` there.
    """
    b = np.asarray(blocked, dtype=bool)
    sampling = (FAR, 1.0, 1.0)
    to_blocked = ndimage.distance_transform_edt(~b, sampling=sampling) if b.any() else np.full(b.shape, FAR)
    to_free = ndimage.distance_transform_edt(b, sampling=sampling) if (~b).any() else np.full(b.shape, FAR)
    return np.where(b, 0.5 - to_free, to_blocked - 0.5)


def field_at(field: np.ndarray, owner: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear value and gradient of ``(K, H, W)`` fields at points.

    Points ``(B, P, 2)`` cells (x = column, y = row; cell centres at +0.5) of curves in
    ``field[owner]`` ``(B,)`` -> value ``(B, P)`` and gradient ``(B, P, 2)`` (d/dx, d/dy);
    points beyond the window read its edge cells.
    """
    k, h, w = field.shape
    u = np.clip(pts[..., 0] - 0.5, 0.0, w - 1.0)
    v = np.clip(pts[..., 1] - 0.5, 0.0, h - 1.0)
    c0 = np.minimum(np.floor(u).astype(np.intp), w - 2)
    r0 = np.minimum(np.floor(v).astype(np.intp), h - 2)
    fu, fv = u - c0, v - r0
    base = (owner[:, None] * h + r0) * w + c0
    flat = field.reshape(-1)
    f00, f01, f10, f11 = flat[base], flat[base + 1], flat[base + w], flat[base + w + 1]
    top, bottom = f00 + fu * (f01 - f00), f10 + fu * (f11 - f10)
    value = top + fv * (bottom - top)
    gx = (1.0 - fv) * (f01 - f00) + fv * (f11 - f10)
    gy = bottom - top
    return value, np.stack([gx, gy], axis=-1)


def nudge(embedding: RBFEmbedding, weights: np.ndarray, field: np.ndarray, owner: np.ndarray,
          r: Refinement) -> np.ndarray:
    """Refine ``(B, 2M)`` weights (cells) of curves in ``field[owner]`` (:func:`signed_distance`) -> ``(B, 2M)``."""
    m = embedding.n_basis
    tau = np.linspace(0.0, 1.0, r.points)
    basis = embedding.basis(tau)  # (P, M)
    ridge = embedding.ridge * r.points / embedding.fit_points  # the embedding's ridge per fitted point
    refit = np.linalg.solve(basis.T @ basis + ridge * np.eye(m), basis.T)  # (M, P): points -> weights
    _, h, w_cells = field.shape
    size = np.array([w_cells, h], dtype=np.float64)
    w = np.array(weights, dtype=np.float64)
    rows = np.arange(len(w))  # the candidates that move
    if np.isfinite(r.reach) and len(w):  # a first look at every 4th point drops most candidates cheaply:
        few = np.unique(np.r_[np.arange(0, r.points, 4), r.points - 1])  # one too deep there is too deep
        pts = np.stack([w[:, :m] @ basis[few].T, w[:, m:] @ basis[few].T], axis=-1)
        finite = np.isfinite(pts).all(axis=(1, 2))
        pts = np.nan_to_num(pts, nan=0.0, posinf=0.0, neginf=0.0)
        rows = rows[finite & (_depth(pts, field_at(field, owner, pts)[0], size) <= r.reach)]
    for step in range(r.steps):  # a few steps over the batch
        pts = np.stack([w[rows, :m] @ basis.T, w[rows, m:] @ basis.T], axis=-1)  # (B', P, 2)
        finite = np.isfinite(pts).all(axis=(1, 2))
        pts = np.nan_to_num(pts, nan=0.0, posinf=0.0, neginf=0.0)
        value, grad = field_at(field, owner[rows], pts)
        if step == 0 and np.isfinite(r.reach):  # too deep in walls or too far out: left as drawn
            keep = finite & (_depth(pts, value, size) <= r.reach)
            rows, pts, value, grad = rows[keep], pts[keep], value[keep], grad[keep]
        norm = np.linalg.norm(grad, axis=-1, keepdims=True)
        lack = np.clip(r.clearance - value, 0.0, r.max_step)[..., None]  # (B', P, 1) cells
        move = np.where(norm > 1e-9, lack * grad / np.maximum(norm, 1e-9), 0.0)
        # beyond the window: back in, by as much as the point is out
        move += np.clip(0.5 - pts, 0.0, r.max_step) - np.clip(pts - (size - 0.5), 0.0, r.max_step)
        if not move.any():
            break
        # (B' * 2, P) @ (P, M): one matrix product, rows x then y of each candidate -> (B', 2M)
        w[rows] += (move.transpose(0, 2, 1).reshape(-1, r.points) @ refit.T).reshape(len(rows), 2 * m)
    return w


def _depth(pts: np.ndarray, value: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Return ``(B,)`` cells the deepest of points ``(B, P, 2)`` (field ``value`` ``(B, P)``) is in walls or out."""
    out = np.maximum(0.5 - pts, pts - (size - 0.5)).max(axis=-1)  # (B, P) cells beyond the window
    return np.maximum(-value, out).max(axis=1)


def refined(draws: Draws, embedding: RBFEmbedding, walls: np.ndarray, r: Refinement) -> Draws:
    """Wrap ``draws`` for windows ``(K, H, W)`` bool ``walls`` so every candidate is nudged first (both proposals)."""
    if not r.active:
        return draws
    field = signed_distance(walls)

    def wrap(fn):
        if fn is None:
            return None

        def draw(active: np.ndarray, b: int) -> np.ndarray:
            w = fn(active, b)  # (A, b, 2M)
            owner = np.repeat(np.asarray(active, dtype=np.intp), b)
            return nudge(embedding, w.reshape(-1, w.shape[-1]), field, owner, r).reshape(w.shape)

        return draw

    return Draws(wrap(draws.fn), draws.capacity, wrap(draws.alternative), draws.alternative_for)
