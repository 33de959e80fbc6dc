import numpy as np

from octnet_core.embedding import RBFEmbedding, resample
from octnet_core.metrics import paired_hausdorff


def test_resample_matches_numpy_interp_for_mixed_lengths():
    rng = np.random.default_rng(0)
    trajs = [rng.normal(size=(n, 2)) for n in (2, 5, 17)]
    out = resample(trajs, 33)
    for t, r in zip(trajs, out):
        s = np.linspace(0, len(t) - 1, 33)
        assert np.allclose(r[:, 0], np.interp(s, np.arange(len(t)), t[:, 0]))
        assert np.allclose(r[:, 1], np.interp(s, np.arange(len(t)), t[:, 1]))


def test_fit_reconstructs_smooth_paths_and_endpoints():
    emb = RBFEmbedding()
    tau = np.linspace(0, 1, 40)
    trajs = [np.stack([5 + 30 * tau, 20 + 8 * np.sin(3 * tau + k)], axis=1) for k in range(5)]
    w = emb.fit(trajs)
    assert w.shape == (5, 40)
    rec = emb.evaluate(w, 40)
    assert np.abs(rec - np.stack(trajs)).max() < 0.2
    # evaluation at any tau: the endpoints sit on the first and last waypoints
    ends = emb.evaluate(w, np.array([0.0, 1.0]))
    assert np.allclose(ends[:, 0], [t[0] for t in trajs], atol=0.2)
    assert np.allclose(ends[:, 1], [t[-1] for t in trajs], atol=0.2)


def test_batch_fit_equals_one_at_a_time():
    rng = np.random.default_rng(2)
    trajs = [np.cumsum(rng.normal(size=(n, 2)), axis=0) for n in (5, 12, 58)]
    emb = RBFEmbedding(15, None, 1e-2)
    batch = emb.fit(trajs)
    single = np.concatenate([emb.fit([t]) for t in trajs])
    assert np.allclose(batch, single)


def test_reconstruction_error_on_waypoint_paths_is_sub_cell():
    rng = np.random.default_rng(3)
    trajs = []
    for _ in range(50):  # piecewise-linear walks with corners, like the dataset's paths
        corners = np.cumsum(rng.uniform(-8, 8, (4, 2)), axis=0)
        trajs.append(resample([corners], int(rng.integers(10, 40)))[0])
    emb = RBFEmbedding()
    h = paired_hausdorff(list(emb.evaluate(emb.fit(trajs), 50)), trajs)
    assert h.mean() < 0.6


def test_each_curve_can_be_evaluated_at_its_own_tau():
    emb = RBFEmbedding()
    rng = np.random.default_rng(0)
    w = rng.normal(size=(3, 2 * emb.n_basis))
    tau = np.sort(rng.random((3, 7)), axis=1)  # (B, P): a row of tau per curve
    got = emb.evaluate(w, tau)
    assert got.shape == (3, 7, 2)
    for i in range(3):
        assert np.allclose(got[i], emb.evaluate(w[i:i + 1], tau[i])[0])


def test_curves_sharing_a_tau_row_get_what_each_would_alone():
    """Rows of tau shared by many curves (whole curves) and rows of their own: each curve as if alone, to the bit."""
    emb = RBFEmbedding()
    rng = np.random.default_rng(1)
    w = rng.normal(size=(9, 2 * emb.n_basis))
    tau = np.tile(np.linspace(0.0, 1.0, 6), (9, 1))
    tau[[2, 5]] = np.sort(rng.random((2, 6)), axis=1)
    got = emb.evaluate(w, tau)
    for i in range(9):
        assert np.array_equal(got[i], emb.evaluate(w[i:i + 1], tau[i:i + 1])[0])


def test_distinct_rows_give_every_row_back_where_two_rows_share_their_number():
    from octnet_core.embedding import _distinct_rows

    rng = np.random.default_rng(0)
    spans = rng.choice([0.0, 0.25, 0.5], (300, 2))
    a = spans[:, :1] + (1.0 - spans[:, :1] - spans[:, 1:]) * np.linspace(0.0, 1.0, 7)[None]  # few distinct rows
    rows, which = _distinct_rows(a)
    assert np.array_equal(rows[which], a) and len(rows) == len(np.unique(a, axis=0))
    clash = np.array([[1.0, 0.0, 1.0], [0.0, 2.0, 0.0], [1.0, 0.0, 1.0]])  # equal weighted sums (1, 1.5, 2)
    rows, which = _distinct_rows(clash)
    assert np.array_equal(rows[which], clash) and len(rows) == 2
