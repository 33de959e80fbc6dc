"""Occupancy maps and their readers.

An :class:`OccupancyMap` follows ``nav_msgs/OccupancyGrid``: ``data[row, col]`` with row 0 at
the bottom (the origin side), values ``-1`` unknown and ``0..100`` occupancy probability.
The origin is the pose (x, y, yaw) of cell (0, 0)'s outer corner in the map frame, metres.
A point (x, y) in the grid's own frame lies in cell ``data[floor(y / res), floor(x / res)]``.

Occ-Traj120 maps are read with resolution 1 and origin (0, 0, 0), so their "metres" are the
dataset's cell units and its trajectory files need no conversion.
"""
from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MapFormatError

#: nav2's costmap convention: an OccupancyGrid value at or above this is an obstacle.
DEFAULT_OCCUPIED_THRESHOLD = 65
#: metres per cell a map may have: finer than a millimetre or coarser than a kilometre is a
#: broken header (a denormal float32 such as 1e-45 m would make every computation meaningless)
MIN_RESOLUTION, MAX_RESOLUTION = 1e-3, 1e3
#: pixels of a map_server image at most (a 10 km x 10 km building at 1 m, 10,000 x 10,000 at 5 cm)
MAX_IMAGE_CELLS = 100_000_000


@dataclass(frozen=True)
class OccupancyMap:
    """A 2-D occupancy grid with its geometry.

    Attributes:
        data: ``(H, W)`` int8, -1 unknown, 0..100 occupancy; row 0 at the origin (bottom).
        resolution: metres per cell, > 0.
        origin: (x, y, yaw) of the grid's corner in the map frame, metres and radians.
        name: a label for messages and output (file name or dataset id).
    """

    data: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "map"

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 2 or min(data.shape) < 1:
            raise MapFormatError(f"{self.name}: a map must be a non-empty 2-D grid, got shape {data.shape}")
        if not np.issubdtype(data.dtype, np.integer):
            raise MapFormatError(f"{self.name}: map values must be integers, got {data.dtype}")
        if data.min() < -1 or data.max() > 100:
            raise MapFormatError(f"{self.name}: map values must lie in -1..100, got {data.min()}..{data.max()}")
        if not (math.isfinite(self.resolution) and MIN_RESOLUTION <= self.resolution <= MAX_RESOLUTION):
            raise MapFormatError(f"{self.name}: resolution must be a finite number of metres in "
                                 f"[{MIN_RESOLUTION:g}, {MAX_RESOLUTION:g}], got {self.resolution:g}")
        if len(self.origin) != 3 or not all(math.isfinite(v) for v in self.origin):
            raise MapFormatError(f"{self.name}: origin must be three finite numbers (x, y, yaw), got {self.origin}")
        object.__setattr__(self, "data", data.astype(np.int8, copy=False))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (H, W)."""
        return self.data.shape  # type: ignore[return-value]

    def blocked(self, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> np.ndarray:
        """``(H, W)`` bool: occupied (value >= threshold) or unknown. Unknown is never free."""
        return (self.data < 0) | (self.data >= occupied_threshold)

    def occupied(self, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> np.ndarray:
        """``(H, W)`` bool: known occupied cells (the set the Hausdorff features compare)."""
        return self.data >= occupied_threshold

    def world_to_grid(self, xy: np.ndarray) -> np.ndarray:
        """Convert map-frame points to grid coordinates.

        Map-frame points ``(..., 2)`` metres -> continuous grid coordinates ``(..., 2)`` in cells
        (x along columns, y along rows), honouring the origin's position and yaw.
        """
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        dx = xy[..., 0] - ox
        dy = xy[..., 1] - oy
        gx = (c * dx + s * dy) / self.resolution
        gy = (-s * dx + c * dy) / self.resolution
        return np.stack([gx, gy], axis=-1)

    def grid_to_world(self, g: np.ndarray) -> np.ndarray:
        """Continuous grid coordinates ``(..., 2)`` cells -> map-frame points ``(..., 2)`` metres."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        gx = g[..., 0] * self.resolution
        gy = g[..., 1] * self.resolution
        return np.stack([ox + c * gx - s * gy, oy + s * gx + c * gy], axis=-1)

    def cells_blocked(self, g: np.ndarray, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> np.ndarray:
        """Tell which points are outside the map or in blocked cells.

        For grid coordinates ``(..., 2)`` (cells): True where the point is outside the map or in a
        blocked (occupied or unknown) cell.
        """
        return blocked_at(self.blocked(occupied_threshold), g)


def blocked_at(blocked: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Look up grid points in a blocked mask.

    ``(H, W)`` bool and grid coordinates ``(..., 2)`` (cells) -> ``(...)`` bool: True where the
    point is outside the grid, not finite, or in a True cell.
    """
    col = np.floor(g[..., 0])
    row = np.floor(g[..., 1])
    h, w = blocked.shape
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h) & np.isfinite(col) & np.isfinite(row)
    out = np.ones(g.shape[:-1], dtype=bool)
    out[inside] = blocked[row[inside].astype(np.intp), col[inside].astype(np.intp)]
    return out


def without_specks(m: OccupancyMap, min_area: float, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
                   ) -> tuple[OccupancyMap, int]:
    """Read occupied specks smaller than ``min_area`` m^2 as free -> (the map, how many specks).

    A speck is an 8-connected group of occupied cells (value >= ``occupied_threshold``); one of
    fewer than ``min_area / resolution^2`` cells becomes free (0), as a SLAM map's noise would be
    cleaned by hand for nav2. Unknown cells stay unknown. ``min_area`` 0: ``m`` itself, 0 specks.
    """
    if not min_area > 0:
        return m, 0
    from scipy import ndimage

    occupied = m.occupied(occupied_threshold)
    labels, n = ndimage.label(occupied, np.ones((3, 3), bool))
    cells = np.bincount(labels.ravel(), minlength=n + 1)  # cells per group; [0]: the unoccupied cells
    small = cells * m.resolution ** 2 < min_area
    small[0] = False
    if not small.any():
        return m, 0
    data = m.data.copy()
    data[small[labels]] = 0
    return OccupancyMap(data, m.resolution, m.origin, m.name), int(small.sum())


def without_unknown_holes(m: OccupancyMap, max_area: float, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
                          ) -> tuple[OccupancyMap, int]:
    """Read small holes of unknown in free space as free -> (the map, how many holes).

    A hole is an 8-connected group of unknown cells (value < 0) of fewer than ``max_area /
    resolution^2`` cells that touches neither the map's edge nor an occupied cell (value >=
    ``occupied_threshold``) among its 8 neighbours: free cells all round, the cells a SLAM map's
    beams passed by (far from the robot a room's floor is stippled with them), or the gaps a drawn
    map leaves between its polygons. It becomes free (0). Unknown inside a pillar (walled round) or
    beyond the explored space (it reaches the edge, or is larger) stays unknown. ``max_area`` 0:
    ``m`` itself, 0 holes.
    """
    if not max_area > 0:
        return m, 0
    from scipy import ndimage

    unknown = m.data < 0
    if not unknown.any():
        return m, 0
    labels, n = ndimage.label(unknown, np.ones((3, 3), bool))
    cells = np.bincount(labels.ravel(), minlength=n + 1)  # cells per group; [0]: the known cells
    hole = cells * m.resolution ** 2 < max_area
    hole[0] = False
    hole[np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))] = False  # the edge
    # a group with an occupied cell among its 8 neighbours has a cell within one cell of an occupied one
    near = ndimage.binary_dilation(m.occupied(occupied_threshold), np.ones((3, 3), bool)) & unknown
    hole[labels[near]] = False
    if not hole.any():
        return m, 0
    data = m.data.copy()
    data[hole[labels]] = 0
    return OccupancyMap(data, m.resolution, m.origin, m.name), int(hole.sum())


def shifted_grid(m: OccupancyMap, cols: int, rows: int | None = None) -> OccupancyMap:
    """Return ``m`` with ``cols`` columns of unknown cells added to the left and ``rows`` (default ``cols``) below.

    The same ground in the same frame (the origin moves back by as many cells, along its yaw), on
    a grid whose cells fall that many cells further along: what a prediction tiled on that grid
    owes to where the map's grid happened to fall (``octnet evaluate-tracks --grid-phases``), or
    a grid put on a lattice (``stable_windows``).
    """
    rows = cols if rows is None else rows
    if cols < 0 or rows < 0:
        raise ValueError(f"cells must be >= 0, got {cols} columns and {rows} rows")
    x, y = m.grid_to_world(np.array([-cols, -rows], float))
    return OccupancyMap(np.pad(m.data, ((rows, 0), (cols, 0)), constant_values=-1), m.resolution,
                        (float(x), float(y), m.origin[2]), m.name)


def moved_in_frame(m: OccupancyMap, cells: int) -> tuple[OccupancyMap, np.ndarray]:
    """Return ``m`` moved ``cells`` cells along both its grid axes in the frame, and that move ``(2,)`` metres.

    The same grid and cells, the ground elsewhere in the frame: points on it (tracks) move by the
    returned offset. A grid put on a lattice fixed in the frame (``stable_windows``) then falls
    elsewhere on the ground, which :func:`shifted_grid` cannot do (it keeps the ground in place,
    and with it the lattice's cells).
    """
    if cells < 0:
        raise ValueError(f"cells must be >= 0, got {cells}")
    x, y = m.grid_to_world(np.array([cells, cells], float))
    return (OccupancyMap(m.data, m.resolution, (float(x), float(y), m.origin[2]), m.name),
            np.array([x - m.origin[0], y - m.origin[1]]))


def same_building(old: OccupancyMap, new: OccupancyMap, occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD,
                  agreement: float = 0.9, max_checked: int = 200_000) -> bool:
    """Tell whether ``new`` is the building ``old`` is a map of, possibly grown or refined (a SLAM map).

    Same resolution and axes; ``new`` still knows (free or occupied) at least half of ``old``'s
    known cells, and at least ``agreement`` of the cells known in both say the same (occupied or
    not). Checked at the centres of up to ``max_checked`` of ``old``'s known cells.
    """
    if abs(old.resolution - new.resolution) > 1e-6 * old.resolution:
        return False
    if abs(math.remainder(old.origin[2] - new.origin[2], 2 * math.pi)) > 1e-6:
        return False
    idx = np.flatnonzero(old.data.ravel() >= 0)
    if len(idx) == 0:
        return True  # nothing known yet: nothing contradicts
    idx = idx[:: max(1, len(idx) // max_checked)]
    w = old.shape[1]
    centres = old.grid_to_world(np.stack([idx % w + 0.5, idx // w + 0.5], axis=1))
    g = new.world_to_grid(centres)
    col, row = np.floor(g[:, 0]).astype(np.int64), np.floor(g[:, 1]).astype(np.int64)
    h2, w2 = new.shape
    inside = (col >= 0) & (col < w2) & (row >= 0) & (row < h2)
    val = np.full(len(idx), -1, np.int16)
    val[inside] = new.data[row[inside], col[inside]]
    both = val >= 0
    if both.mean() < 0.5:
        return False
    same = (old.data.ravel()[idx][both] >= occupied_threshold) == (val[both] >= occupied_threshold)
    return bool(same.mean() >= agreement)


def from_binary(grid: np.ndarray, name: str = "map", resolution: float = 1.0,
                origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> OccupancyMap:
    """Build a map from a binary grid ``(H, W)`` (1/True occupied, 0 free), rows as given."""
    g = np.asarray(grid)
    if g.ndim != 2:
        raise MapFormatError(f"{name}: a binary map must be 2-D, got shape {g.shape}")
    if not np.isin(g, (0, 1)).all():
        raise MapFormatError(f"{name}: a binary map holds only 0 and 1")
    return OccupancyMap(np.where(g.astype(bool), 100, 0).astype(np.int8), resolution, origin, name)


def from_occupancy_grid(data, width: int, height: int, resolution: float,
                        origin: tuple[float, float, float] = (0.0, 0.0, 0.0), name: str = "map") -> OccupancyMap:
    """Build a map from OccupancyGrid-style row-major int8 data (-1 unknown, 0..100)."""
    arr = np.asarray(data)
    if width <= 0 or height <= 0:
        raise MapFormatError(f"{name}: width and height must be positive, got {width}x{height}")
    if arr.size != width * height:
        raise MapFormatError(f"{name}: data has {arr.size} values, expected width*height = {width * height}")
    return OccupancyMap(arr.astype(np.int16).reshape(height, width), resolution, origin, name)


_ROW = re.compile(r"\[([^\[\]]*)\]")


def read_occtraj_map(path: str | Path) -> OccupancyMap:
    """Read an Occ-Traj120 ``*_map.txt``: a binary grid printed by numpy, row r = grid row r."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise MapFormatError(f"cannot read map file {path}: {e.strerror}") from None
    except UnicodeDecodeError:
        raise MapFormatError(f"{path}: a binary file, not an Occ-Traj120 map (text rows like '[1 0 1 ...]')") from None
    rows = _ROW.findall(text)
    if not rows:
        raise MapFormatError(f"{path}: not an Occ-Traj120 map file (expected rows like '[1 0 1 ...]')")
    try:
        grid = [[int(v) for v in r.split()] for r in rows]
    except ValueError:
        raise MapFormatError(f"{path}: map rows must hold integers 0/1") from None
    if len({len(r) for r in grid}) != 1:
        raise MapFormatError(f"{path}: map rows have different lengths")
    name = path.name
    m = re.match(r"occtraj_(\w+?)_map\.txt$", name)
    return from_binary(np.array(grid), name=m.group(1) if m else path.stem)


def write_occtraj_map(grid: np.ndarray, path: str | Path) -> None:
    """Write a binary ``(H, W)`` grid in Occ-Traj120's text format."""
    g = np.asarray(grid).astype(int)
    lines = ["[" + " ".join(str(v) for v in row) + "]" for row in g]
    Path(path).write_text("[" + "\n ".join(lines) + "]\n")


def read_map_server_yaml(path: str | Path) -> OccupancyMap:
    """Read a nav2 map_server map (YAML + image).

    Read a nav2 map_server map (YAML + image), following nav2_map_server's map_io rules:
    v = gray/255, inverted (1 - v) unless ``negate``; trinary: occupied (100) where
    v >= occupied_thresh, free (0) where v <= free_thresh, unknown (-1) between; scale: values between
    the thresholds map linearly onto 0..100; raw: the gray value itself (> 100 unknown);
    pixels with alpha < 255 unknown (trinary, scale); the image's first row is the grid's top row.
    """
    import yaml  # local: only this reader needs it
    from PIL import Image

    path = Path(path)
    try:
        meta = yaml.safe_load(path.read_text())
    except OSError as e:
        raise MapFormatError(f"cannot read map YAML {path}: {e.strerror}") from None
    except UnicodeDecodeError:
        raise MapFormatError(f"{path}: a binary file, not a map_server YAML") from None
    except yaml.YAMLError as e:
        raise MapFormatError(f"{path}: not valid YAML ({e.__class__.__name__})") from None
    if not isinstance(meta, dict):
        raise MapFormatError(f"{path}: a map_server YAML must be a mapping with image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFormatError(f"{path}: missing '{key}'")
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise MapFormatError(f"{path}: mode must be trinary, scale or raw, got '{mode}'")
    try:
        resolution = float(meta["resolution"])
        origin = tuple(float(v) for v in meta["origin"])
        negate = bool(int(meta.get("negate", 0)))
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.25))
    except (TypeError, ValueError):
        raise MapFormatError(f"{path}: resolution, origin, negate and thresholds must be numbers") from None
    if len(origin) != 3:
        raise MapFormatError(f"{path}: origin must be [x, y, yaw], got {meta['origin']}")
    if not (0 <= free_t <= occ_t <= 1):
        raise MapFormatError(f"{path}: thresholds must satisfy 0 <= free_thresh <= occupied_thresh <= 1, "
                             f"got free_thresh {free_t:g}, occupied_thresh {occ_t:g}")
    image_path = Path(str(meta["image"]))
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the size is checked below
            img = Image.open(image_path)
    except Image.DecompressionBombError as e:
        raise MapFormatError(f"{path}: image {image_path} is too large for a map ({e})") from None
    except (OSError, ValueError) as e:
        raise MapFormatError(f"{path}: cannot read image {image_path}: {e}") from None
    if img.size[0] * img.size[1] > MAX_IMAGE_CELLS:
        raise MapFormatError(f"{path}: image {image_path} is too large for a map: {img.size[0]}x{img.size[1]} "
                             f"pixels, more than {MAX_IMAGE_CELLS:,}")
    try:
        img.load()
    except (OSError, ValueError) as e:
        raise MapFormatError(f"{path}: cannot read image {image_path}: {e}") from None

    has_alpha = img.mode in ("RGBA", "LA") or (img.mode == "P" and "transparency" in img.info)
    alpha = np.asarray(img.convert("RGBA"))[..., 3] if has_alpha else None
    # map_io averages the colour channels (Magick's "gray" of an RGB pixel is their mean).
    if img.mode in ("L", "LA", "I", "I;16", "1"):
        gray = np.asarray(img.convert("L"), dtype=np.float64)
    else:
        gray = np.asarray(img.convert("RGB"), dtype=np.float64).mean(axis=-1)

    if mode == "raw":
        raw = np.rint(gray).astype(np.int16)
        data = np.where(raw > 100, -1, raw)
    else:
        v = gray / 255.0
        if not negate:
            v = 1.0 - v
        data = np.full(v.shape, -1, dtype=np.int16)
        occ = v >= occ_t
        free = v <= free_t
        data[occ] = 100
        data[free] = 0
        if mode == "scale":
            mid = ~occ & ~free
            data[mid] = np.rint(100.0 * (v[mid] - free_t) / (occ_t - free_t)).astype(np.int16)
        if alpha is not None:
            data[alpha < 255] = -1
    return OccupancyMap(np.flipud(data).copy(), resolution, origin, path.name)


def write_map_server_yaml(m: OccupancyMap, yaml_path: str | Path) -> None:
    """Write a map as a trinary map_server YAML + PGM.

    Write ``m`` as a trinary map_server YAML + PGM (free 254, occupied 0, unknown 205; free_thresh
    0.196 keeps 205 unknown, as in nav2's tb3 maps).
    """
    from PIL import Image

    yaml_path = Path(yaml_path)
    pgm = yaml_path.with_suffix(".pgm")
    img = np.full(m.shape, 205, dtype=np.uint8)
    img[m.data == 0] = 254
    img[m.data >= DEFAULT_OCCUPIED_THRESHOLD] = 0
    Image.fromarray(np.flipud(img)).save(pgm)
    ox, oy, yaw = m.origin
    yaml_path.write_text(
        f"image: {pgm.name}\nmode: trinary\nresolution: {m.resolution}\n"
        f"origin: [{ox}, {oy}, {yaw}]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )


def read_map(path: str | Path) -> OccupancyMap:
    """Read a map file by its kind: ``.yaml``/``.yml`` map_server, ``.txt`` Occ-Traj120 text."""
    path = Path(path)
    if not path.exists():
        raise MapFormatError(f"map file not found: {path}")
    if path.is_dir():
        raise MapFormatError(f"{path} is a folder, not a map file")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return read_map_server_yaml(path)
    if suffix == ".txt":
        return read_occtraj_map(path)
    if suffix in (".pgm", ".png", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff"):
        raise MapFormatError(f"{path} is an image: give the map_server YAML that names it (image, resolution, "
                             "origin)")
    raise MapFormatError(f"{path}: unknown map format '{suffix or 'no extension'}'; expected a map_server YAML "
                         "(.yaml) or an Occ-Traj120 map (.txt)")
