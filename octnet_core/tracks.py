"""Real tracks of people: ``t,person,x,y[,split]`` CSV files in metres in a map's frame.

The format of ``realtracks-dev`` (one row per observation, sorted or not; ``split`` is
``reference`` or ``test`` when present): :func:`read_tracks` returns each person's track in
time order, and :func:`cut_segments` cuts tracks into pieces of a given length.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DatasetError


@dataclass(frozen=True)
class Track:
    """One person's track: times ``(T,)`` seconds and points ``(T, 2)`` metres, in time order."""

    person: str
    t: np.ndarray
    xy: np.ndarray
    split: str | None = None


def read_tracks(path: str | Path, split: str | None = None) -> list[Track]:
    """Read a tracks CSV (columns ``t,person,x,y`` and optionally ``split``).

    With ``split``, only the tracks of that split. Tracks of fewer than two points are dropped.
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise DatasetError(f"cannot read tracks {path}: {e.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise DatasetError(f"{path}: not a CSV file ({e})") from None
    if not rows or not {"t", "person", "x", "y"} <= set(rows[0]):
        raise DatasetError(f"{path}: a tracks CSV needs the columns t,person,x,y[,split]")
    if split is not None and "split" not in rows[0]:
        raise DatasetError(f"{path}: has no 'split' column, so --split {split} cannot be applied")
    people: dict[str, list[tuple[float, float, float]]] = {}
    splits: dict[str, str | None] = {}
    for i, r in enumerate(rows, start=2):
        try:
            t, x, y = float(r["t"]), float(r["x"]), float(r["y"])
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: line {i}: t, x and y must be numbers") from None
        if not (np.isfinite(t) and np.isfinite(x) and np.isfinite(y)):
            raise DatasetError(f"{path}: line {i}: t, x and y must be finite")
        people.setdefault(r["person"], []).append((t, x, y))
        splits[r["person"]] = r.get("split")
    tracks = []
    for person, obs in people.items():
        if split is not None and splits[person] != split:
            continue
        a = np.array(sorted(obs))
        if len(a) >= 2:
            tracks.append(Track(person, a[:, 0], a[:, 1:], splits[person]))
    if not tracks:
        raise DatasetError(f"{path}: no track of two points or more" + (f" in split '{split}'" if split else ""))
    return tracks


def path_length(xy: np.ndarray) -> float:
    """Return the length (metres) of a polyline ``(T, 2)``."""
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def resample_by_length(xy: np.ndarray, n_points: int, start: float = 0.0, end: float | None = None) -> np.ndarray:
    """Return ``n_points`` points evenly spaced in arc length along a polyline ``(T, 2)``.

    They run from arc length ``start`` to ``end`` metres (None: the polyline's end).
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    q = np.linspace(start, s[-1] if end is None else min(end, s[-1]), n_points)
    return np.stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])], axis=1)


def resample_all_by_length(polylines: list[np.ndarray], n_points: int) -> np.ndarray:
    """Return :func:`resample_by_length` of each polyline ``(T_i, 2)``, whole, at once -> ``(N, n_points, 2)``.

    The same numbers as polyline by polyline: each one's arc length summed along it alone (padded
    rows), and ``np.interp``'s arithmetic on the segment it finds (the last whose start is at
    most the query; a query at a vertex takes the vertex, one at or past the end the end).
    """
    n = len(polylines)
    if n == 0:
        return np.zeros((0, n_points, 2))
    sizes = np.array([len(p) for p in polylines])
    if sizes.min() < 2 or n_points < 2:  # a single point: np.interp's and np.linspace's own rules
        return np.array([resample_by_length(p, n_points) for p in polylines])
    t = int(sizes.max())
    xy = np.zeros((n, t, 2))
    valid = np.arange(t)[None] < sizes[:, None]  # (N, T)
    xy[valid] = np.concatenate(polylines)
    dx, dy = np.diff(xy[..., 0], axis=1), np.diff(xy[..., 1], axis=1)
    step = np.sqrt(dx * dx + dy * dy)  # (N, T - 1), as np.linalg.norm sums a 2-vector's squares; past a row's end 0
    step[~valid[:, 1:]] = 0.0
    s = np.concatenate([np.zeros((n, 1)), np.cumsum(step, axis=1)], axis=1)  # (N, T) arc length at each vertex
    end = s[np.arange(n), sizes - 1]
    # (N, n_points): np.linspace(0, end, n_points) row by row (its arrays' form takes another branch for all
    # rows where any row's step is 0)
    q = np.arange(n_points)[None, :] * (end / (n_points - 1))[:, None] + 0.0
    q[:, -1] = end
    padded = np.where(valid, s, np.inf)
    j = (padded[:, None, :] <= q[:, :, None]).sum(axis=2) - 1  # (N, n_points): the segment's start
    j = np.minimum(j, sizes[:, None] - 2)
    rows = np.arange(n)[:, None]
    x0, x1 = s[rows, j], s[rows, j + 1]
    out = np.empty((n, n_points, 2))
    for c in range(2):
        f0, f1 = xy[rows, j, c], xy[rows, j + 1, c]
        with np.errstate(divide="ignore", invalid="ignore"):
            v = (f1 - f0) / (x1 - x0) * (q - x0) + f0
        v = np.where(q == x0, f0, v)
        out[..., c] = np.where(q >= end[:, None], xy[np.arange(n), sizes - 1, c][:, None], v)
    return out


def cut_segments(polylines: list[np.ndarray], length: float, n_points: int = 20) -> np.ndarray:
    """Cut polylines into consecutive pieces of ``length`` metres.

    A shorter rest is dropped, a polyline shorter than ``length`` is kept whole if at least half
    as long; each piece is resampled at ``n_points`` evenly spaced arc lengths -> ``(S, n_points, 2)``.
    """
    out = []
    for xy in polylines:
        total = path_length(xy)
        if total <= 0:
            continue
        starts = np.arange(0.0, total - length + 1e-9, length) if total >= length else (
            [0.0] if total >= length / 2 else [])
        out += [resample_by_length(xy, n_points, a, a + length) for a in starts]
    return np.array(out) if out else np.zeros((0, n_points, 2))
