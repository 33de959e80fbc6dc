"""What holes of unknown in free space do to the prior, and ``unknown_hole_area`` (RESULTS "holes of unknown").

A SLAM map's floor far from the robot is stippled with unknown cells its beams passed between, and a
drawn map leaves unknown gaps between its polygons (zara02's: the outline of a car painted out). At
the node's 0.25 m model cells a model cell is blocked where any part of it is unknown, so each such
cell blocks a cell of the windows, keeps paths ``body_radius`` away and cuts the paths that cross it.

For each real scene: its own holes (``maps.without_unknown_holes`` at ``--area``), then the scene's
map with one-cell holes added at random free cells (whose 8 neighbours are free) at each of
``--rates`` (share of the free cells; 0: the map as given), predicted with the node's defaults,
the holes read as they are (``unknown_hole_area`` 0) and as free (``--area``), and scored as
``octnet evaluate-tracks`` scores (test half, the node's heat map, segments as long as the paths'
median) on the map as given; means of seeds 0..N-1, and clearance's AUC on the map as given.
With ``--specks``, one-cell occupied specks instead, read as walls (``min_obstacle_area`` 0) and as
free (``--area``; scripts/speckle_probe.py measures them on the example office).

    python scripts/unknown_hole_probe.py [--scenes eth hotel] [--rates 0 0.001 0.005] [--area 0.1] [--seeds 3]
    python scripts/unknown_hole_probe.py --specks --area 0.005
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
REAL = ROOT.parent / "shared/datasets/realtracks-dev"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["eth", "hotel", "zara01", "zara02"])
    ap.add_argument("--rates", type=float, nargs="+", default=[0.0, 0.001, 0.005])
    ap.add_argument("--area", type=float, default=0.1, help="unknown_hole_area read as free, m^2")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--specks", action="store_true", help="occupied specks and min_obstacle_area instead")
    args = ap.parse_args()
    import torch
    from scipy import ndimage

    from octnet_core.maps import OccupancyMap, read_map_server_yaml, without_specks, without_unknown_holes
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.track_eval import Prior, clearance, score_prior, segment_length
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(default_model_path())
    what, field, value = ("specks", "min_obstacle_area", 100) if args.specks else ("holes", "unknown_hole_area", -1)
    count = without_specks if args.specks else without_unknown_holes
    print(f"model {default_model_path()}, seeds 0-{args.seeds - 1}, {what} read as free under {args.area:g} m^2\n")
    print(f"| scene | added {what} (share of free cells) | {what} read as free | AUC tracked / recall (m), {what} "
          f"as they are | the same, {what} read as free | clearance's AUC (map as given) |")
    print("|---|---|---|---|---|---|")
    for scene in args.scenes:
        m0 = read_map_server_yaml(REAL / scene / "map.yaml")
        held = [t.xy for t in read_tracks(REAL / scene / "tracks.csv", "test")]
        base = score_prior(m0, Prior("clearance", [], clearance(m0)), held, 10.0)["auc_tracked"]
        free = m0.data == 0
        inner = ndimage.binary_erosion(free, np.ones((3, 3), bool))  # free all round
        for rate in args.rates:
            data = m0.data.copy()
            cand = np.flatnonzero(inner.ravel())
            pick = np.random.default_rng(7).choice(cand, int(round(rate * free.sum())), replace=False)
            data.ravel()[pick] = value
            m = OccupancyMap(data, m0.resolution, m0.origin, m0.name)
            n_read = count(m, args.area)[1]
            cells = []
            for area in (0.0, args.area):
                s = dataclasses.replace(PredictionSettings(), **{field: area})
                rows = []
                for seed in range(args.seeds):
                    p = predict(model, m, s, seed=seed)
                    r = score_prior(m0, Prior("model", p.paths, prediction_heat(p, s, 0.5)), held,
                                    segment_length(p.paths), seed=seed)
                    rows.append((r["auc_tracked"], r["recall_m"]))
                a, rec = np.mean(rows, axis=0)
                cells.append(f"{a:.3f} / {rec:.2f}")
            print(f"| {scene} | {rate:g} ({len(pick)} cells) | {n_read} | {cells[0]} | {cells[1]} | {base:.3f} |",
                  flush=True)


if __name__ == "__main__":
    main()
