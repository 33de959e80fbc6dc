"""Reconstruction error of the RBF embedding on an Occ-Traj120 folder, over a grid of settings.

For each (M, l_b, lambda): fit every trajectory, evaluate the reconstruction at ``--points`` tau,
and report the mean and 95th percentile Hausdorff distance (cells) to the raw waypoints. The last
row, 'floor', compares each trajectory's own linear resampling at the same points with its raw
waypoints: the error any dense curve pays against sparse waypoints.

    python bench/embedding_error.py --dataset ../shared/datasets/occtraj120 [--ids FILE]
"""
from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from octnet_core.datasets import list_ids, load_environments, read_ids  # noqa: E402
from octnet_core.embedding import RBFEmbedding, resample  # noqa: E402
from octnet_core.metrics import paired_hausdorff  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--ids", help="id list (default: every map)")
    ap.add_argument("--points", type=int, default=50, help="evaluation points per reconstruction")
    ap.add_argument("--max-trajectories", type=int, default=20000, help="random subset size")
    args = ap.parse_args()
    ids = read_ids(args.ids) if args.ids else list_ids(args.dataset)
    trajs = [t for e in load_environments(args.dataset, ids) for t in e.trajectories]
    rng = np.random.default_rng(0)
    if len(trajs) > args.max_trajectories:
        trajs = [trajs[i] for i in rng.choice(len(trajs), args.max_trajectories, replace=False)]
    print(f"{len(trajs)} trajectories from {len(ids)} maps; Hausdorff (cells) to the raw waypoints\n")
    print("| M | l_b (x s^2) | lambda | mean | p95 |\n|---|---|---|---|---|")
    for m, lbf, lam in itertools.product((10, 15, 20, 25, 30), (0.5, 1.0, 2.0), (1e-4, 1e-3, 1e-2)):
        emb = RBFEmbedding(m, lbf * (1.0 / (m - 3)) ** 2, lam)
        rec = emb.evaluate(emb.fit(trajs), args.points)
        h = paired_hausdorff(list(rec), trajs)
        print(f"| {m} | {lbf} | {lam:g} | {h.mean():.3f} | {np.percentile(h, 95):.3f} |")
    h = paired_hausdorff(list(resample(trajs, args.points)), trajs)
    print(f"| floor (linear resampling) | | | {h.mean():.3f} | {np.percentile(h, 95):.3f} |")


if __name__ == "__main__":
    main()
