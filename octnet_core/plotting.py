"""Pictures of a map with trajectories (matplotlib, no display needed)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .maps import OccupancyMap


def plot_map(m: OccupancyMap, trajectories: np.ndarray | list[np.ndarray], path: str | Path,
             title: str | None = None, truth: list[np.ndarray] | None = None) -> Path:
    """Plot trajectories on a map.

    Write a PNG of ``m`` (free white, occupied black, unknown grey) with ``trajectories`` in the
    map frame (metres), each a coloured line with a dot at its start; ``truth`` under-laid in blue.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = _map_image(m)
    h, w = m.shape
    ox, oy, yaw = m.origin
    fig, ax = plt.subplots(figsize=(6, 6 * h / w if w else 6), dpi=120)
    # draw in grid coordinates, then label in metres: handles rotated origins without resampling
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(0, w, 0, h), interpolation="nearest")
    for t in truth or []:
        g = m.world_to_grid(np.asarray(t))
        ax.plot(g[:, 0], g[:, 1], color="tab:blue", lw=0.6, alpha=0.25)
    cmap = plt.get_cmap("plasma")
    trajs = list(trajectories)
    for i, t in enumerate(trajs):
        g = m.world_to_grid(np.asarray(t))
        c = cmap(i / max(len(trajs) - 1, 1) * 0.85)
        ax.plot(g[:, 0], g[:, 1], color=c, lw=1.2, alpha=0.8)
        ax.plot(g[0, 0], g[0, 1], "o", color=c, ms=2.5)
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_xlabel(f"cells  (resolution {m.resolution:g} m, origin {ox:g}, {oy:g}, yaw {yaw:g})")
    ax.set_title(title or f"{m.name}: {len(trajs)} trajectories")
    return _save(fig, path)


def plot_heatmap(m: OccupancyMap, heat: OccupancyMap, path: str | Path, title: str | None = None) -> Path:
    """Plot a heat map over its map.

    Write a PNG of ``m`` (free white, occupied black, unknown grey) with ``heat`` over it: a grid on
    ``m``'s origin (the node's ``predicted_paths/heatmap``: 0..100 density, -1 unknown, any
    resolution), coloured where its value is above 0. Both are drawn in metres from the origin
    along its axes, so a turned origin needs no resampling.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not np.allclose(heat.origin, m.origin):
        raise ValueError(f"the heat map's origin {heat.origin} is not the map's {m.origin}")
    img = _map_image(m)
    h, w = m.shape
    fig, ax = plt.subplots(figsize=(6.6, 6 * h / w if w else 6), dpi=120)
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(0, w * m.resolution, 0, h * m.resolution),
              interpolation="nearest")
    hh, hw = heat.shape
    shown = np.ma.masked_where(heat.data <= 0, heat.data.astype(float))
    im = ax.imshow(shown, cmap="magma", vmin=0, vmax=100, origin="lower", alpha=0.85, interpolation="nearest",
                   extent=(0, hw * heat.resolution, 0, hh * heat.resolution))
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="prior density of people (0-100)")
    ax.set_xlim(0, w * m.resolution)
    ax.set_ylim(0, h * m.resolution)
    ox, oy, yaw = m.origin
    ax.set_xlabel(f"metres from the origin ({ox:g}, {oy:g}, yaw {yaw:g}); heat map at {heat.resolution:g} m")
    ax.set_title(title or f"{m.name}: heat map")
    return _save(fig, path)


def plot_comparison(maps: list[OccupancyMap], samples: dict[str, list[np.ndarray]], path: str | Path,
                    title: str | None = None) -> Path:
    """Plot raw samples of several methods on several maps.

    A grid of panels (a row per map, a column per method) like the paper's Fig. 5:
    ``samples[method][i]`` ``(K, P, 2)`` are that method's curves on ``maps[i]`` in its frame
    (for Occ-Traj120 maps, cells), drawn over the map (free white, occupied black).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(samples)
    fig, axes = plt.subplots(len(maps), len(names), figsize=(3 * len(names), 3 * len(maps)), dpi=110, squeeze=False)
    for i, m in enumerate(maps):
        img = np.where(m.blocked() & (m.data >= 0), 0.0, np.where(m.data < 0, 0.6, 1.0))
        h, w = m.shape
        for j, name in enumerate(names):
            ax = axes[i, j]
            ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(0, w, 0, h), interpolation="nearest")
            for t in samples[name][i]:
                g = m.world_to_grid(np.asarray(t))
                ax.plot(g[:, 0], g[:, 1], lw=0.7, alpha=0.6)
            ax.set_xlim(0, w)
            ax.set_ylim(0, h)
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(name)
            if j == 0:
                ax.set_ylabel(m.name)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _map_image(m: OccupancyMap) -> np.ndarray:
    """Return ``(H, W)`` grey levels of ``m``: free 1 (white), unknown 0.6, occupied 0 (black)."""
    img = np.full(m.shape, 1.0)
    img[m.data < 0] = 0.6
    img[m.blocked() & (m.data >= 0)] = 0.0
    return img


def _save(fig, path: str | Path) -> Path:
    """Write ``fig`` as a PNG at ``path`` (folders created) and free it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    plt.close(fig)
    return path
