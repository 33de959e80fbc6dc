"""Real scenes as training data: a map_server map with tracks of people, cut into model windows.

A scene (map in metres + tracks ``t,person,x,y`` in its frame) becomes Occ-Traj120-like
environments: the map is resampled conservatively to the model's cell size and tiled into
model-sized windows exactly as the predictor tiles a map (:mod:`octnet_core.windows`); each
track is cut into the runs of consecutive points that stay inside a window and on its free cells,
and runs at least ``min_length`` cells long become that window's trajectories (cells, x along
columns, y along rows). Windows with fewer than ``min_trajectories`` runs are dropped. A
window's map marks every blocked cell (occupied, unknown, outside the map) occupied: the model's
features see what the node's windows show it.

:func:`zoomed_environments` does the same to Occ-Traj120 maps drawn larger (each map cell 2, 3 or
4 model cells): the node's windows of real buildings have corridors and open spaces several
times wider, in model cells, than Occ-Traj120's (median clearance 6-9 cells at 0.25 m against 2).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .datasets import Environment
from .errors import DatasetError
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap, read_map
from .tracks import Track, read_tracks
from .windows import Windows, windows_for_map


def scene_of(map_id: str) -> str:
    """Return the scene a window's id ``<scene>@<col>,<row>`` (:func:`scene_environments`) is cut from; '' if none."""
    return map_id.split("@")[0] if "@" in map_id else ""


def is_zoomed(map_id: str) -> bool:
    """Return whether ``map_id`` is a window of a map drawn larger, ``<id>#x<f>:<col>,<row>``.

    The ids :func:`zoomed_environments` gives.
    """
    return "#x" in map_id


@dataclass(frozen=True)
class Scene:
    """A real scene: its map, its tracks and a name (the map file's folder)."""

    name: str
    map: OccupancyMap
    tracks: list[Track]


def read_scene(map_yaml: str | Path, tracks_csv: str | Path, split: str | None = None) -> Scene:
    """Read a scene: a map_server YAML and a tracks CSV (optionally one split of its people)."""
    m = read_map(map_yaml)
    return Scene(Path(map_yaml).resolve().parent.name, m, read_tracks(tracks_csv, split))


def scene_environments(scene: Scene, cell_size: float, size: int = 40, stride: int = 10,
                       min_length: float = 8.0, min_trajectories: int = 3, min_points: int = 4,
                       occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> list[Environment]:
    """Cut a scene into training environments of ``size`` x ``size`` cells of ``cell_size`` metres.

    Windows every ``stride`` cells (as :func:`~octnet_core.windows.tile`); a track's run is kept
    if it has at least ``min_points`` points and is at least ``min_length`` cells long. Returns
    the windows with at least ``min_trajectories`` runs, named ``<scene>@<col>,<row>``.
    """
    if not scene.tracks:
        raise DatasetError(f"scene {scene.name}: no tracks")
    m = scene.map
    win = windows_for_map(m, cell_size, size, stride, 0.0, occupied_threshold)
    runs = window_runs(m, win, [t.xy for t in scene.tracks], min_length, min_points)
    return [_window_environment(blocked, cell_size, f"{scene.name}@{off[0]},{off[1]}", trajs)
            for blocked, off, trajs in zip(win.blocked, win.offsets, runs) if len(trajs) >= min_trajectories]


def _window_environment(blocked: np.ndarray, cell_size: float, name: str, trajectories: list[np.ndarray]
                        ) -> Environment:
    """Return a window ``(S, S)`` bool (blocked cells occupied) with its runs ``(T, 2)`` cells as an environment."""
    data = np.where(blocked, 100, 0).astype(np.int8)
    return Environment(OccupancyMap(data, cell_size, (0.0, 0.0, 0.0), name), trajectories)


def check_zoom_factors(factors) -> tuple[int, ...]:
    """Return ``factors`` as ints; ValueError unless they are whole numbers >= 2 (at least one)."""
    if not len(factors) or any(int(f) != f or f < 2 for f in factors):
        raise ValueError(f"zoom factors must be whole numbers >= 2, got {' '.join(map(str, factors)) or 'none'}")
    return tuple(int(f) for f in factors)


def zoomed_environments(envs: list[Environment], factors: tuple[int, ...], seed: int = 0, size: int = 40,
                        stride: int = 10, min_length: float = 8.0, min_trajectories: int = 3,
                        min_points: int = 4, per_map: int = 1) -> list[Environment]:
    """Return windows of each map drawn larger: ``size`` x ``size`` cells of a map zoomed by a factor of ``factors``.

    ``per_map`` times for each map (trajectories in its cells): the map is zoomed by a factor drawn
    at random from ``factors`` (whole numbers >= 2: each map cell becomes f x f model cells), tiled
    every ``stride`` cells, and one of the windows with at least ``min_trajectories`` track runs
    (as :func:`scene_environments` keeps them) not drawn before is drawn at random (uniformly among
    them); a map with none gives nothing. Ids ``<id>#x<f>:<col>,<row>``: the map's own id before
    ``#``, so the feature floor counts it as the same source map.
    """
    factors = np.asarray(check_zoom_factors(factors))
    rng = np.random.default_rng(seed)
    out = []
    for e in envs:
        m = OccupancyMap(e.map.data, 1.0, (0.0, 0.0, 0.0), e.id)  # a map cell as the unit of length
        taken: set[str] = set()
        for _ in range(per_map):
            f = int(rng.choice(factors))
            win = windows_for_map(m, 1.0 / f, size, stride, 0.0)
            for i in rng.permutation(len(win.offsets)):  # the windows in random order; the first with enough runs
                c, r = win.offsets[i]
                key = f"{e.id}#x{f}:{c},{r}"
                if key in taken:
                    continue
                one = Windows(win.blocked[i:i + 1], win.offsets[i:i + 1], win.cell_size)
                runs = window_runs(m, one, e.trajectories, min_length, min_points)[0]
                if len(runs) >= min_trajectories:
                    out.append(_window_environment(win.blocked[i], 1.0, key, runs))
                    taken.add(key)
                    break
    return out


def window_runs(m: OccupancyMap, win: Windows, tracks: list[np.ndarray], min_length: float = 8.0,
                min_points: int = 4) -> list[list[np.ndarray]]:
    """Cut tracks ``(T_i, 2)`` metres (``m``'s frame) into the runs inside each window of ``win``.

    Per window: the maximal runs of consecutive points inside it and on its free cells with at
    least ``min_points`` points and ``min_length`` cells of length, each ``(T, 2)`` window cells.
    """
    scale = m.resolution / win.cell_size
    size = win.blocked.shape[-1]
    cells = [m.world_to_grid(np.asarray(t, float)) * scale for t in tracks]  # model cells of the whole grid
    out = []
    for blocked, off in zip(win.blocked, win.offsets):  # windows x tracks: each a few array ops
        trajs = []
        for c in cells:
            local = c - off  # (T, 2) window cells
            col, row = np.floor(local[:, 0]).astype(int), np.floor(local[:, 1]).astype(int)
            inside = (col >= 0) & (col < size) & (row >= 0) & (row < size)
            ok = np.zeros(len(local), bool)
            ok[inside] = ~blocked[row[inside], col[inside]]
            trajs += [r for r in _runs(local, ok) if len(r) >= min_points and _length(r) >= min_length]
        out.append(trajs)
    return out


def _runs(points: np.ndarray, ok: np.ndarray) -> list[np.ndarray]:
    """Split ``(T, 2)`` points into the maximal runs of consecutive points where ``ok``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return [points[a:b] for a, b in zip(edges[::2], edges[1::2])]


def _length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
