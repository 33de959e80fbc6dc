"""What nudging candidates off the walls costs: `predict` as drawn (baseline, ``refine_steps`` 0) against the default.

The nudge (``octnet_core/refine.py``) reads every candidate at a few points, then the ones in free
space at 32 points for 5 steps. This prints, per map, the prediction's p50 milliseconds with the
candidates as drawn and with the node's default nudge, runs of the two alternating, and the
ratio, with the node's other default settings and one torch thread; and how many candidates were
drawn and kept, so a change in acceptance shows.

    python bench/bench_refine.py [--model MODEL] [--repeats 3]
"""
from __future__ import annotations

import argparse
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

    from bench_ros import corridors
    from octnet_core.maps import read_map
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    maps = [("example_office (40x40 cells)", read_map(ROOT / "octnet_core/data/example_office.yaml"))]
    eth = SHARED / "datasets/realtracks-dev/eth/map.yaml"
    if eth.exists():
        maps.append(("eth (497x644 cells)", read_map(eth)))
    maps.append(("corridors (2000x2000 cells, bench_ros)", corridors(2000, 0.05)))
    variants = [("as drawn", PredictionSettings(refine_steps=0)), ("nudged (default)", PredictionSettings())]
    print("| map | as drawn, ms p50 | nudged (default), ms p50 | ratio | drawn / kept, as drawn "
          "| drawn / kept, nudged |")
    print("|---|---|---|---|---|---|")
    for name, m in maps:
        ms = {v: [] for v, _ in variants}
        counts = {}
        predict(model, m, variants[0][1], 0)  # warm up
        for rep in range(args.repeats):
            for v, s in variants:  # alternating, so drift of a shared machine hits both alike
                t = time.perf_counter()
                p = predict(model, m, s, rep)
                ms[v].append(1000 * (time.perf_counter() - t))
                counts[v] = (p.attempts, p.valid)
        a, b = (float(np.median(ms[v])) for v, _ in variants)
        (da, ka), (db, kb) = (counts[v] for v, _ in variants)
        print(f"| {name} | {a:.0f} | {b:.0f} | {b / a:.2f} | {da} / {ka} | {db} / {kb} |", flush=True)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "bench"))
    main()
