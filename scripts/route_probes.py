"""Two probes of the node's default prediction on a real scene's reference half (diagnostic only).

- ``continue``: every published route continued at both ends by the model itself, conditioned on
  the route's last 3.2 s at 1.3 m/s (:func:`octnet_core.completion.complete` with the map model
  only: ``kinematic_share`` 0, no walk-on, one completion per end, ``--horizons`` seconds), then
  scored as ``octnet evaluate-tracks`` scores a prior (segments cut to the routes' median length,
  baselines as many and as long as the routes). The heat map is the samples', as the node's.
- ``empty``: the heat map without the samples of the fine tiling's windows whose share of
  occupied cells (walls, not unknown) is at most each of ``--shares``: windows that show the
  model (almost) no wall, where the coarse tiling's windows also cover the ground.

docs/RESULTS.md ("routes continued by the model, and windows without walls"). The test halves
are not read.

    python scripts/route_probes.py continue SCENE [--seeds 0,1,2] [--horizons 0,4,8]
    python scripts/route_probes.py empty SCENE [--seeds 0,1,2] [--shares 0,0.002,0.01,0.03]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENES = ROOT.parent / "shared" / "datasets" / "realtracks-dev"
SPEED = 1.3  # m/s: the pace the routes are read at, for the completions' time stamps
HISTORY_S = 3.2  # seconds of a route's end conditioned on (the completions' default)


def continued(model, frame, paths: list[np.ndarray], horizon: float, seed: int) -> list[np.ndarray]:
    """Return ``paths`` ``(T, 2)`` metres, each continued at both ends by ``horizon`` seconds of completion."""
    from octnet_core.completion import CompletionSettings, Observation, complete

    if horizon <= 0:
        return paths
    s = CompletionSettings(conditioned_per_track=1, conditioned_horizon_s=horizon, kinematic_share=0.0,
                           walk_on=False)
    ends = []
    for p in paths:
        for q in (p, p[::-1]):  # the end, then the start walked backwards
            d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))]
            keep = d >= d[-1] - SPEED * HISTORY_S
            t = d[keep] / SPEED
            step = np.r_[True, np.diff(t) > 1e-6]
            ends.append(Observation(t[step], q[keep][step]))
    done = complete(model, frame, ends, s, seed)
    return [np.concatenate([done[2 * i + 1].paths[0][::-1][:-1], p, done[2 * i].paths[0][1:]])
            for i, p in enumerate(paths)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("probe", choices=("continue", "empty"))
    ap.add_argument("scene", choices=("eth", "hotel", "zara01", "zara02"))
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--horizons", default="0,4,8", help="continue: seconds each end is continued by")
    ap.add_argument("--shares", default="0,0.002,0.01,0.03", help="empty: occupied shares at or below which "
                    "a fine window's samples leave the heat map")
    args = ap.parse_args()
    import torch

    from octnet_core.completion import MapFrame
    from octnet_core.heatmap import heat_map, visits
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.orientation import MIN_TURN, aligned, wall_angle
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.track_eval import Prior, auc, baselines, clearance, hull_mask, score_prior
    from octnet_core.tracks import path_length, read_tracks
    from octnet_core.windows import resample_blocked, tile

    torch.set_num_threads(1)
    model = load_model(default_model_path())
    ps = PredictionSettings()
    m = read_map_server_yaml(SCENES / args.scene / "map.yaml")
    held = [t.xy for t in read_tracks(SCENES / args.scene / "tracks.csv", "reference")]
    seeds = [int(x) for x in args.seeds.split(",")]
    if args.probe == "continue":
        frame = MapFrame.build(m, ps.model_cell_size, ps.align_to_walls, ps.occupied_threshold)
        for seed in seeds:
            p = predict(model, m, ps, seed)
            heat = heat_map(m, list(p.trajectories), 0.5, p.weights)
            for h in (float(x) for x in args.horizons.split(",")):
                paths = continued(model, frame, p.paths, h, seed)
                length = float(np.median([path_length(q) for q in paths]))
                priors = [Prior("octnet", paths, heat)] + baselines(m, paths, None, seed)
                rows = {pr.name: score_prior(m, pr, held, length, 0.5, seed) for pr in priors}
                print(f"{args.scene} seed {seed} horizon {h:g} s, segments {length:.1f} m: " + " | ".join(
                    f"{k} {r['auc_tracked']:.3f} / {r['recall_m']:.2f}" for k, r in rows.items() if k != "uniform"),
                    flush=True)
        return
    free = ~m.blocked(ps.occupied_threshold)
    inside = hull_mask(m, np.concatenate(held)) & free
    walked = (visits(m, held) > 0) & free
    turn = wall_angle(m, ps.occupied_threshold)
    grid_map = aligned(m, turn) if ps.align_to_walls and abs(turn) >= MIN_TURN else m  # as predict tiles it
    cell = ps.model_cell_size
    win = tile(resample_blocked(grid_map, cell, ps.occupied_threshold), model.window_shape[0], ps.window_stride,
               ps.min_free_fraction, cell)
    occupied = resample_blocked(grid_map, cell, ps.occupied_threshold, unknown=False, outside=False)
    size = model.window_shape[0]
    share = np.array([occupied[r:r + size, c:c + size].mean() for c, r in win.offsets])  # (K,) fine windows
    scores: dict[float, list[float]] = {}
    for seed in seeds:
        p = predict(model, m, ps, seed)
        w = np.ones(len(p.trajectories)) if p.weights is None else p.weights
        fine = p.window < len(share)
        for cut in (float(x) for x in args.shares.split(",")):
            drop = fine & (share[np.minimum(p.window, len(share) - 1)] <= cut)
            heat = heat_map(m, list(p.trajectories), 0.5, np.where(drop, 0.0, w))
            scores.setdefault(cut, []).append(auc(heat[inside], walked[inside]))
    print(f"{args.scene}: {len(share)} fine windows; AUC inside the tracked area, mean of seeds {args.seeds}, by the "
          f"occupied share at or below which a fine window's samples are dropped (clearance "
          f"{auc(clearance(m)[inside], walked[inside]):.3f}):")
    for cut, v in scores.items():
        print(f"  <= {cut:g}: {int((share <= cut).sum())} windows dropped, AUC {np.mean(v):.3f}")


if __name__ == "__main__":
    main()
