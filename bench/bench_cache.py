"""What the window cache saves on a SLAM node's map updates: ``stable_windows`` with the cache, against without it.

A SLAM node republishes its map every few seconds, each time a little changed. Two sequences of
updates, each map predicted (the node's defaults, ``stable_windows`` among them, seed 0) with its heat map
at the node's 0.25 m, in one process:

- ``boxes``: ``bench_ros``'s 2000 x 2000 corridors (0.05 m), then ``--updates`` maps each with one
  more 1 m box of wall at a random free place (an obstacle seen);
- ``growth``: the synthetic mall (140 x 60 m, free exterior) with 2 m of unknown all round, seen
  first up to 50 % of its width, then ``--updates`` maps each seeing 10 % more (the map growing
  to the right, its origin where it was, as slam_toolbox grows a map);
- ``turned growth``: the same mall mapped at 30 degrees to its walls (a SLAM map's frame is where
  the robot started), seen first up to 50 % of the turned grid's width, then 10 % more each time:
  the wall angle estimate moves with every update (the cache holds the last one while it is near).

Each update is predicted with the cache the sequence has built and, alternated with it, fresh
(no cache): seconds, windows drawn of all, and the total variation between the two heat maps
(normalised; 0: the same; on the turned mall the fresh prediction turns the map by its own angle
estimate, not the one the cache holds, so the two differ as two grids of the map do), and how
many of the published paths are the last map's again. Then the medians and their ratio.

    python bench/bench_cache.py [--updates 4]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def boxes(updates: int):
    """Yield the corridors, then each time one more 1 m box at a random free place."""
    from bench_ros import corridors
    from octnet_core.maps import OccupancyMap

    m = corridors(2000, 0.05)
    rng = np.random.default_rng(0)
    yield m
    data = m.data.copy()
    free = np.argwhere(data == 0)
    for _ in range(updates):
        r, c = free[rng.integers(len(free))]
        data[r:r + 20, c:c + 20] = 100
        yield OccupancyMap(data.copy(), m.resolution, m.origin, m.name)


PAD = 40  # cells of unknown all round the mall: 2 m


def _seen_mall():
    """Return the whole mall with 2 m of unknown all round (the map a SLAM node ends with)."""
    from octnet_core.maps import OccupancyMap
    from octnet_core.synthetic import mall_map

    mall = mall_map()
    return OccupancyMap(np.pad(mall.data, PAD, constant_values=-1), mall.resolution,
                        (mall.origin[0] - PAD * mall.resolution, mall.origin[1] - PAD * mall.resolution, 0.0), "mall")


def growth(updates: int):
    """Yield the mall with 2 m of unknown all round, seen up to 50 %, 60 %, ... of its width."""
    from octnet_core.maps import OccupancyMap

    full = _seen_mall()
    width = full.shape[1] - 2 * PAD  # the mall's own
    for i in range(updates + 1):
        seen = PAD + int(round(width * min(1.0, 0.5 + 0.1 * i)))
        part = full.data[:, :seen + PAD].copy()
        part[:, seen:] = -1
        yield OccupancyMap(part, full.resolution, full.origin, "mall")


def turned_growth(updates: int):
    """Yield the mall with 2 m of unknown all round, mapped at 30 degrees, seen up to 50 %, 60 %, ... of its grid."""
    from octnet_core.maps import OccupancyMap
    from octnet_core.orientation import aligned

    full = _seen_mall()  # the whole mall, turned once
    turned = aligned(full, math.radians(30))
    for i in range(updates + 1):
        data = turned.data.copy()
        data[:, int(round(turned.shape[1] * min(1.0, 0.5 + 0.1 * i))):] = -1
        yield OccupancyMap(data, full.resolution, (0.0, 0.0, 0.0), "mall at 30 degrees")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--updates", type=int, default=4)
    args = ap.parse_args()
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_grid
    from octnet_core.window_cache import WindowCache

    model = load_model(default_model_path())
    s = dataclasses.replace(PredictionSettings(), stable_windows=True)

    def run(m, cache):
        t = time.perf_counter()
        p = predict(model, m, s, seed=0, cache=cache)
        heat = prediction_grid(p, s, 0.25)[0].astype(float)
        return time.perf_counter() - t, p, heat

    run(next(boxes(0)), None)  # warm-up
    for name, maps in (("boxes", boxes(args.updates)), ("growth", growth(args.updates)),
                       ("turned growth", turned_growth(args.updates))):
        cache = WindowCache()
        timed = {True: [], False: []}
        last: set[bytes] = set()
        for i, m in enumerate(maps):
            sec, p, heat = run(m, cache)
            published = {np.round(x, 9).tobytes() for x in p.paths}
            again, last = len(published & last), published
            if i == 0:
                print(f"{name}: first map {m.shape[1]}x{m.shape[0]}: {sec:.2f} s, {p.n_windows} windows", flush=True)
                continue
            fresh_sec, _, fresh = run(m, None)
            timed[True].append(sec)
            timed[False].append(fresh_sec)
            known = (heat >= 0) & (fresh >= 0)
            a, b = heat[known], fresh[known]
            tv = 0.5 * float(np.abs(a / a.sum() - b / b.sum()).sum())
            print(f"{name} update {i}: {sec:.2f} s with the cache ({p.n_windows - p.n_cached} of {p.n_windows} "
                  f"windows drawn), {fresh_sec:.2f} s without; heat maps' total variation {tv:.4f}; "
                  f"{again} of {len(p.paths)} paths published again", flush=True)
        on, off = float(np.median(timed[True])), float(np.median(timed[False]))
        print(f"{name}: median {on:.2f} s with the cache, {off:.2f} s without: ratio {on / off:.2f}x", flush=True)


if __name__ == "__main__":
    main()
