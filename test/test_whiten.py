"""Whitened network targets (``whiten``): the units, their symmetries, training, persistence."""
import numpy as np
import pytest
from safetensors.numpy import load_file, save_file

from octnet_core.completion import CompletionSettings, MapFrame, Observation, complete
from octnet_core.embedding import RBFEmbedding
from octnet_core.errors import ModelFileError
from octnet_core.maps import OccupancyMap
from octnet_core.mdn import MDNConfig
from octnet_core.methods import load_model, sample_map
from octnet_core.octnet import OCTNet, OCTNetConfig, TargetUnits
from octnet_core.octnet_fit import fit_octnet, whitening_basis
from octnet_core.persistence import model_paths
from octnet_core.symmetry import weights_back


def _weights(n: int = 400, m: int = 20, seed: int = 0) -> np.ndarray:
    """``(n, 2M)`` RBF weights of random smooth curves in a 40-cell window."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 30)
    a, b = rng.uniform(2, 38, (n, 1, 2)), rng.uniform(2, 38, (n, 1, 2))
    bend = rng.normal(0, 4, (n, 1, 2)) * np.sin(np.pi * t)[None, :, None]
    curves = a + (b - a) * t[None, :, None] + bend + rng.normal(0, 0.3, (n, len(t), 2))  # full rank
    return RBFEmbedding(m).fit(list(curves))


def test_units_round_trip_and_decorrelate_the_weights():
    w = _weights()
    units = TargetUnits(w.mean(axis=0), w.std(axis=0), whitening_basis(w, 20))
    z = units.to_units(w)
    assert np.allclose(units.to_cells(z), w, atol=1e-9)
    # the pooled x and y units are white: identity covariance (the standardised ones are not)
    pooled = np.concatenate([z[:, :20] - z[:, :20].mean(0), z[:, 20:] - z[:, 20:].mean(0)])
    assert np.allclose(np.cov(pooled.T), np.eye(20), atol=1e-6)
    plain = TargetUnits(w.mean(axis=0), w.std(axis=0)).to_units(w)
    assert np.abs(np.corrcoef(plain[:, :20].T) - np.eye(20)).max() > 0.3
    # marginal spreads in cells of independent unit spreads: the diagonal of the covariance
    sd = np.random.default_rng(1).uniform(0.1, 2, (3, 40))
    cov = units.decode.T @ (sd[0, :, None] ** 2 * units.decode)
    assert np.allclose(units.spread_in_cells(sd)[0], np.sqrt(np.diag(cov)))


def _units(whiten: bool) -> tuple[TargetUnits, RBFEmbedding]:
    """Return the test weights' units, whitened or standardised, and their embedding."""
    w = _weights()
    return TargetUnits(w.mean(axis=0), w.std(axis=0), whitening_basis(w, 20) if whiten else None), RBFEmbedding(20)


@pytest.mark.parametrize("whiten", [False, True])
def test_a_symmetry_turns_unit_spreads_as_it_turns_cell_spreads(whiten):
    units, emb = _units(whiten)
    sd = np.random.default_rng(2).uniform(0.1, 2, (5, 40))
    for turn in range(8):
        t = np.array([turn])
        a = units.turned_spread(sd[None], t, 40, emb)[0]
        want = np.abs(weights_back(units.spread_in_cells(sd)[None], t, 40, emb, shift=False)[0])
        assert np.allclose(units.spread_in_cells(a), want)
        if whiten:  # the shared basis: a symmetry only permutes and mirrors the whitened axes
            m = weights_back(units.decode[None], t, 40, emb, shift=False)[0] @ units.encode
            assert np.allclose(np.abs(m).sum(axis=1), 1) and ((np.abs(m) > 1e-9).sum(axis=1) == 1).all()


@pytest.mark.parametrize("whiten", [False, True])
def test_turned_means_are_the_three_steps_composed(whiten):
    """to_units(weights_back(to_cells(z))) in one affine map, for every symmetry."""
    units, emb = _units(whiten)
    z = np.random.default_rng(3).normal(0, 1.5, (7, 40))
    for turn in range(8):
        want = units.to_units(weights_back(units.to_cells(z)[None], np.array([turn]), 40, emb)[0])
        assert np.allclose(units.turned_means(z, turn, 40, emb), want, rtol=0, atol=1e-9)
    assert not np.allclose(units.turned_means(z, 1, 40, emb), z, atol=1e-3)  # a turn moves them


@pytest.fixture(scope="module")
def whitened(synthetic_envs):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=3, width=64, depth=1), epochs=40, maps_per_batch=4, lr=3e-3,
                       whiten=True, symmetry_average=1.0)  # the tiny_model fixture's recipe, whitened
    return fit_octnet(synthetic_envs[:10], synthetic_envs[10:], cfg, progress=False, log=lambda _: None)


def test_a_whitened_model_trains_saves_loads_and_averages_symmetries(whitened, synthetic_envs, tmp_path):
    model = whitened
    assert model.w_basis.shape == (20, 20) and np.isfinite(model.info["history"][-1]["val_nll"])
    model.save(tmp_path / "w")
    back = load_model(tmp_path / "w")
    assert back.config.whiten and np.array_equal(back.w_basis, model.w_basis)
    env = synthetic_envs[11]
    a, b = sample_map(model, env.map, 10, seed=5), sample_map(back, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    assert not env.map.cells_blocked(a.trajectories).any()
    logp, mean, sd = back.mixture(env.map.occupied()[None])
    assert mean.shape == sd.shape == (1, 3, 40) and (sd > 0).all()
    # a file of a whitened model without its basis is refused by name
    st, _ = model_paths(tmp_path / "w")
    arrays = load_file(str(st))
    del arrays["w_basis"]
    save_file(arrays, str(st))
    with pytest.raises(ModelFileError, match="w_basis"):
        load_model(tmp_path / "w")


def test_the_basis_must_match_the_config(tiny_model):
    with pytest.raises(ValueError, match="w_basis"):
        OCTNet(tiny_model.config, tiny_model.reference_occupied, tiny_model.reference_ids, tiny_model.w_mean,
               tiny_model.w_std, tiny_model.network, w_basis=np.eye(20))


def test_a_whitened_model_keeps_its_correlations_for_completions(whitened, synthetic_envs):
    window = synthetic_envs[11].map.occupied()[None]
    plain = whitened.mixture(window, search=True)
    logp, mean, sd, bases = whitened.mixture(window, search=True, factored=True)
    assert np.allclose(logp, plain[0]) and np.allclose(mean, plain[1]) and bases.shape == (2, 20, 20)
    for d in range(2):  # the factored deviations give the marginal ones in cells
        sl = slice(20 * d, 20 * (d + 1))
        assert np.allclose(np.sqrt((sd[..., sl] ** 2) @ bases[d] ** 2), plain[2][..., sl])
    # completions with it: K of them, from the last observed position, in free space
    m = OccupancyMap(np.where(np.arange(120)[:, None] // 40 == 1, 0, 100).repeat(300, 1).astype(np.int8), 0.1)
    frame = MapFrame.build(m)
    t = 10.0 + 0.4 * np.arange(8)
    obs = Observation(t, np.stack([4.0 + 1.2 * (t - t[0]), np.full(8, 6.0)], axis=1))
    out = complete(whitened, frame, [obs], CompletionSettings(), seed=0)[0]
    assert out.paths.shape == (20, 13, 2) and np.allclose(out.paths[:, 0], obs.xy[-1])
    assert frame.first_blocked(out.paths).min() == 12  # every segment free


def test_a_standardised_model_factors_into_diagonal_bases(tiny_model, synthetic_envs):
    window = synthetic_envs[11].map.occupied()[None]
    plain = tiny_model.mixture(window, search=True)
    logp, mean, sd, bases = tiny_model.mixture(window, search=True, factored=True)
    assert np.allclose(mean, plain[1]) and np.allclose(bases[0], np.diag(tiny_model.w_std[:20]))
    for d in range(2):
        sl = slice(20 * d, 20 * (d + 1))
        assert np.allclose(np.sqrt((sd[..., sl] ** 2) @ bases[d] ** 2), plain[2][..., sl])
