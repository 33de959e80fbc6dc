"""What the node's heat map costs on the 2000 x 2000 bench map, and its cells crossed against ``np.unique``.

One prediction of the shipped default model on ``bench_ros``'s 2000 x 2000 corridors (0.05 m; about
9,000 samples), then, min / median milliseconds of ``--repeats``:

- ``crossed_cells``, each sample's cells once, as shipped (a sort, then the first of each run of
  equal keys) against a baseline in the same process, the same keys through ``np.unique`` (what it
  did before 2026-12-25: numpy 2.4's ``np.unique`` of integers uses a hash table, much slower than
  a sort on millions of keys); the two give the same cells, checked here;
- the whole heat map as the node publishes it (``prediction_grid`` at the node's
  ``heatmap_resolution`` 0.25 m), and at the map's own 0.05 m cells.

    python bench/bench_heat.py [--repeats 5]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def unique_cells(m, polylines):
    """Return the baseline: :func:`~octnet_core.heatmap.crossed_cells`'s keys through ``np.unique``."""
    h, w = m.shape
    lens = np.array([len(p) for p in polylines])
    keep = np.flatnonzero(lens)
    g = m.world_to_grid(np.concatenate([polylines[i] for i in keep]))
    pid = np.repeat(keep, lens[keep])
    seg = g[1:] - g[:-1]
    inner = pid[1:] == pid[:-1]
    n = np.where(inner, np.maximum(1, np.ceil(2 * np.linalg.norm(seg, axis=1))).astype(np.int64), 0)
    start = np.repeat(np.arange(len(seg)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(np.maximum(n, 1), n)
    pts = np.concatenate([g[start] + seg[start] * frac[:, None], g])
    own = np.concatenate([pid[start], pid])
    c, r = np.floor(pts[:, 0]).astype(np.int64), np.floor(pts[:, 1]).astype(np.int64)
    ok = (c >= 0) & (c < w) & (r >= 0) & (r < h)
    keys = np.unique(own[ok] * (h * w) + r[ok] * w + c[ok])
    return keys // (h * w), keys % (h * w)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    from bench_map_cleaning import timed
    from bench_ros import corridors
    from octnet_core.heatmap import crossed_cells
    from octnet_core.methods import load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_grid

    s = PredictionSettings()
    model = load_model(ROOT / "octnet_core/data/models/octnet-normal.json")
    p = predict(model, corridors(2000, 0.05), s, seed=0)
    lines = [np.asarray(t, float) for t in p.trajectories]
    print(f"2000 x 2000 corridors at 0.05 m: {len(lines)} samples, {sum(len(t) for t in lines)} points")
    new, old = crossed_cells(p.map, lines), unique_cells(p.map, lines)
    same = all(np.array_equal(a, b) for a, b in zip(new, old))
    print(f"  cells crossed: {len(new[0])} (sample, cell) pairs, the same as np.unique's: {same}")
    t_new = timed(lambda: crossed_cells(p.map, lines), args.repeats)
    t_old = timed(lambda: unique_cells(p.map, lines), args.repeats)
    print(f"  crossed_cells (sort):        {t_new[0]:7.0f} / {t_new[1]:7.0f} ms min / median")
    print(f"  baseline (np.unique):        {t_old[0]:7.0f} / {t_old[1]:7.0f} ms   ratio {t_new[1] / t_old[1]:.2f}x")
    for res in (0.25, 0.0):
        t = timed(lambda: prediction_grid(p, s, res), args.repeats)
        print(f"  heat map at {res or p.map.resolution:g} m:            {t[0]:7.0f} / {t[1]:7.0f} ms")
    if not same:
        raise SystemExit("the cells differ from np.unique's")


if __name__ == "__main__":
    main()
