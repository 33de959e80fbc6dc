"""The probe behind ``consensus_power`` (docs/RESULTS.md, "the windows' consensus"): reference halves only.

For each real scene, the shipped default predicts with the node's defaults (``consensus_power`` 0,
so every sample counts 1) at seeds 0-2, and the heat map's AUC inside the tracked area is scored
against the *reference* half of the people (the test half stays out) with each sample weighed by
``(2 a) ** g``, ``a`` its heading's agreement with a field of orientation tensors (sigma ``blur``
metres, rasterised on 0.5 m cells) of:

- ``A``: the coarse tiling's samples (a fine sample against the coarse flow; coarse samples weigh 1);
- ``C``: every sample outside its own window, both tilings;
- ``shipped``: C as ``octnet_core/consensus.py`` computes it (on cells of blur / 3).

With ``--buildings MODEL IDS``, also (or, with ``--no-scenes``, only) a building check: the
Occ-Traj120 maps of IDS (the development split's validation maps, ``runs/i31/dev_val.txt``) drawn
at 0.5 m per cell (20 m square: 3 x 3 windows of 0.25 m cells and one coarse one), predicted by
MODEL (trained on none of them: the development split's ``runs/i31/dev_img``), and the heat
map's AUC over the free cells scored against the map's own (simulated) trajectories, with the
shipped weights (``octnet_core.consensus``) at each blur and power: buildings with rooms, where
the scenes' one dominant flow is not the rule.

With ``--node-heat`` the building check scores the heat map as the node makes it
(``prediction_heat``: the clearance shaping and the grown blur too), each sample weighed by each
blur and power's weights instead of the node's; ``--temperature`` and ``--rescue-temperature`` set
MODEL's sampling (the shipped model's are 0.25 and 1; a freshly trained model has 0.5 and 0).
``--settings JSON`` changes the building check's other prediction settings (``PredictionSettings``
fields, e.g. ``trajectories_per_window``).

    python scripts/consensus_probe.py [--blurs 1.5 2 3 4] [--powers 8 16 32] [--split reference]
        [--buildings runs/i31/dev_img.json runs/i31/dev_val.txt] [--no-scenes]
        [--node-heat] [--temperature 0.25] [--rescue-temperature 1] [--settings JSON]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"
CELL = 0.5  # metres per cell of the probe's fields


def field(m, trajs: np.ndarray, shape: tuple[int, int], blur: float) -> np.ndarray:
    """Return ``(3, H, W)``: the orientation tensors (xx, xy, yy) of ``trajs``' segments, blurred, on the map's grid."""
    from scipy import ndimage

    seg = np.diff(trajs, axis=1)
    mid = 0.5 * (trajs[:, 1:] + trajs[:, :-1])
    length = np.linalg.norm(seg, axis=-1)
    d = seg / np.maximum(length, 1e-9)[..., None]
    ij = np.floor((mid - np.array(m.origin[:2])) / CELL).astype(int)
    ok = (ij[..., 0] >= 0) & (ij[..., 1] >= 0) & (ij[..., 0] < shape[1]) & (ij[..., 1] < shape[0])
    t = np.zeros((3,) + shape)
    for k, comp in enumerate([d[..., 0] ** 2, d[..., 0] * d[..., 1], d[..., 1] ** 2]):
        np.add.at(t[k], (ij[..., 1][ok], ij[..., 0][ok]), (comp * length)[ok])
        t[k] = ndimage.gaussian_filter(t[k], blur / CELL, mode="constant")
    return t


def agreement(m, trajs: np.ndarray, t: np.ndarray, floor: float) -> np.ndarray:
    """Return ``(K,)``: each trajectory's mean agreement d^T T d / tr T with the field ``t`` (0.5 where it is empty)."""
    seg = np.diff(trajs, axis=1)
    mid = 0.5 * (trajs[:, 1:] + trajs[:, :-1])
    d = seg / np.maximum(np.linalg.norm(seg, axis=-1, keepdims=True), 1e-9)
    ij = np.floor((mid - np.array(m.origin[:2])) / CELL).astype(int)
    ij[..., 0] = np.clip(ij[..., 0], 0, t.shape[2] - 1)
    ij[..., 1] = np.clip(ij[..., 1], 0, t.shape[1] - 1)
    a, b, c = (t[k][ij[..., 1], ij[..., 0]] for k in range(3))
    q = (d[..., 0] ** 2 * a + 2 * d[..., 0] * d[..., 1] * b + d[..., 1] ** 2 * c) / np.maximum(a + c, 1e-12)
    return np.where(a + c > floor, q, 0.5).mean(axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blurs", type=float, nargs="+", default=[1.5, 2.0, 3.0, 4.0])
    ap.add_argument("--powers", type=float, nargs="+", default=[8.0, 16.0, 32.0])
    ap.add_argument("--split", default="reference", choices=("reference", "test"))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--buildings", nargs=2, metavar=("MODEL", "IDS"), help="also the Occ-Traj120 building check")
    ap.add_argument("--no-scenes", action="store_true", help="only the building check")
    ap.add_argument("--building-seeds", type=int, default=1, help="the building check at seeds 0..N-1 (default 1: "
                    "seed 0), the mean over every map and seed")
    ap.add_argument("--node-heat", action="store_true",
                    help="the building check scores the node's heat map (prediction_heat), not the blurred visits")
    ap.add_argument("--temperature", type=float, help="the building check's MODEL drawn at this temperature")
    ap.add_argument("--rescue-temperature", type=float, help="and its components rescued up to this temperature")
    ap.add_argument("--settings", default="{}", help="the building check's other PredictionSettings fields, as a JSON "
                                                    "object (e.g. '{\"trajectories_per_window\": 60}')")
    args = ap.parse_args()
    if not args.no_scenes:
        scenes(args)
    if args.buildings:
        buildings(args)


def buildings(args) -> None:
    """Print the heat map's mean AUC over free cells on Occ-Traj120 maps drawn at 0.5 m per (blur, power)."""
    import dataclasses
    import itertools

    import torch

    import octnet_core.prediction as prediction
    from octnet_core.consensus import consensus_weights
    from octnet_core.datasets import load_environments, read_ids
    from octnet_core.heatmap import heat_map
    from octnet_core.methods import load_model
    from octnet_core.track_eval import auc, drawn_buildings

    torch.set_num_threads(1)
    model = load_model(args.buildings[0])
    sampling = {k: v for k, v in (("temperature", args.temperature), ("rescue_temperature", args.rescue_temperature))
                if v is not None}
    if sampling:
        model.config = dataclasses.replace(model.config, **sampling)
    envs = load_environments(SCENES.parent / "occtraj120", read_ids(args.buildings[1]))
    res: dict[tuple, list[float]] = {}
    s = prediction.PredictionSettings(**{"consensus_power": 0.0, **json.loads(args.settings)})

    def heat(p, w):
        if args.node_heat:  # the node's heat map with these weights
            return prediction.prediction_heat(dataclasses.replace(p, weights=w), s)
        return heat_map(p.map, list(p.trajectories), 0.5, w)

    for (m, free, walked), seed in itertools.product(drawn_buildings(envs), range(args.building_seeds)):
        p = prediction.predict(model, m, s, seed)
        if not len(p.trajectories):
            continue
        res.setdefault((0, 0), []).append(auc(heat(p, None)[free], walked[free]))
        for blur in args.blurs:
            for g in args.powers:
                w = consensus_weights(p.trajectories, p.window, blur, g)
                res.setdefault((blur, g), []).append(auc(heat(p, w)[free], walked[free]))
    names = {k: "every sample 1" if k == (0, 0) else f"blur {k[0]:g} g {k[1]:g}" for k in res}
    print(f"buildings ({len(res[(0, 0)])} maps x seeds), AUC over free cells: "
          + ", ".join(f"{names[k]}: {np.mean(v):.3f}" for k, v in res.items()))


def scenes(args) -> None:
    """Print the scenes' reference-half AUC inside the tracked area per field, blur and power."""
    import torch

    import octnet_core.prediction as prediction
    from octnet_core.consensus import consensus_weights
    from octnet_core.heatmap import heat_map, visits
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.track_eval import auc, clearance, hull_mask
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(default_model_path())
    means: dict[tuple, list[float]] = {}
    for scene in ("eth", "hotel", "zara01", "zara02"):
        m = read_map_server_yaml(SCENES / scene / "map.yaml")
        held = [t.xy for t in read_tracks(SCENES / scene / "tracks.csv", args.split)]
        free = ~m.blocked(65)
        walked = (visits(m, held) > 0) & free
        inside = hull_mask(m, np.concatenate(held)) & free
        score = lambda h: auc(h[inside], walked[inside])  # noqa: E731
        shape = tuple(int(np.ceil(n * m.resolution / CELL)) for n in m.shape)
        res: dict[tuple, list[float]] = {}
        for seed in range(args.seeds):
            p = prediction.predict(model, m, prediction.PredictionSettings(consensus_power=0.0), seed)
            t, win = p.trajectories, p.window
            coarse = win >= p.n_windows - p.n_coarse_windows
            res.setdefault(("none", 0, 0), []).append(score(heat_map(m, list(t), 0.5)))
            for blur in args.blurs:
                everyone = field(m, t, shape, blur)
                floor = 1e-3 * everyone[0].max() + 1e-12
                a_c = np.empty(len(t))
                for w in np.unique(win):
                    own = win == w
                    a_c[own] = agreement(m, t[own], everyone - field(m, t[own], shape, blur), floor)
                a_a = np.full(len(t), 0.5)
                if coarse.any():
                    a_a[~coarse] = agreement(m, t[~coarse], field(m, t[coarse], shape, blur), floor)
                for g in args.powers:
                    for name, a in (("A", a_a), ("C", a_c)):
                        res.setdefault((name, blur, g), []).append(score(heat_map(m, list(t), 0.5, (2 * a) ** g)))
                    shipped = consensus_weights(t, win, blur, g)  # C as the node computes it (cells of blur / 3)
                    res.setdefault(("shipped", blur, g), []).append(score(heat_map(m, list(t), 0.5, shipped)))
        print(f"{scene}: clearance {score(clearance(m)):.3f}, " + ", ".join(
            f"{k[0]} blur {k[1]:g} g {k[2]:g}: {np.mean(v):.3f}" for k, v in res.items()), flush=True)
        for k, v in res.items():
            means.setdefault(k, []).append(float(np.mean(v)))
    print("mean over the scenes: " + ", ".join(f"{k[0]} blur {k[1]:g} g {k[2]:g}: {np.mean(v):.3f}"
                                               for k, v in means.items()))


if __name__ == "__main__":
    main()
