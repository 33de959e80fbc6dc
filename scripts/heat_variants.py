"""Heat maps of one real scene's prior: the symmetry search, the average with unknown as wall, and both readings.

The shipped default model (or ``--model``), the node's other defaults, seed 0; white: the convex
hull of the reference half (where AUC inside the tracked area is scored), red: the cells its
people walked, cyan: the published paths. Diagnostic only (docs/RESULTS.md, "test-time symmetry
averaging" and "unknown cells read both ways").

    python scripts/heat_variants.py SCENE [--model PATH] [--png docs/eth_heat_search_average.png]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", choices=("eth", "hotel", "zara01", "zara02"))
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    ap.add_argument("--png", type=Path, help="output picture (default: /tmp/heat_SCENE.png)")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from octnet_core.heatmap import heat_map, visits
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.track_eval import hull_mask
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    m = read_map_server_yaml(SCENES / args.scene / "map.yaml")
    held = [t.xy for t in read_tracks(SCENES / args.scene / "tracks.csv", "reference")]
    free = ~m.blocked(65)
    inside, walked = hull_mask(m, np.concatenate(held)) & free, (visits(m, held) > 0) & free
    fig, ax = plt.subplots(1, 3, figsize=(18, 7))
    for a, (name, search, average, both) in zip(ax, [("search", True, 0.0, False),
                                                     ("average, unknown as wall", False, 1.0, False),
                                                     ("average, both readings (default)", False, 1.0, True)]):
        model.config = dataclasses.replace(model.config, symmetry_search=search)
        p = predict(model, m, PredictionSettings(symmetry_average=average, unknown_as_open=both), 0)
        a.imshow(np.where(free, heat_map(m, list(p.trajectories), 0.5, p.weights), np.nan), origin="lower")
        a.contour(inside, [0.5], colors="w")
        a.contour(walked, [0.5], colors="r", linewidths=0.2)
        for q in p.paths:
            g = m.world_to_grid(q)
            a.plot(g[:, 0], g[:, 1], "c", lw=0.3)
        a.set_title(f"{args.scene}: {name}")
    fig.tight_layout()
    out = args.png or Path(f"/tmp/heat_{args.scene}.png")
    fig.savefig(out, dpi=55)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
