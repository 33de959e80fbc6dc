"""Small synthetic environments for tests and benches.

Walled corridors with trajectories along them, for tests, benches and examples that must run
without any dataset.
"""
from __future__ import annotations

import numpy as np

from .datasets import Environment
from .maps import from_binary


def corridor_environment(seed: int, size: int = 40, n_traj: int = 30) -> Environment:
    """Build a synthetic corridor environment.

    A walled square with one horizontal corridor at a seeded height and trajectories along it
    (in cells); odd seeds add a vertical branch.
    """
    rng = np.random.default_rng(seed)
    g = np.ones((size, size), dtype=int)
    y0 = int(rng.integers(8, size - 14))
    width = int(rng.integers(4, 8))
    g[y0:y0 + width, 2:size - 2] = 0
    if seed % 2:  # a vertical branch on odd seeds
        x0 = int(rng.integers(8, size - 14))
        g[2:size - 2, x0:x0 + 5] = 0
    trajs = []
    for _ in range(n_traj):
        y = rng.uniform(y0 + 1, y0 + width - 1)
        xs = np.linspace(rng.uniform(3, 8), rng.uniform(size - 8, size - 3), int(rng.integers(8, 30)))
        if rng.random() < 0.5:
            xs = xs[::-1]
        trajs.append(np.stack([xs, np.full_like(xs, y) + rng.normal(0, 0.2, xs.size)], axis=1))
    return Environment(from_binary(g, name=f"synthetic{seed:02d}"), trajs)
