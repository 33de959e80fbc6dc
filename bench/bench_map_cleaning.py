"""What reading a map's specks and holes as free costs (``min_obstacle_area``, ``unknown_hole_area``).

The node runs both passes (``prediction.predicted_map``) on every map, twice: for the prediction and
for the completions' map. On 2000 x 2000 maps (``bench_ros``'s corridors: no unknown cell; the
SLAM corridors of ``bench_symmetry``: unknown behind the walls), each also with one-cell holes of
unknown or occupied specks at 1 free cell in 1,000, and the 5000 x 5000 SLAM corridors (the
largest map the node takes), this prints each pass's min / median milliseconds of ``--repeats``,
and the ratio to a baseline in the same process: one Euclidean distance transform of the map's
free space (what one clearance grid of the heat map costs).

    python bench/bench_map_cleaning.py [--repeats 5] [--no-large]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def timed(f, repeats: int) -> tuple[float, float]:
    """Min and median milliseconds of ``repeats`` calls of ``f``."""
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(1000 * (time.perf_counter() - t))
    return min(ts), float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-large", action="store_true", help="skip the 5000 x 5000 map")
    args = ap.parse_args()
    from scipy import ndimage

    from bench_ros import corridors
    from bench_symmetry import slam_corridors
    from octnet_core.maps import OccupancyMap, without_specks, without_unknown_holes
    from octnet_core.prediction import PredictionSettings

    s = PredictionSettings()

    def dotted(m, value):
        d = m.data.copy()
        free = np.flatnonzero(d.ravel() == 0)
        d.ravel()[np.random.default_rng(0).choice(free, len(free) // 1000, replace=False)] = value
        return OccupancyMap(d, m.resolution, m.origin, m.name)

    maps = [("corridors 2000 x 2000", corridors(2000, 0.05)), ("SLAM corridors 2000 x 2000", slam_corridors(2000))]
    maps += [(f"{name}, holes 1 in 1,000", dotted(m, -1)) for name, m in maps[:2]]
    maps += [(f"{name}, specks 1 in 1,000", dotted(m, 100)) for name, m in maps[:2]]
    if not args.no_large:
        maps.append(("SLAM corridors 5000 x 5000", slam_corridors(5000)))
    print(f"min / median ms of {args.repeats}; ratio of the medians to one distance transform of the free space\n")
    print("| map | distance transform (baseline) | specks pass | holes pass | both / baseline |")
    print("|---|---|---|---|---|")
    for name, m in maps:
        base = timed(lambda: ndimage.distance_transform_edt(m.data == 0), args.repeats)
        specks = timed(lambda: without_specks(m, s.min_obstacle_area, s.occupied_threshold), args.repeats)
        holes = timed(lambda: without_unknown_holes(m, s.unknown_hole_area, s.occupied_threshold), args.repeats)
        n_specks = without_specks(m, s.min_obstacle_area)[1]
        n_holes = without_unknown_holes(m, s.unknown_hole_area)[1]
        print(f"| {name} | {base[0]:.0f} / {base[1]:.0f} | {specks[0]:.0f} / {specks[1]:.0f} ({n_specks}) | "
              f"{holes[0]:.0f} / {holes[1]:.0f} ({n_holes}) | {(specks[1] + holes[1]) / base[1]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
