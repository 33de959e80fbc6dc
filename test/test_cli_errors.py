"""Every user mistake on the command line is refused cleanly.

Exit status 2, one line on stderr, no traceback, and no output file left behind.
"""
import json
import os
from contextlib import nullcontext

import numpy as np

from conftest import ROOT
from octnet_core.cli import main

EXAMPLE = ROOT / "octnet_core/data/example_office.yaml"


def _run(argv, capsys) -> tuple[int, str]:
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    return rc, capsys.readouterr().err


def _yaml(tmp_path, **over) -> str:
    fields = {"image": str(ROOT / "octnet_core/data/example_office.pgm"), "resolution": 0.5,
              "origin": [0.0, 0.0, 0.0], "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, **over}
    p = tmp_path / f"map{len(list(tmp_path.glob('map*.yaml')))}.yaml"
    p.write_text("\n".join(f"{k}: {json.dumps(v)}" for k, v in fields.items()) + "\n")
    return str(p)


def _cases(tmp_path):
    """(argv, expected text in the error) for each mistake."""
    out = tmp_path / "out" / "o.json"
    gen = ["generate", "--map", EXAMPLE, "--num", "3"]
    track_csv = tmp_path / "tracks.csv"
    track_csv.write_text("t,person,x,y\n0,1,0.0,0.0\n0.4,1,0.5,0.0\n")
    tracks = ["evaluate-tracks", "--map", EXAMPLE, "--tracks", str(track_csv)]
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    a_dir = tmp_path / "a_dir"
    a_dir.mkdir()
    big = tmp_path / "big.pgm"
    big.write_bytes(b"P5\n20000 20000\n255\n" + bytes(64))  # a header that claims 20000 x 20000 pixels
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    binary_txt = tmp_path / "binary.txt"
    binary_txt.write_bytes(b"\xff\xfe\x00" * 100)
    odd = tmp_path / "map.xyz"
    odd.write_text("hello")
    model = tmp_path / "cvae"
    meta = json.loads((ROOT / "octnet_core/data/models/cvae.json").read_text())
    (tmp_path / "cvae.safetensors").write_bytes((ROOT / "octnet_core/data/models/cvae.safetensors").read_bytes())
    cases = []
    for key, v, text in [("occupied_thresh", -0.1, "thresholds"), ("free_thresh", -0.5, "thresholds"),
                         ("occupied_thresh", 1.5, "thresholds"), ("free_thresh", 0.9, "thresholds")]:
        cases.append((["generate", "--map", _yaml(tmp_path, **{key: v}), "--out", out], text))
    cases += [
        (gen + ["--out", out, "--num", "1000000000000"], "expected an integer in [0, 100,000]"),
        (tracks + ["--consensus-blur", "0"], "a number > 0"),
        (tracks + ["--seeds", "0"], "expected an integer in [1, 1,000]"),
        (tracks + ["--grid-phases", "0"], "expected an integer in [1, 100]"),
        (tracks + ["--bootstrap", "-1"], "expected an integer in [0, 100,000]"),
        (tracks + ["--consensus-power", "1000"], "consensus_power must be in [0.0, 100.0]"),
        (tracks + ["--clearance-power", "-1"], "a number in [0, 10]"),
        (tracks + ["--blur-per-clearance", "11"], "a number in [0, 10]"),
        (gen + ["--out", out, "--num", str(2 ** 63)], "expected an integer in [0, 100,000]"),
        (gen + ["--out", out, "--points", "1000000000"], "expected an integer in [2, 10,000]"),
        (gen + ["--out", out, "--points", str(2 ** 63)], "expected an integer in [2, 10,000]"),
        (gen + ["--out", out, "--num", "100000", "--points", "10000"], "more than 10,000,000 points"),
        (gen + ["--out", out, "--symmetry-average", "-1"], "expected a number >= 0, got -1"),
        (gen + ["--out", out, "--symmetry-average", "nan"], "expected a number >= 0, got nan"),
        (gen + ["--out", out, "--refine-reach", "-2"], "expected a number >= 0, or -1, got -2"),
        (gen + ["--out", out, "--refine-steps", "101"], "expected an integer in [0, 100]"),
        (gen + ["--out", out, "--refine-clearance", "-1"], "expected a number >= 0, got -1"),
        (gen + ["--out", out, "--min-obstacle-area", "-1"], "expected a number >= 0, got -1"),
        (gen + ["--out", out, "--min-cell-size", "-0.1"], "expected a number >= 0, got -0.1"),
        (tracks + ["--min-cell-size", "11"], "min_cell_size must be in [0.0, 10.0]"),
        (tracks + ["--min-obstacle-area", "2e6"], "min_obstacle_area must be in [0.0, 1000000.0]"),
        (gen + ["--out", out, "--unknown-hole-area", "-1"], "expected a number >= 0, got -1"),
        (tracks + ["--unknown-hole-area", "2e6"], "unknown_hole_area must be in [0.0, 1000000.0]"),
        (["generate", "--map", _yaml(tmp_path, image=str(big)), "--out", out], "is too large for a map"),
        (["generate", "--map", binary, "--out", out], "binary file"),
        (["generate", "--map", binary_txt, "--out", out], "binary file"),
        (["generate", "--map", ROOT / "octnet_core/data/example_office.pgm", "--out", out], "is an image"),
        (["generate", "--map", odd, "--out", out], "unknown map format '.xyz'"),
        (["generate", "--map", a_dir, "--out", out], "is a folder"),
        (gen + ["--out", a_file / "o.json"], "is a file, not a folder"),
        (gen + ["--out", a_dir], "is a folder"),
        (gen + ["--out", ""], "empty path"),
        (gen + ["--out", tmp_path / ("n" * 300 + ".json")], "more than the"),
        (gen + ["--out", out, "--plot", a_file / "p.png"], "is a file, not a folder"),
        (gen + ["--out", out, "--plot", out], "same file"),
        (["evaluate", "--dataset", tmp_path, "--ids", a_file, "--json", a_dir], "is a folder"),
        (["train", "--dataset", tmp_path, "--out", a_file / "m"], "is a file, not a folder"),
        (["train", "--dataset", tmp_path, "--feature-noise", "-1", "--out", tmp_path / "z"],
         "expected a number >= 0, got -1"),
        (["train", "--dataset", tmp_path, "--zoom", "2", "1", "--out", tmp_path / "z"], "--zoom factors must be whole"),
        (["train", "--dataset", tmp_path, "--image-features", "8", "--image-dropout", "0.95", "--out", tmp_path / "z"],
         "expected a number from 0 to 0.9, got 0.95"),
        (["train", "--scene", EXAMPLE, a_file, "--zoom", "2", "--out", tmp_path / "z"], "--zoom draws the --dataset"),
        (["plot", "--map", EXAMPLE, "--trajectories", a_file, "--out", ""], "empty path"),
    ]
    for key, value in [("latent", -5), ("hidden", 0), ("map_dim", 0), ("latent", "7")]:
        m = json.loads(json.dumps(meta))
        m["config"][key] = value
        (tmp_path / "cvae.json").write_text(json.dumps(m))
        cases.append(((gen + ["--model", model, "--out", out]), key, json.dumps(m)))
    for shape in ([40, 40, 1], "40x40"):
        m = json.loads(json.dumps(meta))
        m["window_shape"] = shape
        cases.append(((gen + ["--model", model, "--out", out]), "window_shape", json.dumps(m)))
    return cases


def test_every_mistake_gives_one_line_exit_2_and_no_output(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    failures = []
    for case in _cases(tmp_path):
        argv, text = case[0], case[1]
        if len(case) == 3:  # a model JSON variant
            (tmp_path / "cvae.json").write_text(case[2])
        before = {p for p in tmp_path.rglob("*")}
        rc, err = _run(argv, capsys)
        lines = err.strip().splitlines()
        left = {p for p in tmp_path.rglob("*")} - before
        if rc != 2 or len(lines) != 1 or text not in err or "Traceback" in err or left:
            failures.append(f"{argv[:3]}...: rc {rc}, stderr {err.strip()[:200]!r}, left {sorted(map(str, left))}")
    assert not failures, "\n".join(failures)


def test_a_failing_plot_leaves_no_json(tmp_path, capsys, monkeypatch):
    from octnet_core import plotting

    def broken(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plotting, "plot_map", broken)
    out, png = tmp_path / "o.json", tmp_path / "o.png"
    rc, err = _run(["generate", "--map", EXAMPLE, "--num", "2", "--out", out, "--plot", png], capsys)
    assert rc == 1 and "No space left" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not png.exists() and not list(tmp_path.iterdir())


def test_generate_returns_only_valid_trajectories_unless_asked(tmp_path, capsys):
    """The CVAE's paper fallback is opt-in: without --fallback a shortfall is a warning."""
    m = np.ones((40, 40), int)
    m[18:21, 2:38] = 0  # a one-to-three-cell corridor: hard for every model
    from octnet_core.maps import write_occtraj_map

    write_occtraj_map(m, tmp_path / "narrow.txt")  # an Occ-Traj120 map: one window, --num trajectories
    out = tmp_path / "n.json"
    assert main(["generate", "--method", "cvae", "--map", str(tmp_path / "narrow.txt"), "--num", "50",
                 "--max-attempts", "500", "--out", str(out)]) == 0
    key = next(iter(json.loads(out.read_text())["maps"]))
    entry = json.loads(out.read_text())["maps"][key]
    err = capsys.readouterr().err
    assert entry["fallback"] == 0 and len(entry["trajectories"]) < 50 and "were valid" in err
    with nullcontext():
        assert main(["generate", "--method", "cvae", "--map", str(tmp_path / "narrow.txt"), "--num", "50",
                     "--max-attempts", "500", "--fallback", "--out", str(out)]) == 0
    entry = json.loads(out.read_text())["maps"][key]
    assert entry["fallback"] > 0 and len(entry["trajectories"]) == 50


def test_plot_refuses_trajectories_of_the_wrong_shape_and_warns_about_another_map(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"maps": {"m": {"trajectories": [[1, 2, 3]]}}}))
    rc, err = _run(["plot", "--map", EXAMPLE, "--trajectories", bad, "--out", tmp_path / "p.png"], capsys)
    assert rc == 2 and "not a list of finite [x, y] points" in err and not (tmp_path / "p.png").exists()
    elsewhere = tmp_path / "far.json"
    far = (np.random.default_rng(0).random((3, 10, 2)) * 5 + 500).tolist()  # 500 m away: off the map
    elsewhere.write_text(json.dumps({"maps": {"m": {"trajectories": far}}}))
    rc, err = _run(["plot", "--map", EXAMPLE, "--trajectories", elsewhere, "--out", tmp_path / "p.png"], capsys)
    assert rc == 0 and "outside" in err and "another map" in err and (tmp_path / "p.png").exists()
    assert os.path.getsize(tmp_path / "p.png") > 1000
