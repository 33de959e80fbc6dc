"""Test-time symmetry search: weights turned back exactly, and a turned layout served by its references."""
import dataclasses

import numpy as np
import pytest

from octnet_core.datasets import SYMMETRIES, transform_grid, transform_points
from octnet_core.embedding import RBFEmbedding
from octnet_core.sampler import sample_windows
from octnet_core.symmetry import chosen_windows, symmetric_windows, weights_back


def test_weights_back_inverts_every_symmetry():
    emb = RBFEmbedding(20, None, 1e-3)
    t = np.linspace(0.0, 1.0, 60)
    traj = np.stack([4 + 30 * t, 9 + 25 * t ** 2], axis=1)  # cells in a 40 x 40 window
    fitted = emb.evaluate(emb.fit([traj]), 60)[0]
    for k, s in enumerate(SYMMETRIES):
        w = emb.fit([transform_points(traj, s, (40, 40))])  # drawn in the symmetry's frame
        back = emb.evaluate(weights_back(w[None], np.array([k]), 40, emb)[0], 60)[0]
        assert np.abs(back - fitted).max() < 0.1, k
    nan = np.full((1, 2, 40), np.nan)
    assert np.isnan(weights_back(nan, np.array([3]), 40, emb)).all()


def test_symmetric_windows_and_choice():
    g = np.zeros((2, 6, 6), bool)
    g[0, 0, :] = True
    g[1, :, 0] = True
    v = symmetric_windows(g)
    assert v.shape == (8, 2, 6, 6)
    assert (v[0] == g).all()
    assert (chosen_windows(v, np.array([4, 0]))[0] == transform_grid(g[0], SYMMETRIES[4])).all()
    with pytest.raises(ValueError, match="square"):
        symmetric_windows(np.zeros((1, 4, 6), bool))


def _directions(model, windows, seed=0):
    s = sample_windows(model.draws(windows, seed), model.embedding, windows, 20, max_attempts=2000)
    curves = model.embedding.evaluate(s.weights, 30)  # (S, 30, 2)
    spans = [np.ptp(curves[s.window == k], axis=1).mean(axis=0) for k in np.unique(s.window)]  # mean x, y extent
    return s.n_valid / max(s.attempts, 1), spans


@pytest.mark.parametrize("name", ["octnet", "nearest-map"])
def test_turned_corridor_is_served_in_its_own_direction(name, tiny_model, synthetic_envs):
    """Trained on horizontal corridors only, a vertical corridor gets vertical curves with the search."""
    from octnet_core.nearest import NearestConfig, fit_nearest

    model = tiny_model if name == "octnet" else fit_nearest(synthetic_envs[:10], config=NearestConfig(per_map=30),
                                                           progress=False, log=lambda s: None)
    from octnet_core.synthetic import corridor_environment

    # new even seeds: one horizontal corridor each (odd seeds add a vertical branch), turned upright
    vertical = np.stack([transform_grid(corridor_environment(s).map.occupied(), SYMMETRIES[4]) for s in (12, 14, 16)])
    base_cfg = model.config
    try:
        model.config = dataclasses.replace(base_cfg, symmetry_search=False)
        plain_rate, _ = _directions(model, vertical)
        model.config = dataclasses.replace(base_cfg, symmetry_search=True)
        rate, spans = _directions(model, vertical)
    finally:
        model.config = base_cfg
    assert rate > 2 * plain_rate + 0.05, (rate, plain_rate)
    assert spans and all(sy > 2 * sx for sx, sy in spans), spans  # along the vertical corridor


def test_mixture_is_turned_back_with_the_draws(tiny_model):
    """The completions' Gaussian mixture comes in the window's frame too, along the turned corridor."""
    from octnet_core.synthetic import corridor_environment

    window = transform_grid(corridor_environment(12).map.occupied(), SYMMETRIES[4])[None]
    base_cfg = tiny_model.config
    try:
        tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=True)
        logp, mean, sd = tiny_model.mixture(window)
    finally:
        tiny_model.config = base_cfg
    top = mean[0, np.argmax(logp[0])]
    span = np.ptp(tiny_model.embedding.evaluate(top[None], 30)[0], axis=0)
    assert span[1] > 2 * span[0], span
    assert (sd > 0).all() and sd.shape == mean.shape


def test_the_search_can_be_set_per_call_of_mixture(tiny_model):
    """Completions choose the search themselves (``conditioned_symmetry_search``): search= overrides the model's."""
    from octnet_core.synthetic import corridor_environment

    window = transform_grid(corridor_environment(12).map.occupied(), SYMMETRIES[4])[None]
    base_cfg = tiny_model.config
    try:
        for own in (False, True):
            tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=own)
            native = tiny_model.mixture(window)
            for search in (False, True):
                got = tiny_model.mixture(window, search=search)
                tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=search)
                want = tiny_model.mixture(window)
                tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=own)
                assert all(np.allclose(a, b) for a, b in zip(got, want))
            assert all(np.allclose(a, b) for a, b in zip(native, tiny_model.mixture(window, search=own)))
        tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=False)
        off, on = tiny_model.mixture(window, search=False), tiny_model.mixture(window, search=True)
        assert not np.allclose(off[1], on[1])  # the turned corridor: the search changes the mixture
    finally:
        tiny_model.config = base_cfg


def test_every_window_also_gets_the_nearest_references_mixtures(tiny_model, synthetic_envs):
    """A conditional model also proposes, for each window, its mixtures for the most similar references."""
    import dataclasses

    base_config = tiny_model.config
    window = synthetic_envs[10].map.occupied()[None]
    try:
        tiny_model.config = dataclasses.replace(base_config, conditional=False)
        assert tiny_model.draws(window, 0).alternative is None  # no references to be near
        tiny_model.config = base_config
        d = tiny_model.draws(window, 0)
        assert d.alternative is not None and d.alternative_for.tolist() == [True]
        w = d.alternative(np.array([0]), 200)
        assert w.shape == (1, 200, 2 * tiny_model.embedding.n_basis)
        from octnet_core.sampler import curves_valid

        assert curves_valid(tiny_model.embedding, w, window).mean() > 0.2  # training maps' corridors fit it
        rows = np.array([3, 0, 3])
        full = tiny_model.encoder.encode(tiny_model.reference_occupied)
        assert np.allclose(tiny_model.reference_features(rows), full[rows])
    finally:
        tiny_model.config = base_config
