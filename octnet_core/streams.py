"""Random numbers keyed by window: draw j of a window is a function of its key and j alone.

A prediction draws candidates for hundreds of windows in rounds whose sizes depend on every
window's acceptance so far; from one shared generator, a change anywhere in the map (a SLAM
update) changes every window's draws. :class:`KeyedNoise` instead gives the numbers of candidate
j of window k from a hash of (the window's key, a purpose, j, the coordinate), counter-based
as Philox and Threefry are (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011),
vectorised in numpy: a window whose key and content are the same draws the same candidates,
whatever the other windows do and however the rounds are sized.

The mixer is SplitMix64's finaliser (Steele, Lea, Flood, "Fast splittable pseudorandom number
generators", OOPSLA 2014), applied to each of the inputs in turn. Not numpy's Philox bit generator:
it gives one stream per generator, and a prediction would need one per window and round (a
Python loop of thousands of generators); here one vectorised hash serves every window at once.
"""
from __future__ import annotations

import numpy as np
from scipy.special import ndtri

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)

#: each use of a window's stream has its own purpose, so they never share numbers
PURPOSES = {"draw components": 1, "draw normal": 2, "pilot components": 3, "pilot normal": 4,
            "alternative components": 5, "alternative normal": 6, "alternative source": 7, "order": 8,
            "versions": 9, "observed runs": 10}


def mix(h: np.ndarray, x) -> np.ndarray:
    """Return SplitMix64's finaliser of ``h + golden * (x + 1)`` (uint64, broadcast): a well-mixed 64-bit hash."""
    with np.errstate(over="ignore"):
        z = np.asarray(h, np.uint64) + _GOLDEN * (np.asarray(x).astype(np.uint64) + np.uint64(1))
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def window_keys(seed: int, tiling: int, corners: np.ndarray) -> np.ndarray:
    """Return ``(K,)`` uint64 keys of windows from the seed, a further integer key and ``(K, 2)`` int corners.

    ``corners``: each window's place, in whole model cells of a lattice fixed in the map's frame,
    so that the same window of a grown map gets the same key. ``tiling``: any further integer to
    key by (a prediction passes 0: its two tilings draw from ``seed`` and ``seed + 1``, as without
    keys).
    """
    c = np.asarray(corners, np.int64).reshape(-1, 2)
    h = mix(mix(np.uint64(int(seed) % 2**64), np.uint64(tiling)), c[:, 0].view(np.uint64))
    return mix(h, c[:, 1].view(np.uint64))


class KeyedNoise:
    """Uniform and normal numbers per window, each window's own counter per purpose.

    ``keys`` ``(K,)`` uint64 (:func:`window_keys`). ``uniform(active, n, d, purpose)`` gives the
    next ``n`` draws' numbers of each active window: ``(A, n, d)`` in (0, 1), draw j's numbers a
    function of (key, purpose, j, coordinate) alone; that window's counter for ``purpose`` moves
    on by ``n``. ``sub`` ``(A, S)``: S streams per window (a window's several reference mixtures),
    ``(A, S, n, d)``.
    """

    def __init__(self, keys: np.ndarray):
        self.keys = np.asarray(keys, np.uint64).reshape(-1)
        self._next: dict[str, np.ndarray] = {}

    def uniform(self, active: np.ndarray, n: int, d: int, purpose: str, sub: int | None = None) -> np.ndarray:
        active = np.asarray(active, np.intp)
        count = self._next.setdefault(purpose, np.zeros(len(self.keys), np.int64))
        j = count[active][:, None] + np.arange(n)  # (A, n) the draws' own indices
        count[active] += n
        h = mix(self.keys[active], PURPOSES[purpose])[:, None]  # (A, 1)
        if sub is not None:
            h = mix(h, np.arange(sub))[:, :, None]  # (A, S, 1)
            j = j[:, None, :]
        h = mix(mix(h, j)[..., None], np.arange(d))  # (A, [S,] n, d)
        return ((h >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53  # 53 bits, never 0 or 1

    def normal(self, active: np.ndarray, n: int, d: int, purpose: str, sub: int | None = None) -> np.ndarray:
        """As :meth:`uniform`, standard normal (the inverse CDF of each uniform)."""
        return ndtri(self.uniform(active, n, d, purpose, sub))
