"""Selection on the real scenes' reference halves: prediction settings against AUC inside the tracked area and recall.

The leave-one-site-out models of ``scripts/real_scenes.sh`` (``without_eth``, ``without_hotel``,
``without_zara`` for both zara scenes) predict with the node's defaults changed by each JSON
object of SETTINGS (``PredictionSettings`` fields); each prediction is scored against the scene's
*reference* half (``track_eval.score_prior``), so the test half stays out of every choice. The
first settings also print the clearance and random-shortest-path baselines.

    python scripts/reference_halves.py SCENE '[{}, {"body_radius": 0}]' [--models DIR | --model PATH] [--seed N]

``--model PATH`` scores one model on every scene instead (one that was trained on none of them).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"
MODEL = {"eth": "without_eth", "hotel": "without_hotel", "zara01": "without_zara", "zara02": "without_zara"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", choices=sorted(MODEL))
    ap.add_argument("settings", help="JSON list of objects of PredictionSettings fields")
    ap.add_argument("--models", default="runs/real_scenes", help="folder of scripts/real_scenes.sh's models")
    ap.add_argument("--model", help="one model for every scene (trained on none of them), instead of --models")
    ap.add_argument("--symmetry-search", choices=("on", "off"),
                    help="override the model's symmetry search (it decides only with --symmetry-average 0: the "
                         "settings average over the symmetries by default)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--symmetry-average", type=float,
                    help="the settings' symmetry_average where a settings object does not give it (power; 0: off)")
    ap.add_argument("--blurs", type=float, nargs="+", default=[0.5],
                    help="heat-map blurs (metres) to score the model's and the path baselines' AUC at")
    args = ap.parse_args()
    import torch

    from octnet_core.heatmap import heat_map
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.track_eval import Prior, baselines, score_prior, segment_length
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    m = read_map_server_yaml(SCENES / args.scene / "map.yaml")
    held = [t.xy for t in read_tracks(SCENES / args.scene / "tracks.csv", "reference")]
    model = load_model(args.model or Path(args.models) / MODEL[args.scene])
    if args.symmetry_search and hasattr(model.config, "symmetry_search"):
        model.config = dataclasses.replace(model.config, symmetry_search=args.symmetry_search == "on")
    for i, kw in enumerate(json.loads(args.settings)):
        t0 = time.perf_counter()
        given = {} if args.symmetry_average is None else {"symmetry_average": args.symmetry_average}
        settings = PredictionSettings(**{**given, **kw})
        p = predict(model, m, settings, args.seed)
        ms = 1000 * (time.perf_counter() - t0)
        length = segment_length(p.paths)
        for blur in args.blurs:
            heat = prediction_heat(p, settings, blur)
            r = score_prior(m, Prior("model", p.paths, heat), held, length)
            print(f"{args.scene} seed {args.seed} {json.dumps(kw)} blur {blur:g}: {len(p.trajectories)} samples, "
                  f"{p.n_routes} routes, segments {length:.1f} m, AUC tracked {r['auc_tracked']:.3f}, "
                  f"recall {r['recall_m']:.2f} m, precision {r['precision_m']:.2f} m ({ms:.0f} ms)", flush=True)
        if i == 0:
            for b in baselines(m, p.paths, None, args.seed)[1:]:
                for blur in args.blurs if b.heat is None else [None]:
                    heat = b.heat if b.heat is not None else heat_map(m, b.paths, blur)
                    rb = score_prior(m, Prior(b.name, b.paths, heat), held, length)
                    tag = "" if blur is None else f" blur {blur:g}"
                    print(f"{args.scene}   {b.name}{tag}: AUC tracked {rb['auc_tracked']:.3f}, "
                          f"recall {rb['recall_m']:.2f} m", flush=True)


if __name__ == "__main__":
    main()
