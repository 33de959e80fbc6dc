"""Two artefacts of how the real scenes were made: heads for feet, and the camera's edge (RESULTS: "the heads").

UCY's annotators clicked on people's heads (``../shared/datasets/realtracks-dev/README.md``,
"Things to know"), and the homography puts every clicked point on the ground: a head seen from
a camera across the street lands beyond the feet, away from the camera. In the Zara scenes'
map frame the camera looks towards +y (the shop façade), so the points stand up to a metre or
more into the façade. And a scene's unknown cells are the camera's view ending, where tracks
begin and end (ETH's annotators avoided people at the border).

- ``depth``: for each scene and half, the share of track points on occupied cells and how deep
  (metres to the nearest cell that is not occupied) those points stand.
- ``shift SCENE DY OUT``: write SCENE's tracks CSV with every point moved DY metres towards
  -y (towards the Zara camera, feet under heads), for ``octnet evaluate-tracks --tracks OUT``.
  A sensitivity check of the evaluation, not a correction: the offset depends on each person's
  distance to the camera, which the scenes do not record.
- ``edges``: the share of free cells inside the tracked area that the reference half walked,
  by distance to the nearest occupied cell and, apart, to the nearest unknown cell.

    python scripts/scene_artifacts.py depth
    python scripts/scene_artifacts.py shift zara02 0.5 runs/i42/shift/zara02_0.5.csv
    python scripts/scene_artifacts.py edges
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"


def depth() -> None:
    from scipy import ndimage

    from octnet_core.maps import DEFAULT_OCCUPIED_THRESHOLD, read_map_server_yaml
    from octnet_core.tracks import read_tracks

    print("| scene | half | points | on occupied cells | their depth p50 / p90 / max (m) |\n|---|---|---|---|---|")
    for scene in ("eth", "hotel", "zara01", "zara02"):
        m = read_map_server_yaml(SCENES / scene / "map.yaml")
        occupied = m.data >= DEFAULT_OCCUPIED_THRESHOLD
        inside = ndimage.distance_transform_edt(occupied) * m.resolution  # (H, W) metres; 0 off the walls
        for half in ("reference", "test"):
            pts = np.concatenate([t.xy for t in read_tracks(SCENES / scene / "tracks.csv", half)])  # (N, 2) m
            col, row = np.floor(m.world_to_grid(pts)).astype(int).T
            on_map = (row >= 0) & (col >= 0) & (row < m.shape[0]) & (col < m.shape[1])
            d = inside[row[on_map], col[on_map]]
            deep = d[d > 0]
            q = " / ".join(f"{v:.2f}" for v in (np.percentile(deep, [50, 90]).tolist() + [deep.max()])) \
                if len(deep) else "-"
            print(f"| {scene} | {half} | {len(pts)} | {100 * len(deep) / len(pts):.1f} % | {q} |")


def edges() -> None:
    from scipy import ndimage

    from octnet_core.heatmap import visits
    from octnet_core.maps import DEFAULT_OCCUPIED_THRESHOLD, read_map_server_yaml
    from octnet_core.track_eval import hull_mask
    from octnet_core.tracks import read_tracks

    bins = [0, 0.5, 1, 1.5, 2, 3, 4, 6, 8]  # metres
    head = " | ".join(f"{a:g}-{b:g}" for a, b in zip(bins[:-1], bins[1:]))
    print(f"| scene | to the nearest | {head} m |\n|---|---|" + "---|" * (len(bins) - 1))
    for scene in ("eth", "hotel", "zara01", "zara02"):
        m = read_map_server_yaml(SCENES / scene / "map.yaml")
        held = [t.xy for t in read_tracks(SCENES / scene / "tracks.csv", "reference")]
        free = ~m.blocked(DEFAULT_OCCUPIED_THRESHOLD)
        walked = (visits(m, held) > 0) & free
        inside = hull_mask(m, np.concatenate(held)) & free
        for name, cells in (("occupied", m.occupied(DEFAULT_OCCUPIED_THRESHOLD)), ("unknown", m.data < 0)):
            d = ndimage.distance_transform_edt(~cells) * m.resolution  # (H, W) metres to the nearest such cell
            row = []
            for a, b in zip(bins[:-1], bins[1:]):
                sel = inside & (d >= a) & (d < b)
                area = sel.sum() * m.resolution ** 2
                row.append(f"{walked[sel].mean():.2f} ({area:.0f})" if area >= 0.5 else "-")
            print(f"| {scene} | {name} cell | " + " | ".join(row) + " |")


def shift(scene: str, dy: float, out: Path) -> None:
    src = SCENES / scene / "tracks.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(src, newline="") as f, open(out, "w", newline="") as g:
        rows = csv.DictReader(f)
        w = csv.DictWriter(g, rows.fieldnames)
        w.writeheader()
        for row in rows:
            row["y"] = f"{float(row['y']) - dy:.4f}"
            w.writerow(row)
    print(f"wrote {out}: {src} with y - {dy:g} m")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    sub.add_parser("depth", help="share and depth of track points on occupied cells")
    sub.add_parser("edges", help="walked share of the tracked area by distance to occupied and to unknown cells")
    s = sub.add_parser("shift", help="write a scene's tracks moved towards -y")
    s.add_argument("scene")
    s.add_argument("dy", type=float, help="metres")
    s.add_argument("out", type=Path)
    args = ap.parse_args()
    if args.what == "depth":
        depth()
    elif args.what == "edges":
        edges()
    else:
        shift(args.scene, args.dy, args.out)


if __name__ == "__main__":
    main()
