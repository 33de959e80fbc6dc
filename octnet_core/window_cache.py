"""What the last prediction drew and chose, so a map update draws only the windows it changed.

With ``stable_windows`` a window's samples are a function of what it reads (its cells, as the
model and the sampler see them), its key (the seed and its place on a lattice fixed in the map
frame) and the settings; not of the other windows. A SLAM node republishes its map every few
seconds with a small part of it changed. :class:`WindowCache` keeps, per tiling, each window of
the last prediction by everything it read, with its samples; the next prediction takes the
windows it finds there as they are and draws only the others. The whole map's steps after the
sampling (the heat map's consensus, the routes, the choice of published paths) run on every
sample as before.

The cache also holds the wall angle the last prediction turned the map by (``align_to_walls``):
a growing map's estimate moves by tenths of a degree between updates, and a grid turned by
another angle changes every window. :meth:`WindowCache.held_angle` keeps the last angle while
the estimate stays within ``ANGLE_HOLD`` of it.

And it holds the k-means centres the last prediction chose its published paths by
(:func:`~octnet_core.routes.lasting_representative` starts from them), so that the paths far
from a change are published again.

A window is found only where every input of its draws is the same to the bit, compared whole
(not by a hash: no collision can give a window another's samples). What differs from a
prediction without the cache is float rounding: a network's output for a window moves by a
rounding error with the batch it is computed in, so a candidate at the very edge of validity can
fall the other way (``test/test_window_cache.py`` bounds it).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from .orientation import wall_turn

#: radians a wall angle estimate may move from the last prediction's and the map is still turned by
#: the last one: a 40-cell window's far edge moves by half a model cell (atan(0.5 / 40), 0.72
#: degrees); the estimate of a growing SLAM map moved by 0.01-0.34 degrees per update (docs/RESULTS.md)
ANGLE_HOLD = math.atan(0.5 / 40)


@dataclass(frozen=True)
class CachedWindow:
    """One window's samples: points ``(n, P, 2)`` model cells, each cut at unknown space ``(n,)`` bool; drawn, valid."""

    points: np.ndarray
    cut: np.ndarray
    drawn: int
    valid: int


def window_rows(key: np.ndarray, per_window: np.ndarray, *grids: np.ndarray | None) -> list[bytes]:
    """Return one bytes row per window: everything a window's draws read, packed.

    ``key`` ``(K,)`` uint64 (the window's stream), ``per_window`` ``(K,)`` int (samples wanted),
    ``grids`` ``(K, S, S)`` bool each or None (absent: a flag of its own, so that no grid can
    stand for a missing one).
    """
    k = len(key)
    parts = [np.asarray(key, np.uint64).reshape(k, 1).view(np.uint8),
             np.asarray(per_window, np.int64).reshape(k, 1).view(np.uint8)]
    for g in grids:
        present = np.full((k, 1), g is not None, np.uint8)
        parts.append(present)
        if g is not None:
            parts.append(np.packbits(np.asarray(g, bool).reshape(k, -1), axis=1))
    packed = np.ascontiguousarray(np.concatenate(parts, axis=1))
    return [row.tobytes() for row in packed]  # K rows, each a dict key


class WindowCache:
    """The last prediction's windows by what they read, its wall angle and its paths' clusters; thread-safe.

    ``begin(context)`` starts a prediction (a context other than the last one's, such as other
    settings or another model, empties the cache); ``find`` and ``keep`` per tiling, from any
    thread; ``commit()`` makes what was kept the cache (the windows of this prediction only: the
    cache holds one prediction's windows at most); ``held_angle`` and ``centres`` /
    ``keep_centres`` likewise for the angle and the clusters. A prediction that is not committed
    (cut short) leaves the cache as it was.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._context: object = None
        self._store: dict[object, dict[bytes, CachedWindow]] = {}
        self._next: dict[object, dict[bytes, CachedWindow]] = {}
        self._angle: float | None = None  # the wall angle estimate the last committed prediction used
        self._next_angle: float | None = None
        self._centres: np.ndarray | None = None  # the k-means centres of its published paths
        self._next_centres: np.ndarray | None = None

    def begin(self, context: object) -> None:
        with self._lock:
            if context != self._context:
                self._store, self._angle, self._centres = {}, None, None
            self._context = context
            self._next, self._next_angle, self._next_centres = {}, None, None

    def held_angle(self, estimate: float) -> float:
        """Return the wall angle to use (radians) for a map whose walls are estimated at ``estimate``.

        The last prediction's angle while ``estimate`` is within ``ANGLE_HOLD`` of it (modulo 90
        degrees, as wall directions are), else ``estimate``.
        """
        with self._lock:
            last = self._angle
            if last is not None and abs(wall_turn(estimate - last)) < ANGLE_HOLD:
                estimate = last
            self._next_angle = estimate
            return estimate

    def centres(self) -> np.ndarray | None:
        """Return the last committed prediction's k-means centres of its published paths (None: none)."""
        with self._lock:
            return self._centres

    def keep_centres(self, centres: np.ndarray | None) -> None:
        with self._lock:
            self._next_centres = centres

    def find(self, tiling: object, rows: list[bytes]) -> list[CachedWindow | None]:
        with self._lock:
            store = self._store.get(tiling, {})
            return [store.get(r) for r in rows]

    def keep(self, tiling: object, rows: list[bytes], windows: list[CachedWindow]) -> None:
        with self._lock:
            self._next.setdefault(tiling, {}).update(zip(rows, windows))

    def commit(self) -> None:
        with self._lock:
            self._store, self._next = self._next, {}
            self._angle, self._centres = self._next_angle, self._next_centres

    def clear(self) -> None:
        with self._lock:
            self._context, self._store, self._next = None, {}, {}
            self._angle = self._next_angle = self._centres = self._next_centres = None

    def __len__(self) -> int:
        with self._lock:
            return sum(len(v) for v in self._store.values())
