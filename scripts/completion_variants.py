"""Completion variants on the reference halves (how the completion defaults were chosen).

Leave-one-site-out as scripts/people.sh, but on each scene's *reference* half (not the test
people), every ``--stride``-th case: minADE / minFDE of ``octnet_core.completion.complete`` with
the settings given, beside constant velocity and its noisy version (noise fitted on the other
sites). ``align=0`` uses the shared tau grid instead of the per-component alignment,
``top=N`` conditions only the N most probable components.

Usage: python scripts/completion_variants.py [--stride 5] [--models runs/i11/models] [align=1] [top=64]
       [inside_margin=0] [max_tolerance=1] [kinematic_share=0.9] [heading_sd=0.25]
       [...any CompletionSettings field=value]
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
R = ROOT.parent / "shared/datasets/realtracks-dev"
MODEL = {"eth": "without_eth", "hotel": "without_hotel", "zara01": "without_zara", "zara02": "without_zara"}


def main() -> None:
    import octnet_core.completion as C
    from octnet_core.completion import CompletionSettings, MapFrame, complete
    from octnet_core.completion_eval import (at_times, constant_velocity, fit_velocity_noise, min_ade_fde,
                                             noisy_velocity, track_cases)
    from octnet_core.maps import read_map
    from octnet_core.methods import load_model
    from octnet_core.tracks import read_tracks

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--models", default="runs/i11/models")
    ap.add_argument("--scenes", default="eth,hotel,zara01,zara02")
    ap.add_argument("--seed", type=int, default=0, help="the completions' seed")
    ap.add_argument("settings", nargs="*")
    args = ap.parse_args()
    kw = dict(a.split("=", 1) for a in args.settings)
    C.ALIGN = kw.pop("align", "1") == "1"
    C.TOP_COMPONENTS = int(kw.pop("top", str(C.TOP_COMPONENTS)))
    C.INSIDE_MARGIN = float(kw.pop("inside_margin", str(C.INSIDE_MARGIN)))
    C.MAX_TOLERANCE = float(kw.pop("max_tolerance", str(C.MAX_TOLERANCE)))
    C.QMC = kw.pop("qmc", "1") == "1"
    types = {f.name: f.type for f in dataclasses.fields(CompletionSettings)}
    def value(k: str, v: str):
        if types[k] in (bool, "bool"):
            return v.lower() in ("1", "true", "on")
        return int(v) if types[k] in (int, "int") else float(v)

    s = CompletionSettings(**{k: value(k, v) for k, v in kw.items()})
    print(f"align {C.ALIGN}, top {C.TOP_COMPONENTS}, inside margin {C.INSIDE_MARGIN}, max tolerance "
          f"{C.MAX_TOLERANCE}, {s}")
    for sc in args.scenes.split(","):
        m = read_map(R / sc / "map.yaml")
        cases = track_cases(read_tracks(R / sc / "tracks.csv", "reference"), stride=args.stride)
        others = [o for o in MODEL if o != sc and not (sc.startswith("zara") and o.startswith("zara"))]
        noise = fit_velocity_noise(track_cases([t for o in others for t in read_tracks(R / o / "tracks.csv")]))
        model = load_model(Path(args.models) / MODEL[sc])
        frame = MapFrame.build(m)
        t0 = time.perf_counter()
        done = complete(model, frame, cases.observations, s, seed=args.seed)
        ms = 1000 * (time.perf_counter() - t0) / len(done)
        k = s.conditioned_per_track
        pred = np.stack([np.resize(at_times(c.paths, c.times, ft), (k, len(ft), 2))
                         for c, ft in zip(done, cases.future_t)])
        rows = {"completions": pred, "cv": constant_velocity(cases), "cv+noise": noisy_velocity(cases, *noise)}
        figs = " ".join(f"{n} {a.mean():.3f}/{b.mean():.3f}" for n, (a, b) in
                        ((n, min_ade_fde(p, cases.future)) for n, p in rows.items()))
        print(f"{sc}: {len(done)} cases, {ms:.1f} ms each, {figs}, cut {np.mean([c.cut.mean() for c in done]):.3f}")


if __name__ == "__main__":
    main()
