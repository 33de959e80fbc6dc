import numpy as np
import pytest

from octnet_core.embedding import RBFEmbedding
from octnet_core.maps import from_binary
from octnet_core.sampler import curve_valid, rejection_sample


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

    def draw(k):
        c = rng.integers(0, 2, k)
        w = np.where(c[:, None] == 0, left, right) + rng.normal(0, 0.2, (k, left.size))
        return w, c

    r = rejection_sample(draw, emb, m, 30, n_points=17, max_attempts=5000)
    assert r.trajectories.shape == (30, 17, 2)
    assert curve_valid(emb, r.weights, m).all()
    assert (r.components == 0).all()  # every curve through the wall was rejected
    assert 0.3 < r.accept_rate < 0.7 and r.valid >= 30
    # bounded attempts: an impossible request stops at max_attempts with what it has
    def bad(k):
        return np.tile(right, (k, 1)), np.ones(k, int)

    r2 = rejection_sample(bad, emb, m, 5, max_attempts=700)
    assert len(r2.trajectories) == 0 and r2.attempts == 700 and r2.accept_rate == 0.0
    with pytest.raises(ValueError):
        rejection_sample(draw, emb, m, 5, n_points=1)


def test_grid_batch_check_agrees_with_the_single_map_check():
    from octnet_core.sampler import curves_valid_in_grids

    emb = RBFEmbedding()
    rng = np.random.default_rng(4)
    grids = rng.random((3, 20, 20)) < 0.08
    base = _line(emb, [2.5, 2.5], [17.5, 15.5])[0]
    w = base + rng.normal(0, 1.0, (3, 40, base.size))
    got = curves_valid_in_grids(emb, w, grids)
    for k in range(3):
        m = from_binary(grids[k].astype(int))
        assert np.array_equal(got[k], curve_valid(emb, w[k], m))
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
