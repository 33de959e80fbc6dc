"""Does the prior know more than clearance? Its heat map's AUC within bands of equal clearance.

On a real scene's reference half (no test person is looked at), free cells inside the tracked area
are put in bands of their distance to the nearest blocked or unknown cell; per band this prints
the share of cells, the share walked, the prior's mean heat (1 = its mean inside the area) and
the AUC of the heat map for walked cells *within* the band. Clearance alone scores 0.5 within
every band, so a band AUC above 0.5 is what the prior adds to clearance, below 0.5 where it is
wrong.

    python scripts/clearance_bins.py '{"cut_at_unknown": false}' eth hotel [--model PATH] [--seed N]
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
BANDS = np.array([0, 0.25, 0.5, 1, 1.5, 2, 3, 4, 6, np.inf])  # metres


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("settings", help="JSON object of PredictionSettings fields ('{}': the node's defaults)")
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    import torch

    from octnet_core.heatmap import heat_map, visits
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.track_eval import auc, clearance, hull_mask
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    settings = PredictionSettings(**json.loads(args.settings))
    for sc in args.scenes:
        m = read_map_server_yaml(SCENES / sc / "map.yaml")
        held = [t.xy for t in read_tracks(SCENES / sc / "tracks.csv", "reference")]
        p = predict(model, m, settings, args.seed)
        heat = heat_map(m, list(p.trajectories), 0.5, p.weights)
        free = ~m.blocked(settings.occupied_threshold)
        walked = (visits(m, held) > 0) & free
        inside = hull_mask(m, np.concatenate(held)) & free
        cl, h, wk = clearance(m)[inside], heat[inside], walked[inside]
        h = h / max(h.mean(), 1e-12)
        print(f"{sc} seed {args.seed} {args.settings}: AUC tracked {auc(h, wk):.3f}, clearance {auc(cl, wk):.3f}")
        print("| clearance (m) | cells | walked | heat | AUC within |\n|---|---|---|---|---|")
        band = np.digitize(cl, BANDS) - 1
        for b in range(len(BANDS) - 1):
            s = band == b
            if s.any():
                print(f"| {BANDS[b]:g}-{BANDS[b + 1]:g} | {s.mean():.2f} | {wk[s].mean():.2f} | {h[s].mean():.2f} | "
                      f"{auc(h[s], wk[s]):.3f} |")


if __name__ == "__main__":
    main()
