"""How much a real scene's score depends on where its map's grid happens to fall (RESULTS: "the grid's phase").

Each scene's map is given 0..9 rows and columns of unknown cells (0.05 m each) below and to the
left, its origin moved with them: the same ground, the same tracks, and every phase of the
0.25 m and 0.5 m grids the two tilings resample it to. Each is predicted with the node's
defaults at seeds 0..``--seeds``-1 and scored as ``octnet evaluate-tracks`` scores it (the
node's heat map, segments as long as the paths' median) against the ``--split`` half: AUC inside
the tracked area and path recall, per phase (mean of the seeds) and over all of them, beside
mid-corridor clearance's AUC (computed on every padded map: it does not move).

With ``--move frame`` the map and the tracks are moved together by 0..9 cells in the frame
instead (the same grid, the ground elsewhere in the frame): the placements of ``stable_windows``'
lattice, which is fixed in the frame, so padding does not move it (RESULTS: "``stable_windows``
over the map's placements").

    python scripts/grid_phase.py [--scenes eth hotel zara01 zara02] [--split test] [--seeds 3] [--pads 10]
        [--settings '{"blur_per_clearance": 0}'] [--move frame]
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


def main() -> None:
    import torch

    from octnet_core.maps import moved_in_frame, read_map_server_yaml, shifted_grid
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.track_eval import Prior, clearance, score_prior, segment_length
    from octnet_core.tracks import read_tracks

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["eth", "hotel", "zara01", "zara02"])
    ap.add_argument("--split", default="test", choices=("test", "reference"))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--pads", type=int, default=10, help="pads 0..N-1 cells (default 10: every phase of both grids)")
    ap.add_argument("--move", choices=("grid", "frame"), default="grid",
                    help="grid: pad the map (the same ground in the same frame, its grid falling elsewhere); "
                         "frame: move the map and the tracks together by pad cells in x and y (the same grid, "
                         "the ground elsewhere in the frame: the phase of stable_windows' lattice, which is fixed "
                         "in the frame and which padding does not move)")
    ap.add_argument("--settings", default="{}", help="JSON object of PredictionSettings fields changed from the "
                    "node's defaults")
    args = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(default_model_path())
    s = PredictionSettings(**json.loads(args.settings))
    print(f"settings changed from the node's defaults: {args.settings}")
    for scene in args.scenes:
        m0 = read_map_server_yaml(SCENES / scene / "map.yaml")
        held = [t.xy for t in read_tracks(SCENES / scene / "tracks.csv", args.split)]
        print(f"\n{scene}, {args.split} half:\n\n| pad (cells) | AUC tracked, seeds | mean | recall (m) | "
              "clearance's AUC |\n|---|---|---|---|---|")
        per = []
        for pad in range(args.pads):
            if args.move == "grid":
                m, held_here = shifted_grid(m0, pad), held  # the old origin, pad cells back (its yaw too)
            else:  # the map and the people pad cells further along the grid's axes in the frame
                m, d = moved_in_frame(m0, pad)
                held_here = [t + d for t in held]
            base = score_prior(m, Prior("clearance", [], clearance(m)), held_here, 10.0)["auc_tracked"]
            rows = []
            for seed in range(args.seeds):
                p = predict(model, m, s, seed)
                length = segment_length(p.paths)
                got = score_prior(m, Prior("model", p.paths, prediction_heat(p, s, 0.5)), held_here, length,
                                  seed=seed)
                rows.append((got["auc_tracked"], got["recall_m"]))
            a, rec = np.array(rows).T
            per.append((a.mean(), rec.mean(), base))
            print(f"| {pad} | {' / '.join(f'{v:.3f}' for v in a)} | {a.mean():.3f} | {rec.mean():.2f} | {base:.3f} |",
                  flush=True)
        a, rec, base = np.array(per).T
        print(f"{scene}: over the {args.pads} phases, AUC {a.mean():.3f} (phase means {a.min():.3f}-{a.max():.3f}, "
              f"sd {a.std():.3f}), recall {rec.mean():.2f} m; clearance's AUC {base.min():.3f}-{base.max():.3f}")


if __name__ == "__main__":
    main()
