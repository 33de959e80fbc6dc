"""A building's wall direction, and the map re-gridded along it.

Model windows are axis-aligned, and the training maps' walls run along their axes; a building
drawn at 40 degrees to its map's axes looks to the model like a staircase of wall pieces.
:func:`wall_angle` finds the dominant wall direction (modulo 90 degrees) from the occupied cells'
edges; :func:`aligned` resamples the map onto a grid turned by that angle (same resolution and
map frame: its origin's yaw carries the turn), so windows cut from it follow the walls and the
trajectories sampled on it come back in the same map frame through its ``grid_to_world``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap

MIN_TURN = math.radians(2.0)  # a map within this of its walls' direction is used as it is
MAX_MEASURED_CELLS = 1_000_000  # larger maps are measured on every f-th row and column (a statistic)


def wall_angle(m: OccupancyMap, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> float:
    """Return the dominant direction of the map's walls relative to its grid, radians in [-pi/4, pi/4).

    The gradient of the (slightly blurred) occupied mask is normal to the walls; its direction
    modulo 90 degrees, averaged on the circle weighted by gradient strength, is the walls'
    (0 for a map without edges).
    """
    occ = m.occupied(occupied_threshold)
    f = max(1, math.ceil(math.sqrt(occ.size / MAX_MEASURED_CELLS)))
    img = ndimage.gaussian_filter(occ[::f, ::f].astype(np.float32), 1.0)
    gy, gx = ndimage.sobel(img, axis=0), ndimage.sobel(img, axis=1)
    mag = np.hypot(gx, gy)
    if not mag.any():
        return 0.0
    theta = np.arctan2(gy, gx)  # normal direction in grid coordinates (x along columns, y along rows)
    z = (mag * np.exp(4j * theta)).sum()  # four-fold symmetric: walls at right angles agree
    if abs(z) == 0:
        return 0.0
    return wall_turn(float(np.angle(z) / 4))


def wall_turn(angle: float) -> float:
    """Return ``angle`` (radians) modulo 90 degrees, in [-pi/4, pi/4): walls at right angles agree."""
    return float((angle + math.pi / 4) % (math.pi / 2) - math.pi / 4)


def aligned(m: OccupancyMap, angle: float) -> OccupancyMap:
    """Resample ``m`` onto a grid turned by ``angle`` radians (nearest cell; outside the map: unknown).

    The result covers all of ``m``, has its resolution and map frame, and its origin's yaw is
    ``m``'s plus ``angle``.
    """
    h, w = m.shape
    c, s = math.cos(angle), math.sin(angle)
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], float)
    # old grid coordinates of the corners in the turned grid's axes: g' = R(-angle) g
    turned = np.stack([c * corners[:, 0] + s * corners[:, 1], -s * corners[:, 0] + c * corners[:, 1]], axis=1)
    lo = np.floor(turned.min(axis=0))
    hi = np.ceil(turned.max(axis=0))
    nw, nh = int(hi[0] - lo[0]), int(hi[1] - lo[1])
    # centres of the new cells, back in the old grid: g = R(angle) (g' + lo)
    cols = np.arange(nw) + 0.5 + lo[0]
    rows = np.arange(nh) + 0.5 + lo[1]
    gx = c * cols[None, :] - s * rows[:, None]
    gy = s * cols[None, :] + c * rows[:, None]
    ci, ri = np.floor(gx).astype(np.intp), np.floor(gy).astype(np.intp)
    inside = (ci >= 0) & (ci < w) & (ri >= 0) & (ri < h)
    data = np.full((nh, nw), -1, np.int8)
    data[inside] = m.data[ri[inside], ci[inside]]
    ox, oy, yaw = m.origin
    cy, sy = math.cos(yaw), math.sin(yaw)
    # the new grid's corner (g' = 0) is old-grid point R(angle) lo, in the map frame
    gx0, gy0 = (c * lo[0] - s * lo[1]) * m.resolution, (s * lo[0] + c * lo[1]) * m.resolution
    origin = (ox + cy * gx0 - sy * gy0, oy + sy * gx0 + cy * gy0, yaw + angle)
    return OccupancyMap(data, m.resolution, origin, m.name)
