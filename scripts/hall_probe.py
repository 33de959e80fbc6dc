"""The windows' consensus in an open hall (RESULTS: "the consensus in a hall of pillars"): where its heat goes.

A 40 x 30 m hall at 0.1 m, walls all round with an entrance 3 m wide in the lower one, a grid of
24 pillars 6 m apart, unknown outside. Predicted with the node's defaults at each
``--powers`` value of ``consensus_power`` and seeds 0..``--seeds``-1. Printed: the share of the
heat map (the map's own cells) within 2 m of the hall's walls (not the pillars) and in the 4 m
band under its upper wall, against those regions' share of the floor, and the heat's peak over
its mean. No people walk this hall: it says where the prior puts them, not whether that is right.

    python scripts/hall_probe.py [--powers 0 2 4 8] [--seeds 3]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def hall():
    """Return the hall (OccupancyMap, 460 x 360 cells at 0.1 m) and its walls' cells ``(H, W)`` bool."""
    from octnet_core.maps import OccupancyMap

    h = np.full((360, 460), -1, np.int8)
    h[30:330, 30:430] = 0
    walls = np.zeros(h.shape, bool)
    walls[30:34, 30:430] = walls[326:330, 30:430] = walls[30:330, 30:34] = walls[30:330, 426:430] = True
    walls[30:34, 200:230] = False  # the entrance, x 20-23 m
    h[walls] = 100
    for i in range(80, 320, 60):
        for j in range(80, 420, 60):
            h[i:i + 5, j:j + 5] = 100  # a pillar, 0.5 m square
    return OccupancyMap(h, 0.1, (0.0, 0.0, 0.0), "hall"), walls


def main() -> None:
    from scipy import ndimage

    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--powers", type=float, nargs="+", default=[0.0, 2.0, 4.0, 8.0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    model = load_model(default_model_path())
    m, walls = hall()
    inside = m.data == 0  # the free floor
    near = inside & (ndimage.distance_transform_edt(~walls) * m.resolution < 2.0)
    top = inside & (np.arange(m.shape[0])[:, None] * m.resolution > 29.0)  # under the upper wall (y 32.6 m)
    print(f"floor share: within 2 m of the walls {near.sum() / inside.sum():.3f}, "
          f"the 4 m band under the upper wall {top.sum() / inside.sum():.3f}\n")
    print("| consensus_power | heat within 2 m of the walls | heat in the band | peak / mean |\n|---|---|---|---|")
    for power in args.powers:
        s = dataclasses.replace(PredictionSettings(), consensus_power=power)
        rows = []
        for seed in range(args.seeds):
            h = prediction_heat(predict(model, m, s, seed), s, 0.5)  # (H, W) on the map's cells
            total = h[inside].sum()
            rows.append((h[near].sum() / total, h[top].sum() / total, h[inside].max() / h[inside].mean()))
        r = np.mean(rows, axis=0)
        print(f"| {power:g} | {r[0]:.3f} | {r[1]:.3f} | {r[2]:.1f} |")


if __name__ == "__main__":
    main()
