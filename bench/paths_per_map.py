"""Paths with the node's default parameters on every shared real map, and on the free-exterior mall.

For each map: the cell size and windows used, valid samples, routes, published paths (at most
max_paths), the longest route and the prediction's milliseconds (in-process, one torch thread).

    python bench/paths_per_map.py [--model MODEL]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    args = ap.parse_args()
    import torch

    from octnet_core.maps import read_map
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.synthetic import mall_map
    from octnet_core.tracks import path_length

    torch.set_num_threads(1)
    model = load_model(args.model or default_model_path())
    maps = [(p.parent.name, read_map(p)) for p in sorted((SHARED / "datasets/realtracks-dev").glob("*/map.yaml"))]
    maps += [(p.stem, read_map(p)) for p in sorted((SHARED / "maps").glob("*.yaml"))]
    maps.append(("mall (synthetic, free exterior)", mall_map()))
    print(f"model {args.model or default_model_path()}\n")
    print("| map | size (cells) | free area (m^2) | cell (m) | windows | samples | routes | paths | longest route (m) "
          "| ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, m in maps:
        free = float((m.data == 0).sum()) * m.resolution ** 2
        try:
            p = predict(model, m, PredictionSettings(), seed=0)
        except Exception as e:  # noqa: BLE001 - a bench reports every map, whatever happens on one
            print(f"| {name} | {m.shape[1]}x{m.shape[0]} | {free:.0f} | | | | | 0 ({e}) | | |")
            continue
        longest = max((path_length(q) for q in p.paths), default=0.0)
        print(f"| {name} | {m.shape[1]}x{m.shape[0]} | {free:.0f} | {p.cell_size:g} | {p.n_windows} | "
              f"{len(p.trajectories)} | {p.n_routes} | {len(p.paths)} | {longest:.1f} | {p.ms:.0f} |", flush=True)


if __name__ == "__main__":
    main()
