"""The probe behind ``clearance_power`` (docs/RESULTS.md, "the heat map shaped by clearance"): development data only.

The heat map of each prediction (node defaults, the windows' consensus on) is scored with the
model's density multiplied by the clearance, capped at each ``--caps`` value (metres; 0 = no cap;
default: the node's), to each ``--powers`` value (``heatmap.prior_heat``; 0 = the density alone),
beside mid-corridor clearance itself:

- **scenes**: the shipped default on the four real scenes at seeds 0..``--seeds``-1, AUC inside
  the tracked area against the *reference* half of the people (the test half stays out);
- **buildings** (``--buildings MODEL IDS``): the Occ-Traj120 maps of IDS (the development split's
  validation maps, ``runs/i31/dev_val.txt``) drawn at 0.5 m per cell, predicted by MODEL (trained
  on none of them: ``runs/i31/dev_img``), AUC over the free cells against the maps' own simulated
  trajectories; random shortest paths too (as many and as long as the routes).

    python scripts/clearance_probe.py [--powers 0 0.5 1 1.5 2] [--caps 0 3] [--seeds 3] [--settings JSON]
        [--buildings runs/i31/dev_img.json runs/i31/dev_val.txt] [--no-scenes]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--powers", type=float, nargs="+", default=[0.0, 0.5, 1.0, 1.5, 2.0])
    ap.add_argument("--caps", type=float, nargs="+", help="clearance caps, metres (0: none; default: the node's)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--settings", default="{}", help="JSON object of PredictionSettings fields the predictions use "
                                                     "(default: the node's)")
    ap.add_argument("--buildings", nargs=2, metavar=("MODEL", "IDS"), help="also the Occ-Traj120 building check")
    ap.add_argument("--no-scenes", action="store_true", help="only the building check")
    args = ap.parse_args()
    import torch

    from octnet_core.prediction import PredictionSettings

    import json

    args.caps = args.caps or [PredictionSettings().clearance_cap]
    args.settings = PredictionSettings(**json.loads(args.settings))

    torch.set_num_threads(1)
    if not args.no_scenes:
        scenes(args)
    if args.buildings:
        buildings(args)


def _line(res: dict) -> str:
    return ", ".join(f"{k}: {np.mean(v):.3f}" for k, v in res.items())


def _shaped(m, p, args):
    """Yield (name, heat map) of prediction ``p`` on ``m`` for each power and cap."""
    from octnet_core.heatmap import prior_heat

    for b in args.powers:
        for cap in args.caps if b > 0 else args.caps[:1]:
            name = f"power {b:g}" + (f" cap {cap:g}" if len(args.caps) > 1 and b > 0 else "")
            yield name, prior_heat(m, list(p.trajectories), 0.5, p.weights, p.n_observed, b, clearance_cap=cap,
                                   blur_per_clearance=args.settings.blur_per_clearance)


def scenes(args) -> None:
    from octnet_core.heatmap import visits
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import predict
    from octnet_core.track_eval import auc, clearance, hull_mask
    from octnet_core.tracks import read_tracks

    model = load_model(default_model_path())
    means: dict[str, list[float]] = {}
    for scene in ("eth", "hotel", "zara01", "zara02"):
        m = read_map_server_yaml(SCENES / scene / "map.yaml")
        held = [t.xy for t in read_tracks(SCENES / scene / "tracks.csv", "reference")]
        free = ~m.blocked(65)
        walked = (visits(m, held) > 0) & free
        inside = hull_mask(m, np.concatenate(held)) & free
        res: dict[str, list[float]] = {"clearance": [auc(clearance(m)[inside], walked[inside])]}
        for seed in range(args.seeds):
            p = predict(model, m, args.settings, seed)
            for name, h in _shaped(m, p, args):
                res.setdefault(name, []).append(auc(h[inside], walked[inside]))
        print(f"{scene} (reference half, seeds 0-{args.seeds - 1}): {_line(res)}", flush=True)
        for k, v in res.items():
            means.setdefault(k, []).append(float(np.mean(v)))
    print(f"mean over the scenes: {_line(means)}", flush=True)


def buildings(args) -> None:
    from octnet_core.datasets import load_environments, read_ids
    from octnet_core.heatmap import heat_map
    from octnet_core.methods import load_model
    from octnet_core.prediction import predict
    from octnet_core.track_eval import auc, clearance, drawn_buildings, random_shortest_paths
    from octnet_core.tracks import path_length

    model = load_model(args.buildings[0])
    res: dict[str, list[float]] = {}
    envs = load_environments(SCENES.parent / "occtraj120", read_ids(args.buildings[1]))
    for m, free, walked in drawn_buildings(envs):
        p = predict(model, m, args.settings, 0)
        if not len(p.trajectories):
            continue
        res.setdefault("clearance", []).append(auc(clearance(m)[free], walked[free]))
        rsp = random_shortest_paths(m, np.array([path_length(q) for q in p.paths]), 0)
        res.setdefault("random shortest paths", []).append(auc(heat_map(m, rsp, 0.5)[free], walked[free]))
        for name, h in _shaped(m, p, args):
            res.setdefault(name, []).append(auc(h[free], walked[free]))
    print(f"buildings ({len(res['clearance'])} maps, seed 0), AUC over free cells: {_line(res)}", flush=True)


if __name__ == "__main__":
    main()
