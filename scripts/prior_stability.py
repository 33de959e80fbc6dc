"""How much the prior moves between predictions: another seed, a small change of the map, a SLAM map grown.

What a SLAM user sees when the node predicts again on every map update. The heat map compared is
the prediction's (``prediction_heat``, float, at the map's own cells, so that a grown map's cells
line up with the first map's), each normalised to sum 1 over the cells compared; the figure is
their total variation distance (0: the same, 1: disjoint), and the share of samples lying wholly
there that are drawn again (a twin within 0.1 mm).

1. Each real scene: seed 0 against seed 1 (the Monte Carlo noise of one prediction), over its
   free cells.
2. The synthetic mall (140 x 60 m, free exterior) with 2 m of unknown all round, as a SLAM map:
   - a 1 m occupied box added 30 m from its left edge;
   - the map as first seen: its left 20 % (plus 3 cells) not yet seen, the map's grid starting
     that much further right, not a whole number of model cells (slam_toolbox moves the origin);
   each with the node's defaults (every prediction from seed + 1, one stream) and with
   ``stable_windows`` (the same seed, each window's own stream, windows on a lattice), over the
   cells more than 20 m + 3 ``consensus_blur`` from the change.

    python scripts/prior_stability.py [--scenes eth hotel zara01 zara02] [--scenes-dir DIR] [--model PATH]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def total_variation(a: np.ndarray, b: np.ndarray) -> float:
    """Return the total variation distance between two non-negative arrays, each normalised to sum 1."""
    return 0.5 * float(np.abs(a / a.sum() - b / b.sum()).sum())


def redrawn(one: np.ndarray, other: np.ndarray) -> float:
    """Return the share of samples ``(K, P, 2)`` of ``one`` with a twin in ``other`` (every point within 0.1 mm)."""
    from scipy.spatial.distance import cdist

    if not len(one) or not len(other):
        return float("nan")
    return float((cdist(one.reshape(len(one), -1), other.reshape(len(other), -1), "chebyshev").min(axis=1)
                  < 1e-4).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=["eth", "hotel", "zara01", "zara02"])
    ap.add_argument("--scenes-dir", default=str(ROOT.parent / "shared/datasets/realtracks-dev"))
    ap.add_argument("--model", help="a model's JSON (default: the shipped default, OCTNet)")
    args = ap.parse_args()
    from octnet_core.maps import OccupancyMap, read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.synthetic import mall_map

    model = load_model(args.model or default_model_path())
    base = PredictionSettings()
    print("| map | change | stable_windows | total variation | samples drawn again |")
    print("|---|---|---|---|---|")
    for name in args.scenes:
        m = read_map_server_yaml(Path(args.scenes_dir) / name / "map.yaml")
        a, b = predict(model, m, base, seed=0), predict(model, m, base, seed=1)
        free = m.data == 0
        print(f"| {name} | seed 0 / seed 1, the same map | false | "
              f"{total_variation(prediction_heat(a, base)[free], prediction_heat(b, base)[free]):.3f} | "
              f"{redrawn(a.trajectories, b.trajectories):.2f} |")
    mall = mall_map()
    pad = 40  # 2 m of unknown all round
    seen = OccupancyMap(np.pad(mall.data, pad, constant_values=-1), mall.resolution,
                        (mall.origin[0] - pad * mall.resolution, mall.origin[1] - pad * mall.resolution, 0.0), "mall")
    res, (h, w) = seen.resolution, seen.shape
    boxed = seen.data.copy()
    c0 = int(30 / res) + pad
    rows = np.flatnonzero((seen.data[:, c0] == 0))
    r0 = int(rows[len(rows) // 2])
    boxed[r0:r0 + 20, c0:c0 + 20] = 100
    k = int(0.2 * w) + 3
    first = seen.data[:, k:].copy()
    first[:, :pad] = -1
    changes = [("a 1 m box", OccupancyMap(boxed, res, seen.origin, "mall"), 0, c0 + 10),
               ("first seen: the left 20 %", OccupancyMap(first, res, (seen.origin[0] + k * res, seen.origin[1], 0.0),
                                                         "mall"), k, k)]
    for label, other, shift, at in changes:
        for stable in (False, True):
            s = dataclasses.replace(base, stable_windows=stable)
            p = predict(model, seen, s, seed=0)
            q = predict(model, other, s, seed=0 if stable else 1)  # the node: seed + 1 without stable_windows
            x_far = seen.origin[0] + (at + 0.5) * res + 20.0 + 3 * s.consensus_blur
            cols = seen.origin[0] + (np.arange(w) + 0.5) * res > x_far
            hp, hq = prediction_heat(p, s), prediction_heat(q, s)
            hq = np.concatenate([np.zeros((h, shift)), hq], axis=1) if shift else hq  # on the grown map's cells
            far = cols[None, :] & (seen.data == 0)
            tp = p.trajectories[(p.trajectories[..., 0] > x_far).all(axis=1)]
            tq = q.trajectories[(q.trajectories[..., 0] > x_far).all(axis=1)]
            print(f"| mall, beyond x = {x_far:.0f} m | {label} | {str(stable).lower()} | "
                  f"{total_variation(hp[far], hq[far]):.3f} | {redrawn(tp, tq):.2f} |")


if __name__ == "__main__":
    main()
