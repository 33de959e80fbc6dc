"""The model shipped inside the package.

The model shipped inside the package: it loads, and generates valid trajectories on the
shipped example map (the README's main job).
"""
import json

import numpy as np
import pytest

from conftest import ROOT
from octnet_core.cli import main
from octnet_core.maps import read_map
from octnet_core.mdn import EnsembleMDN, GatedMDN
from octnet_core.methods import DEFAULT_METHOD, default_model_path, load_model, method_of


def test_shipped_default_model_loads_and_records_how_it_was_trained():
    model = load_model(default_model_path())
    assert method_of(model) == DEFAULT_METHOD and model.window_shape == (40, 40)
    info = model.info
    # scene windows are named <scene>@<col>,<row>, windows of maps drawn larger <id>#x<f>:<col>,<row>
    occtraj = [i for i in info["train_ids"] if "@" not in i and "#" not in i]
    assert len(occtraj) == 256
    assert not set(info["train_ids"]) & set(info.get("val_ids", []))
    split = [ln for ln in (ROOT / "config/splits/occtraj120_train.txt").read_text().splitlines()
             if ln and not ln.startswith("#")]
    assert sorted(occtraj) == sorted(split)
    # an ensemble of three trainings of one recipe on the same references (other --seed, one --zoom-seed)
    assert info["command"].startswith("octnet ensemble ") and " --temperature 0.25 " in info["command"]
    members = info["ensemble_of"]
    assert len(members) == 3 and " --seed " not in members[0]
    assert " --seed 1 --zoom-seed 0 " in members[1] and " --seed 2 --zoom-seed 0 " in members[2]
    assert isinstance(model.network, GatedMDN) and isinstance(model.network.seen, EnsembleMDN)
    assert len(model.network.seen.members) == 3 and model.n_components == 180
    assert DEFAULT_METHOD.startswith("octnet-")  # the mission's method is the default
    for command in members:
        assert command.startswith("octnet train ") and f" --method {DEFAULT_METHOD} " in command
        # the search is off for windows drawn as the references are (chosen on the development split)
        assert " --symmetry-search" not in command
        # windows like the training maps read their image too; the others go to the phi-only network of the
        # model named by --phi-model, trained by the same recipe without the image (its command recorded)
        assert " --image-features 128 --phi-model " in command
        # the image networks trained at Adam 3e-4 (1e-3 before)
        assert " --lr 3e-4 " in command
        # targets on the weights' principal axes: independent components vary a curve as trajectories vary
        assert " --whiten" in command and " --zoom 2 3 4" in command
    assert not model.config.symmetry_search and model.config.image_features == 128
    # the gate one cell of delta_H beyond the training maps' 5th-percentile nearest-other similarity (0.919 at
    # margin 0 sent held-out Occ-Traj120 maps to the phi network): S_H about 0.858
    assert model.config.image_gate_margin == 1.0 and 0.85 < model.image_gate < 0.87
    assert info["phi_model"].startswith("octnet train ") and " --image-features" not in info["phi_model"]
    assert " --whiten" in info["phi_model"] and " --zoom 2 3 4" in info["phi_model"]
    # drawn at temperature 0.25 (chosen on the development split for the ensemble)
    assert model.config.lr == 3e-4 and model.config.temperature == 0.25
    # a component whose draws in a window are all invalid at 0.25 is drawn hotter there, up to the model's own
    # spread (chosen on the development split; set in the file, the weights unchanged)
    assert model.config.rescue_temperature == 1.0 and "development split" in info["rescue"]
    assert model.config.whiten and model.w_basis.shape == (20, 20)
    # corridors as wide as a real building's at the node's 0.25 m cells; both members on the same windows
    assert info["zoom"]["factors"] == [2, 3, 4] and info["zoom"]["seed"] == 0
    zoomed = [i for i in info["train_ids"] if "#x" in i]
    assert len(zoomed) > 200 and {i.split("#")[0] for i in zoomed} <= set(occtraj)


def test_the_shipped_image_gate_follows_its_rule_from_the_shipped_references():
    from octnet_core.octnet_fit import image_gate, nearest_other_similarity
    from octnet_core.scenes import is_zoomed, scene_of

    model = load_model(default_model_path())
    n, ids = model.n_references, model.reference_ids
    phi = model.encoder.encode(model.reference_occupied)[:, :n]  # (N, N): each reference against all of them
    nearest = nearest_other_similarity(phi, np.array([i.split("#")[0] for i in ids]))
    plain = np.array([not (is_zoomed(i) or scene_of(i)) for i in ids])  # the training maps as given
    assert plain.sum() == 256
    c = model.config
    assert model.image_gate == pytest.approx(image_gate(nearest[plain], c.image_gate_quantile, c.image_gate_margin,
                                                        c.hausdorff_length_scale), rel=1e-9)


def test_main_job_on_the_example_map(tmp_path, capsys):
    out, png = tmp_path / "paths.json", tmp_path / "paths.png"
    example = ROOT / "octnet_core/data/example_office.yaml"
    assert main(["generate", "--map", str(example), "--num", "50", "--points", "50", "--seed", "0",
                 "--out", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    assert data["units"] == "m"
    entry = data["maps"]["example_office.yaml"]
    paths = [np.asarray(t) for t in entry["trajectories"]]  # tiled as the node tiles it: its routes
    assert entry["cell_size"] == 0.25 and entry["windows"] > 1 and len(paths) >= 10
    m = read_map(example)
    assert not m.cells_blocked(m.world_to_grid(np.concatenate(paths))).any()
    assert entry["accept_rate"] > 0.02
    assert png.stat().st_size > 10_000
    assert f"{len(paths)} valid trajectories" in capsys.readouterr().out


def test_a_shipped_model_of_every_method_loads_and_was_trained_on_the_training_split():
    from octnet_core.methods import METHODS, load_model, method_of, shipped_model_path

    split = sorted(ln for ln in (ROOT / "config/splits/occtraj120_train.txt").read_text().splitlines()
                   if ln and not ln.startswith("#"))
    for name in METHODS:
        path = shipped_model_path(name)
        model = load_model(path)
        assert method_of(model) == name and model.window_shape == (40, 40)
        assert sorted(i for i in model.info["train_ids"] if "@" not in i and "#" not in i) == split, name
        # the JSON names the weights file that ships beside it (a file put together elsewhere keeps its old name)
        meta = json.loads(path.with_suffix(".json").read_text())
        assert meta["weights_file"] == path.with_suffix(".safetensors").name, name
        if name in ("cvae", "gan"):  # the default's ensembling: as many trainings as its image networks
            members = model.info["ensemble_of"]
            assert model.n_members == 3 and len(members) == 3, name
            assert " --seed 1" in members[1] and " --seed 2" in members[2] and " --seed" not in members[0], name


def test_every_shipped_method_generates_on_the_example_map(tmp_path):
    from octnet_core.methods import METHODS

    example = ROOT / "octnet_core/data/example_office.yaml"
    m = read_map(example)
    for name in METHODS:
        out = tmp_path / f"{name}.json"
        assert main(["generate", "--method", name, "--map", str(example), "--num", "5", "--max-attempts", "3000",
                     "--out", str(out)]) == 0
        entry = json.loads(out.read_text())["maps"]["example_office.yaml"]
        paths = [np.asarray(t) for t in entry["trajectories"]]  # tiled: routes, all valid
        assert entry["fallback"] == 0
        if paths:
            assert not m.cells_blocked(m.world_to_grid(np.concatenate(paths))).any()
