"""Buildings at an angle to the map axes: what wall alignment buys.

Each scene's map is turned by each angle (re-gridded with octnet_core.orientation.aligned, then
given origin yaw 0, as if the building had been mapped at that angle; its tracks turned with it)
and predicted on with the node's defaults, with ``align_to_walls`` on and off: windows, valid
samples, acceptance, published paths, and, against the scene's test half (octnet_core.track_eval,
as ``octnet evaluate-tracks`` scores it: the node's heat map, segments as long as the paths'
median), the heat map's AUC inside the tracked area and path recall, beside mid-corridor
clearance's AUC on the same turned map; with ``--seeds N``, means over seeds 0..N-1.

With ``--occtraj DIR --ids FILE``, the same on Occ-Traj120 maps (walls everywhere) instead: each
map drawn at 0.05 m per cell (5 x 5 cells per map cell: a 10 x 10 m building at the node's
0.25 m model cells), turned, predicted on, and scored by MTD and coverage (Hausdorff, metres)
against its own true trajectories turned with it.

    python bench/bench_rotation.py [--model MODEL] [--angles 0,20,40] [--seeds 1] [--scenes DIR ...]
    python bench/bench_rotation.py --occtraj ../shared/datasets/occtraj120 --ids config/splits/occtraj120_val.txt
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
REAL = ROOT.parent / "shared/datasets/realtracks-dev"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    ap.add_argument("--angles", default="0,20,40")
    ap.add_argument("--seeds", type=int, default=1, help="scenes: seeds 0..N-1, means (default 1)")
    ap.add_argument("--scenes", nargs="*", default=[str(REAL / s) for s in ("eth", "hotel", "zara01", "zara02")])
    ap.add_argument("--occtraj", help="Occ-Traj120 folder: measure on its maps instead of the scenes")
    ap.add_argument("--ids", help="with --occtraj: file of map ids")
    args = ap.parse_args()
    if args.occtraj:
        return occtraj(args)
    import torch

    from octnet_core.maps import OccupancyMap, read_map
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.orientation import aligned
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.track_eval import Prior, clearance, score_prior, segment_length
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    print(f"model {args.model or default_model_path()}, seeds 0-{args.seeds - 1}\n")
    print("| scene | turned | align_to_walls | windows | samples | acceptance | paths | AUC tracked | recall (m) | "
          "clearance's AUC |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for folder in args.scenes:
        m0 = read_map(Path(folder) / "map.yaml")
        held0 = [t.xy for t in read_tracks(Path(folder) / "tracks.csv", "test")]
        for deg in [float(a) for a in args.angles.split(",")]:
            turned = aligned(m0, math.radians(deg))
            flat = OccupancyMap(turned.data, turned.resolution, (0.0, 0.0, 0.0), turned.name)
            held = [flat.grid_to_world(turned.world_to_grid(t)) for t in held0]  # the tracks, turned with the map
            base = score_prior(flat, Prior("clearance", [], clearance(flat)), held, 10.0)["auc_tracked"]
            for align in (True, False):
                s = PredictionSettings(align_to_walls=align)
                rows = []
                for seed in range(args.seeds):
                    p = predict(model, flat, s, seed=seed)
                    length = segment_length(p.paths)
                    r = score_prior(flat, Prior("model", p.paths, prediction_heat(p, s, 0.5)), held, length,
                                    seed=seed)
                    rows.append((p.n_windows, len(p.trajectories), p.valid / p.attempts if p.attempts else 0.0,
                                 len(p.paths), r["auc_tracked"], r["recall_m"]))
                w, k, rate, n, a, rec = np.mean(rows, axis=0)
                print(f"| {Path(folder).name} | {deg:g} deg | {align} | {w:.0f} | {k:.0f} | {100 * rate:.1f} % | "
                      f"{n:.0f} | {a:.3f} | {rec:.2f} | {base:.3f} |", flush=True)


def occtraj(args) -> None:
    """Rotated Occ-Traj120 maps: MTD / coverage (Hausdorff, metres) with and without wall alignment."""
    import torch

    from octnet_core.datasets import load_environments, read_ids
    from octnet_core.maps import OccupancyMap
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.metrics import coverage, distance_matrix, mtd
    from octnet_core.orientation import aligned
    from octnet_core.prediction import PredictionSettings, predict

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    envs = load_environments(args.occtraj, read_ids(args.ids))
    up = 5  # source cells per map cell
    print(f"model {args.model or default_model_path()}, {len(envs)} maps at 0.05 m (10 x 10 m each)\n")
    print("| turned | align_to_walls | samples per map | acceptance | MTD-H (m) | coverage-H (m) | maps with none |")
    print("|---|---|---|---|---|---|---|")
    for deg in [float(a) for a in args.angles.split(",")]:
        for align in (True, False):
            n, att, val, md, cv, none = [], 0, 0, [], [], 0
            for e in envs:
                big = OccupancyMap(np.kron(e.map.data, np.ones((up, up), np.int8)), 0.05)
                turned = aligned(big, math.radians(deg))
                flat = OccupancyMap(turned.data, 0.05)
                truth = [flat.grid_to_world(turned.world_to_grid(t * 0.25)) for t in e.trajectories]
                p = predict(model, flat, PredictionSettings(align_to_walls=align, window_stride=40), seed=0)
                att += p.attempts
                val += p.valid
                n.append(len(p.trajectories))
                if not len(p.trajectories):
                    none += 1
                    continue
                d = distance_matrix(list(p.trajectories), truth, "hausdorff")
                md.append(mtd(d))
                cv.append(coverage(d))
            print(f"| {deg:g} deg | {align} | {np.mean(n):.1f} | {100 * val / max(att, 1):.1f} % | {np.mean(md):.2f} | "
                  f"{np.mean(cv):.2f} | {none} |", flush=True)


if __name__ == "__main__":
    main()
