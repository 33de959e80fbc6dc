"""What the symmetry search costs: `predict` with it off (the baseline) and on, in this process.

The search encodes each window in its 8 symmetries against the model's references, so the
features cost about 8 times as much; this prints, per map, the prediction's p50 milliseconds with
the search off and on, and the ratio, with the node's default settings and one torch thread.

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
    predict(model, maps[0][1], PredictionSettings(), seed=0)  # warm-up: reference features, torch
    print(f"model {args.model or default_model_path()}, {args.repeats} repeats, p50 of predict (ms)\n")
    print("| map | windows | search off (baseline) | search on | ratio |\n|---|---|---|---|---|")
    for name, m in maps:
        ms = {}
        for on in (False, True):
            model.config = dataclasses.replace(base, symmetry_search=on)
            times = []
            for r in range(args.repeats):
                t = time.perf_counter()
                p = predict(model, m, PredictionSettings(), seed=r)
                times.append(1e3 * (time.perf_counter() - t))
            ms[on] = float(np.median(times))
        print(f"| {name} | {p.n_windows} | {ms[False]:.0f} | {ms[True]:.0f} | {ms[True] / ms[False]:.2f} |", flush=True)
    model.config = base


if __name__ == "__main__":
    main()
