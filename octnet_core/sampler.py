"""THE rejection loop and THE validity check, for one window or many.

A candidate (RBF weights in window cells) is valid if its whole curve lies in free cells of its
window: the curve is checked exactly at the points that will be output and at tau fine enough
that consecutive checked points are at most ``check_spacing`` cells apart; a point outside the
window or in an occupied, unknown or padding cell rejects it. :func:`sample_windows` draws
candidates for K windows in rounds (one batch over all windows) until each has what it needs or
its budget is spent; the CLI on one map and the node on a tiled map run this same loop.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .embedding import RBFEmbedding
from .interface import Draws
from .refine import Refinement, refined

PREPASS_POINTS = 9  # a first, cheap check of every candidate at this many points
MAX_SUBDIVISION = 64  # checked points per dense step at most (a curve moving faster is rejected)
ROUND_CANDIDATES = 32768  # candidates drawn in one round over all windows at most (bounds memory)
PROBE_RATE = 0.25  # acceptance assumed for sizing the first round (a lower rate is learnt in the next)
ROUND_MIN, ROUND_MAX = 32, 512  # candidates per window and round
GIVE_UP_AFTER = 0.25  # a window with nothing valid after this share of its attempts stops
OVERDRAW = 1.15  # a round draws this many times what the expected acceptance needs
PROPOSAL_PROBE = 64  # candidates drawn from each of a model's two proposals to pick one (settle_proposals)
PROPOSAL_MIN_RATE = 1 / 16  # below this probe acceptance a proposal counts as failing in a window
DENSE_CHUNK = 2048  # candidates whose dense points are checked at once by curves_spans
MIN_VISIBLE = 0.25  # a curve cut where it leaves the known free space keeps at least this share of its tau
#                    (0.1, 0.5, 0.75 measured level on the real scenes' reference halves: docs/RESULTS.md)
PRIOR_DRAWS = 64  # a window's acceptance is estimated as if it had drawn this many more at the pooled rate


@dataclass(frozen=True)
class Samples:
    """The valid candidates of a batch of windows.

    Accepted candidates of K windows: weights ``(S, 2M)`` cells, the window of each ``(S,)``
    (round by round, in draw order within a window); per window ``(K,)``: candidates drawn and how many of them
    were valid (valid may exceed what was kept: the last round can overshoot).
    """

    weights: np.ndarray
    window: np.ndarray
    drawn: np.ndarray
    valid: np.ndarray
    spans: np.ndarray | None = None  # (S, 2) tau: the part of each curve kept (with soft cells; None: all of it)

    def evaluate(self, embedding: RBFEmbedding, n_points: int) -> np.ndarray:
        """``(S, n_points, 2)`` cells: each kept curve at evenly spaced tau over its kept part."""
        if self.spans is None:
            return embedding.evaluate(self.weights, n_points)
        return embedding.evaluate(self.weights, span_taus(self.spans, n_points))

    @property
    def attempts(self) -> int:
        return int(self.drawn.sum())

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())


def span_taus(spans: np.ndarray, n_points: int) -> np.ndarray:
    """Return ``(B, n_points)`` evenly spaced tau over each of ``(B, 2)`` spans ``[tau_a, tau_b]``."""
    spans = np.asarray(spans, dtype=np.float64)
    return spans[:, :1] + (spans[:, 1:] - spans[:, :1]) * np.linspace(0.0, 1.0, n_points)[None]


def checked_points(embedding: RBFEmbedding, weights: np.ndarray, check_spacing: float = 0.1,
                   dense_points: int = 200):
    """Return points along curves, dense enough to check them.

    ``(B, 2M)`` weights -> groups ``(indices (G,), points (G, C, 2))`` covering the batch:
    points on each curve at tau fine enough that consecutive points are at most
    ``check_spacing`` cells apart (the spacing is set from each curve's longest step at
    ``dense_points`` tau, and curves are grouped by it, so one fast curve does not make every
    curve's check dense). Non-finite curves, and curves that move more than ``MAX_SUBDIVISION``
    x ``check_spacing`` cells between dense points (no trajectory does), give NaN points: they
    count as outside the map.
    """
    dense = embedding.evaluate(weights, dense_points)  # (B, T, 2)
    longest = np.linalg.norm(np.diff(dense, axis=1), axis=-1).max(axis=1)  # NaN for non-finite curves
    wild = ~(longest <= MAX_SUBDIVISION * check_spacing)
    n_sub = np.ceil(np.where(wild, 0.0, longest) / check_spacing).astype(np.int64)
    n_sub = 2 ** np.ceil(np.log2(np.maximum(1, n_sub))).astype(np.int64)  # few distinct groups: powers of two
    groups = []
    for s in np.unique(n_sub[~wild]):  # a handful of values, not a loop over curves
        idx = np.nonzero((n_sub == s) & ~wild)[0]
        groups.append((idx, embedding.evaluate(weights[idx], (dense_points - 1) * int(s) + 1)))
    if wild.any():
        groups.append((np.nonzero(wild)[0], np.full((int(wild.sum()), 1, 2), np.nan)))
    return groups


def curves_valid(embedding: RBFEmbedding, weights: np.ndarray, blocked: np.ndarray,
                 check_spacing: float = 0.1, dense_points: int = 200, output_points: int = 32) -> np.ndarray:
    """Check curves against the free space of their grids.

    Weights ``(K, B, 2M)`` of curves in K grids ``(K, H, W)`` bool blocked -> ``(K, B)`` bool:
    curve b of grid k lies wholly in free cells of grid k, checked exactly at ``output_points``
    evenly spaced tau (the points a caller outputs) and at sub-cell spacing in between.
    """
    k, b, d = weights.shape
    flat = weights.reshape(k * b, d)
    owner = np.repeat(np.arange(k), b)
    padded = np.pad(blocked, ((0, 0), (1, 1), (1, 1)), constant_values=True)  # outside = blocked
    # cheap passes first: any point of a curve in a blocked cell rejects it, and most rejected
    # candidates fail at a few points; survivors are checked at the output points, then densely
    ok = ~_blocked_any(embedding.evaluate(flat, PREPASS_POINTS), owner, padded)
    idx = np.nonzero(ok)[0]
    if len(idx):
        ok[idx] = ~_blocked_any(embedding.evaluate(flat[idx], output_points), owner[idx], padded)
        idx = idx[ok[idx]]
    if len(idx):
        for sub, pts in checked_points(embedding, flat[idx], check_spacing, dense_points):
            ok[idx[sub]] = ~_blocked_any(pts, owner[idx[sub]], padded)
    return ok.reshape(k, b)


def curves_spans(embedding: RBFEmbedding, weights: np.ndarray, blocked: np.ndarray, soft: np.ndarray,
                 check_spacing: float = 0.1, dense_points: int = 200, output_points: int = 32,
                 min_visible: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Check curves that may run on out of the known free space: cut there instead of rejected.

    Weights ``(K, B, 2M)`` of curves in K grids ``(K, H, W)`` bool blocked, of which ``soft``
    ``(K, H, W)`` bool are cells a curve may leave through (unknown cells, beyond the map: not
    known to be walls) -> ``ok`` ``(K, B)`` bool and ``spans`` ``(K, B, 2)`` tau: a curve is valid
    if it touches no blocked cell outside ``soft`` (nor leaves its grid) and its longest part in free
    cells covers at least ``min_visible`` of its tau; that part, ``[tau_a, tau_b]``, is what is
    kept. Checked at sub-cell spacing, as :func:`curves_valid`, and exactly at ``output_points``
    evenly spaced tau over the kept part (the points a caller outputs). A curve wholly in free
    cells is valid exactly where :func:`curves_valid` says so, with the span ``[0, 1]``.
    """
    min_visible = MIN_VISIBLE if min_visible is None else min_visible
    k, b, d = weights.shape
    flat = weights.reshape(k * b, d)
    owner = np.repeat(np.arange(k), b)
    padded = np.pad(blocked, ((0, 0), (1, 1), (1, 1)), constant_values=True)  # outside the window = blocked
    hard = np.pad(blocked & ~soft, ((0, 0), (1, 1), (1, 1)), constant_values=True)
    spans = np.tile(np.array([0.0, 1.0]), (k * b, 1))
    ok = ~_blocked_any(embedding.evaluate(flat, PREPASS_POINTS), owner, hard)  # cheap pass: walls reject
    idx = np.nonzero(ok)[0]
    for start in range(0, len(idx), DENSE_CHUNK):  # chunks bound the dense points' memory
        part = idx[start:start + DENSE_CHUNK]
        for sub, pts in checked_points(embedding, flat[part], check_spacing, dense_points):
            rows = part[sub]
            cells = _cell_index(pts, owner[rows], padded.shape)  # (R, C)
            wall = hard.reshape(-1)[cells].any(axis=1)
            free = ~padded.reshape(-1)[cells]
            c = free.shape[1]
            at = np.arange(c, dtype=np.int32)
            last_break = np.maximum.accumulate(np.where(free, np.int32(-1), at[None]), axis=1)
            run = np.where(free, at[None] - last_break, np.int32(0))  # length of the free run ending at each point
            end = run.argmax(axis=1)
            length = run[np.arange(len(rows)), end]
            ok[rows] = ~wall & (length - 1 >= min_visible * (c - 1))
            spans[rows] = np.stack([(end - length + 1) / max(c - 1, 1), end / max(c - 1, 1)], axis=1)
    idx = idx[ok[idx]]
    if len(idx):  # the output points themselves, exactly
        pts = embedding.evaluate(flat[idx], span_taus(spans[idx], output_points))
        ok[idx] = ~_blocked_any(pts, owner[idx], padded)
    return ok.reshape(k, b), spans.reshape(k, b, 2)


def _blocked_points(pts: np.ndarray, owner: np.ndarray, padded: np.ndarray) -> np.ndarray:
    """Tell which points of curves are blocked or outside their grids.

    Points ``(B, C, 2)`` (cells; overwritten) of curves in grids ``padded[owner]`` (each grid
    with a one-cell blocked border) -> ``(B, C)``: the point is blocked or outside its grid.
    """
    return padded.reshape(-1)[_cell_index(pts, owner, padded.shape)]


def _cell_index(pts: np.ndarray, owner: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Return flat indices ``(B, C)`` into grids of ``shape`` (K, H + 2, W + 2) of points ``(B, C, 2)`` (changed)."""
    hp, wp = shape[1:]
    np.nan_to_num(pts, copy=False, nan=-1.0, posinf=-1.0, neginf=-1.0)  # non-finite: outside
    np.floor(pts, out=pts)
    col = np.clip(pts[..., 0], -1, wp - 2).astype(np.intp) + 1  # anything outside lands on the border
    row = np.clip(pts[..., 1], -1, hp - 2).astype(np.intp) + 1
    return (owner[:, None] * hp + row) * wp + col


def _blocked_any(pts: np.ndarray, owner: np.ndarray, padded: np.ndarray) -> np.ndarray:
    """As :func:`_blocked_points`, reduced to ``(B,)``: any point of the curve blocked."""
    return _blocked_points(pts, owner, padded).any(axis=1)


def sample_windows(draws: Draws, embedding: RBFEmbedding, blocked: np.ndarray, per_window: int | np.ndarray,
                   n_points: int = 50, max_attempts: int = 2000, check_spacing: float = 0.1,
                   cancelled: Callable[[], bool] | None = None, give_up_after: float = GIVE_UP_AFTER,
                   soft: np.ndarray | None = None, refine: Refinement | None = None) -> Samples:
    """Up to ``per_window`` valid candidates for each of K windows ``(K, H, W)`` bool blocked.

    ``per_window``: one number for every window, or ``(K,)``, one per window.

    A window draws until it has ``per_window``, until it has drawn ``max_attempts`` (or all its
    ``draws.capacity``), or until ``give_up_after`` x ``max_attempts`` draws gave it nothing (its
    free space is nothing like what the model knows; 1: spend the whole budget). Rounds are sized
    from the pooled acceptance so far (the first assumes ``PROBE_RATE``): few large rounds, not
    many small ones. ``cancelled()`` is asked before each round; when true, the loop stops with
    what it has.

    ``soft`` ``(K, H, W)`` bool: blocked cells a curve may run on into (unknown, beyond the map);
    such a curve is cut where it leaves the free cells (:func:`curves_spans`) and the result has
    ``spans``. The proposals are still chosen (``settle_proposals``) by whole curves.

    ``refine``: every candidate (the proposals' probes too) is first nudged off the walls
    (:mod:`octnet_core.refine`; the walls are the blocked cells that are not ``soft``).
    """
    k = len(blocked)
    per_window = np.broadcast_to(np.asarray(per_window, dtype=np.intp), (k,))
    if (per_window < 0).any() or n_points < 2 or max_attempts < 1:
        raise ValueError("need per_window >= 0, n_points >= 2, max_attempts >= 1")
    if refine is not None and refine.active:
        draws = refined(draws, embedding, blocked if soft is None else blocked & ~soft, refine)
    draws = settle_proposals(draws, embedding, blocked, per_window > 0, n_points, check_spacing,
                             max_probe=max_attempts // 2)
    budget = np.full(k, max_attempts, dtype=np.intp)
    if draws.capacity is not None:
        budget = np.minimum(budget, draws.capacity)
    have = np.zeros(k, dtype=np.intp)  # kept so far, per window
    drawn = np.zeros(k, dtype=np.intp)  # candidates drawn so far, per window
    valid = np.zeros(k, dtype=np.intp)
    kept_w: list[np.ndarray] = []
    kept_k: list[np.ndarray] = []
    kept_s: list[np.ndarray] = []
    while cancelled is None or not cancelled():
        hopeless = (have == 0) & (drawn >= give_up_after * max_attempts)
        active = np.nonzero((have < per_window) & (drawn < budget) & ~hopeless)[0]
        if len(active) == 0:
            break
        left = budget[active] - drawn[active]
        # a window with nothing yet draws no further than its give-up point in this round
        until_give_up = np.ceil(give_up_after * max_attempts).astype(np.intp) - drawn[active]
        left = np.where(have[active] == 0, np.minimum(left, np.maximum(until_give_up, ROUND_MIN)), left)
        for group, b in _round_sizes(active, per_window[active] - have[active], drawn[active], valid[active], left,
                                     max_attempts):
            w = draws(group, b)  # (A, b, 2M) cells
            left = np.minimum(budget[group] - drawn[group], b)  # a window near its budget uses only what it has left
            if soft is None:
                ok = curves_valid(embedding, w, blocked[group], check_spacing, output_points=n_points)
            else:
                ok, sp = curves_spans(embedding, w, blocked[group], soft[group], check_spacing, output_points=n_points)
            ok &= np.arange(b)[None] < left[:, None]
            drawn[group] += left
            valid[group] += ok.sum(axis=1)
            # keep, per window, as many as it still needs (in draw order)
            rank = np.cumsum(ok, axis=1) - 1
            take = ok & (rank < (per_window[group] - have[group])[:, None])
            aa, bb = np.nonzero(take)
            kept_w.append(w[aa, bb])
            kept_k.append(group[aa])
            if soft is not None:
                kept_s.append(sp[aa, bb])
            have[group] += take.sum(axis=1)
    weights = np.concatenate(kept_w) if kept_w else np.zeros((0, 2 * embedding.n_basis))
    which = np.concatenate(kept_k) if kept_k else np.zeros(0, dtype=np.intp)
    spans = None if soft is None else (np.concatenate(kept_s) if kept_s else np.zeros((0, 2)))
    return Samples(weights, which, drawn, valid, spans)


def settle_proposals(draws: Draws, embedding: RBFEmbedding, blocked: np.ndarray, wanted: np.ndarray,
                     n_points: int = 50, check_spacing: float = 0.1, probe: int = PROPOSAL_PROBE,
                     max_probe: int = PROPOSAL_PROBE) -> Draws:
    """Pick, per window, which of a model's two proposals the sampler draws from.

    Where ``draws`` has an ``alternative`` for a window (``alternative_for``) that is ``wanted``
    ``(K,)`` bool, ``probe`` candidates are drawn from the first proposal and checked; where it is
    failing (fewer than ``PROPOSAL_MIN_RATE`` of them valid), ``probe`` of the alternative too,
    and the window switches to it if more of those are valid. Where both probes give nothing
    valid (acceptance rates too low for ``probe`` candidates to tell apart), both are probed
    again with 4x as many, while that is at most ``max_probe``. The probe's candidates are not
    kept or counted. Returns draws with one proposal per window.
    """
    if draws.alternative is None or draws.alternative_for is None:
        return draws
    cand = np.nonzero(np.asarray(draws.alternative_for, dtype=bool) & np.asarray(wanted, dtype=bool))[0]
    use_alt = np.zeros(len(blocked), dtype=bool)
    if len(cand):
        own = curves_valid(embedding, draws.fn(cand, probe), blocked[cand], check_spacing, output_points=n_points)
        n_own = own.sum(axis=1)
        fails = n_own < PROPOSAL_MIN_RATE * probe
        failing = cand[fails]  # only these probe (and compute) the alternative
        n_own = n_own[fails]
        size = probe
        while len(failing) and size <= max(probe, max_probe):  # a few rounds, batched over undecided windows
            if size > probe:  # both found nothing: look again, larger
                n_own = _valid_counts(draws.fn, failing, size, embedding, blocked, check_spacing, n_points)
            n_alt = _valid_counts(draws.alternative, failing, size, embedding, blocked, check_spacing, n_points)
            use_alt[failing] = n_alt > n_own
            undecided = (n_alt == 0) & (n_own == 0)
            failing, size = failing[undecided], 4 * size
    if not use_alt.any():
        return Draws(draws.fn, draws.capacity)

    def draw(active: np.ndarray, b: int) -> np.ndarray:
        alt = use_alt[active]
        out = np.empty((len(active), b, 2 * embedding.n_basis))
        if (~alt).any():
            out[~alt] = draws.fn(active[~alt], b)
        if alt.any():
            out[alt] = draws.alternative(active[alt], b)
        return out

    return Draws(draw, draws.capacity)


def _valid_counts(fn, windows: np.ndarray, size: int, embedding: RBFEmbedding, blocked: np.ndarray,
                  check_spacing: float, n_points: int) -> np.ndarray:
    """Count valid candidates among ``size`` drawn by ``fn`` for each of ``windows`` -> ``(A,)``.

    At most ``ROUND_CANDIDATES`` candidates are drawn at once (bounds the probes' memory).
    """
    out = np.zeros(len(windows), np.intp)
    step = max(1, ROUND_CANDIDATES // size)
    for i in range(0, len(windows), step):  # one call unless thousands of windows probe at once
        w = windows[i:i + step]
        out[i:i + step] = curves_valid(embedding, fn(w, size), blocked[w], check_spacing,
                                       output_points=n_points).sum(axis=1)
    return out


#: candidates per window and round come in these sizes (steps of 2^(1/4)), so one round
#: makes a few batched calls instead of one per window
_SIZES = np.unique(np.round(ROUND_MIN * 2.0 ** (np.arange(int(4 * np.log2(ROUND_MAX / ROUND_MIN)) + 1) / 4)
                            ).astype(np.intp))


def _round_sizes(active: np.ndarray, need: np.ndarray, drawn: np.ndarray, valid: np.ndarray, left: np.ndarray,
                 max_attempts: int) -> list[tuple[np.ndarray, int]]:
    """Size this round's draws per window.

    ``OVERDRAW x need / rate``, the rate of each window estimated from its own draws shrunk
    towards the pooled rate (worth ``PRIOR_DRAWS`` draws; the first round assumes
    ``PROBE_RATE``), clipped to ``[ROUND_MIN, ROUND_MAX]`` and to what the window has left, then
    rounded up to a size of ``_SIZES``. Returns (windows ``(A_g,)``, b) groups; all groups
    together draw at most ``ROUND_CANDIDATES`` (bounding one round's memory).
    """
    total = drawn.sum()
    pooled = max(valid.sum() / total, 1.0 / max_attempts) if total else PROBE_RATE
    rate = (valid + PRIOR_DRAWS * pooled) / (drawn + PRIOR_DRAWS)
    want = np.clip(np.ceil(OVERDRAW * need / rate), ROUND_MIN, ROUND_MAX)
    scale = min(1.0, ROUND_CANDIDATES / float(want.sum()))
    size = _SIZES[np.minimum(np.searchsorted(_SIZES, want * scale), len(_SIZES) - 1)]
    size = np.maximum(1, np.minimum(size, left))
    return [(active[size == b], int(b)) for b in np.unique(size)]


def overlap_fraction(embedding: RBFEmbedding, weights: np.ndarray, blocked: np.ndarray,
                     check_spacing: float = 0.1, dense_points: int = 200) -> np.ndarray:
    """Return the blocked share of each curve's length.

    ``(B, 2M)`` weights -> ``(B,)`` fraction of each curve's length (checked points at most
    ``check_spacing`` cells apart) in blocked or outside cells of one grid ``(H, W)``; 1 for
    non-finite curves.
    """
    if len(weights) == 0:
        return np.zeros(0)
    padded = np.pad(blocked, ((1, 1), (1, 1)), constant_values=True)[None]
    frac = np.ones(len(weights))
    for sub, pts in checked_points(embedding, weights, check_spacing, dense_points):
        frac[sub] = _blocked_points(pts, np.zeros(len(sub), np.intp), padded).mean(axis=1)
    return frac
