import json
import os
import subprocess
import sys

import numpy as np
import pytest
from safetensors.numpy import load_file

from conftest import ROOT
from octnet_core.cli import main
from octnet_core.datasets import write_environment
from octnet_core.maps import OccupancyMap, read_map, write_map_server_yaml


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, synthetic_envs):
    d = tmp_path_factory.mktemp("ds")
    for e in synthetic_envs:
        write_environment(e, d)
    (d / "train.txt").write_text("\n".join(e.id for e in synthetic_envs[:10]) + "\n")
    (d / "val.txt").write_text("# held out\n" + "\n".join(e.id for e in synthetic_envs[10:]) + "\n")
    (d / "gen.txt").write_text("synthetic10\nsynthetic02\n")
    return d


@pytest.fixture(scope="module")
def trained(dataset):
    out = dataset / "model"
    rc = main(["train", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"), "--val-ids",
               str(dataset / "val.txt"), "--dist", "laplace", "--components", "3", "--width", "64",
               "--depth", "1", "--maps-per-batch", "4", "--lr", "0.003", "--epochs", "40",
               "--trajectories-per-map", "0", "--hausdorff-length-scale", "40", "--out", str(out), "--quiet"])
    assert rc == 0
    return out


def test_train_writes_safetensors_and_json(trained):
    assert trained.with_suffix(".safetensors").exists()
    meta = json.loads(trained.with_suffix(".json").read_text())
    assert meta["config"]["mdn"]["distribution"] == "laplace" and meta["method"] == "octnet-laplace"
    assert meta["config"]["hausdorff_length_scale"] == 40.0  # --hausdorff-length-scale reaches the config
    assert len(meta["info"]["train_ids"]) == 10


def test_map_symmetries_and_noise_flags_reach_the_config(dataset, tmp_path, capsys):
    out = tmp_path / "ms"
    rc = main(["train", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"), "--components", "2",
               "--width", "16", "--depth", "1", "--maps-per-batch", "4", "--epochs", "1", "--map-symmetries",
               "--feature-noise", "0.03", "--target-noise", "0.1", "--zoom-weight", "0.5", "--image-features", "8",
               "--image-dropout", "0.25", "--out", str(out), "--quiet"])
    config = json.loads(out.with_suffix(".json").read_text())["config"]
    assert rc == 0 and config["map_symmetries"] is True
    assert config["feature_noise"] == 0.03 and config["target_noise"] == 0.1  # the noise flags too
    assert config["image_features"] == 8 and config["image_dropout"] == 0.25
    assert config["zoom_weight"] == 0.5  # saved, though without --zoom it has nothing to weigh: said so
    assert "--zoom-weight weighs the --zoom windows, and there are none without --zoom" in capsys.readouterr().err


def test_train_with_the_image_and_a_phi_model_for_the_other_windows(trained, dataset, tmp_path, capsys):
    same = ["train", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"), "--dist", "laplace",
            "--components", "3", "--width", "64", "--depth", "1", "--maps-per-batch", "4", "--lr", "0.003",
            "--epochs", "2", "--trajectories-per-map", "0", "--hausdorff-length-scale", "40", "--quiet"]  # trained's
    out = tmp_path / "img"
    assert main(same + ["--image-features", "8", "--phi-model", str(trained), "--out", str(out)]) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["config"]["image_features"] == 8 and 0 < meta["image_gate"] <= 1 and "phi_model" in meta["info"]
    weights = load_file(str(out.with_suffix(".safetensors")))
    assert any(k.startswith("net.unseen.") for k in weights)
    assert meta["config"]["image_gate_margin"] == 1.0  # the default: one cell beyond the training maps' percentile
    again = tmp_path / "img_again"  # the image network alone trained again, beside the gated file's phi network
    assert main(same + ["--image-features", "8", "--phi-model", str(out), "--lr", "0.001", "--image-gate-margin", "0",
                        "--out", str(again)]) == 0
    margin0 = json.loads(again.with_suffix(".json").read_text())
    assert margin0["config"]["image_gate_margin"] == 0.0 and margin0["image_gate"] > meta["image_gate"]  # stricter
    kept = load_file(str(again.with_suffix(".safetensors")))
    assert all(np.array_equal(kept[k], weights[k]) for k in weights if k.startswith("net.unseen."))
    assert json.loads(again.with_suffix(".json").read_text())["info"]["phi_model"] == meta["info"]["phi_model"]
    capsys.readouterr()
    for extra, text in ((["--image-features", "8"], "--image-features needs --phi-model"),
                        (["--phi-model", str(trained)], "--phi-model is for --image-features"),
                        (["--image-features", "8", "--phi-model", str(trained), "--components", "4"],
                         "the phi model's mixture differs"),
                        (["--image-features", "8", "--phi-model", str(ROOT / "octnet_core/data/models/cvae")],
                         "the phi model must be a conditional OCTNet")):
        assert main(same + extra + ["--out", str(tmp_path / "no")]) == 2
        err = capsys.readouterr().err
        assert text in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_ensemble_joins_trainings_of_other_seeds_into_one_model(trained, dataset, tmp_path, capsys):
    same = ["train", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"), "--dist", "laplace",
            "--components", "3", "--width", "64", "--depth", "1", "--maps-per-batch", "4", "--lr", "0.003",
            "--epochs", "2", "--trajectories-per-map", "0", "--hausdorff-length-scale", "40", "--quiet"]  # trained's
    a, b, out = tmp_path / "a", tmp_path / "b", tmp_path / "ens"
    for path, seed in ((a, "1"), (b, "2")):
        assert main(same + ["--image-features", "8", "--phi-model", str(trained), "--seed", seed,
                            "--out", str(path)]) == 0
    capsys.readouterr()
    assert main(["ensemble", str(a), str(b), "--temperature", "0.4", "--rescue-temperature", "1", "--out",
                 str(out)]) == 0
    assert "ensemble of 2 models (6 components)" in capsys.readouterr().out
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["config"]["temperature"] == 0.4 and meta["info"]["members"] == [str(a), str(b)]
    assert meta["config"]["rescue_temperature"] == 1.0
    assert json.loads(a.with_suffix(".json").read_text())["config"]["rescue_temperature"] == 0.0  # off by default
    weights = load_file(str(out.with_suffix(".safetensors")))
    assert any(k.startswith("net.seen.members.1.") for k in weights)  # two image networks
    assert any(k.startswith("net.unseen.") for k in weights) and not any("unseen.members" in k for k in weights)
    rc = main(["generate", "--model", str(out), "--dataset", str(dataset), "--ids", str(dataset / "gen.txt"),
               "--num", "5", "--points", "12", "--out", str(tmp_path / "g.json")])
    assert rc == 0 and capsys.readouterr()
    for args, text in (([str(a), str(trained)], "network kind differ"),
                       ([str(a)], "at least two models"),
                       ([str(a), str(ROOT / "octnet_core/data/models/cvae")], "an ensemble is of trainings of one"),
                       ([str(ROOT / "octnet_core/data/models/cvae"), str(a)], "not octnet-laplace beside cvae"),
                       ([str(ROOT / "octnet_core/data/models/cvae")] * 2, "network kind differ")):  # of ensembles
        assert main(["ensemble", *args, "--out", str(tmp_path / "no")]) == 2
        err = capsys.readouterr().err
        assert text in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    # the baselines join too: each draw from one member
    cvaes = [tmp_path / "cvae1", tmp_path / "cvae2"]
    for k, path in enumerate(cvaes, 1):
        assert main(["train", "--method", "cvae", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"),
                     "--steps", "3", "--seed", str(k), "--quiet", "--out", str(path)]) == 0
    capsys.readouterr()
    assert main(["ensemble", *map(str, cvaes), "--out", str(tmp_path / "cvae12")]) == 0
    assert "cvae: an ensemble of 2 models (2 networks)" in capsys.readouterr().out
    weights = load_file(str(tmp_path / "cvae12.safetensors"))
    assert any(k.startswith("net.members.1.") for k in weights)
    assert main(["ensemble", *map(str, cvaes), "--temperature", "0.5", "--out", str(tmp_path / "no")]) == 2
    assert "cvae models have no sampling temperature" in capsys.readouterr().err
    assert main(["ensemble", str(a), str(b), "--rescue-temperature", "9", "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "--rescue-temperature: rescue_temperature must be 0 (off) or in (0, 4]" in err and "Traceback" not in err


def test_generate_for_listed_dataset_maps_in_cells(trained, dataset, tmp_path, capsys):
    out = tmp_path / "g.json"
    rc = main(["generate", "--model", str(trained), "--dataset", str(dataset), "--ids", str(dataset / "gen.txt"),
               "--num", "7", "--points", "12", "--seed", "1", "--out", str(out), "--plot", str(tmp_path / "g.png")])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["units"] == "cells" and set(data["maps"]) == {"synthetic10", "synthetic02"}
    for key, entry in data["maps"].items():
        m = read_map(dataset / f"occtraj_{key}_map.txt")
        t = np.asarray(entry["trajectories"])
        assert t.shape == (7, 12, 2) and 0 < entry["accept_rate"] <= 1
        assert not m.cells_blocked(t).any()
    assert (tmp_path / "g.png").stat().st_size > 1000
    assert "acceptance" in capsys.readouterr().out


def test_generate_on_a_yaml_map_gives_metres_in_the_map_frame(trained, dataset, tmp_path):
    from octnet_core.maps import write_map_server_yaml, OccupancyMap

    src = read_map(dataset / "occtraj_synthetic10_map.txt")
    m = OccupancyMap(src.data, 0.25, (3.0, -2.0, 0.5), "y")
    write_map_server_yaml(m, tmp_path / "y.yaml")
    out = tmp_path / "y.json"
    assert main(["generate", "--model", str(trained), "--map", str(tmp_path / "y.yaml"), "--num", "5",
                 "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["units"] == "m" and list(data["maps"]) == ["y.yaml"]
    t = np.asarray(data["maps"]["y.yaml"]["trajectories"])
    assert not read_map(tmp_path / "y.yaml").cells_blocked(m.world_to_grid(t)).any()


def test_generate_on_a_map_with_no_valid_path_says_why_and_what_to_change(trained, tmp_path, capsys):
    data = np.full((80, 220), 100, np.int8)
    data[34:46, 10:210] = 0  # a 0.6 m wide, 10 m long corridor: no path keeps 0.25 m clear of both walls
    write_map_server_yaml(OccupancyMap(data, 0.05, name="slot"), tmp_path / "slot.yaml")
    out = tmp_path / "slot.json"
    assert main(["generate", "--model", str(trained), "--map", str(tmp_path / "slot.yaml"), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "slot.yaml: no valid path: none of" in err and "0.25 m (body_radius)" in err and "--cell-size" in err
    assert "of 0.125 m cells (none at 0.25 m and each half of it down to min_cell_size either)" in err
    assert json.loads(out.read_text())["maps"]["slot.yaml"]["trajectories"] == []  # the JSON as before: no hint


def test_generate_reads_specks_as_free_with_min_obstacle_area_and_says_how_many(trained, dataset, tmp_path, capsys):
    data = read_map(dataset / "occtraj_synthetic10_map.txt").data.copy()
    rows, cols = np.nonzero(data[1:-1, 1:-1] == 0)
    apart = [(r + 1, c + 1) for r, c in zip(rows, cols) if (data[r:r + 3, c:c + 3] == 0).all() and r % 3 == c % 3 == 0]
    for r, c in apart[:4]:  # four one-cell specks, none touching a wall or another
        data[r, c] = 100
    write_map_server_yaml(OccupancyMap(data, 0.25, name="specks"), tmp_path / "specks.yaml")
    got = {}
    for area in ("0", "0.1"):  # one cell is 0.0625 m^2
        out = tmp_path / f"specks_{area}.json"
        assert main(["generate", "--model", str(trained), "--map", str(tmp_path / "specks.yaml"),
                     "--min-obstacle-area", area, "--out", str(out)]) == 0
        got[area] = json.loads(out.read_text())["maps"]["specks.yaml"]
    assert got["0"]["specks_read_as_free"] == 0 and got["0.1"]["specks_read_as_free"] == 4
    assert got["0"]["trajectories"] != got["0.1"]["trajectories"]  # the flag reaches the prediction
    assert "4 occupied specks read as free" in capsys.readouterr().out


def test_generate_reads_holes_of_unknown_as_free_by_default_and_says_how_many(trained, dataset, tmp_path, capsys):
    data = read_map(dataset / "occtraj_synthetic10_map.txt").data.copy()
    rows, cols = np.nonzero(data[1:-1, 1:-1] == 0)
    apart = [(r + 1, c + 1) for r, c in zip(rows, cols) if (data[r:r + 3, c:c + 3] == 0).all() and r % 3 == c % 3 == 0]
    for r, c in apart[:4]:  # four one-cell holes of unknown, none touching a wall or another
        data[r, c] = -1
    write_map_server_yaml(OccupancyMap(data, 0.25, name="holes"), tmp_path / "holes.yaml")
    got = {}
    for area in (None, "0"):  # one cell is 0.0625 m^2, under the default 0.1
        out = tmp_path / f"holes_{area}.json"
        flag = [] if area is None else ["--unknown-hole-area", area]
        assert main(["generate", "--model", str(trained), "--map", str(tmp_path / "holes.yaml"), "--out", str(out)]
                    + flag) == 0
        got[area] = json.loads(out.read_text())["maps"]["holes.yaml"]
    assert got[None]["holes_read_as_free"] == 4 and got["0"]["holes_read_as_free"] == 0
    assert got[None]["trajectories"] != got["0"]["trajectories"]  # the flag reaches the prediction
    assert "4 holes of unknown read as free" in capsys.readouterr().out


def _generate_on_and_off(trained, tmp_path, m: OccupancyMap, flag: str, *extra: str) -> dict:
    """Run ``octnet generate --map`` on ``m`` with ``flag`` on and off -> {"on"|"off": the map's JSON, as arrays}."""
    write_map_server_yaml(m, tmp_path / f"{m.name}.yaml")
    got = {}
    for value in ("on", "off"):
        out = tmp_path / f"{value}.json"
        assert main(["generate", "--model", str(trained), "--map", str(tmp_path / f"{m.name}.yaml"), "--num", "5",
                     flag, value, *extra, "--out", str(out)]) == 0
        data = json.loads(out.read_text())["maps"][f"{m.name}.yaml"]
        data["trajectories"] = np.asarray(data["trajectories"])
        t = data["trajectories"]
        assert not len(t) or not m.cells_blocked(m.world_to_grid(t)).any()  # never into unknown cells or walls
        got[value] = data
    a, b = got["on"]["trajectories"], got["off"]["trajectories"]
    assert not (a.shape == b.shape and np.allclose(a, b))  # the flag reaches the prediction
    return got


def test_generate_on_a_map_with_unknown_cells_reads_them_both_ways_unless_told(trained, dataset, tmp_path,
                                                                               monkeypatch):
    """``--unknown-as-open off`` reads unknown cells as walls only: another prior; neither walks into them.

    Every window keeps its first proposal: the small model's fails here, and the reference proposal
    the sampler would switch to reads unknown cells as walls either way (with each window drawing
    from a stream of its own, ``stable_windows``, both flags would then give the same paths).
    """
    monkeypatch.setattr("octnet_core.sampler.PROPOSAL_MIN_RATE", 0.0)
    data = read_map(dataset / "occtraj_synthetic10_map.txt").data.copy()
    data[:10][data[:10] >= 65] = -1  # the lower wall, unknown
    got = _generate_on_and_off(trained, tmp_path, OccupancyMap(data, 0.25, (0.0, 0.0, 0.0), "u"), "--unknown-as-open")
    for value, d in got.items():
        assert len(d["trajectories"]) and (d["windows_read_both"] > 0) == (value == "on"), d


def test_generate_with_stable_windows_draws_each_window_from_its_own_stream(trained, dataset, tmp_path):
    """``--stable-windows on`` reaches the prediction, for OCTNet and for a baseline (the nearest map)."""
    data = read_map(dataset / "occtraj_synthetic10_map.txt").data.copy()
    m = OccupancyMap(data, 0.25, (0.0, 0.0, 0.0), "s")
    got = _generate_on_and_off(trained, tmp_path, m, "--stable-windows")
    assert len(got["on"]["trajectories"]) and len(got["off"]["trajectories"])
    nearest = tmp_path / "nearest"
    assert main(["train", "--method", "nearest-map", "--dataset", str(dataset), "--out", str(nearest)]) == 0
    near = _generate_on_and_off(nearest, tmp_path, m, "--stable-windows")
    assert len(near["on"]["trajectories"])


def test_generate_cuts_paths_at_unknown_unless_told(trained, dataset, tmp_path):
    """``--cut-at-unknown off`` rejects the paths that run on into unknown cells; on, they are cut there."""
    data = read_map(dataset / "occtraj_synthetic10_map.txt").data.copy()
    data[:, 25:][data[:, 25:] < 65] = -1  # the right part of the free space, unknown
    got = _generate_on_and_off(trained, tmp_path, OccupancyMap(data, 0.25, (0.0, 0.0, 0.0), "c"), "--cut-at-unknown",
                               "--unknown-as-open", "off")
    assert len(got["on"]["trajectories"])
    for value, d in got.items():
        assert (d["samples_cut_at_unknown"] > 0) == (value == "on"), d


def test_generate_on_a_map_pilots_components_only_with_rescue_components_on(trained, dataset, tmp_path, monkeypatch):
    """``--rescue-components on`` lets the model's rescue_temperature pilot the tiled windows (off: the default)."""
    import shutil

    from octnet_core.octnet import OCTNet
    meta = json.loads(trained.with_suffix(".json").read_text())
    meta["config"].update(rescue_temperature=1.0, temperature=0.25)  # hotter than it is drawn
    meta["weights_file"] = "hot.safetensors"
    (tmp_path / "hot.json").write_text(json.dumps(meta))
    shutil.copy(trained.with_suffix(".safetensors"), tmp_path / "hot.safetensors")
    calls = []
    pilot = OCTNet.rescued_temperatures
    monkeypatch.setattr(OCTNet, "rescued_temperatures", lambda self, *a, **k: calls.append(1) or pilot(self, *a, **k))
    m = read_map(dataset / "occtraj_synthetic10_map.txt")
    write_map_server_yaml(OccupancyMap(m.data, 0.25, (0.0, 0.0, 0.0), "r"), tmp_path / "r.yaml")
    for value, piloted in (("off", False), ("on", True)):
        calls.clear()
        assert main(["generate", "--model", str(tmp_path / "hot"), "--map", str(tmp_path / "r.yaml"), "--num", "5",
                     "--rescue-components", value, "--out", str(tmp_path / f"{value}.json")]) == 0
        assert bool(calls) == piloted, value


def test_evaluate_and_generate_take_a_rescue_temperature(trained, dataset, tmp_path, monkeypatch, capsys):
    """``--rescue-temperature T`` sets OCTNet's rescue for single maps (the shipped default's is 1; 0 turns it off)."""
    from octnet_core.octnet import OCTNet
    calls = []
    pilot = OCTNet.rescued_temperatures
    monkeypatch.setattr(OCTNet, "rescued_temperatures", lambda self, *a, **k: calls.append(1) or pilot(self, *a, **k))
    base = ["evaluate", "--model", str(trained), "--dataset", str(dataset), "--ids", str(dataset / "val.txt"),
            "--num", "3", "--points", "10", "--temperature", "0.25"]
    for extra, piloted in (([], False), (["--rescue-temperature", "1"], True), (["--rescue-temperature", "0"], False)):
        calls.clear()
        assert main(base + extra) == 0 and bool(calls) == piloted, extra
    calls.clear()
    assert main(["generate", "--model", str(trained), "--dataset", str(dataset), "--ids", str(dataset / "gen.txt"),
                 "--num", "3", "--points", "10", "--temperature", "0.25", "--rescue-temperature", "1",
                 "--out", str(tmp_path / "g.json")]) == 0 and calls
    capsys.readouterr()
    assert main(base + ["--rescue-temperature", "9"]) == 2
    err = capsys.readouterr().err
    assert "--rescue-temperature: rescue_temperature must be 0 (off) or in (0, 4]" in err and "Traceback" not in err
    # models without the rescue (the CVAE) are drawn as they are beside it
    assert main(["evaluate", "--dataset", str(dataset), "--ids", str(dataset / "val.txt"), "--methods", "cvae",
                 "--num", "2", "--points", "10", "--rescue-temperature", "1"]) == 0


def test_evaluate_prints_a_markdown_table_and_its_tails(trained, dataset, capsys, tmp_path):
    rc = main(["evaluate", "--model", str(trained), "--dataset", str(dataset), "--ids", str(dataset / "val.txt"),
               "--num", "5", "--points", "10", "--methods", "octnet,nearest-map,floor", "--json",
               str(tmp_path / "e.json")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "| method | MTD hausdorff | MTD frechet | MTD dtw |" in out
    head, tails = out.split("Tails over the maps")
    assert "| method | MTD-H median | 90th percentile | largest | worst maps (MTD-H) |" in tails
    ids = [ln.strip() for ln in (dataset / "val.txt").read_text().splitlines() if ln.strip() and ln[0] != "#"]
    results = json.loads((tmp_path / "e.json").read_text())
    for name in ("octnet (model)", "nearest-map (shipped)", "floor"):
        assert f"| {name} |" in head and f"| {name} |" in tails
        per_map = results[name]["per_map"]  # one row per map, whose mean is the table's figure
        assert [r["id"] for r in per_map] == ids
        assert np.isclose(np.nanmean([r["mtd_hausdorff"] for r in per_map]), results[name]["mtd_hausdorff"])
        mtd = [np.inf if np.isnan(r["mtd_hausdorff"]) else r["mtd_hausdorff"] for r in per_map]  # none: the worst
        worst = per_map[int(np.argmax(mtd))]
        assert f"{worst['id']} ({max(mtd):.2f})" in tails.split(f"| {name} |")[1].splitlines()[0]
    assert results["octnet (model)"]["oversample"] == 1 and "oversample" not in results["floor"]
    assert main(["evaluate", "--model", str(trained), "--dataset", str(dataset), "--ids", str(dataset / "val.txt"),
                 "--num", "5", "--points", "10", "--oversample", "3", "--json", str(tmp_path / "r.json")]) == 0
    assert "the 5 most representative of up to 15 valid per map" in capsys.readouterr().out
    assert json.loads((tmp_path / "r.json").read_text())["octnet (model)"]["oversample"] == 3


def test_plot_draws_a_generate_json(trained, dataset, tmp_path):
    g = tmp_path / "g.json"
    main(["generate", "--model", str(trained), "--map", str(dataset / "occtraj_synthetic11_map.txt"),
          "--num", "3", "--out", str(g)])
    assert main(["plot", "--map", str(dataset / "occtraj_synthetic11_map.txt"), "--trajectories", str(g),
                 "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").exists()


@pytest.mark.parametrize("argv, message", [
    (["generate", "--map", "missing.txt", "--out", "x.json"], "map file not found"),
    (["generate", "--num", "-1", "--map", "m.txt", "--out", "x.json"], "expected an integer in [0, 100,000]"),
    (["generate", "--points", "1", "--map", "m.txt", "--out", "x.json"], "expected an integer in [2, 10,000]"),
    (["evaluate", "--oversample", "0", "--dataset", ".", "--ids", "i.txt"], "expected an integer in [1, 100]"),
    (["train", "--dataset", "nowhere", "--out", "m", "--epochs", "1"], "dataset folder not found"),
    (["train", "--dataset", ".", "--out", "m", "--dist", "cauchy"], "invalid choice"),
    (["generate", "--model", "nowhere/model", "--map", str(ROOT / "octnet_core/data/example_office.yaml"),
      "--out", "x.json"], "model not found"),
])
def test_user_mistakes_give_one_line_and_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argparse_errors = ("expected an integer in", "invalid choice")
    with pytest.raises(SystemExit) if any(message.startswith(a) for a in argparse_errors) \
            else _no_exit() as ctx:
        rc = main(argv)
    code = ctx.value.code if isinstance(ctx, pytest.ExceptionInfo) else rc
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) <= 2  # argparse adds its usage line


def test_evaluate_rejects_unknown_method_and_wrong_map_shape(trained, dataset, tmp_path, capsys):
    assert main(["evaluate", "--model", str(trained), "--dataset", str(dataset), "--ids",
                 str(dataset / "val.txt"), "--methods", "octnet,gan9"]) == 2
    assert "unknown method 'gan9'" in capsys.readouterr().err
    (tmp_path / "small.txt").write_text("[[1 1 1]\n [1 0 1]\n [1 1 1]]\n")
    assert main(["generate", "--model", str(trained), "--map", str(tmp_path / "small.txt"), "--out",
                 str(tmp_path / "o.json")]) == 2
    assert "no 40x40-cell window" in capsys.readouterr().err  # tiled like the node: no free window


def test_console_entry_point_has_no_traceback_for_mistakes(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-m", "octnet_core", "generate", "--map", "nope.yaml", "--out", "o.json"],
                       capture_output=True, text=True, cwd=tmp_path, env=env)
    assert p.returncode == 2 and "Traceback" not in p.stderr and "not found" in p.stderr
    for cmd in ("train", "generate", "evaluate", "plot"):
        h = subprocess.run([sys.executable, "-m", "octnet_core", cmd, "--help"], capture_output=True, text=True,
                           env=env)
        assert h.returncode == 0 and "--" in h.stdout


class _no_exit:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_every_method_trains_generates_and_evaluates_through_the_cli(dataset, tmp_path, capsys):
    ids = ["--dataset", str(dataset), "--ids", str(dataset / "train.txt")]
    small = {"cvae": ["--steps", "30"], "gan": ["--steps", "3"], "nearest-map": [],
             "unconditional": ["--epochs", "2", "--components", "2", "--width", "32", "--depth", "1",
                               "--maps-per-batch", "4"]}
    for method, extra in small.items():
        assert main(["train", "--method", method, *ids, *extra, "--out", str(tmp_path / method), "--quiet"]) == 0
    capsys.readouterr()
    out = tmp_path / "g.json"
    assert main(["generate", "--method", "gan", "--model", str(tmp_path / "gan"), "--map",
                 str(dataset / "occtraj_synthetic11_map.txt"), "--num", "4", "--max-attempts", "20", "--fallback",
                 "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["method"] == "gan"
    entry = data["maps"]["synthetic11"]
    assert len(entry["trajectories"]) == 4 and 0 <= entry["fallback"] <= 4  # the GAN's fallback fills up
    argv = ["evaluate", "--dataset", str(dataset), "--ids", str(dataset / "val.txt"), "--num", "4", "--points",
            "10", "--max-attempts", "50", "--methods", "cvae,gan,nearest-map,unconditional,floor"]
    for method in small:
        argv += ["--model-for", f"{method}={tmp_path / method}"]
    assert main(argv) == 0
    table = capsys.readouterr().out
    assert "| accept | fallback | generation s/map | maps |" in table
    for method in small:
        fallback = ", paper's fallback" if method in ("gan", "cvae") else ""
        assert f"| {method} ({method}{fallback}) |" in table


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--dataset", ".", "--ids", "x", "--methods", "gan", "--model-for", "gan"], "NAME=PATH"),
    (["train", "--dataset", ".", "--out", "m", "--method", "octnet-laplace", "--dist", "normal"], "contradicts"),
])
def test_method_flag_mistakes(argv, message, tmp_path, capsys, monkeypatch, dataset):
    monkeypatch.chdir(dataset)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_generate_refuses_a_model_of_another_method(trained, tmp_path, capsys):
    assert main(["generate", "--method", "gan", "--model", str(trained), "--map",
                 str(ROOT / "octnet_core/data/example_office.yaml"), "--out", str(tmp_path / "o.json")]) == 2
    assert "is a 'octnet-laplace' model, not 'gan'" in capsys.readouterr().err


def test_plot_compare_draws_raw_samples_per_map_and_method(dataset, tmp_path, capsys):
    (tmp_path / "three.txt").write_text("synthetic10\nsynthetic11\nsynthetic02\n")
    png = tmp_path / "fig5.png"
    assert main(["plot", "--compare", "octnet,nearest-map", "--dataset", str(dataset), "--ids",
                 str(tmp_path / "three.txt"), "--num", "10", "--out", str(png)]) == 0
    assert png.stat().st_size > 20_000 and "3 maps x 2 methods" in capsys.readouterr().out
    assert main(["plot", "--out", str(png)]) == 2
    assert "--compare" in capsys.readouterr().err


def test_generate_tiles_other_maps_as_the_node_does(tmp_path):
    """A map of any size: the CLI's prior is the node's (its default settings), for the same seed."""
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict

    data = np.full((400, 400), 100, np.int8)
    for k in range(60, 400, 120):  # 2 m corridors every 6 m at 0.05 m, as in the node's bench
        data[k:k + 40, :] = 0
        data[:, k:k + 40] = 0
    m = OccupancyMap(data, 0.05, (1.0, 2.0, 0.2))
    write_map_server_yaml(m, tmp_path / "hall.yaml")
    out = tmp_path / "o.json"
    assert main(["generate", "--map", str(tmp_path / "hall.yaml"), "--seed", "3", "--out", str(out)]) == 0
    entry = json.loads(out.read_text())["maps"]["hall.yaml"]
    got = [np.asarray(t) for t in entry["trajectories"]]
    p = predict(load_model(default_model_path()), read_map(tmp_path / "hall.yaml"), PredictionSettings(), 3)
    assert entry["windows"] == p.n_windows and entry["cell_size"] == p.cell_size
    assert entry["window_samples"] == len(p.trajectories) and entry["routes"] == p.n_routes
    assert len(got) == len(p.paths) > 0  # the routes the node publishes
    assert all(a.shape == b.shape and np.abs(a - b).max() < 1e-4 for a, b in zip(got, p.paths))


def test_tiled_maps_search_as_the_node_does_whatever_the_models_own_setting(tmp_path):
    """With the symmetry average off, a tiled map searches the symmetries (the node's default).

    The shipped model's own setting, for Occ-Traj120 windows, is off; ``--symmetry-search off`` turns it off.
    """
    import dataclasses

    from octnet_core.cli import _model_for
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import TILED_SYMMETRY_SEARCH, PredictionSettings, predict

    data = np.full((300, 300), 100, np.int8)
    data[40:260, 60:120] = 0  # an L of 3 m corridors at 0.05 m: not the same in every symmetry
    data[200:260, 60:280] = 0
    data[40:100, 200:280] = 0
    write_map_server_yaml(OccupancyMap(data, 0.05, (0.0, 0.0, 0.0)), tmp_path / "ell.yaml")
    model = load_model(default_model_path())
    assert TILED_SYMMETRY_SEARCH and not model.config.symmetry_search
    # evaluate-tracks, complete, evaluate-completions load it so; evaluate and generate --dataset as it is
    assert _model_for(None, None, tiled=True)[0].config.symmetry_search
    assert not _model_for(None, None)[0].config.symmetry_search
    m = read_map(tmp_path / "ell.yaml")
    s = PredictionSettings(symmetry_average=0.0)
    routes = {}
    for search in (True, False):
        model.config = dataclasses.replace(model.config, symmetry_search=search)
        routes[search] = predict(model, m, s, 3).paths
    assert len(routes[True]) != len(routes[False]) or any(
        a.shape != b.shape or np.abs(a - b).max() > 1e-3 for a, b in zip(routes[True], routes[False]))
    for flag, search in ((None, True), ("off", False)):
        out = tmp_path / f"{flag}.json"
        argv = ["generate", "--map", str(tmp_path / "ell.yaml"), "--symmetry-average", "0", "--seed", "3",
                "--out", str(out)] + (["--symmetry-search", flag] if flag else [])
        assert main(argv) == 0
        got = [np.asarray(t) for t in json.loads(out.read_text())["maps"]["ell.yaml"]["trajectories"]]
        assert len(got) == len(routes[search]) > 0
        assert all(a.shape == b.shape and np.abs(a - b).max() < 1e-4 for a, b in zip(got, routes[search]))


def test_symmetry_search_is_saved_by_train_and_overridden_per_command(dataset, tmp_path, capsys):
    from octnet_core.methods import load_model

    out = tmp_path / "sym"
    assert main(["train", "--method", "nearest-map", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"),
                 "--symmetry-search", "--out", str(out), "--quiet"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["config"]["symmetry_search"] is True
    assert load_model(out).config.symmetry_search
    for flag in ("on", "off"):
        g = tmp_path / f"g_{flag}.json"
        assert main(["generate", "--model", str(out), "--symmetry-search", flag, "--map",
                     str(dataset / "occtraj_synthetic10_map.txt"), "--num", "3", "--out", str(g)]) == 0
        assert len(json.loads(g.read_text())["maps"]["synthetic10"]["trajectories"]) == 3
    capsys.readouterr()
    with pytest.raises(SystemExit) as ctx:
        main(["generate", "--model", str(out), "--symmetry-search", "sideways", "--map",
              str(dataset / "occtraj_synthetic10_map.txt"), "--out", str(tmp_path / "x.json")])
    assert ctx.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_symmetry_average_is_saved_by_train_and_overridden_per_command(dataset, tmp_path):
    from octnet_core.methods import load_model

    out = tmp_path / "avg"
    assert main(["train", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"), "--epochs", "2",
                 "--components", "2", "--width", "32", "--depth", "1", "--symmetry-average", "2", "--out", str(out),
                 "--quiet"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["config"]["symmetry_average"] == 2.0
    assert load_model(out).config.symmetry_average == 2.0
    got = {}
    for power in ("0", "1"):
        g = tmp_path / f"g_{power}.json"
        assert main(["generate", "--model", str(out), "--symmetry-average", power, "--map",
                     str(dataset / "occtraj_synthetic10_map.txt"), "--num", "3", "--out", str(g)]) == 0
        got[power] = json.loads(g.read_text())["maps"]["synthetic10"]["trajectories"]
        assert len(got[power]) == 3
    assert got["0"] != got["1"]  # the flag reaches the sampler


def test_train_with_zoom_adds_one_larger_window_per_map_as_a_reference(dataset, tmp_path):
    out = tmp_path / "zoomed"
    assert main(["train", "--method", "nearest-map", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"),
                 "--zoom", "2", "3", "--out", str(out), "--quiet"]) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["info"]["zoom"] == {"factors": [2, 3], "seed": 0, "windows_per_map": 1}
    from octnet_core.methods import load_model

    ids = load_model(out).reference_ids
    plain = [i for i in ids if "#" not in i]
    assert len(plain) == 10 and 0 < len(ids) - len(plain) <= 10
    assert all(i.split("#")[1][:2] in ("x2", "x3") for i in ids if "#" in i)
    # --zoom-seed: trainings of other --seed on one set of windows (an ensemble's members)
    picked = {}
    for seed, zoom_seed in (("5", "0"), ("5", None)):
        path = tmp_path / f"z{seed}_{zoom_seed}"
        assert main(["train", "--method", "nearest-map", "--dataset", str(dataset), "--ids", str(dataset / "train.txt"),
                     "--zoom", "2", "3", "--seed", seed, *(["--zoom-seed", zoom_seed] if zoom_seed else []),
                     "--out", str(path), "--quiet"]) == 0
        picked[zoom_seed] = load_model(path).reference_ids
        assert json.loads(path.with_suffix(".json").read_text())["info"]["zoom"]["seed"] == int(zoom_seed or seed)
    assert picked["0"] == ids and picked[None] != ids
