"""How the prior on the real scenes moves with the map's details (RESULTS "holes of unknown ... resolution").

Each part predicts with the node's defaults (or ``--settings``) on a changed copy of each scene's
map, seeds 0..N-1, and scores the node's heat map and paths against the test half as ``octnet
evaluate-tracks`` does (AUC inside the tracked area / recall in metres, means of the seeds):

- ``resolution``: the map redrawn on the same ground and origin at 0.1 m (2 x 2 blocks: occupied
  where any cell is, else free where any is, else unknown) and at 0.025 m (each cell split in 2 x 2);
  each of the three predicted and scored on each grid (the heat map at the scoring map's cells),
  with clearance on the scoring map; and the 0.1 m map split back into 0.05 m cells.
- ``perturb``: the 0.05 m map with its occupied cells grown by one cell (3 x 3), its unknown cells
  shrunk by one cell, or its unknown groups of at most 3 cells read as free; scored on the map as given.
- ``angle``: the map turned 40 degrees and aligned back by the estimated wall angle (the node) and
  by exactly -40 degrees; then the wall angle's consistency over turns of 10-40 degrees.

    python scripts/map_detail_probe.py resolution [--scenes eth hotel] [--seeds 3]
    python scripts/map_detail_probe.py perturb [--scenes zara02] [--settings '{"unknown_hole_area": 0}']
    python scripts/map_detail_probe.py angle [--scenes hotel]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
REAL = ROOT.parent / "shared/datasets/realtracks-dev"


def coarser(m):
    """``m`` at twice its cell size: occupied where any of a 2 x 2 block is, else free where any is, else unknown."""
    from octnet_core.maps import OccupancyMap

    d = m.data
    h, w = d.shape[0] // 2 * 2, d.shape[1] // 2 * 2
    blk = d[:h, :w].reshape(h // 2, 2, w // 2, 2).transpose(0, 2, 1, 3).reshape(h // 2, w // 2, 4)
    occ, free = (blk >= 65).any(-1), ((blk >= 0) & (blk < 65)).any(-1)
    return OccupancyMap(np.where(occ, 100, np.where(free, 0, -1)).astype(np.int8), 2 * m.resolution, m.origin, m.name)


def split(m, k: int = 2):
    """``m`` with each cell split into ``k`` x ``k`` (the same ground)."""
    from octnet_core.maps import OccupancyMap

    return OccupancyMap(np.kron(m.data, np.ones((k, k), np.int8)), m.resolution / k, m.origin, m.name)


def perturbed(m, how: str):
    """``m`` with its occupied cells grown, its unknown shrunk (one cell), or its unknown groups of <= 3 cells free."""
    from scipy import ndimage

    from octnet_core.maps import OccupancyMap

    d, square = m.data.copy(), np.ones((3, 3), bool)
    if how == "walls_grown":
        d[ndimage.binary_dilation(m.data >= 65, square) & (m.data >= 0)] = 100
    elif how == "unknown_shrunk":
        unk = m.data < 0
        d[unk & ~ndimage.binary_erosion(unk, square, border_value=1)] = 0
    elif how == "small_unknown_free":
        labels, _ = ndimage.label(m.data < 0, square)
        small = np.flatnonzero(np.bincount(labels.ravel()) <= 3)
        d[np.isin(labels, small[small > 0])] = 0
    return OccupancyMap(d, m.resolution, m.origin, m.name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("resolution", "perturb", "angle"))
    ap.add_argument("--scenes", nargs="+", default=["eth", "hotel", "zara01", "zara02"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--settings", default="{}", help="JSON object of PredictionSettings fields changed from the "
                                                     "node's defaults")
    args = ap.parse_args()
    import torch

    from octnet_core.maps import OccupancyMap, read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.orientation import aligned, wall_angle
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.track_eval import Prior, clearance, score_prior, segment_length
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(default_model_path())
    s = dataclasses.replace(PredictionSettings(), **json.loads(args.settings))

    def scored_on(pred_map, score_maps, held) -> list[tuple[float, float]]:
        """Mean AUC inside the tracked area and recall over the seeds: predicted on one map, scored on each given."""
        rows = []
        for seed in range(args.seeds):
            p = predict(model, pred_map, s, seed=seed)
            row = []
            for sm in score_maps:  # the heat map at the scoring map's cells, on the same origin
                heat = prediction_heat(p, s, 0.5, resolution=sm.resolution)
                h = np.zeros(sm.shape)
                a, b = min(heat.shape[0], h.shape[0]), min(heat.shape[1], h.shape[1])
                h[:a, :b] = heat[:a, :b]
                r = score_prior(sm, Prior("model", p.paths, h), held, segment_length(p.paths), seed=seed)
                row.append((r["auc_tracked"], r["recall_m"]))
            rows.append(row)
        return [tuple(x) for x in np.mean(rows, axis=0)]

    def scored(pred_map, score_map, held) -> tuple[float, float]:
        return scored_on(pred_map, [score_map], held)[0]

    print(f"model {default_model_path()}, seeds 0-{args.seeds - 1}, settings {args.settings}\n")
    for scene in args.scenes:
        m0 = read_map_server_yaml(REAL / scene / "map.yaml")
        held = [t.xy for t in read_tracks(REAL / scene / "tracks.csv", "test")]
        if args.part == "resolution":
            grids = {"0.025 m": split(m0), "0.05 m": m0, "0.1 m": coarser(m0)}
            table = {k: scored_on(pm, list(grids.values()), held) for k, pm in grids.items()}  # [predicted][scored]
            for j, (score_name, sm) in enumerate(grids.items()):
                base = score_prior(sm, Prior("clearance", [], clearance(sm)), held, 10.0)["auc_tracked"]
                print(f"{scene}, scored at {score_name}: predicted at " + ", ".join(
                    f"{k} {table[k][j][0]:.3f} / {table[k][j][1]:.2f}" for k in grids) + f"; clearance {base:.3f}",
                      flush=True)
            a, r = scored(split(grids["0.1 m"]), m0, held)
            print(f"{scene}: the 0.1 m map split back into 0.05 m cells, scored at 0.05 m: {a:.3f} / {r:.2f}",
                  flush=True)
        elif args.part == "perturb":
            for how in ("none", "walls_grown", "unknown_shrunk", "small_unknown_free"):
                a, r = scored(perturbed(m0, how), m0, held)
                print(f"{scene}, {how}: {a:.3f} / {r:.2f}", flush=True)
        else:
            turned = aligned(m0, math.radians(40))
            flat = OccupancyMap(turned.data, turned.resolution, (0.0, 0.0, 0.0), m0.name)
            held40 = [flat.grid_to_world(turned.world_to_grid(t)) for t in held]  # the tracks turned with it
            estimate = wall_angle(flat, s.occupied_threshold)
            a, r = scored(flat, flat, held40)
            print(f"{scene}, turned 40 deg, aligned by the estimate {math.degrees(estimate):.2f} deg: {a:.3f} / "
                  f"{r:.2f}", flush=True)
            # the same with the node's estimate replaced by the exact turn: the map's own orientation again
            with mock.patch("octnet_core.prediction.wall_angle", lambda *_, **__: math.radians(-40)):
                a, r = scored(flat, flat, held40)
            print(f"{scene}, turned 40 deg, aligned by exactly -40 deg: {a:.3f} / {r:.2f}", flush=True)
            own = math.degrees(wall_angle(m0, s.occupied_threshold))
            errs = []
            for deg in (10, 20, 30, 40):
                t = aligned(m0, math.radians(deg))
                e = math.degrees(wall_angle(OccupancyMap(t.data, t.resolution, (0.0, 0.0, 0.0)), s.occupied_threshold))
                errs.append(f"{((e + deg) - own + 45) % 90 - 45:+.2f}")
            print(f"{scene}: wall angle {own:.2f} deg as given; turned 10 / 20 / 30 / 40 deg, the estimate is off by "
                  + " / ".join(errs) + " deg", flush=True)


if __name__ == "__main__":
    main()
