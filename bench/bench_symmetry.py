"""What the symmetry search and the symmetry average cost: `predict` with neither (baseline), either one.

Both encode each window in its 8 symmetries against the model's references, so the features cost
about 8 times as much; the average also runs the network on all 8 versions and draws from 8 x Q
components. This prints, per map, the prediction's p50 milliseconds with neither (search off,
``symmetry_average`` 0), with the search alone, with the average over the windows as blocked
(``unknown_as_open`` false), with the average over both readings of unknown cells (16 versions
where a window has unknown cells) and with that and paths cut where they run on into unknown
space (``cut_at_unknown``, the node's default; off in the other columns), and the ratios to the
baseline, with the node's other default settings and one torch thread.

    python bench/bench_symmetry.py [--model MODEL] [--repeats 3]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared"


def slam_corridors(n: int, res: float = 0.05):
    """``n`` x ``n`` cells of 2 m corridors every 6 m, walls 0.3 m thick and unknown behind them (a SLAM map)."""
    from scipy import ndimage

    from octnet_core.maps import OccupancyMap

    data = np.full((n, n), 100, np.int8)
    step, width = int(6 / res), int(2 / res)
    for k in range(step // 2, n, step):
        data[k:k + width, :] = 0
        data[:, k:k + width] = 0
    data[ndimage.distance_transform_edt(data != 0) * res > 0.3] = -1
    return OccupancyMap(data, res, (0.0, 0.0, 0.0), "slam")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import torch

    from octnet_core.maps import read_map
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.synthetic import mall_map

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    base = model.config
    maps = [("example_office (40x40 cells)", read_map(ROOT / "octnet_core/data/example_office.yaml"))]
    eth = SHARED / "datasets/realtracks-dev/eth/map.yaml"
    if eth.exists():
        maps.append(("eth", read_map(eth)))
    maps.append(("mall (synthetic, 2800x1200 cells)", mall_map()))
    maps.append(("corridors as SLAM sees them (1000x1000 cells, unknown behind 0.3 m walls)", slam_corridors(1000)))
    predict(model, maps[0][1], PredictionSettings(), seed=0)  # warm-up: reference features, torch
    print(f"model {args.model or default_model_path()}, {args.repeats} repeats, p50 of predict (ms)\n")
    print("| map | windows | neither (baseline) | search | ratio | average, unknown as wall | ratio | "
          "average, both readings | ratio | both readings, cut at unknown (default) | ratio |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")
    variants = {"neither": (False, 0.0, False, False), "search": (True, 0.0, False, False),
                "average": (False, 1.0, False, False), "both": (False, 1.0, True, False),
                "default": (False, 1.0, True, True)}
    for name, m in maps:
        ms = {}
        for key, (search, average, both, cut) in variants.items():
            model.config = dataclasses.replace(base, symmetry_search=search)
            times = []
            for r in range(args.repeats):
                t = time.perf_counter()
                p = predict(model, m, PredictionSettings(symmetry_average=average, unknown_as_open=both,
                                                         cut_at_unknown=cut), seed=r)
                times.append(1e3 * (time.perf_counter() - t))
            ms[key] = float(np.median(times))
        cells = " | ".join(f"{ms[k]:.0f} | {ms[k] / ms['neither']:.2f}"
                           for k in ("search", "average", "both", "default"))
        print(f"| {name} | {p.n_windows} | {ms['neither']:.0f} | {cells} |", flush=True)
    model.config = base


if __name__ == "__main__":
    main()
