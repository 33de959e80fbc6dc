"""Unknown cells read both ways: as walls and as open space (``unknown_as_open``), averaged like the symmetries."""
import numpy as np
import pytest

from octnet_core.maps import OccupancyMap
from octnet_core.prediction import PredictionSettings, predict
from octnet_core.synthetic import corridor_environment
from octnet_core.windows import resample_blocked


def _probs(model, versions, same=None):
    """One window's averaged mixture probabilities ``(V * Q,)`` and means ``(V * Q, 2M)`` (network units)."""
    import torch

    logits, mu, _ = model._averaged_params(versions, 1.0, same)
    return torch.softmax(logits[0].double() / model.config.mixture_temperature, -1).numpy(), mu[0].numpy()


def _corridor_with_unknown_side() -> tuple[np.ndarray, np.ndarray]:
    """Return a 40 x 40 corridor window whose lower wall is unknown: (as walls, as open) bool grids."""
    occ = corridor_environment(13).map.occupied()
    unknown = np.zeros_like(occ)
    unknown[:12] = occ[:12]  # the lower wall block, unknown instead of occupied
    return occ, occ & ~unknown


def test_resample_blocked_can_read_unknown_cells_as_free():
    data = np.zeros((8, 8), np.int8)
    data[:, :2] = -1  # unknown
    data[:, 6:] = 100  # occupied
    m = OccupancyMap(data, 0.05)
    walls = resample_blocked(m, 0.1)
    opened = resample_blocked(m, 0.1, unknown=False)
    assert walls.shape == opened.shape == (4, 4)
    assert walls[:, 0].all() and not opened[:, 0].any()  # unknown: blocked one way, free the other
    assert walls[:, 3].all() and opened[:, 3].all()  # occupied either way
    assert resample_blocked(m, 0.15, unknown=False)[:, -1].all()  # the outside still blocks (8 cells / 3)


def test_a_second_reading_equal_to_the_first_changes_nothing(tiny_model):
    """Two equal readings split every version's mass in half: the same mixture; copying equals recomputing."""
    occ, _ = _corridor_with_unknown_side()
    v = tiny_model._raw_versions(occ[None], True)  # (8, 1, N)
    p8, mu8 = _probs(tiny_model, v)
    both = np.concatenate([v, v])
    p16, mu16 = _probs(tiny_model, both, np.array([True]))
    p16r, mu16r = _probs(tiny_model, both, np.array([False]))
    q = len(p8)
    assert np.allclose(p16[:q], p8 / 2, atol=1e-7) and np.allclose(p16[q:], p8 / 2, atol=1e-7)
    assert np.allclose(mu16[:q], mu8) and np.allclose(mu16[q:], mu8)
    assert np.allclose(p16, p16r, atol=1e-6) and np.allclose(mu16, mu16r, atol=1e-5)


def test_the_open_reading_weighs_by_its_own_similarity(tiny_model):
    """Each of the 16 versions (8 per reading) carries its largest S_H of the mass, normalised."""
    walls, opened = _corridor_with_unknown_side()
    both = np.concatenate([tiny_model._raw_versions(walls[None], True), tiny_model._raw_versions(opened[None], True)])
    best = both.max(axis=2)[:, 0].astype(float)  # (16,)
    assert not np.allclose(best[:8], best[8:])  # the readings differ to the model
    probs, _ = _probs(tiny_model, both, np.array([False]))
    q = tiny_model.config.mdn.n_components
    assert np.allclose(probs.reshape(16, q).sum(axis=1), best / best.sum(), atol=1e-6)
    d = tiny_model.draws(walls[None], 0, symmetry_average=1.0, open_reading=opened[None])
    assert np.isfinite(d(np.array([0]), 8)).all()
    with pytest.raises(ValueError, match="open_reading"):
        tiny_model.draws(walls[None], 0, symmetry_average=1.0, open_reading=np.stack([opened, opened]))


def test_predict_reads_unknown_both_ways_and_never_walks_into_it(tiny_model):
    walls, opened = _corridor_with_unknown_side()
    data = np.where(walls, 100, 0).astype(np.int8)
    data[walls & ~opened] = -1
    m = OccupancyMap(data, 0.25)
    kw = dict(body_radius=0.0, align_to_walls=False, coarse_scale=0.0)  # one window
    assert PredictionSettings().unknown_as_open
    on = predict(tiny_model, m, PredictionSettings(**kw), seed=2)
    off = predict(tiny_model, m, PredictionSettings(unknown_as_open=False, **kw), seed=2)
    assert len(on.trajectories) and len(off.trajectories)
    assert on.n_read_both == 1 and off.n_read_both == 0
    assert not (on.trajectories.shape == off.trajectories.shape and np.allclose(on.trajectories, off.trajectories))
    cells = np.floor(on.trajectories / 0.25).astype(int)
    assert not walls[cells[..., 1].clip(0, 39), cells[..., 0].clip(0, 39)].any()  # not into unknown or walls
    # a map without unknown cells: one reading, the same prediction either way
    known = OccupancyMap(np.where(walls, 100, 0).astype(np.int8), 0.25)
    a = predict(tiny_model, known, PredictionSettings(**kw), seed=2)
    b = predict(tiny_model, known, PredictionSettings(unknown_as_open=False, **kw), seed=2)
    assert np.array_equal(a.trajectories, b.trajectories) and a.n_read_both == 0


def test_averaged_draws_take_both_readings_evenly():
    """Models that cannot weigh versions: the even mixture over both readings' 8 versions (16) where they differ."""
    from octnet_core.embedding import RBFEmbedding
    from octnet_core.interface import Draws
    from octnet_core.symmetry import averaged_draws

    emb = RBFEmbedding(20, None, 1e-3)
    asked, rows = [], []

    def draw(active, b):
        rows.extend((int(a), b) for a in active)
        return np.zeros((len(active), b, 40))

    def draws_for(windows):
        asked.append(len(windows))
        return Draws(draw, None)

    blocked = np.zeros((2, 40, 40), bool)
    opened = blocked.copy()
    opened[0, :5] = True
    d = averaged_draws(draws_for, blocked, seed=0, embedding=emb, open_reading=opened)
    assert asked == [24]  # 8 versions x 2 windows, and the open reading's 8 of window 0, the one it changes
    assert d(np.array([0]), 16).shape == (1, 16, 40)
    assert sorted(rows) == [(s * 2, 1) for s in range(8)] + [(16 + s, 1) for s in range(8)]  # 16 versions, once
    rows.clear()
    assert d(np.array([1]), 16).shape == (1, 16, 40)
    assert sorted(rows) == [(s * 2 + 1, 2) for s in range(8)]  # readings agree: its 8 versions, twice each
    rows.clear()
    assert d(np.array([0, 1]), 16).shape == (2, 16, 40) and len(rows) == 24
    with pytest.raises(ValueError, match="open_reading"):
        averaged_draws(draws_for, blocked, 0, emb, open_reading=opened[:1])


def test_only_a_model_that_averages_reads_unknown_both_ways():
    """The open reading follows the average: weighed by OCTNet, even for others, none for a model that cannot."""
    from octnet_core.prediction import _averaging

    class Weighs:
        averages_symmetries = True

    class Cannot:  # a low-rank or unconditional OCTNet
        averages_symmetries = False

    class Even:  # nearest map, CVAE, GAN
        pass

    s = PredictionSettings()
    assert [_averaging(M(), s) for M in (Weighs, Cannot, Even)] == ["weighted", None, "even"]
    assert _averaging(Weighs(), PredictionSettings(symmetry_average=0.0)) is None
