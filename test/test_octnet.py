"""OCTNet: fit, draws, persistence (strict), determinism, divergence."""
import dataclasses
import json

import numpy as np
import pytest
import torch
from safetensors.numpy import load_file, save_file

from octnet_core.errors import ModelFileError, TrainingDivergedError
from octnet_core.mdn import MDNConfig
from octnet_core.methods import load_model, sample_map
from octnet_core.octnet import OCTNet, OCTNetConfig, ReferenceMixtures
from octnet_core.octnet_fit import fit_octnet
from octnet_core.persistence import model_paths
from octnet_core.sampler import curves_valid


def test_fit_sample_valid_and_learns_the_corridors(tiny_model, synthetic_envs):
    env = synthetic_envs[10]  # a validation map
    r = sample_map(tiny_model, env.map, 20, n_points=30, seed=3)
    assert r.trajectories.shape == (20, 30, 2) and 0 < r.accept_rate <= 1
    assert not env.map.cells_blocked(r.trajectories).any()
    same = sample_map(tiny_model, env.map, 20, n_points=30, seed=3)
    assert np.array_equal(r.trajectories, same.trajectories)  # seeded


def test_oversample_keeps_representatives_of_more_valid_draws(tiny_model, synthetic_envs):
    env = synthetic_envs[10]
    many = sample_map(tiny_model, env.map, 60, n_points=30, seed=3)  # the same draws, all 60 kept
    first = sample_map(tiny_model, env.map, 20, n_points=30, seed=3)
    kept = sample_map(tiny_model, env.map, 20, n_points=30, seed=3, oversample=3)
    assert len(many.trajectories) == 60 and kept.trajectories.shape == (20, 30, 2)
    assert kept.valid >= 60 and kept.valid > first.valid  # three times the valid draws were made
    flat = many.trajectories.reshape(60, -1)
    index = [int(np.flatnonzero((np.abs(flat - t.ravel()) < 1e-9).all(axis=1))[0]) for t in kept.trajectories]
    assert len(set(index)) == 20  # 20 different ones among the 60 valid draws, all valid
    assert index != list(range(20))  # not simply the first 20
    assert not env.map.cells_blocked(kept.trajectories).any()

    def spread(t):  # mean distance of the curves' midpoints to their mean: representatives span the draws
        mid = t[:, t.shape[1] // 2]
        return np.linalg.norm(mid - mid.mean(0), axis=1).mean()
    assert spread(kept.trajectories) >= 0.8 * spread(many.trajectories)
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match="oversample"):
            sample_map(tiny_model, env.map, 20, oversample=bad)


def test_oversample_fills_the_set_when_a_centre_has_no_members(tiny_model, synthetic_envs, monkeypatch):
    import octnet_core.methods as methods
    monkeypatch.setattr(methods, "representative", lambda paths, k, seed=0: np.arange(0, len(paths), 7)[:k - 3])
    kept = sample_map(tiny_model, synthetic_envs[10].map, 20, n_points=30, seed=3, oversample=3)
    assert kept.trajectories.shape == (20, 30, 2) and kept.fallback == 0


def test_draws_are_seeded_per_window_batch(tiny_model, synthetic_envs):
    blocked = np.stack([e.map.blocked() for e in synthetic_envs[10:]])
    a = tiny_model.draws(blocked, 7)(np.array([0, 1]), 5)
    b = tiny_model.draws(blocked, 7)(np.array([0, 1]), 5)
    assert a.shape == (2, 5, 40) and np.array_equal(a, b)
    ok = curves_valid(tiny_model.embedding, a, blocked)
    assert ok.shape == (2, 5)


def test_components_whose_pilot_draws_all_fail_are_drawn_hotter_up_to_the_ceiling(tiny_model, monkeypatch):
    import octnet_core.octnet as octnet
    pattern = np.array([0, 1, 3, 0, 1, 3] * 42 + [2, 2] + [0, 1])  # 256 draws: component 2 only twice

    def first(active, b, t):  # (A, b, 2M): [its temperature, its component, its window, 0...]
        comp = np.broadcast_to(pattern[:b], (len(active), b))
        w = np.zeros((len(active), b, 40))
        w[..., 0] = np.take_along_axis(t.numpy(), comp, axis=1)
        w[..., 1], w[..., 2] = comp, active[:, None]
        return w, comp

    def valid(embedding, w, blocked):  # component 0 always; 1 from temperature 1 (always in window 1); 3 from 0.5
        temp, comp, window = w[..., 0], w[..., 1], w[..., 2]
        return (comp == 0) | ((comp == 1) & ((temp >= 1) | (window == 1))) | ((comp == 3) & (temp >= 0.5))

    monkeypatch.setattr(octnet, "curves_valid", valid)
    blocked = np.zeros((2, 40, 40), bool)
    t = tiny_model.rescued_temperatures(first, blocked, 0.25, 1.0, 4)
    assert t.shape == (2, 4)
    assert np.allclose(t, [[0.25, 1.0, 0.25, 0.5],  # 1 twice doubled; 2 too rarely drawn to judge; 3 once
                           [0.25, 0.25, 0.25, 0.5]])
    assert np.allclose(tiny_model.rescued_temperatures(first, blocked, 0.25, 0.4, 4),
                       [[0.25, 0.4, 0.25, 0.4], [0.25, 0.25, 0.25, 0.4]])  # never above the ceiling
    # a mixture too large for the pilot to judge (the node's symmetry average of 180 components) is not piloted
    assert octnet.rescuable(180) and octnet.rescuable(256) and not octnet.rescuable(257)
    assert not octnet.rescuable(16 * 180)


def test_a_rescue_keeps_the_samples_valid_and_seeded_and_off_changes_nothing(tiny_model, synthetic_envs):
    env = synthetic_envs[10]
    blocked = env.map.blocked()[None]
    plain = tiny_model.draws(blocked, 7, temperature=0.25)(np.array([0]), 64)
    off = tiny_model.draws(blocked, 7, temperature=0.25, rescue_temperature=0)(np.array([0]), 64)
    assert np.array_equal(plain, off)
    on = tiny_model.draws(blocked, 7, temperature=0.25, rescue_temperature=1.0)(np.array([0]), 64)
    again = tiny_model.draws(blocked, 7, temperature=0.25, rescue_temperature=1.0)(np.array([0]), 64)
    assert on.shape == plain.shape and np.array_equal(on, again)
    hot = dataclasses.replace(tiny_model.config, rescue_temperature=1.0, temperature=0.25)
    model = dataclasses.replace(tiny_model, config=hot)
    r = sample_map(model, env.map, 20, n_points=30, seed=3)
    assert len(r.trajectories) == 20 and not env.map.cells_blocked(r.trajectories).any()
    for bad in (-1.0, 5.0, float("nan")):
        with pytest.raises(ValueError, match="rescue_temperature"):
            dataclasses.replace(tiny_model.config, rescue_temperature=bad)


def test_the_references_mixtures_are_the_networks_computed_once_each(tiny_model, monkeypatch):
    model = tiny_model
    rows = np.array([3, 1, 3, 0])
    model.network.eval()
    with torch.no_grad():
        expected = model.network(torch.from_numpy(model.reference_features(rows)))
    calls = []
    forward = model.network.forward
    monkeypatch.setattr(model.network, "forward", lambda x: calls.append(len(x)) or forward(x))
    store = ReferenceMixtures(model)
    got = store(rows)
    assert calls == [3]  # the unique rows, once
    assert all(torch.allclose(a, b, atol=1e-6) for a, b in zip(got, expected))  # to the batch's rounding
    again = store(np.array([1, 2, 0]))
    assert calls == [3, 1]  # only row 2 is new
    assert all(torch.equal(a[0], b[1]) and torch.equal(a[2], b[3]) for a, b in zip(again, got))
    assert all(torch.equal(a[1], b[0]) for a, b in zip(again, store(np.array([2]))))
    assert calls == [3, 1]
    ReferenceMixtures(model)(np.array([1]))
    assert calls == [3, 1, 1]  # a new store (a new draws call) keeps nothing of the last one's


def test_save_load_round_trip_reproduces_samples(tiny_model, synthetic_envs, tmp_path):
    st, js = tiny_model.save(tmp_path / "m")
    assert st.suffix == ".safetensors" and js.suffix == ".json"
    back = load_model(tmp_path / "m.json")
    assert isinstance(back, OCTNet) and back.config == tiny_model.config
    env = synthetic_envs[11]
    a = sample_map(tiny_model, env.map, 10, seed=5)
    b = sample_map(back, env.map, 10, seed=5)
    assert np.allclose(a.trajectories, b.trajectories)
    meta = json.loads(js.read_text())
    assert meta["format"] == "octnet-model" and meta["version"] == 2 and meta["method"] == "octnet-normal"
    assert meta["config"]["mdn"]["n_components"] == 3
    assert meta["info"]["train_ids"] and "val_nll" in meta["info"]["history"][-1]
    assert not list(tmp_path.glob(".m.*"))  # no temporary file left from the atomic write


def test_low_rank_model_trains_saves_loads_and_samples(synthetic_envs, tmp_path):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=3, width=64, depth=1, rank=2), epochs=40, maps_per_batch=4,
                       lr=3e-3)  # the tiny_model fixture's recipe, with factors
    model = fit_octnet(synthetic_envs[:10], synthetic_envs[10:], cfg, progress=False, log=lambda _: None)
    assert np.isfinite(model.info["history"][-1]["val_nll"])
    model.save(tmp_path / "lr")
    back = load_model(tmp_path / "lr")
    assert back.config.mdn.rank == 2
    env = synthetic_envs[11]
    a, b = sample_map(model, env.map, 10, seed=5), sample_map(back, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    logp, mean, sd = back.mixture(env.map.occupied()[None])  # marginal standard deviations
    assert logp.shape == (1, 3) and mean.shape == sd.shape == (1, 3, 2 * cfg.n_basis) and (sd > 0).all()


def test_loading_rejects_bad_files_with_clear_messages(tiny_model, tmp_path):
    st, js = tiny_model.save(tmp_path / "m")
    with pytest.raises(ModelFileError, match="model not found"):
        load_model(tmp_path / "other")
    good = json.loads(js.read_text())

    def rejects(change, match):
        meta = json.loads(json.dumps(good))
        change(meta)
        js.write_text(json.dumps(meta))
        with pytest.raises(ModelFileError, match=match):
            load_model(js)

    rejects(lambda d: d.update(version=99), "version 99")
    rejects(lambda d: d.update(reference_ids=d["reference_ids"][:-1]), "shape")
    rejects(lambda d: d["config"].update(colour="red"), "no setting.*colour")  # unknown keys are refused
    rejects(lambda d: d["config"]["mdn"].update(width="wide"), "width.*must be an integer")
    rejects(lambda d: d["config"]["mdn"].update(n_components=0), "n_components must be >= 1")
    rejects(lambda d: d["config"].update(epochs=True), "epochs")
    rejects(lambda d: d.update(method="octnet-laplace"), "describes 'octnet-normal'")
    rejects(lambda d: d.update(method="teleport"), "unknown method 'teleport'")
    rejects(lambda d: d.update(window_shape=[40, 40, 1]), "window_shape")
    rejects(lambda d: d.update(window_shape="40x40"), "window_shape")
    js.write_text(json.dumps(good))
    arrays = load_file(str(st))
    arrays["net.mu.weight"] = arrays["net.mu.weight"][:-1]
    save_file(arrays, str(st))
    with pytest.raises(ModelFileError, match="do not match"):
        load_model(js)
    st.write_bytes(b"not safetensors")
    with pytest.raises(ModelFileError, match="safetensors"):
        load_model(js)
    js.write_text("{")
    with pytest.raises(ModelFileError, match="JSON"):
        load_model(js)


def test_version_1_files_still_load(tiny_model, tmp_path):
    """The layout before one format served every method (flat config, a separate 'mdn' entry)."""
    st, js = tiny_model.save(tmp_path / "m")
    meta = json.loads(js.read_text())
    from octnet_core.persistence import _V1_MDN_KEYS

    mdn = {k: v for k, v in meta["config"].pop("mdn").items() if k in _V1_MDN_KEYS}  # rank came later
    meta["config"].update(mdn)
    meta.update(version=1, mdn={**mdn, "in_dim": len(meta["reference_ids"]), "out_dim": 40})
    del meta["method"]
    js.write_text(json.dumps(meta))
    back = load_model(js)
    assert back.config == tiny_model.config and back.method == "octnet-normal"


def test_training_is_deterministic_on_cpu(synthetic_envs):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=3, augment=True, maps_per_batch=4,
                       trajectories_per_map=8, seed=7)
    a = fit_octnet(synthetic_envs[:4], None, cfg, progress=False, log=lambda s: None)
    b = fit_octnet(synthetic_envs[:4], None, cfg, progress=False, log=lambda s: None)
    for (k, v), (_, u) in zip(a.network.state_dict().items(), b.network.state_dict().items()):
        assert torch.equal(v, u), k
    assert len(a.reference_ids) == 4 * 8  # the 8 symmetries of each map serve as references


def test_divergence_raises_instead_of_returning_nan_weights(synthetic_envs, monkeypatch, tmp_path):
    from octnet_core import mdn

    monkeypatch.setattr(mdn.MDN, "nll", lambda self, *a, **k: torch.tensor(float("nan"), requires_grad=True))
    with pytest.raises(TrainingDivergedError, match="diverged at step 1.*lower --lr"):
        fit_octnet(synthetic_envs[:4], None, OCTNetConfig(mdn=MDNConfig(width=8), epochs=2, maps_per_batch=2),
                   progress=False, log=lambda s: None, checkpoint=tmp_path / "ck")
    assert not list(tmp_path.iterdir())  # nothing written


def test_checkpoint_writes_the_model_so_far_every_epoch(synthetic_envs, tmp_path):
    saved = []
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=3, maps_per_batch=4)
    model = fit_octnet(synthetic_envs[:4], None, cfg, progress=False, log=saved.append, checkpoint=tmp_path / "ck")
    back = load_model(tmp_path / "ck")
    assert len(back.info["history"]) == 3 and len(model.info["history"]) == 3
    assert sum("OCTNet 3/3" in line for line in saved) == 1


def test_model_paths():
    assert model_paths("a/m") == model_paths("a/m.json") == model_paths("a/m.safetensors")


def test_a_model_with_regional_features_trains_saves_loads_and_averages_symmetries(synthetic_envs, tmp_path):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=3, width=64, depth=1), epochs=40, maps_per_batch=4, lr=3e-3,
                       feature_regions=2)  # the tiny_model fixture's recipe, with regions
    model = fit_octnet(synthetic_envs[:10], synthetic_envs[10:], cfg, progress=False, log=lambda _: None)
    assert model.n_references == 10 and model.in_dim == 50 and model.network.in_dim == 50
    env = synthetic_envs[10]
    phi = model.features(env.map.occupied()[None])
    assert phi.shape == (1, 50) and np.isfinite(model.info["history"][-1]["val_nll"])
    model.save(tmp_path / "r")
    back = load_model(tmp_path / "r")
    assert back.config.feature_regions == 2 and back.in_dim == 50
    assert np.array_equal(back.features(env.map.occupied()[None]), phi)
    a, b = sample_map(model, env.map, 10, seed=5), sample_map(back, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    d = back.draws(env.map.occupied()[None], seed=1, symmetry_average=1.0)  # the 8 versions' weights: whole S_H
    assert d(np.array([0]), 4).shape == (1, 4, 2 * cfg.n_basis) and d.alternative(np.array([0]), 3).shape == (1, 3, 40)
    assert back.reference_features(np.array([0, 3])).shape == (2, 50)
    try:
        OCTNetConfig(feature_regions=0)
    except ValueError as e:
        assert "feature_regions" in str(e)
    else:
        raise AssertionError("feature_regions 0 must be rejected")


def test_a_model_that_sees_the_window_cells_trains_saves_loads_and_averages_symmetries(synthetic_envs, tmp_path):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=3, width=64, depth=1), epochs=40, maps_per_batch=4, lr=3e-3,
                       image_features=16, image_dropout=0.5, feature_floor_quantile=0.05, feature_noise=0.01)
    model = fit_octnet(synthetic_envs[:10], synthetic_envs[10:], cfg, progress=False, log=lambda _: None)
    assert model.n_references == 10 and model.in_dim == 10 + 1 + 40 * 40 and model.network.in_dim == model.in_dim
    env = synthetic_envs[10]
    occ = env.map.occupied()[None]
    phi = model.features(occ)
    assert phi[0, :10].max() >= model.feature_floor and phi[0, 10] == 1.0  # like a reference: its image is read
    assert np.array_equal(phi[0, 11:], occ[0].reshape(-1))  # the cells follow S_H and the flag, as they are
    empty = np.zeros((1, 40, 40), bool)
    empty[0, 0, 0] = True  # unlike every reference: S_H lifted to the floor, the image not read, the cells kept
    lift = model.features(empty)
    assert np.isclose(lift[0, :10].max(), model.feature_floor) and lift[0, 10] == 0.0
    assert np.array_equal(lift[0, 11:], empty[0].reshape(-1))
    # the network reads the cells where the flag is 1, and only there
    other = phi.copy()
    other[0, 11:] = 1.0 - other[0, 11:]
    net = model.network
    with torch.no_grad():
        assert not torch.allclose(net(torch.from_numpy(phi))[1], net(torch.from_numpy(other))[1])
        phi[0, 10] = other[0, 10] = 0.0
        assert torch.equal(net(torch.from_numpy(phi))[1], net(torch.from_numpy(other))[1])
    phi = model.features(occ)
    assert np.isfinite(model.info["history"][-1]["val_nll"])
    model.save(tmp_path / "c")
    back = load_model(tmp_path / "c")
    assert back.config.image_features == 16 and np.array_equal(back.features(occ), phi)
    a, b = sample_map(model, env.map, 10, seed=5), sample_map(back, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    d = back.draws(occ, seed=1, symmetry_average=1.0)
    assert d(np.array([0]), 4).shape == (1, 4, 40) and d.alternative(np.array([0]), 3).shape == (1, 3, 40)
    assert back.reference_features(np.array([0, 3])).shape == (2, 10 + 1 + 1600)
    for bad in ({"image_features": -1}, {"image_features": 16, "conditional": False},
                {"image_features": 16, "exclude_self": True}, {"image_dropout": 0.95}):
        with pytest.raises(ValueError, match="image_"):
            OCTNetConfig(**bad)


def test_the_image_gate_is_the_training_maps_quantile_moved_a_margin_further_in_hausdorff_distance():
    from octnet_core.features import similarity
    from octnet_core.octnet_fit import image_gate

    delta = np.array([1.0, 2.0, 3.0, 4.0, 5.0])  # cells: the training maps' distances to their nearest other
    nearest = similarity(delta, 50.0)
    assert image_gate(nearest, 0.0, 0.0, 50.0) == pytest.approx(float(similarity(5.0, 50.0)))  # the farthest
    assert image_gate(nearest, 0.5, 0.0, 50.0) == pytest.approx(float(np.quantile(nearest, 0.5)))
    # the margin: one cell further than the quantile's distance, as an S_H (a lower gate, more windows read)
    assert image_gate(nearest, 0.5, 1.0, 50.0) == pytest.approx(float(similarity(4.0, 50.0)))
    assert image_gate(nearest, 0.5, 1.0, 50.0) < image_gate(nearest, 0.5, 0.0, 50.0)
    assert image_gate(np.array([1.0]), 0.5, 0.0, 50.0) == pytest.approx(1.0)  # distance 0
    with pytest.raises(ValueError, match="image_gate_margin"):
        OCTNetConfig(image_gate_margin=-1.0)


def test_a_gated_model_reads_the_image_like_the_training_maps_and_phi_alone_elsewhere(tiny_model, synthetic_envs,
                                                                                       tmp_path):
    from octnet_core.mdn import GatedMDN

    cfg = dataclasses.replace(tiny_model.config, image_features=16)  # the fixture's recipe, with the image
    with pytest.raises(ValueError, match="phi_model"):  # without a second network nothing draws the others
        fit_octnet(synthetic_envs[:10], None, cfg, progress=False, log=lambda _: None)
    model = fit_octnet(synthetic_envs[:10], synthetic_envs[10:], cfg, progress=False, log=lambda _: None,
                       phi_model=tiny_model)
    assert isinstance(model.network, GatedMDN) and 0 < model.image_gate <= 1
    n = model.n_references
    similar = np.stack([e.map.occupied() for e in synthetic_envs[:2]])  # training maps: S_H 1, above the gate
    empty = np.zeros((1, 40, 40), bool)
    empty[0, 0, 0] = True  # unlike every training map: below the gate
    x = model.features(np.concatenate([similar, empty]))
    assert x[:, n].tolist() == [1.0, 1.0, 0.0]
    with torch.no_grad():
        out = model.network(torch.from_numpy(x))
        seen = model.network.seen(torch.from_numpy(x[:2]))
        alone = tiny_model.network(torch.from_numpy(tiny_model.features(empty)))
    for o, a, b in zip(out, seen, alone):  # each row from its own network, in row order
        assert torch.allclose(o[:2], a) and torch.allclose(o[2:], b)
    model.save(tmp_path / "g")
    back = load_model(tmp_path / "g")
    assert isinstance(back.network, GatedMDN) and back.image_gate == model.image_gate
    assert back.config.image_gate_margin == cfg.image_gate_margin == 1.0
    meta = json.loads((tmp_path / "g.json").read_text())  # a file saved before the margin: its gate had none
    del meta["config"]["image_gate_margin"]
    (tmp_path / "old.json").write_text(json.dumps({**meta, "weights_file": "old.safetensors"}))
    (tmp_path / "old.safetensors").write_bytes((tmp_path / "g.safetensors").read_bytes())
    old = load_model(tmp_path / "old")
    assert old.config.image_gate_margin == 0.0 and old.image_gate == model.image_gate
    env = synthetic_envs[10]
    a, b = sample_map(model, env.map, 10, seed=5), sample_map(back, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    # a gated model serves as the phi model with its phi network: its image network alone is trained again
    part = back.phi_part()
    assert part.network is back.network.unseen and not part.config.image_features and part.image_gate == 0
    assert part.info["command"] == back.info.get("phi_model")
    again = fit_octnet(synthetic_envs[:10], None, dataclasses.replace(cfg, epochs=1), progress=False,
                       log=lambda _: None, phi_model=back)
    kept, given = again.network.unseen.state_dict(), tiny_model.network.state_dict()
    assert kept.keys() == given.keys() and all(torch.equal(kept[k], given[k]) for k in kept)
    with pytest.raises(ModelFileError, match="gated"):
        tiny_model.phi_part()
    # every map also turned (map_symmetries): the target units stay the maps' as given, so the phi model fits
    turned = fit_octnet(synthetic_envs[:10], None, dataclasses.replace(cfg, map_symmetries=True, epochs=1),
                        progress=False, log=lambda _: None, phi_model=tiny_model)
    assert np.allclose(turned.w_mean, tiny_model.w_mean) and np.allclose(turned.w_std, tiny_model.w_std)
    other = fit_octnet(synthetic_envs[:9], None, tiny_model.config, progress=False, log=lambda _: None)
    with pytest.raises(ModelFileError, match="reference maps"):  # trained on other maps: refused before training
        fit_octnet(synthetic_envs[:10], None, cfg, progress=False, log=lambda _: None, phi_model=other)
    from octnet_core.methods import shipped_model_path

    with pytest.raises(ModelFileError, match="conditional OCTNet without image features"):  # not an OCTNet
        fit_octnet(synthetic_envs[:10], None, cfg, progress=False, log=lambda _: None,
                   phi_model=load_model(shipped_model_path("cvae")))


def test_the_feature_floor_lifts_maps_unlike_every_reference(synthetic_envs, tmp_path):
    from octnet_core.mdn import MDNConfig
    from octnet_core.methods import load_model
    from octnet_core.octnet import OCTNetConfig, lifted
    from octnet_core.octnet_fit import fit_octnet

    phi = np.array([[0.02, 0.01, 0.0], [0.95, 0.5, 0.1], [0.0, 0.0, 0.0]], np.float32)
    out = lifted(phi, 0.9)
    assert np.allclose(out[0], [0.9, 0.45, 0.0]) and np.array_equal(out[1:], phi[1:])
    two = lifted(np.concatenate([phi, phi[::-1] * [[1.0], [0.5], [1.0]]], axis=1), 0.9, blocks=2)  # each block alone
    assert np.allclose(two[0], [0.9, 0.45, 0.0, 0.0, 0.0, 0.0])
    assert np.allclose(two[1, 3:], [0.9, 0.25 * 0.9 / 0.475, 0.05 * 0.9 / 0.475])
    assert np.allclose(two[2, 3:], [0.9, 0.45, 0.0])
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=2, maps_per_batch=4,
                       feature_floor_quantile=0.05)
    model = fit_octnet(synthetic_envs[:6], None, cfg, progress=False, log=lambda s: None)
    assert 0.0 < model.feature_floor < 1.0
    empty = np.zeros((1, 40, 40), bool)
    empty[0, 0, 0] = True  # one occupied cell: unlike every corridor map
    assert model.features(empty).max() == np.float32(model.feature_floor) or \
        np.isclose(model.features(empty).max(), model.feature_floor)
    own = model.features(model.reference_occupied[:2])
    assert np.allclose(own.max(axis=1), 1.0)  # a training map is its own reference: unchanged
    model.save(tmp_path / "m")
    assert load_model(tmp_path / "m").feature_floor == model.feature_floor


def test_scene_windows_train_in_all_symmetries_but_stay_one_reference_each(synthetic_envs):
    from octnet_core.datasets import Environment
    from octnet_core.maps import OccupancyMap
    from octnet_core.mdn import MDNConfig
    from octnet_core.octnet import OCTNetConfig
    from octnet_core.octnet_fit import fit_octnet

    scenes = [Environment(OccupancyMap(e.map.data, 0.25, (0.0, 0.0, 0.0), f"street@{k},0"), e.trajectories)
              for k, e in enumerate(synthetic_envs[:3])]
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=2, maps_per_batch=4,
                       scene_symmetries=True, exclude_self=True)
    lines = []
    model = fit_octnet(synthetic_envs[3:6] + scenes, None, cfg, progress=False, log=lines.append)
    assert len(model.reference_ids) == 6 and model.in_dim == 6
    assert "27 with the versions seen by training" in lines[0]  # 3 maps + 3 scene windows x 8
    lines.clear()  # --map-symmetries: every map's 8 versions are seen, the references stay the 6 maps
    model = fit_octnet(synthetic_envs[3:6] + scenes, None, dataclasses.replace(cfg, map_symmetries=True),
                       progress=False, log=lines.append)
    assert len(model.reference_ids) == 6 and model.in_dim == 6
    assert "48 with the versions seen by training" in lines[0]


@pytest.mark.parametrize("field, name, weights, bad", [
    ("scene_weight", "street@{k},0", {1.0: 4, 0.5: 3}, (0.0, 1.5)),
    ("zoom_weight", "{id}#x2:{k},0", {1.0: 4, 0.5: 3, 2.0: 6, 1.5: 5}, (0.0, 4.5))])
def test_window_weights_train_on_a_share_of_those_windows_each_pass(synthetic_envs, field, name, weights, bad):
    """--scene-weight (scene windows, '<scene>@..') and --zoom-weight (maps drawn larger, '<id>#x<f>:..')."""
    from octnet_core.datasets import Environment
    from octnet_core.mdn import MDNConfig
    from octnet_core.octnet import OCTNetConfig
    from octnet_core.octnet_fit import fit_octnet

    extra = [Environment(dataclasses.replace(e.map, name=name.format(k=k, id=e.id)), e.trajectories)
             for k, e in enumerate(synthetic_envs[:4])]
    steps = {}
    for weight in weights:
        cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=2, maps_per_batch=2,
                           **{field: weight})
        model = fit_octnet(synthetic_envs[4:8] + extra, None, cfg, progress=False, log=lambda _: None)
        steps[weight] = model.info["history"][0]["step"]  # steps in the first pass
        assert len(model.reference_ids) == 8  # every such window stays a reference
    assert steps == weights  # (4 maps + 4 x weight of those windows) / 2 per batch
    for value in bad:
        with pytest.raises(ValueError, match=field):
            OCTNetConfig(**{field: value})


def test_scene_windows_train_on_features_without_their_own_scene():
    """--exclude-own-scene: a scene window's entries for its own scene's windows are zeroed, the row floor-lifted."""
    import torch

    from octnet_core.octnet_fit import _without_own_scene

    phi = torch.tensor([[1.0, 0.9, 0.2, 0.1], [0.9, 1.0, 0.3, 0.1], [0.2, 0.3, 1.0, 0.5]])
    rows = ["eth@0,0", "eth@10,0", "map1"]
    refs = ["eth@0,0", "eth@10,0", "map1", "hotel@0,0"]
    out = _without_own_scene(phi, rows, refs, 0.6).numpy()
    assert np.allclose(out[0], [0, 0, 0.6, 0.3]) and np.allclose(out[1], [0, 0, 0.6, 0.2])
    assert np.allclose(out[2], phi[2].numpy())  # an Occ-Traj120 map keeps its own entry
    assert _without_own_scene(phi, ["a", "b", "c"], ["a", "b", "c", "d"], 0.6) is phi


def test_noise_regularisation_changes_training_only_when_on(synthetic_envs):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=3, maps_per_batch=4)

    def last(c: OCTNetConfig) -> float:
        m = fit_octnet(synthetic_envs[:6], synthetic_envs[10:], c, progress=False, log=lambda _: None)
        return m.info["history"][-1]["val_nll"]

    plain = last(cfg)
    assert last(dataclasses.replace(cfg, feature_noise=0.0, target_noise=0.0)) == plain  # off: the same run
    assert last(dataclasses.replace(cfg, feature_noise=0.05)) != plain
    assert last(dataclasses.replace(cfg, target_noise=0.1)) != plain
    for name in ("feature_noise", "target_noise"):
        with pytest.raises(ValueError, match=name):
            OCTNetConfig(**{name: -0.1})


def test_moving_average_of_the_weights_is_kept_only_when_on(synthetic_envs, tmp_path):
    cfg = OCTNetConfig(mdn=MDNConfig(n_components=2, width=16, depth=1), epochs=3, maps_per_batch=4, seed=3)

    def fit(c: OCTNetConfig) -> OCTNet:
        return fit_octnet(synthetic_envs[:6], synthetic_envs[10:], c, progress=False, log=lambda _: None)

    plain, nearly = fit(cfg), fit(dataclasses.replace(cfg, ema_decay=1e-9))  # an average of the last step alone
    averaged = fit(dataclasses.replace(cfg, ema_decay=0.9))
    for (k, v), u, w in zip(plain.network.state_dict().items(), nearly.network.state_dict().values(),
                            averaged.network.state_dict().values()):
        assert torch.allclose(v, u, atol=1e-5), k
    assert any(not torch.allclose(v, w, atol=1e-4) for (k, v), w in zip(plain.network.state_dict().items(),
                                                                         averaged.network.state_dict().values())
               if v.is_floating_point() and "running" not in k)  # the average is another network
    # the held-out NLL recorded is the kept network's, and the file keeps the decay and the network
    assert averaged.info["history"][-1]["val_nll"] != plain.info["history"][-1]["val_nll"]
    averaged.save(tmp_path / "ema")
    back = load_model(tmp_path / "ema")
    assert back.config.ema_decay == 0.9
    blocked = synthetic_envs[-1].map.occupied()[None]
    assert np.allclose(back.draws(blocked, 0).fn(np.arange(1), 5), averaged.draws(blocked, 0).fn(np.arange(1), 5))
    with pytest.raises(ValueError, match="ema_decay"):
        OCTNetConfig(ema_decay=1.0)


def test_an_ensemble_is_the_equal_mixture_of_its_members_and_round_trips(tiny_model, synthetic_envs, tmp_path):
    from octnet_core.mdn import EnsembleMDN, GatedMDN

    other = fit_octnet(synthetic_envs[:10], None, dataclasses.replace(tiny_model.config, seed=1), progress=False,
                       log=lambda _: None)
    ens = OCTNet.ensemble([tiny_model, other])
    assert isinstance(ens.network, EnsembleMDN) and ens.n_components == 2 * tiny_model.n_components == 6
    blocked = np.stack([e.map.occupied() for e in synthetic_envs[9:12]])
    x = torch.from_numpy(tiny_model.features(blocked))
    with torch.no_grad():
        (la, ma, sa), (lb, mb, sb), (le, me, se) = tiny_model.network(x), other.network(x), ens.network(x)
    assert torch.allclose(torch.softmax(le, -1), 0.5 * torch.cat([torch.softmax(la, -1), torch.softmax(lb, -1)], 1))
    assert torch.equal(me, torch.cat([ma, mb], 1)) and torch.equal(se, torch.cat([sa, sb], 1))
    w = torch.from_numpy(tiny_model.units.to_units(ens.draws(blocked[:1], 0).fn(np.zeros(1, np.intp), 1)[0]))
    with torch.no_grad():  # the ensemble's density: the mean of the members' densities
        pe, pa, pb = (float(torch.exp(-net.nll(x[:1], w.float(), torch.zeros(1, dtype=torch.long))))
                      for net in (ens.network, tiny_model.network, other.network))
    assert pe == pytest.approx(0.5 * (pa + pb), rel=1e-4) and pa != pytest.approx(pb, rel=1e-3)
    ens.save(tmp_path / "e")
    back = load_model(tmp_path / "e")
    assert isinstance(back.network, EnsembleMDN) and back.n_components == 6
    env = synthetic_envs[10]
    a, b = sample_map(ens, env.map, 10, seed=5), sample_map(back, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    # the symmetry average and the completions' mixtures take its E x Q components
    avg = dataclasses.replace(ens.config, symmetry_average=1.0)
    back.config = avg
    assert back.draws(blocked, 0).fn(np.arange(3), 5).shape == (3, 5, 2 * ens.config.n_basis)
    assert back.mixture(blocked)[0].shape == (3, 6)
    # gated members sharing their phi network: one phi network, repeated for the windows it takes
    cfg = dataclasses.replace(tiny_model.config, image_features=16, epochs=3)
    g0 = fit_octnet(synthetic_envs[:10], None, cfg, progress=False, log=lambda _: None, phi_model=tiny_model)
    g1 = fit_octnet(synthetic_envs[:10], None, dataclasses.replace(cfg, seed=1), progress=False, log=lambda _: None,
                    phi_model=tiny_model)
    ge = OCTNet.ensemble([g0, g1])
    assert isinstance(ge.network, GatedMDN) and isinstance(ge.network.seen, EnsembleMDN)
    assert ge.network.unseen is g0.network.unseen and ge.n_components == 6
    empty = np.zeros((1, 40, 40), bool)
    empty[0, 0, 0] = True  # below the gate: drawn by the phi network alone
    with torch.no_grad():
        le, me, _ = ge.network(torch.from_numpy(ge.features(empty)))
        lp, mp, _ = tiny_model.network(torch.from_numpy(tiny_model.features(empty)))
    assert torch.allclose(torch.softmax(le, -1), 0.5 * torch.softmax(lp, -1).repeat(1, 2), atol=1e-6)
    assert torch.equal(me, mp.repeat(1, 2, 1))
    ge.save(tmp_path / "ge")
    gb = load_model(tmp_path / "ge")
    assert isinstance(gb.network.seen, EnsembleMDN) and not isinstance(gb.network.unseen, EnsembleMDN)
    a, b = sample_map(ge, env.map, 10, seed=5), sample_map(gb, env.map, 10, seed=5)
    assert len(a.trajectories) and np.allclose(a.trajectories, b.trajectories)
    with pytest.raises(ValueError, match="references"):  # other training maps
        OCTNet.ensemble([tiny_model, fit_octnet(synthetic_envs[:9], None, tiny_model.config, progress=False,
                                                log=lambda _: None)])
    with pytest.raises(ValueError, match="network kind"):
        OCTNet.ensemble([tiny_model, g0])
    colder = dataclasses.replace(other.config, temperature=0.3, symmetry_average=1.0)  # sampling defaults may differ
    assert OCTNet.ensemble([tiny_model, dataclasses.replace(other, config=colder)]).config == tiny_model.config
    with pytest.raises(ValueError, match="config"):  # the recipe may not
        OCTNet.ensemble([tiny_model, dataclasses.replace(other, config=dataclasses.replace(other.config, lr=1.0))])
    with pytest.raises(ValueError, match="two"):
        OCTNet.ensemble([tiny_model])
    # gated members with phi networks of their own: both networks an ensemble, 2 x Q components throughout
    g2 = fit_octnet(synthetic_envs[:10], None, dataclasses.replace(cfg, seed=2), progress=False, log=lambda _: None,
                    phi_model=other)
    both = OCTNet.ensemble([g0, g2])
    assert isinstance(both.network.unseen, EnsembleMDN) and both.n_components == 6
    both.config = dataclasses.replace(both.config, symmetry_average=1.0)
    assert both.draws(np.concatenate([blocked, empty]), 0).fn(np.arange(4), 5).shape == (4, 5, 2 * cfg.n_basis)
    with pytest.raises(ValueError, match="network kind"):  # no ensemble of ensembles
        OCTNet.ensemble([ge, g2])
    with pytest.raises(ValueError, match="single networks"):
        EnsembleMDN([ens.network, tiny_model.network])
    with pytest.raises(ValueError, match="ensemble members"):  # one image network cannot match two phi networks
        GatedMDN(g0.network.seen, EnsembleMDN([tiny_model.network, other.network]))
