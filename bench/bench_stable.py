"""What ``stable_windows`` (the default) costs a first map: a prediction and its heat map, with and without it.

The shipped default model on ``bench_ros``'s 2000 x 2000 corridors (0.05 m), the node's defaults
but for ``stable_windows``, no window cache (a first map), the heat map at the node's 0.25 m;
the two alternated ``--repeats`` times (seeds 0, 1, ...), after one warm-up prediction. Prints
each run's seconds, windows and samples, and the ratio of the medians.

    python bench/bench_stable.py [--repeats 3]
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
sys.path.insert(0, str(ROOT / "bench"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from bench_ros import corridors
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_grid

    m = corridors(2000, 0.05)
    model = load_model(default_model_path())
    predict(model, m, PredictionSettings(), seed=0)  # warm-up
    seconds: dict[bool, list[float]] = {False: [], True: []}
    for i in range(args.repeats):
        for stable in (False, True):
            s = dataclasses.replace(PredictionSettings(), stable_windows=stable)
            t = time.perf_counter()
            p = predict(model, m, s, seed=i)
            prediction_grid(p, s, 0.25)
            seconds[stable].append(time.perf_counter() - t)
            print(f"stable_windows {str(stable).lower():5}: {seconds[stable][-1]:5.2f} s, {p.n_windows} windows, "
                  f"{len(p.trajectories)} samples", flush=True)
    off, on = float(np.median(seconds[False])), float(np.median(seconds[True]))
    print(f"median {off:.2f} s without stable_windows, {on:.2f} s with it (the default): ratio {on / off:.2f}x")


if __name__ == "__main__":
    main()
