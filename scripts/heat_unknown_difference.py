"""Where reading unknown cells both ways moves a scene's prior: heat maps with unknown as wall, both, the difference.

The shipped default model (or ``--model``), the node's other defaults, each heat map the mean of
seeds 0-2 normalised over the free cells; black: the convex hull of the reference half (where
AUC inside the tracked area is scored), red: the cells its people walked. Diagnostic only
(docs/RESULTS.md, "unknown cells read both ways").

    python scripts/heat_unknown_difference.py SCENE [--model PATH] [--png docs/zara02_unknown_difference.png]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", choices=("eth", "hotel", "zara01", "zara02"))
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    ap.add_argument("--png", type=Path, help="output picture (default: /tmp/unknown_difference_SCENE.png)")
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
    heats = []
    for both in (False, True):
        runs = []
        for seed in range(3):
            p = predict(model, m, PredictionSettings(unknown_as_open=both), seed)
            h = heat_map(m, list(p.trajectories), 0.5, p.weights)
            runs.append(h / h[free].sum())
        heats.append(np.mean(runs, axis=0))
    diff = heats[1] - heats[0]
    fig, ax = plt.subplots(1, 3, figsize=(18, 6))
    lim = np.abs(diff[free]).max()
    for a, h, title in zip(ax, [heats[0], heats[1], diff], ["unknown as wall", "both readings (default)",
                                                            "both - wall (red: more)"]):
        kw = dict(cmap="RdBu_r", vmin=-lim, vmax=lim) if h is diff else {}
        a.imshow(np.where(free, h, np.nan), origin="lower", **kw)
        a.contour(inside, [0.5], colors="k")
        a.contour(walked, [0.5], colors="r", linewidths=0.2)
        a.set_title(f"{args.scene}: {title}")
    fig.tight_layout()
    out = args.png or Path(f"/tmp/unknown_difference_{args.scene}.png")
    fig.savefig(out, dpi=55)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
