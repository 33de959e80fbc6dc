"""The compared methods through the one interface.

The compared methods through the one interface: GAN, CVAE, nearest map, unconditional MDN;
the registry; the paper's fallback; persistence.
"""
import numpy as np
import pytest

from octnet_core.cvae import CVAEConfig, fit_cvae
from octnet_core.gan import GANConfig, fit_gan
from octnet_core.maps import OccupancyMap
from octnet_core.mdn import MDNConfig
from octnet_core.methods import REGISTRY, UnknownSettings, load_model, method_named, sample_map
from octnet_core.nearest import NearestConfig, fit_nearest
from octnet_core.octnet import OCTNetConfig
from octnet_core.octnet_fit import fit_octnet
from octnet_core.sampler import overlap_fraction

QUIET = dict(progress=False, log=lambda s: None)


@pytest.fixture(scope="module")
def gan(synthetic_envs):
    return fit_gan(synthetic_envs[:10], None, GANConfig(steps=6, hidden=32, map_dim=16, maps_per_batch=4), **QUIET)


@pytest.fixture(scope="module")
def cvae(synthetic_envs):
    return fit_cvae(synthetic_envs[:10], None, CVAEConfig(steps=150, hidden=64, map_dim=16, maps_per_batch=4), **QUIET)


def _first(model, m, seed, b):
    return model.draws(m.blocked()[None], seed)(np.zeros(1, np.intp), b)[0]


@pytest.mark.parametrize("which", ["gan", "cvae"])
def test_generators_round_trip_and_draw_reproducibly(which, gan, cvae, synthetic_envs, tmp_path):
    model = {"gan": gan, "cvae": cvae}[which]
    model.save(tmp_path / which)
    again = load_model(tmp_path / which)
    assert type(again) is type(model) and again.method == which
    m = synthetic_envs[10].map
    a, b = _first(model, m, 3, 7), _first(again, m, 3, 7)
    assert a.shape == (7, 40) and np.allclose(a, b)
    assert not np.allclose(a, _first(again, m, 4, 7))


@pytest.mark.parametrize("which", ["gan", "cvae"])
def test_an_ensemble_of_generators_draws_each_sample_from_one_member_in_equal_shares(which, gan, cvae,
                                                                                      synthetic_envs, tmp_path):
    import copy
    import dataclasses

    import torch

    from octnet_core.conditional import GeneratorEnsemble

    model = {"gan": gan, "cvae": cvae}[which]
    far = copy.deepcopy(model.network)
    with torch.no_grad():  # a second "training" whose draws lie 1e4 standard deviations away
        far.decoder[-1].bias += 1e4
    other = dataclasses.replace(model, network=far, config=dataclasses.replace(model.config, seed=7))
    ens = type(model).ensemble([model, other], {"note": "test"})
    assert isinstance(ens.network, GeneratorEnsemble) and ens.n_members == 2 and model.n_members == 1
    assert ens.info["note"] == "test" and ens.info["train_ids"] == model.info["train_ids"]
    windows = np.stack([e.map.blocked() for e in synthetic_envs[9:12]])
    w = ens.draws(windows, 3)(np.arange(3), 9)  # (3, 9, 2M)
    shifted = np.abs(w - model.w_mean).max(axis=-1) > 1e3 * model.w_std.max()
    counts = shifted.sum(axis=1)
    assert set(counts) <= {4, 5} and w.shape == (3, 9, 2 * model.config.n_basis)  # 9 // 2 each, the rest at random
    # the near draws follow the first member's distribution: the same mean within the sampling error
    many = ens.draws(windows[:1], 0)(np.zeros(1, np.intp), 800)[0]
    near = many[np.abs(many - model.w_mean).max(axis=-1) < 1e3 * model.w_std.max()]
    alone = model.draws(windows[:1], 1)(np.zeros(1, np.intp), 400)[0]
    assert len(near) == 400
    assert np.all(np.abs(near.mean(0) - alone.mean(0)) < 5 * alone.std(0) / np.sqrt(200) + 1e-9)
    # the file keeps both members; the same seed draws the same
    ens.save(tmp_path / "ens")
    back = load_model(tmp_path / "ens")
    assert back.n_members == 2 and np.array_equal(back.draws(windows, 3)(np.arange(3), 9), w)
    # a file whose members are not numbered 0..N-1 is refused by name, not loaded in part
    from safetensors.numpy import load_file, save_file

    from octnet_core.errors import ModelFileError

    arrays = load_file(str(tmp_path / "ens.safetensors"))
    save_file({k.replace("net.members.1.", "net.members.2."): v for k, v in arrays.items()},
              str(tmp_path / "ens.safetensors"))
    with pytest.raises(ModelFileError, match="not numbered 0..N-1"):
        load_model(tmp_path / "ens")
    # trainings of another recipe, another method, or an ensemble are refused
    for members, text in (([model, dataclasses.replace(model, config=dataclasses.replace(model.config, steps=1))],
                           "config"),
                          ([model, {"gan": cvae, "cvae": gan}[which]], "method"),
                          ([ens, model], "network kind"),
                          ([model], "at least two")):
        with pytest.raises(ValueError, match=text):
            type(model).ensemble(members)


@pytest.mark.parametrize("which", ["gan", "cvae"])
def test_generator_configs_are_checked(which):
    config = {"gan": GANConfig, "cvae": CVAEConfig}[which]
    for bad in ({"latent": -5}, {"hidden": 0}, {"map_dim": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            config(**bad)


def test_fallback_fills_the_gap_with_least_overlap_candidates(gan, synthetic_envs):
    m = synthetic_envs[10].map
    g = sample_map(gan, m, 20, n_points=30, seed=0, max_attempts=50, fallback_draws=3000)
    assert len(g.trajectories) == 20 and g.trajectories.shape[1:] == (30, 2)
    valid = 20 - g.fallback
    assert 0 <= valid <= g.valid
    # the valid ones come first and lie in free space
    assert not m.cells_blocked(g.trajectories[:valid]).any()
    # without the fallback only valid trajectories come back
    plain = sample_map(gan, m, 20, n_points=30, seed=0, max_attempts=50)
    assert plain.fallback == 0 and len(plain.trajectories) == valid


def test_overlap_fraction_measures_the_blocked_share_of_a_curve():
    from octnet_core.embedding import RBFEmbedding

    emb = RBFEmbedding()
    blocked = np.zeros((40, 40), bool)
    blocked[:, 20:] = True  # right half blocked
    line = np.stack([np.linspace(5, 35, 60), np.full(60, 20.5)], axis=1)  # x 5..35: 15 of 30 cells blocked
    inside = np.stack([np.linspace(5, 15, 60), np.full(60, 20.5)], axis=1)
    outside = np.stack([np.linspace(-10, -5, 60), np.full(60, 20.5)], axis=1)
    frac = overlap_fraction(emb, emb.fit([line, inside, outside]), blocked)
    assert abs(frac[0] - 0.5) < 0.03 and frac[1] == 0.0 and frac[2] == 1.0


def test_nearest_map_retrieves_the_most_similar_map_but_never_the_query(synthetic_envs, tmp_path):
    model = fit_nearest(synthetic_envs[:10], None, NearestConfig(per_map=20), **QUIET)
    model.save(tmp_path / "nm")
    again = load_model(tmp_path / "nm")
    assert np.array_equal(again.weights.astype(np.float32), model.weights.astype(np.float32))
    assert np.array_equal(again.owner, model.owner)
    # a query like reference 3 but for one cell: reference 3's trajectories come first
    q = synthetic_envs[3].map
    near = q.data.copy()
    near[1, 1] = 0
    draws = again.draws(np.stack([OccupancyMap(near).blocked(), q.blocked()]), 0)
    first = draws(np.array([0]), 20)[0]
    stored3 = again.weights[again.owner == 3]
    assert all(np.isclose(stored3, w).all(axis=1).any() for w in first)
    # identical to reference 3 (a training map evaluated against itself): reference 3 is skipped
    assert draws.capacity.tolist() == [200, 180]
    rest = draws(np.array([1]), 180)[0]
    assert not any(np.isclose(stored3, w).all(axis=1).any() for w in rest)
    assert np.isnan(draws(np.array([1]), 1)).all()  # past the store: nothing
    g = sample_map(again, OccupancyMap(near), 10, seed=1)
    assert len(g.trajectories) == 10 and not q.cells_blocked(g.trajectories).any()


def test_unconditional_model_ignores_the_map(synthetic_envs, tmp_path):
    cfg = method_named("unconditional").make_config(n_components=3, width=32, depth=1, epochs=3, maps_per_batch=4)
    assert cfg.conditional is False
    model = fit_octnet(synthetic_envs[:10], None, cfg, **QUIET)
    model.save(tmp_path / "u")
    again = load_model(tmp_path / "u")
    assert again.method == "unconditional"
    a = _first(again, synthetic_envs[10].map, 5, 6)
    b = _first(again, synthetic_envs[11].map, 5, 6)
    assert np.allclose(a, b)  # the same draws whatever the map


def test_sample_map_rejects_a_map_of_the_wrong_shape(gan):
    with pytest.raises(ValueError, match="40x40"):
        sample_map(gan, OccupancyMap(np.zeros((30, 30), np.int8), 1.0), 3)


def test_the_registry_builds_every_method_from_flat_settings():
    for name, entry in REGISTRY.items():
        config = entry.make_config(seed=3, n_basis=12)
        assert isinstance(config, entry.config_type) and config.seed == 3 and config.n_basis == 12, name
    laplace = method_named("octnet-laplace").make_config(n_components=7, epochs=2)
    assert laplace == OCTNetConfig(mdn=MDNConfig(n_components=7, distribution="laplace"), epochs=2)
    with pytest.raises(UnknownSettings, match="n_components"):
        method_named("gan").make_config(n_components=3)
    assert method_named("octnet") is REGISTRY["octnet-normal"]  # "octnet" names the shipped default's method
    with pytest.raises(ValueError, match="unknown method"):
        method_named("teleport")


@pytest.mark.parametrize("which", ["gan", "cvae", "nearest"])
def test_every_method_predicts_on_large_maps_like_octnet(which, gan, cvae, synthetic_envs):
    from octnet_core.prediction import PredictionSettings, predict

    data = np.full((200, 300), 100, np.int8)
    data[40:160, 20:280] = 0  # one big room
    m = OccupancyMap(data, 0.1, (2.0, -3.0, 0.4))
    model = {"gan": gan, "cvae": cvae,
             "nearest": fit_nearest(synthetic_envs[:5], None, NearestConfig(per_map=10), **QUIET)}[which]
    s = PredictionSettings(model_cell_size=0.25, trajectories_per_window=3, max_attempts=300)
    p = predict(model, m, s, seed=0)
    assert p.n_windows > 1 and p.attempts > 0
    if len(p.trajectories):
        assert not m.cells_blocked(m.world_to_grid(p.trajectories)).any()
    assert np.array_equal(p.trajectories, predict(model, m, s, seed=0).trajectories)


@pytest.mark.parametrize("which", ["gan", "cvae"])
def test_the_fused_decoder_draws_what_the_network_computes(which, gan, cvae, synthetic_envs):
    import torch

    from octnet_core.interface import torch_generator

    model = {"gan": gan, "cvae": cvae}[which]
    blocked = np.stack([e.map.blocked() for e in synthetic_envs[8:11]])
    got = model.draws(blocked, 11)(np.array([2, 0]), 5)  # (2, 5, 2M)
    net = model.network
    with torch.no_grad():
        z = torch.randn(10, net.latent, generator=torch_generator(11))
        cond = net.condition(torch.from_numpy(blocked.astype(np.float32)[:, None]))[[2, 2, 2, 2, 2, 0, 0, 0, 0, 0]]
        want = net.decoder(torch.cat([z, cond], dim=1)).double().numpy() * model.w_std + model.w_mean
    assert np.allclose(got.reshape(10, -1), want, atol=1e-4 * np.abs(want).max())
