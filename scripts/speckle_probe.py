"""What a SLAM map's speckle does to the prior, and ``min_obstacle_area`` (README "Maps"; RESULTS "specks").

The example office drawn at 0.05 m (each 0.5 m cell as 10 x 10), with one-cell occupied specks
at random free cells at each ``--rates`` (share of the free cells); predicted with the node's
defaults, seed 0, the specks read as walls (``min_obstacle_area`` 0) and as free (``--area``).
Printed: candidates accepted, samples, specks read as free, and the Spearman rank correlation of
the heat map (0.25 m cells) with the clean map's at the same seed; beside it the clean map's
own correlation between seeds 0 and 1. Then how many specks under ``--area`` each shared real
map has (a real pillar may be one of them).

    python scripts/speckle_probe.py [--rates 0.0005 0.001] [--area 0.01]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared"


def main() -> None:
    from scipy.stats import spearmanr

    from octnet_core.maps import OccupancyMap, read_map_server_yaml, without_specks
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[0.0005, 0.001])
    ap.add_argument("--area", type=float, default=0.01,
                    help="min_obstacle_area, m^2 (0.01: groups of up to 3 cells at 0.05 m)")
    args = ap.parse_args()
    model = load_model(default_model_path())
    office = read_map_server_yaml(ROOT / "octnet_core/data/example_office.yaml")
    fine = np.kron(office.data, np.ones((10, 10), np.int8))  # (400, 400) at 0.05 m

    def heat(data: np.ndarray, area: float, seed: int = 0):
        m = OccupancyMap(data, 0.05, (-10.0, -10.0, 0.0), "office")
        s = PredictionSettings(min_obstacle_area=area)
        p = predict(model, m, s, seed)
        return prediction_heat(p, s, 0.5, 0.25).ravel(), p

    def rho(a: np.ndarray, b: np.ndarray) -> float:
        return float(spearmanr(a, b).statistic)

    clean, p0 = heat(fine, 0.0)
    seeds = rho(clean, heat(fine, 0.0, 1)[0])
    print(f"clean: {p0.valid}/{p0.attempts} accepted ({100 * p0.valid / p0.attempts:.1f} %), "
          f"{len(p0.trajectories)} samples; heat map, seed 0 against seed 1: rho {seeds:.3f}")
    print("\n| specks (share of free cells) | min_obstacle_area (m^2) | accepted | samples | specks read as free | "
          "rho with the clean map |\n|---|---|---|---|---|---|")
    for rate in args.rates:
        data = fine.copy()
        data[(data == 0) & (np.random.default_rng(5).random(data.shape) < rate)] = 100
        for area in (0.0, args.area):
            h, p = heat(data, area)
            print(f"| {rate:g} | {area:g} | {p.valid}/{p.attempts} ({100 * p.valid / p.attempts:.1f} %) | "
                  f"{len(p.trajectories)} | {p.n_specks} | {rho(clean, h):.3f} |")
    print()
    real = sorted((SHARED / "maps").glob("*.yaml")) + sorted((SHARED / "datasets/realtracks-dev").glob("*/map.yaml"))
    for path in real:
        m = read_map_server_yaml(path)
        print(f"{path.relative_to(SHARED)}: {without_specks(m, args.area)[1]} specks under {args.area:g} m^2")


if __name__ == "__main__":
    main()
