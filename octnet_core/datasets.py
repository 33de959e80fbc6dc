"""Occ-Traj120 folders: ids, maps with their trajectories, splits by map, and the 8 symmetries.

Trajectories are lists of ``(T_i, 2)`` float arrays in the dataset's cell units
(x along columns, y along rows), as in its ``*_trajs.txt`` files.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DatasetError, MapFormatError
from .maps import OccupancyMap, read_occtraj_map


@dataclass(frozen=True)
class Environment:
    """One map with its observed trajectories."""

    map: OccupancyMap
    trajectories: list[np.ndarray]  # each (T_i, 2) float, cells

    @property
    def id(self) -> str:
        return self.map.name


def read_trajectories(path: str | Path) -> list[np.ndarray]:
    """Read an Occ-Traj120 ``*_trajs.txt``: blocks ``traj-K:`` + a line of x + a line of y."""
    path = Path(path)
    try:
        lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    except OSError as e:
        raise DatasetError(f"cannot read trajectory file {path}: {e.strerror}") from None
    trajs = []
    i = 0
    while i < len(lines):
        if not re.match(r"traj-\d+:$", lines[i]):
            raise DatasetError(f"{path}: line '{lines[i][:40]}' should be a 'traj-K:' header")
        if i + 2 >= len(lines):
            raise DatasetError(f"{path}: {lines[i]} lacks its x and y lines")
        try:
            xs = np.array(lines[i + 1].split(), dtype=float)
            ys = np.array(lines[i + 2].split(), dtype=float)
        except ValueError:
            raise DatasetError(f"{path}: {lines[i]} must be followed by a line of x and a line of y numbers") from None
        if xs.size != ys.size or xs.size < 2:
            raise DatasetError(f"{path}: {lines[i]} has {xs.size} x and {ys.size} y values (need equal, >= 2)")
        trajs.append(np.stack([xs, ys], axis=1))
        i += 3
    if not trajs:
        raise DatasetError(f"{path}: no trajectories")
    return trajs


def list_ids(dataset: str | Path) -> list[str]:
    """Sorted ids of the maps in an Occ-Traj120 folder."""
    d = Path(dataset)
    if not d.is_dir():
        raise DatasetError(f"dataset folder not found: {d}")
    ids = sorted(m.group(1) for p in d.iterdir() if (m := re.match(r"occtraj_(\w+?)_map\.txt$", p.name)))
    if not ids:
        raise DatasetError(f"{d}: no occtraj_<ID>_map.txt files")
    return ids


def read_ids(path: str | Path) -> list[str]:
    """Read an id list: one id per line, '#' comments and blank lines ignored."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise DatasetError(f"cannot read id list {p}: {e.strerror}") from None
    ids = [ln.split("#", 1)[0].strip() for ln in text.splitlines()]
    ids = [i for i in ids if i]
    if not ids:
        raise DatasetError(f"{p}: the id list is empty")
    return ids


def load_environment(dataset: str | Path, env_id: str) -> Environment:
    """Load one map and its trajectories from an Occ-Traj120 folder."""
    d = Path(dataset)
    map_path = d / f"occtraj_{env_id}_map.txt"
    traj_path = d / f"occtraj_{env_id}_trajs.txt"
    if not map_path.exists():
        raise DatasetError(f"{d}: no map for id '{env_id}' ({map_path.name} missing)")
    try:
        m = read_occtraj_map(map_path)
    except MapFormatError as e:
        raise DatasetError(str(e)) from None
    trajs = read_trajectories(traj_path) if traj_path.exists() else []
    return Environment(m, trajs)


def load_environments(dataset: str | Path, ids: list[str] | None = None) -> list[Environment]:
    """Load the listed environments (all in the folder when ``ids`` is None)."""
    ids = list_ids(dataset) if ids is None else ids
    return [load_environment(dataset, i) for i in ids]


def split_ids(ids: list[str], n_val: int, seed: int = 0) -> tuple[list[str], list[str]]:
    """Split map ids (never trajectories) into (train, validation) with a seeded permutation."""
    if not 0 < n_val < len(ids):
        raise DatasetError(f"validation size must be in 1..{len(ids) - 1}, got {n_val}")
    perm = np.random.default_rng(seed).permutation(len(ids))
    val = sorted(ids[i] for i in perm[:n_val])
    train = sorted(ids[i] for i in perm[n_val:])
    return train, val


# --- the 8 symmetries of a square grid (dihedral group D4) ---------------------------------
# A symmetry is (transpose, flip_x, flip_y), applied in that order, to grid and points alike.
SYMMETRIES: tuple[tuple[bool, bool, bool], ...] = tuple(
    (t, fx, fy) for t in (False, True) for fx in (False, True) for fy in (False, True)
)


def transform_grid(grid: np.ndarray, sym: tuple[bool, bool, bool]) -> np.ndarray:
    """Apply a symmetry to ``(..., H, W)`` grids (rows = y, cols = x)."""
    t, fx, fy = sym
    g = np.swapaxes(grid, -1, -2) if t else grid
    if fx:
        g = g[..., :, ::-1]
    if fy:
        g = g[..., ::-1, :]
    return np.ascontiguousarray(g)


def transform_points(xy: np.ndarray, sym: tuple[bool, bool, bool], shape: tuple[int, int]) -> np.ndarray:
    """Apply a symmetry to points ``(..., 2)`` in cells on a grid of ``shape`` (H, W) before it."""
    t, fx, fy = sym
    h, w = shape
    p = xy[..., ::-1] if t else xy
    if t:
        h, w = w, h
    p = p.copy()
    if fx:
        p[..., 0] = w - p[..., 0]
    if fy:
        p[..., 1] = h - p[..., 1]
    return p


def augment(envs: list[Environment]) -> list[Environment]:
    """Each environment under all 8 symmetries (map and trajectories together); names get '#k'."""
    out = []
    for env in envs:
        g = env.map.data
        for k, sym in enumerate(SYMMETRIES):
            m = OccupancyMap(transform_grid(g, sym), env.map.resolution, env.map.origin,
                             env.id if k == 0 else f"{env.id}#{k}")
            out.append(Environment(m, [transform_points(t, sym, g.shape) for t in env.trajectories]))
    return out


def write_trajectories(trajectories: list[np.ndarray], path: str | Path) -> None:
    """Write trajectories in Occ-Traj120's ``*_trajs.txt`` format."""
    blocks = []
    for k, t in enumerate(trajectories):
        xs = " ".join(f"{v:5.2f}" for v in t[:, 0])
        ys = " ".join(f"{v:5.2f}" for v in t[:, 1])
        blocks.append(f"traj-{k}:\n{xs}\n{ys}")
    Path(path).write_text("\n".join(blocks) + "\n")


def write_environment(env: Environment, folder: str | Path) -> None:
    """Write one environment into an Occ-Traj120-style folder (map file and trajectory file)."""
    from .maps import write_occtraj_map

    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    write_occtraj_map(env.map.data >= 65, d / f"occtraj_{env.id}_map.txt")
    write_trajectories(env.trajectories, d / f"occtraj_{env.id}_trajs.txt")
