import json

import numpy as np
import pytest
import torch
from safetensors.numpy import load_file, save_file

from octnet_core.errors import ModelFileError, TrainingDivergedError
from octnet_core.model import OCTNet, OCTNetConfig, model_paths
from octnet_core.sampler import curve_valid
from octnet_core.training import fit


def test_fit_sample_valid_and_learns_the_corridors(tiny_model, synthetic_envs):
    env = synthetic_envs[10]  # a validation map
    r = tiny_model.sample(env.map, 20, n_points=30, seed=3)
    assert r.trajectories.shape == (20, 30, 2) and 0 < r.accept_rate <= 1
    assert curve_valid(tiny_model.embedding, r.weights, env.map).all()
    assert not env.map.cells_blocked(r.trajectories).any()
    same = tiny_model.sample(env.map, 20, n_points=30, seed=3)
    assert np.array_equal(r.trajectories, same.trajectories)  # seeded


def test_save_load_round_trip_reproduces_samples(tiny_model, synthetic_envs, tmp_path):
    st, js = tiny_model.save(tmp_path / "m")
    assert st.suffix == ".safetensors" and js.suffix == ".json"
    back = OCTNet.load(tmp_path / "m.json")
    env = synthetic_envs[11]
    a = tiny_model.sample(env.map, 10, seed=5)
    b = back.sample(env.map, 10, seed=5)
    assert np.allclose(a.trajectories, b.trajectories)
    meta = json.loads(js.read_text())
    assert meta["format"] == "octnet-model" and meta["version"] == 1
    assert meta["info"]["train_ids"] and "val_nll" in meta["info"]["history"][-1]


def test_loading_rejects_bad_files_with_clear_messages(tiny_model, tmp_path):
    st, js = tiny_model.save(tmp_path / "m")
    with pytest.raises(ModelFileError, match="model not found"):
        OCTNet.load(tmp_path / "other")
    meta = json.loads(js.read_text())
    meta["version"] = 99
    js.write_text(json.dumps(meta))
    with pytest.raises(ModelFileError, match="version 99"):
        OCTNet.load(js)
    meta["version"] = 1
    meta["reference_ids"] = meta["reference_ids"][:-1]
    js.write_text(json.dumps(meta))
    with pytest.raises(ModelFileError, match="shape"):
        OCTNet.load(js)
    tiny_model.save(tmp_path / "m")
    arrays = load_file(str(st))
    arrays["net.mu.weight"] = arrays["net.mu.weight"][:-1]
    save_file(arrays, str(st))
    with pytest.raises(ModelFileError, match="do not match"):
        OCTNet.load(js)
    st.write_bytes(b"not safetensors")
    with pytest.raises(ModelFileError, match="safetensors"):
        OCTNet.load(js)
    js.write_text("{")
    with pytest.raises(ModelFileError, match="JSON"):
        OCTNet.load(js)


def test_training_is_deterministic_on_cpu(synthetic_envs):
    cfg = OCTNetConfig(n_components=2, width=16, depth=1, epochs=3, augment=True, maps_per_batch=4,
                       trajectories_per_map=8, seed=7)
    a = fit(synthetic_envs[:4], None, cfg, progress=False, log=lambda s: None)
    b = fit(synthetic_envs[:4], None, cfg, progress=False, log=lambda s: None)
    for (k, v), (_, u) in zip(a.network.state_dict().items(), b.network.state_dict().items()):
        assert torch.equal(v, u), k
    assert len(a.reference_ids) == 4 * 8  # the 8 symmetries of each map serve as references


def test_divergence_raises_instead_of_returning_nan_weights(synthetic_envs, monkeypatch):
    from octnet_core import mdn

    monkeypatch.setattr(mdn.MDN, "nll", lambda self, *a, **k: torch.tensor(float("nan"), requires_grad=True))
    with pytest.raises(TrainingDivergedError, match="diverged at epoch 1"):
        fit(synthetic_envs[:4], None, OCTNetConfig(epochs=2, width=8, augment=False, maps_per_batch=2),
            progress=False, log=lambda s: None)


def test_model_paths():
    assert model_paths("a/m") == model_paths("a/m.json") == model_paths("a/m.safetensors")
