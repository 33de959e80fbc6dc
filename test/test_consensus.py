"""The consensus of windows: samples weighed by the other windows' flow (octnet_core/consensus.py)."""
import numpy as np
import pytest

from octnet_core.consensus import CELLS_PER_SIGMA, TRUNCATE, _agreement, _blurred, consensus_weights
from octnet_core.prediction import PredictionSettings, predict


def _line(a, b, n=20):
    return np.linspace(a, b, n)


def _flow():
    """Windows 0-3: eight paths each along y = 5 m (x 0..10 m); window 4: one along and one across them."""
    rng = np.random.default_rng(0)
    paths, window = [], []
    for w in range(4):
        for _ in range(8):
            y = 5.0 + rng.normal(0, 0.3)
            paths.append(_line([0.0, y], [10.0, y + rng.normal(0, 0.2)]))
            window.append(w)
    paths += [_line([2.0, 5.2], [8.0, 5.1]), _line([5.0, 2.0], [5.2, 8.0])]
    window += [4, 4]
    return np.array(paths), np.array(window)


def test_a_sample_along_the_other_windows_flow_outweighs_one_across_it():
    paths, window = _flow()
    w = consensus_weights(paths, window, blur=1.0, power=8.0)
    along, across = w[-2], w[-1]
    assert w.shape == (len(paths),) and np.isclose(w.mean(), 1.0)
    assert along > 1.0 > across and along > 20 * across
    assert np.allclose(consensus_weights(paths, window, blur=1.0, power=0.0), 1.0)


def test_no_sample_votes_for_itself():
    """One window alone has no other windows' flow: every weight is 1, however its samples agree."""
    paths, window = _flow()
    alone = paths[window == 0]
    assert np.allclose(consensus_weights(alone, np.zeros(len(alone), int), blur=1.0, power=8.0), 1.0)
    # sharing its window, the along sample has no vote on the across one; in a window of its own it
    # votes, against it
    w_shared = consensus_weights(paths, window, 1.0, 8.0)
    w_apart = consensus_weights(paths, np.r_[window[:-2], 4, 5], 1.0, 8.0)
    assert w_apart[-1] < w_shared[-1]  # apart, the along sample votes against the across one


def test_a_windows_own_part_is_the_whole_grids_field_of_it_alone(monkeypatch):
    """The crops give what the whole grid gives: every window's field less that window's alone."""
    import octnet_core.consensus as consensus

    paths, window = _flow()
    window = window[::-1].copy()  # samples not sorted by window
    seg = np.diff(paths, axis=1)
    length = np.linalg.norm(seg, axis=-1)
    d = seg / length[..., None]
    comps = np.stack([d[..., 0] ** 2, d[..., 0] * d[..., 1], d[..., 1] ** 2]) * length
    reach = int(TRUNCATE * CELLS_PER_SIGMA + 0.5)
    mid = 0.5 * (paths[:, 1:] + paths[:, :-1])
    ij = np.floor((mid - mid.reshape(-1, 2).min(axis=0)) / (1.0 / CELLS_PER_SIGMA)).astype(int) + reach
    shape = tuple(ij.reshape(-1, 2).max(axis=0)[::-1] + reach + 1)

    def field_of(sel):
        out = np.zeros((3,) + shape)
        for c in range(3):
            np.add.at(out[c], (ij[sel, :, 1], ij[sel, :, 0]), comps[c][sel])
        return _blurred(out)

    whole = field_of(np.ones(len(paths), bool))
    want = np.empty(len(paths))
    for w in np.unique(window):
        sel = window == w
        t = (whole - field_of(sel))[:, ij[sel, :, 1], ij[sel, :, 0]]
        a = (d[sel, :, 0] ** 2 * t[0] + 2 * d[sel, :, 0] * d[sel, :, 1] * t[1] + d[sel, :, 1] ** 2 * t[2])
        want[sel] = np.where(t[0] + t[2] <= 1e-9, 0.5, a / np.maximum(t[0] + t[2], 1e-300)).mean(axis=1)
    for budget in (10 ** 9, 1):  # all windows in one batch, and one window per batch
        monkeypatch.setattr(consensus, "CROP_BUDGET", budget)
        assert np.allclose(_agreement(whole, ij, d, comps, window, reach, 1e-9), want, atol=1e-9)


def test_the_weights_turn_and_move_with_the_paths():
    paths, window = _flow()
    w = consensus_weights(paths, window, 1.0, 8.0)
    # the same up to where the grid's cells fall (segments are binned to cells of sigma / 6)
    quarter = paths[..., ::-1] * np.array([-1.0, 1.0])  # turned by 90 degrees
    assert np.allclose(consensus_weights(quarter, window, 1.0, 8.0), w, rtol=0.02, atol=1e-6)
    assert np.allclose(consensus_weights(paths + np.array([123.4, -56.7]), window, 1.0, 8.0), w, rtol=0.02,
                       atol=1e-6)
    assert np.allclose(consensus_weights(paths[:, ::-1], window, 1.0, 8.0), w, rtol=1e-9)  # a heading's sign


def test_bad_arguments_are_named():
    paths, window = _flow()
    with pytest.raises(ValueError, match="blur"):
        consensus_weights(paths, window, 0.0, 8.0)
    with pytest.raises(ValueError, match="window"):
        consensus_weights(paths, window[:-1], 1.0, 8.0)
    assert consensus_weights(np.zeros((0, 5, 2)), np.zeros(0, int), 1.0, 8.0).shape == (0,)


def test_prediction_weighs_its_samples_and_leaves_them_as_they_are(tiny_model, synthetic_envs):
    m = synthetic_envs[0].map
    base = dict(model_cell_size=0.5, body_radius=0.0, align_to_walls=False, coarse_scale=0.0, window_stride=10)
    off = predict(tiny_model, m, PredictionSettings(consensus_power=0.0, **base), seed=0)
    on = predict(tiny_model, m, PredictionSettings(**base), seed=0)
    assert off.weights is None and on.n_windows > 1
    assert np.array_equal(on.trajectories, off.trajectories)  # the same samples and paths, weighed
    assert len(on.paths) == len(off.paths) and all(np.array_equal(a, b) for a, b in zip(on.paths, off.paths))
    assert np.isclose(on.weights.mean(), 1.0) and on.weights.std() > 0.01
    s = PredictionSettings()
    assert np.allclose(on.weights, consensus_weights(on.trajectories, on.window, s.consensus_blur, s.consensus_power))


def test_people_seen_vote_in_every_window():
    """Support polylines (observed tracks) vote for a window's own samples too, with their weight."""
    paths, window = _flow()
    across, along = paths[-1:], paths[-2:-1]
    alone = np.r_[across, along]
    lone = np.zeros(2, int)  # one window: no other window's vote, both weigh 1
    assert np.allclose(consensus_weights(alone, lone, 1.0, 8.0), 1.0)
    seen = [p[:, ::-1].copy() for p in paths[:5]]  # five tracks across the flow (x and y swapped)
    w = consensus_weights(alone, lone, 1.0, 8.0, support=seen)
    assert w[0] > 1.0 > w[1]  # the sample across the old flow runs with the people seen
    faint = consensus_weights(alone, lone, 1.0, 8.0, support=seen, support_weights=np.full(5, 1e-9))
    assert np.allclose(faint, 1.0, atol=1e-3)  # weightless tracks: below the empty field's threshold
    # many short tracks at once give the same field as one batch of their pieces
    halves = [p[:10] for p in seen] + [p[10:] for p in seen]
    w2 = consensus_weights(alone, lone, 1.0, 8.0, support=halves)
    assert np.allclose(w2, w, rtol=0.05)
