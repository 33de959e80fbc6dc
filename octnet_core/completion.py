"""Completing observed tracks: where will *this* person go.

OCTNet's p(w | phi) is a mixture of Gaussians over RBF weights (a Laplace component is replaced by
the Gaussian of its mean and variance, see :meth:`~octnet_core.octnet.OCTNet.mixture`): diagonal
in cells for a model in standardised units, and for a whitened one (``whiten``, the shipped
default) diagonal on the weights' principal axes, so that within a coordinate a component's
weights are correlated and the observed points move the whole curve, not only the RBF weights
next to them.
A person's recent positions are linear observations of those weights, ``y_i = Phi(tau_i) w + e``
with ``e ~ N(0, sigma^2)``, so conditioning is closed-form: each component's Gaussian is
conditioned on the points and the components are reweighted by their marginal likelihood
``N(y; Phi mu_q, Phi S_q Phi^T + sigma^2 I)``. The unknown tau of the observed points is searched:
for each component, the last point is put at the tau of the component's mean curve nearest to
it (and 2 cells of arc length before and after), and every other point at the tau where that
mean curve is as much arc length earlier as the point is back along the track
(:func:`_aligned_taus`); the hypotheses are mixed like components, by marginal likelihood
(uniform prior). A component whose mean curve runs the other way, or passes far away, explains
the points badly and gets little weight. (``ALIGN = False``: a grid of hypotheses shared by all
components, tau of the last point x tau per cell; measured worse.)

Per observed track: one model window is cut from the map (on the same grid along the walls as
:func:`~octnet_core.prediction.predict` uses) around the span of the track and its likely
future; posterior weights are drawn with Matheron's rule (a prior draw corrected by the
observation residual: no posterior covariance to factorise); each curve is followed from the
hypothesised tau of the last point, moved to start exactly at the last observed position, and
walked at the person's speed (over the last ``speed_steps`` steps), straight on past the curve's
end if it is shorter than the horizon.

The map model's candidates are mixed with the person's own motion, ``kinematic_share`` of the
candidates going straight on at the last step's heading (spread ``heading_sd``) -- the
constant-velocity predictor with noise, as a mixture component -- and every candidate's speed is
drawn about the person's (``log_speed_sd``). The map's candidates are also weighed by the person's
motion: one is kept with probability ``exp(-turn^2 / (2 heading_sd^2))``, turn = its overall
direction against the last step's (the components' diagonal covariances carry no momentum, so a
curve conditioned on the points can still turn back right after them; measured on ETH).

Completions are checked against the map at its own resolution, whole segments included; if too
few are wholly free after ``completion_rounds`` rounds, the rest are the candidates with the
longest free beginning, stopping (holding their last free pose) where they would meet an
obstacle or unknown space. Every returned completion lies in free space, or, for a person
observed inside what the map calls blocked (a head annotated over a shop facade), no deeper in
blocked cells than the person already was (at most ``MAX_TOLERANCE``), or than
``obstacle_tolerance`` (default 0). Finished tracks of the building (``history``) show where the
map is wrong in the same way: the blocked cells they walked through, and those within
``WALKED_RADIUS`` of them, count as free (:meth:`History.opened`).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import OctnetError
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .orientation import MIN_TURN, aligned, wall_angle
from .prediction import check_ranges, setting
from .heatmap import crossed_cells
from .tracks import resample_by_length
from scipy import ndimage
from scipy.special import ndtri

from .windows import DEFAULT_CELL_SIZE, disc, resample_blocked

HISTORY_POINTS = 8  # observed points conditioned on at most (the latest, spread over the history)
TAU_LAST = np.linspace(0.1, 0.9, 9)  # hypotheses: tau of the last observed point
PATH_CELLS = np.geomspace(16.0, 96.0, 4)  # hypotheses: the person's path length in the window (cells)
TOP_COMPONENTS = 64  # at most this many of a window's components (by prior weight) are conditioned: all of the
#                     shipped models' 60 (24 was faster and worse for the posterior alone: docs/RESULTS.md)
MIN_TAU = -0.05  # grid hypotheses: an observed point may sit this far before the curve's start
ALIGN = True  # tau hypotheses aligned to each component's mean curve (False: the grid)
ALIGN_POINTS = 101  # the mean curves are searched at this many tau
ALIGN_SHIFTS = np.array([-2.0, 0.0, 2.0])  # cells of arc length: the last point at, before, after the nearest
CURVE_POINTS = 64  # the followed part of a curve is evaluated at this many tau
CHUNK = 1  # observations conditioned in one batch: larger batches measured no faster per track (they are
#           already batches of 80 candidates), and one at a time lets a caller stream them
DRAWS_PER_ROUND = 4  # candidates per wanted completion and round
MAX_TOLERANCE = 1.0  # metres: completions never go deeper into an obstacle than this
INSIDE_MARGIN = 0.0  # metres beyond its own observed depth a person seen inside blocked cells may go
MASKED_SD = 1e4  # cells: the noise of a padded (absent) observation, which then carries no information
QMC = True  # the own-motion candidates' noise from a shifted Sobol net (False: independent draws)
WALK_ON_TURN = math.radians(10.0)  # walk_on: the turns tried at each step, in steps of this up to 90 degrees
WALKED_RADIUS = 0.25  # metres (a body radius): blocked cells this near a finished track's points inside blocked
#                      cells count as free for completions (people walked there: the map is wrong there)


@dataclass(frozen=True)
class CompletionSettings:
    """How observed tracks are completed (the node's parameters of the same names)."""

    conditioned_per_track: int = setting(20, 1, 1000, "completions published per observed track")
    conditioned_horizon_s: float = setting(4.8, 0.1, 600.0, "seconds a completion reaches beyond the last "
                                           "observed pose")
    conditioned_step_s: float = setting(0.4, 0.01, 60.0, "seconds between a completion's poses")
    conditioned_history_s: float = setting(3.2, 0.1, 600.0, "seconds of the observed track conditioned on "
                                           "(its latest; at most 8 points of them)")
    observation_noise: float = setting(0.25, 0.01, 10.0, "metres: standard deviation of an observed position "
                                       "about the person's smooth path")
    kinematic_share: float = setting(0.9, 0.0, 1.0, "share of candidates drawn from the person's own motion "
                                     "(straight on at the observed heading and speed, with heading_sd and "
                                     "log_speed_sd) instead of the map model's posterior")
    heading_sd: float = setting(0.25, 0.0, 3.2, "radians: spread of the heading of the person's-own-motion "
                                "candidates about the last observed step's")
    log_speed_sd: float = setting(0.25, 0.0, 3.0, "spread of every candidate's speed about the observed speed "
                                  "(standard deviation of its logarithm)")
    speed_steps: int = setting(1, 1, 100, "the observed speed is the mean over the track's last this many steps")
    obstacle_tolerance: float = setting(0.0, 0.0, 1.0, "metres a completion may reach into blocked cells (for "
                                        "maps known to be imprecise); 0: free space only, except as deep as the "
                                        "person's own observed positions already are")
    history_weight: float = setting(10.0, 0.0, 1e6, "finished tracks of this building: with n of them passing "
                                    "within history_radius of the person, heading the same way (within 45 degrees), "
                                    "n / (history_weight + n) of the candidates follow them on")
    history_radius: float = setting(1.0, 0.0, 100.0, "metres: a finished track passing this close to the "
                                    "person's last position counts for its completions")
    completion_rounds: int = setting(4, 1, 100, "rounds of candidates (4 x conditioned_per_track each) before "
                                     "completions that meet an obstacle are cut there instead")
    walk_on: bool = setting(True, description="one of each person's completions walks straight on at the "
                            "observed heading and speed, turning at each step only as far as the map makes it "
                            "(the least turn, in steps of WALK_ON_TURN up to 90 degrees, that keeps the step "
                            "free; it stops where none does); false: all are drawn")
    conditioned_symmetry_search: bool = setting(False, description="encode each person's window in its 8 "
                                                "symmetries too (the prior's symmetry_search): 8x the features, "
                                                "about twice a completion's time, measured no better")

    def __post_init__(self) -> None:
        check_ranges(self)

    @property
    def times(self) -> np.ndarray:
        """``(P + 1,)`` seconds after the last observation of a completion's poses (0 first)."""
        n = max(1, int(math.floor(self.conditioned_horizon_s / self.conditioned_step_s + 1e-9)))
        return np.arange(n + 1) * self.conditioned_step_s


@dataclass(frozen=True)
class Observation:
    """One person's track so far: times ``(n,)`` seconds, strictly increasing; points ``(n, 2)`` metres."""

    t: np.ndarray
    xy: np.ndarray

    def __post_init__(self) -> None:
        t, xy = np.asarray(self.t, float).reshape(-1), np.asarray(self.xy, float)
        if xy.shape != (len(t), 2):
            raise ValueError(f"an observed track needs (n, 2) points for its n times, got {xy.shape} for {len(t)}")
        if len(t) < 2:
            raise ValueError(f"an observed track needs at least 2 poses, got {len(t)}")
        if not (np.isfinite(t).all() and np.isfinite(xy).all()):
            raise ValueError("an observed track's times and positions must be finite")
        if not (np.diff(t) > 0).all():
            raise ValueError("an observed track's time stamps must increase strictly")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "xy", xy)


@dataclass(frozen=True)
class Completion:
    """Completions of one observed track.

    ``paths`` ``(K, P + 1, 2)`` metres, map frame, pose 0 the last observed position, pose j at
    ``times[j]`` seconds after it; ``cut`` ``(K,)``: the completion stops where it would have met an
    obstacle, or is one of the least plausible candidates (the fallback when too few are wholly
    free and plausible); ``speed`` m/s, the person's observed speed.
    """

    paths: np.ndarray
    times: np.ndarray
    cut: np.ndarray
    speed: float


@dataclass(frozen=True)
class MapFrame:
    """A map prepared for completions (built once per map): its blocked cells and the model's grid."""

    map: OccupancyMap
    blocked: np.ndarray  # (H, W) bool, the map's own cells
    grid_map: OccupancyMap  # the map on a grid along its walls (same map frame), or the map itself
    model_blocked: np.ndarray  # (h, w) bool, grid_map at cell_size
    cell_size: float

    @classmethod
    def build(cls, m: OccupancyMap, cell_size: float = DEFAULT_CELL_SIZE, align_to_walls: bool = True,
              occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> "MapFrame":
        if not cell_size > 0:
            raise OctnetError("completions need a model cell size > 0 (the matched size, 0, is not supported)")
        g = m
        if align_to_walls:
            turn = wall_angle(m, occupied_threshold)
            if abs(turn) >= MIN_TURN:
                g = aligned(m, turn)
        blocked = m.blocked(occupied_threshold)
        return cls(m, blocked, g, resample_blocked(g, cell_size, occupied_threshold), float(cell_size))

    @functools.cached_property  # works on a frozen dataclass: it writes the instance __dict__ directly
    def depth(self) -> np.ndarray:
        """``(H, W)`` uint8: cells from each blocked cell to the nearest free one (0 on free cells, 255 at most).

        Computed on first use (only tracks inside blocked cells, or a tolerance, need it) and kept:
        a byte per cell, so a 25-million-cell map costs 25 MB, not 200.
        """
        d = ndimage.distance_transform_edt(self.blocked) if (~self.blocked).any() \
            else np.full(self.blocked.shape, 255.0)
        return np.minimum(np.ceil(d), 255).astype(np.uint8)

    def depth_at(self, xy: np.ndarray) -> np.ndarray:
        """Metres ``(...)`` from free space of the cells under map-frame points ``(..., 2)`` (inf off the map)."""
        g = self.map.world_to_grid(xy)
        col, row = np.floor(g[..., 0]), np.floor(g[..., 1])
        h, w = self.blocked.shape
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        out = np.full(col.shape, np.inf)
        rr, cc = row[inside].astype(np.intp), col[inside].astype(np.intp)
        if self.blocked[rr, cc].any():
            cells = self.depth[rr, cc].astype(float)
            out[inside] = np.where(cells >= 255, np.inf, cells * self.map.resolution)
        else:
            out[inside] = 0.0
        return out

    def to_cells(self, xy: np.ndarray) -> np.ndarray:
        """Map-frame metres ``(..., 2)`` -> model grid cells ``(..., 2)`` (x along columns)."""
        return self.grid_map.world_to_grid(xy) * (self.grid_map.resolution / self.cell_size)

    def to_world(self, cells: np.ndarray) -> np.ndarray:
        """Model grid cells ``(..., 2)`` -> map-frame metres ``(..., 2)``."""
        return self.grid_map.grid_to_world(cells * (self.cell_size / self.grid_map.resolution))

    @functools.cached_property
    def _padded_blocked(self) -> np.ndarray:
        """``(H + 2, W + 2)`` bool: :attr:`blocked` in a border of blocked cells (off the map is blocked)."""
        return np.pad(self.blocked, 1, constant_values=True)

    @functools.cached_property
    def _padded_depth(self) -> np.ndarray:
        """``(H + 2, W + 2)`` uint8: :attr:`depth` in a border of 255 (off the map: never free)."""
        return np.pad(self.depth, 1, constant_values=255)

    @functools.cached_property
    def clearance(self) -> np.ndarray:
        """``(H + 2, W + 2)`` uint8, padded as :attr:`_padded_blocked`: cells to the nearest blocked cell.

        From each cell's centre to the nearest blocked cell's, in the chessboard metric (the larger
        of the row and column steps: never more than the Euclidean distance, so a bound on it holds
        for the Euclidean one); off the map is blocked; 0 on blocked cells, 255 at most. Computed on
        first use and kept (a byte per cell); lets :meth:`first_blocked` pass whole segments in the
        open without looking along them. A chamfer transform: on a 25-million-cell map 0.4 s and
        about 310 MiB while it runs, against 2.4 s and 790 MiB for the Euclidean one.
        """
        d = ndimage.distance_transform_cdt(~self._padded_blocked, metric="chessboard")
        return np.minimum(d, 255).astype(np.uint8)

    def _padded_index(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid points ``(..., 2)`` (cells, finite) -> (row, col) ``(...)`` into the padded grids.

        Points off the map land on the padded grids' border.
        """
        h, w = self.blocked.shape
        cells = np.floor(g)
        col = np.clip(cells[..., 0], -1, w).astype(np.intp) + 1
        row = np.clip(cells[..., 1], -1, h).astype(np.intp) + 1
        return row, col

    def _in_the_open(self, g: np.ndarray, length: np.ndarray) -> np.ndarray:
        """``(D, P)`` bool: the segments that surely touch no blocked cell, by their ends' :attr:`clearance`.

        Segments between grid points ``(D, P + 1, 2)`` (cells, finite), ``length`` ``(D, P)`` cells.
        """
        room = self.clearance[self._padded_index(g)] - 2 ** 0.5  # (D, P + 1)
        return room[:, :-1] + room[:, 1:] > length

    def first_blocked(self, poses: np.ndarray, tolerance: np.ndarray | float = 0.0) -> np.ndarray:
        """Return ``(D,)``: the first segment of each pose sequence ``(D, P + 1, 2)`` metres touching a blocked cell.

        Segments are checked every half map cell; ``P`` where none does. A blocked cell within
        ``tolerance`` ``(D,)`` metres of free space counts as free (see :func:`complete`). Off the
        map, and a segment with a non-finite end, is blocked.

        A segment in the open is passed first, exactly: a point within ``r`` cells of a pose lies in
        a cell whose centre is within ``r + sqrt 2`` of the pose's cell's centre, so a segment of
        ``L`` cells whose ends have clearances ``c0, c1`` (:attr:`clearance`, at most the Euclidean
        ones) with ``c0 + c1 - 2 sqrt 2 > L`` touches no blocked cell; only the others are looked
        along.
        """
        tolerance = np.broadcast_to(np.asarray(tolerance, float), poses.shape[:1])
        d, n = poses.shape[0], poses.shape[1] - 1
        if d == 0:
            return np.zeros(0, np.intp)
        finite = np.isfinite(poses).all(axis=-1)  # (D, P + 1)
        # (D, P + 1, 2) cells: the map's transform is linear, so points between poses are interpolated in cells
        g = self.map.world_to_grid(np.where(finite[..., None], poses, 0.0))
        seg = np.diff(g, axis=1)  # (D, P, 2) cells
        length = np.sqrt((seg * seg).sum(-1))  # (D, P)
        finite_seg = finite[:, :-1] & finite[:, 1:]
        hit = ~finite_seg
        look = np.flatnonzero(finite_seg & ~self._in_the_open(g, length))  # segments not surely free
        if len(look):
            sub = int(min(64, max(1, math.ceil(length.reshape(-1)[look].max() / 0.5))))
            f = (np.arange(sub) + 1.0) / sub
            start = g[:, :-1].reshape(-1, 2)[look]
            at = self._padded_index(start[:, None, :] + seg.reshape(-1, 2)[look][:, None, :] * f[None, :, None])
            if (tolerance > 0).any():  # (S, sub) looks along the S segments
                depth = self._padded_depth[at]
                tol = tolerance[look // n][:, None]
                bad = (depth >= 255) | (depth * self.map.resolution > tol)
            else:  # free space only: the blocked grid itself
                bad = self._padded_blocked[at]
            hit.reshape(-1)[look] = bad.any(axis=1)
        return np.where(hit.any(axis=1), hit.argmax(axis=1), n)


def complete(model, frame: MapFrame, observations: list[Observation],
             s: CompletionSettings = CompletionSettings(), seed: int | None = 0,
             history: "History | None" = None) -> list[Completion]:
    """Complete each observed track (map-frame metres) with ``s.conditioned_per_track`` futures.

    ``model`` needs :meth:`mixture` (OCTNet, Normal or Laplace, and the unconditional baseline);
    other models raise :class:`OctnetError`. ``history``: finished tracks of people seen in this
    building; where some pass the person heading the same way, a share of the candidates follow
    them on (see :class:`History`).
    """
    if not hasattr(model, "mixture"):
        raise OctnetError(f"completions condition a Gaussian mixture; the {model.method} model has none "
                          "(use an OCTNet model)")
    if history is not None and len(history):
        frame = history.opened(frame)
    rng = np.random.default_rng(seed)
    out: list[Completion] = []
    for i in range(0, len(observations), CHUNK):  # chunks of observations, each one batch
        out += _complete_chunk(model, frame, observations[i:i + CHUNK], s, rng, history=history)
    return out


class History:
    """Finished tracks of people seen in this building, ready to be followed from any position.

    Built once from tracks ``(T_i, 2)`` metres: every point with its track, its arc length along
    the track and the track's heading there. Where the tracks ran through cells the map calls
    blocked (a door closed when the map was made, a low obstacle, annotated heads over a facade),
    the map is wrong: :meth:`opened` frees those cells for completions.
    """

    MAX_TURN = math.radians(45.0)  # a track counts only where it heads within this of the person

    def __init__(self, tracks: list[np.ndarray], previous: "History | None" = None):
        self.tracks = [np.asarray(t, float) for t in tracks if len(t) >= 2]
        step = [np.diff(t, axis=0) for t in self.tracks]
        arcs = [np.concatenate([[0.0], np.cumsum(np.linalg.norm(d, axis=1))]) for d in step]
        # per point of every track (N,): position, its track, arc length along it, the track's length, heading
        self.xy = np.concatenate(self.tracks) if self.tracks else np.zeros((0, 2))
        self.owner = np.concatenate([np.full(len(t), i) for i, t in enumerate(self.tracks)] + [np.zeros(0, np.intp)])
        self.arc = np.concatenate(arcs + [np.zeros(0)])
        self.total = np.concatenate([np.full(len(a), a[-1]) for a in arcs] + [np.zeros(0)])
        d = np.concatenate([np.concatenate([e, e[-1:]]) for e in step] + [np.zeros((0, 2))])
        self.heading = np.arctan2(d[:, 1], d[:, 0])
        # per track (the same array objects as ``previous``'s keep theirs): the blocked cells it walked
        # through on the frame ``_walked_on``; and the last opened frame
        self._walked_on: MapFrame | None = previous._walked_on if previous is not None else None
        self._walked: dict[int, tuple[np.ndarray, np.ndarray]] = dict(previous._walked) if previous is not None else {}
        self._opened: tuple[MapFrame, MapFrame] | None = None

    def opened(self, frame: MapFrame) -> MapFrame:
        """Return ``frame`` with the blocked cells these tracks walked through counted free.

        Every track segment is sampled every half map cell; the blocked cells within
        ``WALKED_RADIUS`` of a sample that lies in a blocked cell become free (samples in free cells
        open nothing, so a track along a wall leaves the wall). The same frame as given when no
        track enters a blocked cell. Kept for the next call with the same frame, and each track's
        cells for a History built with this one as ``previous`` (a node adding one finished track
        computes that track's cells only).
        """
        if self._opened is not None and self._opened[0] is frame:
            return self._opened[1]
        if self._walked_on is not frame:
            self._walked_on, self._walked = frame, {}
        todo = [t for t in self.tracks if self._walked.get(id(t), (None,))[0] is not t]
        for t, cells in zip(todo, _walked_cells(frame, todo)):
            self._walked[id(t)] = (t, cells)
        live = {id(t) for t in self.tracks}
        self._walked = {k: v for k, v in self._walked.items() if k in live}  # forget dropped tracks
        flat = np.unique(np.concatenate([self._walked[id(t)][1] for t in self.tracks] + [np.zeros(0, np.int64)]))
        out = frame
        if len(flat):
            h, w = frame.blocked.shape
            shape = disc(WALKED_RADIUS / frame.map.resolution)  # the cells within the radius, about each
            off = np.argwhere(shape) - shape.shape[0] // 2  # (k, 2) row, col
            rows = (flat // w)[:, None] + off[None, :, 0]
            cols = (flat % w)[:, None] + off[None, :, 1]
            ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
            blocked = frame.blocked.copy()
            blocked[rows[ok], cols[ok]] = False
            out = dataclasses.replace(frame, blocked=blocked)
        self._opened = (frame, out)
        return out

    def __len__(self) -> int:
        return len(self.tracks)

    def continuations(self, last: np.ndarray, heading: float, radius: float, length: float) -> np.ndarray:
        """Curves ``(C, CURVE_POINTS, 2)`` metres: each matching track, on from its point nearest ``last``.

        A track matches where it passes within ``radius`` of ``last`` heading within 45 degrees of
        ``heading``; it is followed for ``length`` metres (or to its end, at least 0.5 m).
        """
        if not len(self.xy):
            return np.zeros((0, CURVE_POINTS, 2))
        dist = np.linalg.norm(self.xy - last, axis=1)
        turn = np.abs(np.angle(np.exp(1j * (self.heading - heading))))
        ok = (dist <= radius) & (turn <= self.MAX_TURN)
        if not ok.any():
            return np.zeros((0, CURVE_POINTS, 2))
        idx = np.flatnonzero(ok)
        order = np.lexsort((dist[idx], self.owner[idx]))  # per track, the nearest point first
        idx = idx[order]
        first = idx[np.concatenate([[True], self.owner[idx][1:] != self.owner[idx][:-1]])]

        first = first[self.total[first] - self.arc[first] >= 0.5]  # at least half a metre still to go
        out = [resample_by_length(self.tracks[self.owner[j]], CURVE_POINTS, self.arc[j],
                                  min(self.total[j], self.arc[j] + length)) for j in first]  # a handful of tracks
        return np.array(out).reshape(-1, CURVE_POINTS, 2)


def _walked_cells(frame: MapFrame, tracks: list[np.ndarray]) -> list[np.ndarray]:
    """Per track ``(T_i, 2)`` metres: ``(n_i,)`` flat indices (row * W + col) of the blocked map cells it walked."""
    if not tracks:
        return []
    owner, cell = crossed_cells(frame.map, tracks)  # sorted by track
    inside = frame.blocked.ravel()[cell]
    owner, cell = owner[inside], cell[inside]
    return np.split(cell, np.searchsorted(owner, np.arange(1, len(tracks))))


@dataclass(frozen=True)
class _Prepared:
    """Observations of one chunk, padded.

    Window offsets ``(B, 2)``, window grids ``(B, S, S)``, conditioned points in window cells
    ``(B, n, 2)`` with mask ``(B, n)``, arc length of each to the last point ``(B, n)`` cells,
    last positions ``(B, 2)`` metres, speeds ``(B,)`` m/s, headings ``(B,)`` radians; tolerance
    ``(B,)`` metres: how far into blocked cells the person's conditioned positions are (a person
    observed inside an obstacle shows that the map is that wrong there: completions may go as
    deep).
    """

    offsets: np.ndarray
    windows: np.ndarray
    local: np.ndarray
    mask: np.ndarray
    back: np.ndarray
    last: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    tolerance: np.ndarray


def _prepare(frame: MapFrame, observations: list[Observation], size: int, s: CompletionSettings,
             offsets: np.ndarray | None = None) -> _Prepared:
    b = len(observations)
    local = np.zeros((b, HISTORY_POINTS, 2))
    mask = np.zeros((b, HISTORY_POINTS), bool)
    speed = np.zeros(b)
    last = np.zeros((b, 2))
    heading = np.zeros(b)  # radians, map frame: the last observed step's
    hist = []
    for k, o in enumerate(observations):  # per track: pick its conditioned points (a handful of array ops)
        idx = np.flatnonzero(o.t >= o.t[-1] - s.conditioned_history_s - 1e-9)
        if len(idx) < 2:
            idx = np.arange(len(o.t) - 2, len(o.t))
        idx = idx[np.unique(np.round(np.linspace(0, len(idx) - 1, min(len(idx), HISTORY_POINTS))).astype(int))]
        xy = o.xy[idx]
        j = max(0, len(o.t) - 1 - s.speed_steps)
        speed[k] = np.linalg.norm(np.diff(o.xy[j:], axis=0), axis=1).sum() / (o.t[-1] - o.t[j])
        step = o.xy[-1] - o.xy[-2]
        heading[k] = math.atan2(step[1], step[0])
        last[k] = o.xy[-1]
        hist.append(xy)
    n = np.array([len(x) for x in hist])
    cells = np.zeros((b, HISTORY_POINTS, 2))
    for k, x in enumerate(hist):
        cells[k, HISTORY_POINTS - len(x):] = frame.to_cells(x)  # right-aligned: the last point is column -1
        mask[k, HISTORY_POINTS - len(x):] = True
    first = cells[np.arange(b), HISTORY_POINTS - n]
    end = cells[:, -1]
    move = end - first
    norm = np.linalg.norm(move, axis=1, keepdims=True)
    towards = np.where(norm > 1e-9, move / np.maximum(norm, 1e-9), 0.0)
    ahead = speed * s.conditioned_horizon_s / frame.cell_size  # cells
    centre = 0.5 * (first + end + towards * ahead[:, None])
    # the last point must be in the window, well inside it: otherwise centre the window on it
    far = np.abs(centre - end).max(axis=1) > 0.4 * size
    centre[far] = end[far]
    off = np.floor(centre - size / 2).astype(np.intp) if offsets is None else np.asarray(offsets, np.intp)
    padded = np.pad(frame.model_blocked, size, constant_values=True)
    rows = off[:, 1, None] + size + np.arange(size)[None]
    cols = off[:, 0, None] + size + np.arange(size)[None]
    windows = padded[rows[:, :, None], cols[:, None, :]]  # (B, S, S)
    local = cells - off[:, None, :]
    mask &= ((local >= 0) & (local < size)).all(axis=-1)
    step = np.where(mask[:, 1:] & mask[:, :-1], np.linalg.norm(np.diff(local, axis=1), axis=-1), 0.0)
    back = np.concatenate([np.cumsum(step[:, ::-1], axis=1)[:, ::-1], np.zeros((b, 1))], axis=1)
    # the map is at least as wrong near a person as the person's own observed positions show
    depth = np.array([frame.depth_at(x).max() for x in hist])
    tolerance = np.maximum(np.minimum(np.where(depth > 0, depth + frame.map.resolution + INSIDE_MARGIN, 0.0),
                                      MAX_TOLERANCE),
                           s.obstacle_tolerance)
    return _Prepared(off, windows, local, mask, back, last, speed, heading, tolerance)


def _complete_chunk(model, frame: MapFrame, observations: list[Observation], s: CompletionSettings,
                    rng: np.random.Generator, offsets: np.ndarray | None = None,
                    history: History | None = None) -> list[Completion]:
    size = model.window_shape[0]
    emb = model.embedding
    m_basis = emb.n_basis
    p = _prepare(frame, observations, size, s, offsets)
    b = len(observations)
    # (B, Q), (B, Q, 2M) cells, (B, Q, 2M) independent deviations in units, (2, M, M) units -> cells
    logp, mu, sd, bases = model.mixture(p.windows, search=s.conditioned_symmetry_search, factored=True)
    if logp.shape[1] > TOP_COMPONENTS:  # the rest carry little prior mass: not worth conditioning
        top = np.argsort(-logp, axis=1)[:, :TOP_COMPONENTS]
        logp = np.take_along_axis(logp, top, 1)
        mu, sd = np.take_along_axis(mu, top[..., None], 1), np.take_along_axis(sd, top[..., None], 1)
    q = logp.shape[1]
    tau, t_last, ok_h = _aligned_taus(emb, mu, p) if ALIGN else _grid_taus(p, q)  # (B, H, Q, n), (B, H, Q) x 2
    phi = emb.basis(tau.reshape(-1)).reshape(*tau.shape, m_basis)  # (B, H, Q, n, M)
    # the observation matrices of each coordinate's independent units, phi @ basis^T (for a whitened
    # model a component's weights in cells are correlated: the observed points move the whole curve)
    seen = [phi @ bases[d].T for d in range(2)]
    noise = np.where(p.mask, s.observation_noise / frame.cell_size, MASKED_SD) ** 2  # (B, n) cells^2
    var = sd ** 2  # (B, Q, 2M) units
    loglik = np.zeros(t_last.shape)
    solved = []
    for d in range(2):  # x, then y: independent given the component
        md, vd = mu[..., d * m_basis:(d + 1) * m_basis], var[..., d * m_basis:(d + 1) * m_basis]  # (B, Q, M)
        pred = np.einsum("bhqnm,bqm->bhqn", phi, md)  # (B, H, Q, n)
        cov = (seen[d] * vd[:, None, :, None, :]) @ np.swapaxes(seen[d], -1, -2)  # (B, H, Q, n, n)
        cov += noise[:, None, None, :, None] * np.eye(HISTORY_POINTS)
        resid = np.where(p.mask[:, None, None, :], p.local[:, None, None, :, d] - pred, 0.0)
        chol = cholesky(cov)
        z = forward(chol, resid)  # L^-1 r: the quadratic form is |z|^2
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(-1)
        loglik += -0.5 * ((z * z).sum(-1) + logdet)
        solved.append(chol)
    ok_h = ok_h | ~ok_h.any(axis=(1, 2), keepdims=True)  # no hypothesis fits a track: all of them compete
    score = np.where(ok_h, loglik + logp[:, None, :], -np.inf).reshape(b, -1)  # (B, H*Q)
    score -= score.max(axis=1, keepdims=True)
    prob = np.exp(score)
    prob /= prob.sum(axis=1, keepdims=True)
    want = s.conditioned_per_track
    times = s.times
    # finished tracks of this building passing each person, heading the same way: followed on by a share
    ahead = 1.5 * p.speed * times[-1] + 1.0
    followed = [history.continuations(p.last[k], p.heading[k], s.history_radius, ahead[k])
                if history is not None and len(history) else np.zeros((0, CURVE_POINTS, 2)) for k in range(b)]
    n_follow = np.array([len(f) for f in followed], float)
    follow_share = n_follow / np.maximum(s.history_weight + n_follow, 1e-12)
    kept: list[list[np.ndarray]] = [[] for _ in range(b)]
    # each person's own-motion candidates take their heading and speed noise from a Sobol net shifted
    # at random (randomised quasi-Monte Carlo: every candidate is still a draw of the same Normals, and
    # the first n of them cover those Normals evenly, which a best-of-K set needs); the rest draw freely
    shift = rng.random((b, 2))
    used_net = np.zeros(b, np.intp)  # net points each person has used, over the rounds
    spare: list[list[tuple]] = [[] for _ in range(b)]  # (plausible, free segments, poses) of the others
    for _ in range(s.completion_rounds):
        need = np.array([want - sum(len(x) for x in kept[k]) for k in range(b)])
        if (need <= 0).all():
            break
        nd = DRAWS_PER_ROUND * want
        bb = np.repeat(np.arange(b), nd)
        # each candidate is one of three kinds: a finished track followed on, the person's own motion
        # (straight on, the heading drawn about the last step's), or a draw of the map's posterior
        follow = rng.random(len(bb)) < follow_share[bb]
        kin = ~follow & (rng.random(len(bb)) < s.kinematic_share)
        world = np.empty((len(bb), CURVE_POINTS, 2))
        for k in np.flatnonzero(n_follow):  # the people some finished track passes (B <= CHUNK)
            rows = np.flatnonzero((bb == k) & follow)
            world[rows] = followed[k][rng.integers(len(followed[k]), size=len(rows))]
        zs = rng.standard_normal((len(bb), 2))
        if QMC:
            for k in range(b):
                rows = np.flatnonzero(kin & (bb == k))
                u = (_sobol()[used_net[k]:used_net[k] + len(rows)] + shift[k]) % 1.0
                zs[rows[:len(u)]] = ndtri(np.clip(u, 1e-9, 1 - 1e-9))
                used_net[k] += len(rows)
        a = p.heading[bb[kin]] + s.heading_sd * zs[kin, 0]
        line = np.stack([np.cos(a), np.sin(a)], axis=-1)[:, None] * np.linspace(0.0, 1.0, CURVE_POINTS)[None, :, None]
        world[kin] = p.last[bb[kin], None] + line
        mapped = np.flatnonzero(~follow & ~kin)  # only these need the posterior
        if len(mapped):
            world[mapped] = _posterior_curves(emb, frame, p, bb[mapped], prob, q, mu, sd, bases, phi, seen,
                                              noise, solved, t_last, rng)
        kin = kin | follow  # observed people's paths need no heading check: they are what people did
        speed = p.speed[bb] * np.exp(s.log_speed_sd * zs[:, 1])
        poses = walk(world, p.last[bb], speed, times)
        first_bad = frame.first_blocked(poses, p.tolerance[bb])
        # the map's candidates are weighed by the person's own motion (a product of the two): a
        # candidate's overall direction against the last observed step's, with the spread
        # heading_sd of the person's own candidates; accepted with that likelihood
        go = poses[:, -1] - poses[:, 0]
        turn = np.angle(np.exp(1j * (np.arctan2(go[:, 1], go[:, 0]) - p.heading[bb])))
        still = np.linalg.norm(go, axis=1) < 0.2  # metres: standing people have no heading to keep
        plausible = kin | still | (rng.random(len(bb)) < np.exp(-0.5 * (turn / max(s.heading_sd, 1e-3)) ** 2))
        for k in range(b):  # sort this round's candidates to their tracks (B <= CHUNK)
            rows = np.flatnonzero(bb == k)
            good = rows[(first_bad[rows] == len(times) - 1) & plausible[rows]]
            if need[k] > 0:
                kept[k].append(poses[good[:need[k]]])
            rest = rows[(first_bad[rows] < len(times) - 1) | ~plausible[rows]]
            spare[k] += [(bool(plausible[j]), int(first_bad[j]), poses[j]) for j in rest[:want]]
    on, on_cut = walk_on(frame, p.last, p.heading, p.speed, times, p.tolerance) if s.walk_on else (None, None)
    out = []
    for k in range(b):
        good = np.concatenate(kept[k]) if kept[k] else np.zeros((0, len(times), 2))
        n_cut = want - len(good)
        # the fallback: plausible ones first, the longest free beginning first, cut where they meet an obstacle
        order = sorted(spare[k], key=lambda x: (not x[0], -x[1]))[:n_cut]
        cut_paths = [hold_from(pz, j + 1) for _, j, pz in order]
        paths = np.concatenate([good, np.array(cut_paths).reshape(-1, len(times), 2)])
        cut = np.arange(len(paths)) >= len(good)
        if s.walk_on:  # in place of the last (a cut one where there are any)
            paths = np.concatenate([paths[:-1], on[k][None]])
            cut = np.append(cut[:-1], on_cut[k])
        out.append(Completion(paths, times, cut, float(p.speed[k])))
    return out


def _posterior_curves(emb, frame: MapFrame, p: _Prepared, bb: np.ndarray, prob: np.ndarray, q: int, mu, sd, bases,
                      phi, seen, noise, solved, t_last, rng: np.random.Generator) -> np.ndarray:
    """Draw one curve of the posterior mixture for each of the tracks ``bb`` ``(D,)`` -> ``(D, C, 2)`` metres.

    A (hypothesis, component) pair from the track's posterior weights ``prob`` ``(B, H*Q)``, then
    Matheron's rule: a prior draw of the component, corrected by the residual of a simulated
    observation (``solved``: the Cholesky factors of the observations' covariances, per
    coordinate); the curve is followed from the hypothesised tau of the last point. ``sd`` and
    ``seen`` (the observation matrices) are of the components' independent units, which ``bases``
    ``(2, M, M)`` turn into cells.
    """
    m_basis = emb.n_basis
    pick = np.empty(len(bb), np.intp)
    for k in np.unique(bb):  # a track at a time (B <= CHUNK)
        rows = np.flatnonzero(bb == k)
        pick[rows] = rng.choice(prob.shape[1], len(rows), p=prob[k])
    h_f, q_f = pick // q, pick % q
    spread = sd[bb, q_f] * rng.standard_normal((len(bb), 2 * m_basis))  # (D, 2M) units
    w = mu[bb, q_f].copy()
    ph = phi[bb, h_f, q_f]  # (D, n, M) the points' rows, cells
    for d in range(2):
        sl = slice(d * m_basis, (d + 1) * m_basis)
        w[:, sl] += spread[:, sl] @ bases[d]  # the prior draw
        y_sim = np.einsum("dnm,dm->dn", ph, w[:, sl]) + np.sqrt(noise[bb]) * rng.standard_normal(ph.shape[:2])
        r = np.where(p.mask[bb], p.local[bb, :, d] - y_sim, 0.0)
        chol = solved[d][bb, h_f, q_f]
        gain = backward(chol, forward(chol, r))  # C^-1 r, (D, n)
        step = sd[bb, q_f][:, sl] ** 2 * np.einsum("dnm,dn->dm", seen[d][bb, h_f, q_f], gain)  # S Phi_u^T C^-1 r
        w[:, sl] += step @ bases[d]
    start = t_last[bb, h_f, q_f][:, None]
    taus = start + (1.0 - start) * np.linspace(0.0, 1.0, CURVE_POINTS)[None]
    return frame.to_world(emb.evaluate(w, taus) + p.offsets[bb, None, :])


def _grid_taus(p: "_Prepared", q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tau hypotheses on a grid: (tau of the last point) x (tau per cell), the same for every component."""
    t_last, rate = np.meshgrid(TAU_LAST, 1.0 / PATH_CELLS, indexing="ij")
    t_last, rate = t_last.ravel(), rate.ravel()  # (H,)
    tau = t_last[None, :, None] - rate[None, :, None] * p.back[:, None, :]  # (B, H, n)
    ok = np.where(p.mask[:, None, :], tau >= MIN_TAU, True).all(axis=2)  # (B, H)
    b, h = ok.shape
    return (np.broadcast_to(tau[:, :, None], (b, h, q, tau.shape[-1])),
            np.broadcast_to(t_last[None, :, None], (b, h, q)), np.broadcast_to(ok[:, :, None], (b, h, q)))


def _aligned_taus(emb, mu: np.ndarray, p: "_Prepared") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tau hypotheses aligned to each component's mean curve.

    The last observed point sits at the tau of the mean curve's nearest point (and ``ALIGN_SHIFTS``
    cells of arc length either side of it); every other point at the tau where the mean curve is
    that point's arc length (back along the track) earlier. -> taus ``(B, H, Q, n)``, tau of the
    last point ``(B, H, Q)``, valid ``(B, H, Q)`` (no point before the curve's start).
    """
    m = emb.n_basis
    t = np.linspace(0.0, 1.0, ALIGN_POINTS)
    k = emb.basis(t)  # (T, M)
    curve = np.stack([mu[..., :m] @ k.T, mu[..., m:] @ k.T], axis=-1)  # (B, Q, T, 2) cells
    arc = np.concatenate([np.zeros(curve.shape[:2] + (1,)),
                          np.cumsum(np.linalg.norm(np.diff(curve, axis=2), axis=-1), axis=2)], axis=2)  # (B, Q, T)
    near = np.linalg.norm(curve - p.local[:, None, None, -1, :], axis=-1).argmin(axis=2)  # (B, Q)
    at = np.take_along_axis(arc, near[..., None], 2)[..., 0]  # (B, Q) arc length of the last point
    target = at[:, None, :, None] + ALIGN_SHIFTS[None, :, None, None] - p.back[:, None, None, :]  # (B, H, Q, n)
    idx = (arc[:, None, :, None, :] <= target[..., None]).sum(-1) - 1  # (B, H, Q, n)
    idx = np.clip(idx, 0, ALIGN_POINTS - 2)
    bq = arc[:, None, :, None, :]
    a0 = np.take_along_axis(bq, idx[..., None], -1)[..., 0]
    a1 = np.take_along_axis(bq, idx[..., None] + 1, -1)[..., 0]
    tau = t[idx] + (t[1] - t[0]) * np.clip((target - a0) / np.maximum(a1 - a0, 1e-9), 0.0, 1.0)
    ok = np.where(p.mask[:, None, None, :], target >= 0, True).all(axis=-1) & (target[..., -1] <= arc[:, None, :, -1])
    return tau, tau[..., -1], ok


def cholesky(a: np.ndarray) -> np.ndarray:
    """Return the lower Cholesky factor of each of a batch of small SPD matrices ``(..., n, n)``.

    Column by column, vectorised over the batch: for the many 8 x 8 covariances of the
    conditioning this is several times faster than ``np.linalg.cholesky``'s one LAPACK call per matrix.
    """
    n = a.shape[-1]
    low = np.zeros_like(a)
    for j in range(n):  # n = 8 steps, each over the whole batch
        d = a[..., j, j] - np.einsum("...k,...k->...", low[..., j, :j], low[..., j, :j])
        low[..., j, j] = np.sqrt(np.maximum(d, 1e-300))
        if j + 1 < n:
            off = a[..., j + 1:, j] - np.einsum("...ik,...k->...i", low[..., j + 1:, :j], low[..., j, :j])
            low[..., j + 1:, j] = off / low[..., j, j][..., None]
    return low


def forward(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L x = b`` for lower-triangular ``L`` ``(..., n, n)`` and ``b`` ``(..., n)`` (batched)."""
    x = np.zeros(np.broadcast_shapes(low.shape[:-1], b.shape))
    for i in range(low.shape[-1]):
        x[..., i] = (b[..., i] - np.einsum("...k,...k->...", low[..., i, :i], x[..., :i])) / low[..., i, i]
    return x


def backward(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L^T x = b`` for lower-triangular ``L`` ``(..., n, n)`` and ``b`` ``(..., n)``."""
    n = low.shape[-1]
    x = np.zeros(np.broadcast_shapes(low.shape[:-1], b.shape))
    for i in range(n - 1, -1, -1):
        x[..., i] = (b[..., i] - np.einsum("...k,...k->...", low[..., i + 1:, i], x[..., i + 1:])) / low[..., i, i]
    return x


def walk(curves: np.ndarray, start: np.ndarray, speed: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Walk curves at given speeds from a given start.

    Curves ``(D, C, 2)`` metres (in the direction of travel), each moved to begin at ``start``
    ``(D, 2)`` and followed at ``speed`` ``(D,)`` m/s -> poses ``(D, P + 1, 2)`` at ``times``
    ``(P + 1,)`` s; past its end a curve goes straight on along its last direction.
    """
    c = curves - curves[:, :1] + start[:, None]
    step = np.linalg.norm(np.diff(c, axis=1), axis=-1)  # (D, C-1)
    arc = np.concatenate([np.zeros((len(c), 1)), np.cumsum(step, axis=1)], axis=1)  # (D, C)
    target = speed[:, None] * times[None]  # (D, P+1)
    tail = c[:, -1] - c[:, -2]
    tn = np.linalg.norm(tail, axis=1, keepdims=True)
    tail = np.where(tn > 1e-9, tail / np.maximum(tn, 1e-9), 0.0)
    # batched interpolation of arc length -> position
    j = np.clip((arc[:, None, :] <= target[:, :, None]).sum(axis=2) - 1, 0, c.shape[1] - 2)  # (D, P+1)
    rows = np.arange(len(c))[:, None]
    a0, a1 = arc[rows, j], arc[rows, j + 1]
    f = np.clip((target - a0) / np.maximum(a1 - a0, 1e-12), 0.0, 1.0)[..., None]
    pos = (1 - f) * c[rows, j] + f * c[rows, j + 1]
    beyond = np.maximum(target - arc[:, -1:], 0.0)[..., None]  # metres past the curve's end
    return np.where(beyond > 0, c[:, -1:, :] + tail[:, None, :] * beyond, pos)


@functools.lru_cache(maxsize=1)
def _sobol() -> np.ndarray:
    """``(4096, 2)``: the first points of the 2-D Sobol sequence (unscrambled; each person shifts them)."""
    from scipy.stats import qmc

    return qmc.Sobol(2, scramble=False).random_base2(12)


def warm_up() -> None:
    """Load now what the first completion would load: the Sobol net (importing scipy.stats, 0.4-0.8 s here).

    A node calls it once at start, so that the first person it sees is completed as fast as the rest.
    """
    _sobol()


def walk_on(frame: MapFrame, start: np.ndarray, heading: np.ndarray, speed: np.ndarray, times: np.ndarray,
            tolerance: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Walk people straight on, turning only where the map makes them.

    From ``start`` ``(B, 2)`` metres at ``heading`` ``(B,)`` radians and ``speed`` ``(B,)`` m/s,
    each step to the next of ``times`` ``(P + 1,)`` s goes the way nearest the observed heading
    (0, then +-WALK_ON_TURN, +-2 WALK_ON_TURN, ... up to 90 degrees; left first on a tie) whose
    segment is free (as :meth:`MapFrame.first_blocked` says, with ``tolerance`` ``(B,)`` metres):
    around an obstacle and on the same way again past it. Where no way is free the person stops.
    -> (poses ``(B, P + 1, 2)``, stopped ``(B,)`` bool).
    """
    b, n = len(start), len(times) - 1
    heading = np.asarray(heading, float)
    tol = np.broadcast_to(np.asarray(tolerance, float), (b,))
    along = (speed[:, None] * times[None])[..., None] * np.stack([np.cos(heading), np.sin(heading)], -1)[:, None]
    poses = start[:, None] + along  # (B, P + 1, 2): straight on, where nothing is in the way
    first = frame.first_blocked(poses, tol)  # (B,) the first step that meets an obstacle (P: none)
    stopped = np.zeros(b, bool)
    rows = np.flatnonzero(first < n)  # only these turn, step by step from there
    if not len(rows):
        return poses, stopped
    n_turns = int(math.floor(math.pi / 2 / WALK_ON_TURN + 1e-9))
    turns = np.concatenate([[0.0], (np.arange(1, n_turns + 1)[:, None] * WALK_ON_TURN * np.array([1, -1])).ravel()])
    unit = np.stack([np.cos(heading[rows, None] + turns), np.sin(heading[rows, None] + turns)], -1)  # (R, A, 2)
    dt = np.diff(times)
    for j in range(int(first[rows].min()) + 1, n + 1):  # at most P steps, the people and turns at once
        r = rows[first[rows] < j]
        u = unit[first[rows] < j]
        prev = poses[r, j - 1]
        ends = prev[:, None] + (speed[r] * dt[j - 1])[:, None, None] * u  # (R', A, 2)
        seg = np.stack([np.repeat(prev, len(turns), 0), ends.reshape(-1, 2)], 1)
        free = (frame.first_blocked(seg, np.repeat(tol[r], len(turns))) == 1).reshape(len(r), len(turns))
        go = free.any(axis=1) & ~stopped[r]
        nxt = np.where(go[:, None], ends[np.arange(len(r)), free.argmax(axis=1)], prev)  # the least turn that is free
        stopped[r] |= ~go
        poses[r, j] = nxt
    return poses, stopped


def hold_from(poses: np.ndarray, j: int) -> np.ndarray:
    """Return ``poses`` ``(P + 1, 2)`` with pose ``j - 1`` held from pose ``j`` on (the person stops)."""
    out = poses.copy()
    if j < len(out):
        out[j:] = out[j - 1]
    return out


def prior_completions(model, frame: MapFrame, observations: list[Observation],
                      s: CompletionSettings = CompletionSettings(), seed: int | None = 0,
                      pool: int = 200) -> list[Completion]:
    """Complete tracks from the prior without conditioning (for comparison): unconditioned samples.

    In the window :func:`complete` would use, ``pool`` valid samples of the model (any model: its
    ``draws``) are followed from their point nearest the last observed position, moved to start
    there and walked at the person's speed; the ``conditioned_per_track`` samples passing nearest
    it are returned (cut where they meet an obstacle, as the fallback of :func:`complete`).
    """
    from .sampler import sample_windows

    size = model.window_shape[0]
    times = s.times
    out = []
    for i in range(0, len(observations), CHUNK):
        chunk = observations[i:i + CHUNK]
        p = _prepare(frame, chunk, size, s)
        r = sample_windows(model.draws(p.windows, seed), model.embedding, p.windows, pool, max_attempts=20 * pool)
        dense = model.embedding.evaluate(r.weights, 100) + p.offsets[r.window, None, :]
        world = frame.to_world(dense)  # (S, 100, 2)
        for k in range(len(chunk)):
            rows = np.flatnonzero(r.window == k)
            if len(rows) == 0:
                still = np.repeat(p.last[k][None, None], len(times), axis=1)
                out.append(Completion(np.repeat(still, s.conditioned_per_track, 0), times,
                                      np.ones(s.conditioned_per_track, bool), float(p.speed[k])))
                continue
            dist = np.linalg.norm(world[rows] - p.last[k], axis=-1)  # (S_k, 100)
            near = dist.argmin(axis=1)
            order = np.argsort(dist[np.arange(len(rows)), near])[:s.conditioned_per_track]
            start = near[order, None] / 99.0  # the tau of the nearest point, followed to the curve's end
            taus = start + (1.0 - start) * np.linspace(0.0, 1.0, CURVE_POINTS)[None]
            curves = frame.to_world(model.embedding.evaluate(r.weights[rows[order]], taus)
                                    + p.offsets[k][None, None, :])
            poses = walk(curves, np.repeat(p.last[k][None], len(order), 0), np.full(len(order), p.speed[k]), times)
            bad = frame.first_blocked(poses, p.tolerance[k])
            poses = np.array([hold_from(z, j + 1) for z, j in zip(poses, bad)])
            out.append(Completion(poses, times, bad < len(times) - 1, float(p.speed[k])))
    return out
