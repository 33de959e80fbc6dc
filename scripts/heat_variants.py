"""Heat maps of one real scene's prior side by side: how the symmetries and the unknown cells are read.

The shipped default model (or ``--model``), the node's other defaults; black or white: the convex
hull of the reference half (where AUC inside the tracked area is scored), red: the cells its
people walked. Diagnostic only (docs/RESULTS.md, "test-time symmetry averaging" and "unknown
cells read both ways").

- default: the symmetry search, the average with unknown cells as walls, and the average over
  both readings of unknown cells (the node's default), seed 0, with the published paths (cyan);
- ``--unknown-difference``: unknown as wall, both readings, and their difference (red: more
  density with both readings), each the mean of seeds 0-2 normalised over the free cells.

Every panel predicts with ``cut_at_unknown`` as ``--cut-at-unknown`` says (default on, the node's
default; the figures in docs/ were drawn before the cut existed, as with ``off``).

    python scripts/heat_variants.py SCENE [--model PATH] [--unknown-difference] [--cut-at-unknown on|off] [--png FILE]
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
    ap.add_argument("--unknown-difference", action="store_true",
                    help="unknown as wall, both readings and their difference, seeds 0-2 averaged")
    ap.add_argument("--cut-at-unknown", choices=("on", "off"), default="on",
                    help="the prediction setting cut_at_unknown in every panel (default on)")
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
    cut = args.cut_at_unknown == "on"
    panels = []  # (title, heat (H, W), paths, imshow keywords)
    if args.unknown_difference:
        heats = []
        for both in (False, True):
            s = PredictionSettings(unknown_as_open=both, cut_at_unknown=cut)
            runs = [heat_map(m, list(p.trajectories), 0.5, p.weights) for p in
                    (predict(model, m, s, seed) for seed in range(3))]
            heats.append(np.mean([h / h[free].sum() for h in runs], axis=0))
        diff = heats[1] - heats[0]
        lim = np.abs(diff[free]).max()
        panels = [("unknown as wall", heats[0], [], {}), ("both readings (default)", heats[1], [], {}),
                  ("both - wall (red: more)", diff, [], dict(cmap="RdBu_r", vmin=-lim, vmax=lim))]
    else:
        for name, search, average, both in [("search", True, 0.0, False),
                                            ("average, unknown as wall", False, 1.0, False),
                                            ("average, both readings (default)", False, 1.0, True)]:
            model.config = dataclasses.replace(model.config, symmetry_search=search)
            s = PredictionSettings(symmetry_average=average, unknown_as_open=both, cut_at_unknown=cut)
            p = predict(model, m, s, 0)
            panels.append((name, heat_map(m, list(p.trajectories), 0.5, p.weights), p.paths, {}))
    fig, ax = plt.subplots(1, 3, figsize=(18, 7))
    for a, (name, heat, paths, kw) in zip(ax, panels):
        a.imshow(np.where(free, heat, np.nan), origin="lower", **kw)
        a.contour(inside, [0.5], colors="k" if kw else "w")
        a.contour(walked, [0.5], colors="r", linewidths=0.2)
        for q in paths:
            g = m.world_to_grid(q)
            a.plot(g[:, 0], g[:, 1], "c", lw=0.3)
        a.set_title(f"{args.scene}: {name}")
    fig.tight_layout()
    out = args.png or Path(f"/tmp/heat_{args.scene}.png")
    fig.savefig(out, dpi=55)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
