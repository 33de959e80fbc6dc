import numpy as np
import pytest

from octnet_core.embedding import RBFEmbedding
from octnet_core.interface import Draws
from octnet_core.maps import from_binary
from octnet_core.sampler import curves_valid, sample_windows


def curve_valid(emb, w, m):
    """Check curves on one map with the one validity check: ``(B, 2M)`` weights -> ``(B,)``."""
    return curves_valid(emb, w[None], m.blocked()[None])[0]


def _wall_map():
    g = np.zeros((20, 20), int)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = 1
    g[:, 10] = 1  # a one-cell wall
    return from_binary(g)


def _line(emb, a, b):
    tau = np.linspace(0, 1, 100)
    return emb.fit([np.outer(1 - tau, a) + np.outer(tau, b)])


def test_the_check_covers_the_whole_curve_not_only_output_points():
    emb = RBFEmbedding()
    m = _wall_map()
    w = _line(emb, [3.5, 5.5], [16.5, 5.5])
    pts = emb.evaluate(w, 2)[0]  # the two output points lie in free cells...
    assert not m.cells_blocked(pts).any()
    assert not curve_valid(emb, w, m)[0]  # ...but the curve crosses the wall
    assert curve_valid(emb, _line(emb, [3.5, 5.5], [8.5, 15.5]), m)[0]
    assert not curve_valid(emb, _line(emb, [3.5, 5.5], [25.0, 5.5]), m)[0]  # leaves the map


def test_unknown_cells_block():
    emb = RBFEmbedding()
    m = from_binary(np.zeros((10, 10), int))
    data = m.data.copy()
    data[5, :] = -1
    from octnet_core.maps import OccupancyMap

    um = OccupancyMap(data)
    w = _line(emb, [2.5, 2.5], [2.5, 8.5])
    assert curve_valid(emb, w, m)[0] and not curve_valid(emb, w, um)[0]


def test_rejection_sampling_returns_valid_curves_and_honest_rates():
    emb = RBFEmbedding()
    m = _wall_map()
    rng = np.random.default_rng(0)
    left, right = _line(emb, [3.5, 3.5], [3.5, 16.5])[0], _line(emb, [3.5, 5.5], [16.5, 5.5])[0]
    through = []

    def draw(active, b):
        c = rng.integers(0, 2, (len(active), b))
        through.append(c)
        return np.where(c[..., None] == 0, left, right) + rng.normal(0, 0.2, (len(active), b, left.size))

    blocked = m.blocked()[None]
    r = sample_windows(Draws(draw), emb, blocked, 30, n_points=17, max_attempts=5000)
    assert r.weights.shape == (30, left.size) and (r.window == 0).all()
    assert curve_valid(emb, r.weights, m).all()
    # every curve through the wall was rejected: only draws of the left line were valid
    assert r.n_valid <= (np.concatenate([c.ravel() for c in through])[:r.attempts] == 0).sum()
    assert 0.3 < r.n_valid / r.attempts < 0.7 and r.n_valid >= 30
    # bounded attempts: an impossible request stops with what it has, after a quarter of the
    # budget gave nothing (max_attempts bounds it in any case)
    r2 = sample_windows(Draws(lambda a, b: np.tile(right, (len(a), b, 1))), emb, blocked, 5, max_attempts=700)
    assert len(r2.weights) == 0 and 175 <= r2.attempts <= 700 and r2.n_valid == 0
    # a finite source (capacity) is never asked for more than it has
    r3 = sample_windows(Draws(lambda a, b: np.tile(left, (len(a), b, 1)), np.array([7])), emb, blocked, 30)
    assert r3.attempts == 7 and len(r3.weights) == 7
    with pytest.raises(ValueError):
        sample_windows(Draws(draw), emb, blocked, 5, n_points=1)


def test_grid_batch_check_agrees_with_the_single_map_check():
    emb = RBFEmbedding()
    rng = np.random.default_rng(4)
    grids = rng.random((3, 20, 20)) < 0.08
    base = _line(emb, [2.5, 2.5], [17.5, 15.5])[0]
    w = base + rng.normal(0, 1.0, (3, 40, base.size))
    got = curves_valid(emb, w, grids)
    for k in range(3):
        m = from_binary(grids[k].astype(int))
        pts = emb.evaluate(w[k], 4000)  # a brute-force check along the curve
        assert np.array_equal(got[k], curve_valid(emb, w[k], m))
        assert (~m.cells_blocked(pts).any(axis=1) >= got[k]).all()
    assert got.any() and not got.all()


def test_checked_points_cover_every_curve_at_the_spacing_and_reject_wild_ones():
    from octnet_core.sampler import MAX_SUBDIVISION, checked_points

    emb = RBFEmbedding()
    rng = np.random.default_rng(0)
    slow = emb.fit([np.cumsum(rng.normal(0, 0.3, (30, 2)), axis=0) + 20 for _ in range(20)])
    fast = slow[:3] * 10  # the same shapes stretched: longer steps
    wild = np.full((1, 40), 1e6)
    groups = checked_points(emb, np.concatenate([slow, fast, wild]), check_spacing=0.1)
    seen = np.concatenate([idx for idx, _ in groups])
    assert sorted(seen.tolist()) == list(range(24))  # every curve exactly once
    for idx, pts in groups:
        if np.isnan(pts).all():
            assert idx.tolist() == [23]  # only the wild curve, counted as outside
            continue
        step = np.linalg.norm(np.diff(pts, axis=1), axis=-1).max()
        assert step <= 0.1 * 1.05 and step > 0.1 / 2.2 / MAX_SUBDIVISION  # at the spacing, not far finer
    assert len(groups) >= 3  # slow and fast curves are checked at different densities


def test_the_sampler_keeps_whichever_proposal_fits_each_window():
    """A window marked for an alternative draws from it where the first proposal fails and it does not."""
    emb = RBFEmbedding(20, None, 1e-3)
    g = np.zeros((3, 40, 40), bool)
    g[:, :20, :] = True  # the lower half is a wall in every window
    upper = emb.fit([np.array([[5.0, 30.0], [35.0, 30.0]])])[0]  # a free line
    lower = emb.fit([np.array([[5.0, 10.0], [35.0, 10.0]])])[0]  # through the wall

    def const(w):
        return lambda active, b: np.broadcast_to(w, (len(active), b, w.size)).copy()

    draws = Draws(const(lower), None, const(upper), np.array([True, True, False]))
    s = sample_windows(draws, emb, g, 5, max_attempts=200)
    assert np.bincount(s.window, minlength=3).tolist() == [5, 5, 0]
    # the other way round: the first proposal fits, so the alternative is never used
    s = sample_windows(Draws(const(upper), None, const(lower), np.array([True, True, True])), emb, g, 5)
    assert (np.bincount(s.window, minlength=3) == 5).all()


def _wall_and_two_lines(k: int):
    """Return an embedding, k windows whose lower half is a wall, and a free line's and a walled line's weights."""
    emb = RBFEmbedding(20, None, 1e-3)
    g = np.zeros((k, 40, 40), bool)
    g[:, :20, :] = True
    upper = emb.fit([np.array([[5.0, 30.0], [35.0, 30.0]])])[0]
    lower = emb.fit([np.array([[5.0, 10.0], [35.0, 10.0]])])[0]
    return emb, g, upper, lower


def test_proposals_too_rare_to_tell_apart_are_probed_again_larger():
    """Both probes empty: a second, 4x larger look finds the alternative's 1 % of valid candidates."""
    from octnet_core.sampler import PROPOSAL_PROBE, settle_proposals

    emb, g, upper, lower = _wall_and_two_lines(1)
    asked = []

    def own(active, b):
        return np.broadcast_to(lower, (len(active), b, lower.size)).copy()

    def alternative(active, b):  # valid only at draws 100, 200, ...: never in the first probe
        asked.append(b)
        w = np.broadcast_to(lower, (len(active), b, lower.size)).copy()
        w[:, 99::100] = upper
        return w

    draws = Draws(own, None, alternative, np.array([True]))
    first = settle_proposals(draws, emb, g, np.array([True]), max_probe=PROPOSAL_PROBE)
    assert asked == [PROPOSAL_PROBE] and (first(np.array([0]), 200) == lower).all()  # no second look: stays
    asked.clear()
    again = settle_proposals(draws, emb, g, np.array([True]), max_probe=1000)
    assert asked == [PROPOSAL_PROBE, 4 * PROPOSAL_PROBE]  # looked again once, then decided
    assert (again(np.array([0]), 200)[0, 99] == upper).all()  # switched to the alternative


def test_larger_probes_are_drawn_in_bounded_chunks(monkeypatch):
    """A second look over many windows draws at most ROUND_CANDIDATES candidates per call."""
    import octnet_core.sampler as sampler

    emb, g, upper, lower = _wall_and_two_lines(3)
    calls = []

    def alternative(active, b):
        calls.append((len(active), b))
        w = np.broadcast_to(lower, (len(active), b, lower.size)).copy()
        w[:, 99::100] = upper
        return w

    monkeypatch.setattr(sampler, "ROUND_CANDIDATES", 300)
    draws = Draws(lambda a, b: np.broadcast_to(lower, (len(a), b, lower.size)).copy(), None, alternative,
                  np.ones(3, bool))
    d = sampler.settle_proposals(draws, emb, g, np.ones(3, bool), max_probe=1000)
    assert calls == [(3, 64), (1, 256), (1, 256), (1, 256)]  # 64 x 3 <= 300 at once; 256 one window at a time
    assert (d(np.arange(3), 100)[:, 99] == upper).all()
