"""Small synthetic environments for tests and benches.

Walled corridors with trajectories along them, for tests, benches and examples that must run
without any dataset.
"""
from __future__ import annotations

import numpy as np

from .datasets import Environment
from .maps import OccupancyMap, from_binary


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


def mall_map(seed: int = 0, resolution: float = 0.05) -> OccupancyMap:
    """Build a 140 x 60 m laser-style map of a shopping mall whose exterior is free (a car park).

    A 100 x 36 m building (0.15 m walls) with a 6 m concourse along its length, 8 m deep shops
    on both sides opening onto it through 2 m doors, pillars in the concourse and two 4 m
    entrances; outside, free tarmac with rows of parked cars (2 x 4.5 m) and laser speckle. It is
    the kind of map on which a scale matched to the free space's clearance breaks (the car park's
    clearance is metres). ``(1200, 2800)`` cells at 0.05 m, origin (0, 0).
    """
    rng = np.random.default_rng(seed)
    h, w = int(round(60 / resolution)), int(round(140 / resolution))
    occ = np.zeros((h, w), bool)

    def box(x0, y0, x1, y1, value=True):  # metres
        rows = slice(int(y0 / resolution), int(np.ceil(y1 / resolution)))
        occ[rows, int(x0 / resolution):int(np.ceil(x1 / resolution))] = value

    t = 0.15
    bx0, by0, bx1, by1 = 20.0, 12.0, 120.0, 48.0
    for x0, y0, x1, y1 in ((bx0, by0, bx1, by0 + t), (bx0, by1 - t, bx1, by1), (bx0, by0, bx0 + t, by1),
                           (bx1 - t, by0, bx1, by1)):
        box(x0, y0, x1, y1)
    cy0, cy1 = 27.0, 33.0  # the concourse
    for y in (cy0, cy1 - t):  # shop fronts with a door per shop
        box(bx0, y, bx1, y + t)
    x = bx0
    while x < bx1 - 1:
        for y0, y1 in ((by0, cy0), (cy1, by1)):
            box(x, y0, x + t, y1)  # party walls between shops
        door = x + 3.0 + rng.uniform(0, 3)
        box(door, cy0 - 0.1, door + 2.0, cy0 + t + 0.1, False)
        box(door, cy1 - t - 0.1, door + 2.0, cy1 + 0.1, False)
        x += 8.0 + rng.uniform(-1, 2)
    for px in np.arange(bx0 + 6, bx1 - 4, 12.0):  # pillars in the concourse
        box(px, 29.6, px + 0.8, 30.4)
    box(bx0 - 0.1, cy0 + 1, bx0 + t + 0.1, cy1 - 1, False)  # the two entrances at the concourse's ends
    box(bx1 - t - 0.1, cy0 + 1, bx1 + 0.1, cy1 - 1, False)
    for row_y in (3.0, 52.0):  # parked cars along the car park
        for cx in np.arange(4.0, 136.0, 2.6):
            if rng.random() < 0.7:
                box(cx, row_y, cx + 2.0, row_y + 4.5)
    speckle = rng.random((h, w)) < 0.0005
    data = np.where(occ | speckle, 100, 0).astype(np.int8)
    data[:4, :] = data[-4:, :] = -1  # beyond the laser's range at the far edges
    return OccupancyMap(data, resolution, (0.0, 0.0, 0.0), "mall")
