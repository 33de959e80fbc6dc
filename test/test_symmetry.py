"""Test-time symmetry search and averaging: weights turned back exactly, a turned layout served by its references."""
import dataclasses

import numpy as np
import pytest

from octnet_core.datasets import SYMMETRIES, transform_grid, transform_points
from octnet_core.embedding import RBFEmbedding
from octnet_core.sampler import sample_windows
from octnet_core.features import HausdorffEncoder
from octnet_core.symmetry import chosen_windows, encode_versions, symmetric_windows, weights_back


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


def _averaged(model, window, power):
    """Return one window's averaged mixture: (probabilities (8Q,), mean curves (8Q, 30, 2) cells)."""
    import torch

    logits, mu, _ = model._averaged_params(model._raw_versions(window[None], True), power)
    probs = torch.softmax(logits[0].double() / model.config.mixture_temperature, -1).numpy()
    curves = model.embedding.evaluate(mu[0].double().numpy() * model.w_std + model.w_mean, 30)
    return probs, curves


def test_symmetry_average_makes_the_prior_equivariant(tiny_model):
    """Averaged over the 8 symmetries, a turned window's mixture is the window's mixture, turned."""
    from octnet_core.synthetic import corridor_environment

    window = corridor_environment(13).map.occupied()  # a corridor with a branch: no symmetry of its own
    probs, curves = _averaged(tiny_model, window, 1.0)
    assert probs.shape == (8 * tiny_model.config.mdn.n_components,) and np.isclose(probs.sum(), 1.0)
    for k in (1, 4, 6):
        s = SYMMETRIES[k]
        probs_t, curves_t = _averaged(tiny_model, transform_grid(window, s), 1.0)
        moved = np.stack([transform_points(c, s, window.shape) for c in curves])  # (8Q, 30, 2)
        d = np.abs(moved[:, None] - curves_t[None]).max(axis=(2, 3))  # (8Q, 8Q) cells
        match = d.argmin(axis=1)
        assert d.min(axis=1).max() < 0.1, k
        assert np.allclose(probs, probs_t[match], atol=1e-6), k


def test_symmetry_average_weighs_each_version_by_its_similarity(tiny_model):
    """Version s of a window carries S_s ** power of the mass (S_s its largest S_H), normalised."""
    from octnet_core.synthetic import corridor_environment

    window = corridor_environment(13).map.occupied()
    best = tiny_model._raw_versions(window[None], True).max(axis=2)[:, 0].astype(float)  # (8,)
    q = tiny_model.config.mdn.n_components
    for power in (1.0, 30.0):
        probs, _ = _averaged(tiny_model, window, power)
        want = best ** power / (best ** power).sum()
        assert np.allclose(probs.reshape(8, q).sum(axis=1), want, atol=1e-6), power
    with pytest.raises(ValueError, match="symmetry_average"):
        dataclasses.replace(tiny_model.config, symmetry_average=-1.0)


def test_symmetry_average_serves_a_turned_corridor(tiny_model):
    """Trained on horizontal corridors only, a vertical corridor gets valid vertical curves from the average."""
    from octnet_core.synthetic import corridor_environment

    vertical = np.stack([transform_grid(corridor_environment(s).map.occupied(), SYMMETRIES[4]) for s in (12, 14, 16)])
    base_cfg = tiny_model.config
    try:
        tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=False)
        plain_rate, _ = _directions(tiny_model, vertical)
        tiny_model.config = dataclasses.replace(base_cfg, symmetry_search=False, symmetry_average=1.0)
        rate, spans = _directions(tiny_model, vertical)
    finally:
        tiny_model.config = base_cfg
    assert rate > 1.5 * plain_rate + 0.02, (rate, plain_rate)
    assert spans and all(sy > 2 * sx for sx, sy in spans), spans


def test_predict_averages_symmetries_on_real_maps_by_default(tiny_model, monkeypatch):
    """The node's settings average (``symmetry_average`` 1); 0 gives the model's own draws, as before.

    The tiny model's own proposal fails on these windows, and the sampler would switch each to the
    reference proposal (which reads the window as it is, with no symmetries); each window drawing
    from a stream of its own (``stable_windows``), both settings would then give the same paths.
    So here every window keeps its first proposal.
    """
    monkeypatch.setattr("octnet_core.sampler.PROPOSAL_MIN_RATE", 0.0)
    from octnet_core.maps import OccupancyMap
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.synthetic import corridor_environment

    occ = np.concatenate([corridor_environment(13).map.occupied(), corridor_environment(12).map.occupied()], axis=1)
    m = OccupancyMap(np.where(occ, 100, 0).astype(np.int8), 0.25, (0.0, 0.0, 0.0))
    assert PredictionSettings().symmetry_average == 1.0
    kw = dict(body_radius=0.0, align_to_walls=False)
    on = predict(tiny_model, m, PredictionSettings(**kw), seed=3)
    off = predict(tiny_model, m, PredictionSettings(symmetry_average=0.0, **kw), seed=3)
    base = tiny_model.draws(np.stack([occ[:, :40], occ[:, 40:]]), 3)(np.arange(2), 5)
    avg = tiny_model.draws(np.stack([occ[:, :40], occ[:, 40:]]), 3, symmetry_average=1.0)(np.arange(2), 5)
    assert len(on.trajectories) and len(off.trajectories)
    assert not np.allclose(base, avg)
    assert not (on.trajectories.shape == off.trajectories.shape and np.allclose(on.trajectories, off.trajectories))
    with pytest.raises(ValueError, match="symmetry_average"):
        tiny_model.draws(occ[None, :, :40], 0, symmetry_average=-1.0)


def test_averaged_draws_take_every_version_equally_and_turn_them_back():
    """The even mixture for models that cannot weigh versions: b/8 from each version, in the window's frame."""
    from octnet_core.interface import Draws
    from octnet_core.symmetry import averaged_draws

    emb = RBFEmbedding(20, None, 1e-3)
    t = np.linspace(0.0, 1.0, 60)
    line = emb.fit([np.stack([2 + 28 * t, 3 + 7 * t], axis=1)])[0]  # one curve, drawn in every version's frame
    asked = []

    def draws_for(windows):
        asked.append(len(windows))
        return Draws(lambda active, b: np.broadcast_to(line, (len(active), b, len(line))).copy(),
                     np.full(len(windows), 5))

    blocked = np.zeros((3, 40, 40), bool)
    d = averaged_draws(draws_for, blocked, seed=0, embedding=emb)
    assert asked == [24] and (d.capacity == 40).all()  # 8 versions x 3 windows; 8 x 5 stored each
    w = d(np.array([0, 2]), 16)  # (2, 16, 2M)
    curves = emb.evaluate(w.reshape(32, -1), 20).reshape(2, 16, 20, 2)
    want = np.stack([emb.evaluate(weights_back(line[None, None], np.array([s]), 40, emb)[0], 20)[0]
                     for s in range(8)])  # (8, 20, 2): the line turned back from each version
    for row in curves:
        which = np.abs(row[:, None] - want[None]).max(axis=(2, 3)).argmin(axis=1)
        assert np.abs(row - want[which]).max() < 1e-6
        assert np.bincount(which, minlength=8).tolist() == [2] * 8  # stratified: every version twice
    assert len({tuple(np.round(c[0], 3)) for c in want}) == 8  # the 8 versions differ
    with pytest.raises(ValueError, match="one proposal"):
        averaged_draws(lambda g: Draws(lambda a, b: None, None, lambda a, b: None, np.ones(len(g), bool)),
                       blocked, 0, emb)


def test_a_model_that_cannot_weigh_versions_averages_them_evenly_in_predict(synthetic_envs):
    """The nearest map in predict: the even average by default (its search off inside), its own draws at 0."""
    from octnet_core.maps import OccupancyMap
    from octnet_core.nearest import NearestConfig, fit_nearest
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.synthetic import corridor_environment

    model = fit_nearest(synthetic_envs[:10], config=NearestConfig(per_map=30, symmetry_search=True), progress=False,
                        log=lambda s: None)
    occ = transform_grid(corridor_environment(12).map.occupied(), SYMMETRIES[4])  # a vertical corridor
    m = OccupancyMap(np.where(occ, 100, 0).astype(np.int8), 0.25, (0.0, 0.0, 0.0))
    kw = dict(body_radius=0.0, align_to_walls=False, trajectories_per_window=16)
    on = predict(model, m, PredictionSettings(**kw), seed=1)
    off = predict(model, m, PredictionSettings(symmetry_average=0.0, **kw), seed=1)
    assert len(on.trajectories) == len(off.trajectories) == 16
    assert not np.allclose(on.trajectories, off.trajectories)
    assert model.config.symmetry_search  # the model itself is left as it was
    free = ~occ
    cells = np.floor(on.trajectories / 0.25).astype(int)  # map frame at origin 0: cells (col, row)
    assert free[cells[..., 1].clip(0, 39), cells[..., 0].clip(0, 39)].all()


def test_each_versions_distance_transform_is_the_windows_turned():
    """encode_versions passes each version the window's transform turned: each version's own features, to the bit."""
    rng = np.random.default_rng(5)
    windows = rng.random((6, 13, 13)) < rng.uniform(0.05, 0.6, (6, 1, 1))
    windows[0] = False  # an empty window: an infinite transform
    windows[1, :, :4] = True  # a wall down one side
    enc = HausdorffEncoder(rng.random((9, 13, 13)) < 0.3)
    got = encode_versions(enc.encode, windows)
    for k, sym in enumerate(SYMMETRIES):
        assert np.array_equal(got[k], enc.encode(transform_grid(windows, sym)))
    turned = transform_grid(windows, SYMMETRIES[3])
    assert np.array_equal(encode_versions(enc.distances, windows)[3], enc.distances(turned))
    with pytest.raises(ValueError, match="distance transforms"):
        enc.encode(windows, dt=np.zeros((2, 13, 13)))
