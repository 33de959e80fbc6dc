"""The compared methods: GAN, CVAE, nearest map, unconditional MDN; fallback; persistence."""
import numpy as np
import pytest

from octnet_core.cvae import CVAEConfig, fit_cvae
from octnet_core.gan import GANConfig, fit_gan
from octnet_core.maps import OccupancyMap
from octnet_core.methods import generate, load_model, method_of
from octnet_core.model import OCTNetConfig
from octnet_core.nearest import fit_nearest
from octnet_core.sampler import overlap_fraction, sample_with_fallback
from octnet_core.training import fit


@pytest.fixture(scope="module")
def gan(synthetic_envs):
    return fit_gan(synthetic_envs[:10], GANConfig(steps=6, hidden=32, map_dim=16, maps_per_batch=4), False, lambda s: None)


@pytest.fixture(scope="module")
def cvae(synthetic_envs):
    return fit_cvae(synthetic_envs[:10], CVAEConfig(steps=150, hidden=64, map_dim=16, maps_per_batch=4), False,
                    lambda s: None)


@pytest.mark.parametrize("which", ["gan", "cvae"])
def test_generators_round_trip_and_draw_reproducibly(which, gan, cvae, synthetic_envs, tmp_path):
    model = {"gan": gan, "cvae": cvae}[which]
    model.save(tmp_path / which)
    again = load_model(tmp_path / which)
    assert type(again) is type(model) and method_of(again) == which
    m = synthetic_envs[10].map
    a, _ = model.map_drawer(m, 3)(7)
    b, _ = again.map_drawer(m, 3)(7)
    assert a.shape == (7, 40) and np.allclose(a, b)
    c, _ = again.map_drawer(m, 4)(7)
    assert not np.allclose(a, c)


def test_fallback_fills_the_gap_with_least_overlap_candidates(gan, synthetic_envs):
    m = synthetic_envs[10].map
    g = generate(gan, "gan", m, 20, n_points=30, seed=0, max_attempts=50)
    assert len(g.trajectories) == 20 and g.trajectories.shape[1:] == (30, 2)
    valid = 20 - g.fallback
    assert 0 <= valid <= g.valid
    # the fallback ones are the best of their draws; the valid ones come first and lie in free space
    assert not m.cells_blocked(g.trajectories[:valid]).any()
    # without the fallback (OCTNet's rule) only valid trajectories come back
    plain = generate(gan, "octnet", m, 20, n_points=30, seed=0, max_attempts=50)
    assert plain.fallback == 0 and len(plain.trajectories) == valid


def test_overlap_fraction_measures_the_blocked_share_of_a_curve():
    from octnet_core.embedding import RBFEmbedding

    emb = RBFEmbedding()
    data = np.zeros((40, 40), np.int8)
    data[:, 20:] = 100  # right half blocked
    m = OccupancyMap(data, 1.0)
    line = np.stack([np.linspace(5, 35, 60), np.full(60, 20.5)], axis=1)  # x 5..35: 15 of 30 cells blocked
    inside = np.stack([np.linspace(5, 15, 60), np.full(60, 20.5)], axis=1)
    w = emb.fit([line, inside])
    frac = overlap_fraction(emb, w, m)
    assert abs(frac[0] - 0.5) < 0.03 and frac[1] == 0.0
    draws = iter([w[:1], w[1:]])
    res, fb = sample_with_fallback(lambda k: (next(draws), np.zeros(1, np.int64)), emb, m, 1, max_attempts=1,
                                   fallback_draws=1)
    # the one draw allowed (half in the wall) was invalid; the fallback's draw filled the gap
    assert res.valid == 0 and fb == 1 and np.allclose(res.weights, w[1:])


def test_nearest_map_retrieves_the_most_similar_map_but_never_the_query(synthetic_envs, tmp_path):
    model = fit_nearest(synthetic_envs[:10], per_map=20)
    model.save(tmp_path / "nm")
    again = load_model(tmp_path / "nm")
    assert np.array_equal(again.weights.astype(np.float32), model.weights.astype(np.float32))
    assert np.array_equal(again.owner, model.owner)
    # a query identical to reference 3 but named otherwise: its own trajectories come first
    q = synthetic_envs[3].map
    first, owner = again.map_drawer(OccupancyMap(q.data, q.resolution, name="other"), 0)(20)
    assert (owner == 3).all()
    # named like reference 3 (a training map evaluated against itself): reference 3 is skipped
    _, owner = again.map_drawer(q, 0)(200)
    assert 3 not in owner and len(owner) == 180
    g = generate(again, "nearest-map", OccupancyMap(q.data, q.resolution, name="other"), 10, seed=1)
    assert len(g.trajectories) == 10 and not q.cells_blocked(g.trajectories).any()


def test_unconditional_model_ignores_the_map(synthetic_envs, tmp_path):
    cfg = OCTNetConfig(n_components=3, width=32, depth=1, epochs=3, maps_per_batch=4, conditional=False)
    model = fit(synthetic_envs[:10], None, cfg, progress=False, log=lambda s: None)
    model.save(tmp_path / "u")
    again = load_model(tmp_path / "u")
    assert method_of(again) == "unconditional"
    a = again.map_drawer(synthetic_envs[10].map, 5)(6)[0]
    b = again.map_drawer(synthetic_envs[11].map, 5)(6)[0]
    assert np.allclose(a, b)  # the same draws whatever the map


def test_generate_rejects_a_map_of_the_wrong_shape(gan):
    with pytest.raises(ValueError, match="40x40"):
        generate(gan, "gan", OccupancyMap(np.zeros((30, 30), np.int8), 1.0), 3)


@pytest.mark.parametrize("which", ["gan", "cvae"])
def test_generators_predict_on_large_maps_like_octnet(which, gan, cvae):
    from octnet_core.prediction import PredictionSettings, predict

    data = np.full((200, 300), 100, np.int8)
    data[40:160, 20:280] = 0  # one big room
    m = OccupancyMap(data, 0.1, (2.0, -3.0, 0.4))
    model = {"gan": gan, "cvae": cvae}[which]
    p = predict(model, m, PredictionSettings(cell_size=0.25, per_window=3, max_attempts=300), seed=0)
    assert p.n_windows > 1 and p.attempts > 0
    if len(p.trajectories):
        assert not m.cells_blocked(m.world_to_grid(p.trajectories)).any()
    again = predict(model, m, PredictionSettings(cell_size=0.25, per_window=3, max_attempts=300), seed=0)
    assert np.array_equal(p.trajectories, again.trajectories)


def test_nearest_map_cannot_predict_on_maps(synthetic_envs):
    from octnet_core.errors import OctnetError
    from octnet_core.prediction import predict

    with pytest.raises(OctnetError, match="cannot predict"):
        predict(fit_nearest(synthetic_envs[:3], per_map=5), OccupancyMap(np.zeros((80, 80), np.int8), 0.5))
