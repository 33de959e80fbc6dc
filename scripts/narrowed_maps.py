"""Occ-Traj120 maps with narrower corridors: a stress test for the benchmark's tails (issue 10).

No validation map has corridors one to three cells wide (the truth's median clearance is at
least 2.8 cells on every one), so the narrow-corridor tail the issue names cannot be shown on
them as they are. This writes a copy of the given maps with every wall thickened by ``--cells``
cells on each side (4-neighbour dilation of the blocked cells: a 5-cell corridor becomes 3 cells
wide, a 3-cell door 1), keeping the true trajectories that stay in free space (each checked every
quarter cell along its polyline) and the maps that keep at least ``--min-trajectories`` of them.
The output is an Occ-Traj120-style folder for ``octnet evaluate --dataset``, plus ``ids.txt``.

    python scripts/narrowed_maps.py --dataset ../shared/datasets/occtraj120 \
        --ids config/splits/occtraj120_val.txt --out runs/narrowed [--cells 1]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def free_along(blocked: np.ndarray, t: np.ndarray, step: float = 0.25) -> bool:
    """Whether the polyline ``t`` ``(T, 2)`` cells (x along columns) stays on free cells of ``blocked``."""
    seg = np.diff(t, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / step)).astype(int)
    pts = np.concatenate([t[i] + seg[i] * (np.arange(n[i]) / n[i])[:, None] for i in range(len(seg))] + [t[-1:]])
    g = np.floor(pts).astype(int)
    h, w = blocked.shape
    inside = (g[:, 0] >= 0) & (g[:, 0] < w) & (g[:, 1] >= 0) & (g[:, 1] < h)
    return bool(inside.all() and not blocked[g[:, 1], g[:, 0]].any())


def main() -> None:
    from octnet_core.datasets import Environment, load_environments, read_ids, write_environment
    from octnet_core.maps import OccupancyMap

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--ids", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cells", type=int, default=1, help="cells added to every wall on each side")
    ap.add_argument("--min-trajectories", type=int, default=10)
    args = ap.parse_args()
    out = Path(args.out)
    kept_ids, lines = [], []
    for env in load_environments(args.dataset, read_ids(args.ids)):
        blocked = env.map.blocked()
        thick = ndimage.binary_dilation(blocked, ndimage.generate_binary_structure(2, 1), iterations=args.cells)
        trajs = [t for t in env.trajectories if free_along(thick, t)]
        lines.append(f"{env.id}: {len(trajs)}/{len(env.trajectories)} trajectories kept, "
                     f"free cells {int((~blocked).sum())} -> {int((~thick).sum())}")
        if len(trajs) < args.min_trajectories:
            continue
        m = OccupancyMap(np.where(thick, 100, 0).astype(np.int8), env.map.resolution, name=env.id)
        write_environment(Environment(m, trajs), out)
        kept_ids.append(env.id)
    (out / "ids.txt").write_text("\n".join(kept_ids) + "\n")
    print("\n".join(lines))
    print(f"{len(kept_ids)} maps written to {out} (ids in {out / 'ids.txt'})")


if __name__ == "__main__":
    main()
