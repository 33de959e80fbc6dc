"""What the completion set's design costs: independent draws, + walk_on, + the Sobol net (the default).

One observed window of 8 points of every 10th ETH reference-half person (100 of them; a synthetic
hall without ``../shared``), each completed alone with the shipped default model, the three
variants interleaved in the same process; p50/p95 and the ratio to the first (the baseline).

    python bench/bench_completion_variants.py [--tracks 100] [--rounds 2]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
ETH = ROOT.parent / "shared/datasets/realtracks-dev/eth"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    import torch

    import octnet_core.completion as C
    from octnet_core.completion import CompletionSettings, MapFrame, Observation, complete
    from octnet_core.completion_eval import track_cases
    from octnet_core.maps import OccupancyMap, read_map
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = load_model(default_model_path())
    if ETH.exists():
        m = read_map(ETH / "map.yaml")
        obs = track_cases(read_tracks(ETH / "tracks.csv", "reference"), stride=10).observations[:args.tracks]
    else:  # a 30 x 12 m hall with a corridor along y = 6 m, people walking along it
        data = np.full((120, 300), 100, np.int8)
        data[40:80, 5:295] = 0
        m = OccupancyMap(data, 0.1)
        t = 0.4 * np.arange(8)
        obs = [Observation(t, np.stack([2.0 + 0.2 * i + 1.2 * t, np.full(8, 6.0)], 1)) for i in range(args.tracks)]
    frame = MapFrame.build(m)
    complete(model, frame, obs[:5], seed=0)  # warm up
    variants = (("independent draws, no walk_on", False, False), ("independent draws + walk_on", False, True),
                ("Sobol net + walk_on (default)", True, True))
    times: dict[str, list[float]] = {}
    try:
        for _ in range(args.rounds):
            for name, qmc, walk in variants:
                C.QMC = qmc
                s = CompletionSettings(walk_on=walk)
                for o in obs:
                    t0 = time.perf_counter()
                    complete(model, frame, [o], s, seed=0)
                    times.setdefault(name, []).append(time.perf_counter() - t0)
    finally:
        C.QMC = True
    base = np.median(times[variants[0][0]])
    print(f"{len(obs)} tracks x {args.rounds} rounds, one at a time, K = 20, one torch thread:")
    for name, v in times.items():
        print(f"  {name:32s} p50 {1000 * np.median(v):6.2f} ms   p95 {1000 * np.percentile(v, 95):6.2f} ms   "
              f"ratio to baseline {np.median(v) / base:.3f}")


if __name__ == "__main__":
    main()
