"""Four probes of the real scenes' heat map on their reference halves (measured, not adopted).

For each scene, the shipped default model (or ``--model``) predicts with the node's defaults at
seeds 0..N-1 and AUC inside the tracked area is scored against the *reference* half of the
people (the test half stays out), beside clearance's:

- ``product``: the heat map times clearance ** a, for a in ``--powers``: does the model add
  anything to clearance where clearance is right?
- ``centre``: each sample's heat weight divided, to the power b in ``--powers``, by the positional
  bias of Occ-Traj120's training trajectories (their density per free cell by square ring of
  four cells about the map's centre, computed here from the training maps, at the sample's
  window-local points, averaged along it): a window cut from a building is not a closed map whose
  trajectories cross its middle.
- ``tilings``: the two tilings' samples (the model cell size's and ``coarse_scale``'s) as two heat
  maps, each normalised to mean 1 over the free cells, and joined otherwise than the node's one
  count of all samples: each alone, their sum, product (each + 0.05), minimum and maximum.
- ``portals``: no model; shortest paths between random pairs of free cells next to unknown ones
  (where the known map ends and people come and go), 200 of them on 0.25 m cells.
- ``through``: each sample weighs g ** (how many of its two ends lie at its window's border), g in
  ``--powers``: do samples that cross their window (through-traffic) mark where people walk?
- ``straight``: each sample weighs (the distance between its ends / its length) ** b, b in
  ``--powers``: people walk straight where they can.
- ``social``: no model; 150 routes between random free 0.25 m cells about L metres apart in a
  straight line (L in ``--lengths``), each the shortest path when a metre costs 1 + a / clearance
  (a in ``--powers``; ``track_eval.clearance_paths(..., keep_off=a)``): people take short routes
  and keep off walls, a route model of the whole map with no window.

docs/RESULTS.md, "a third image network in the ensemble, and four heat-map probes", and
"straight samples weighed up in the heat map" (``through``, ``straight``), "the whole map's routes
without the model" (``social``).

    python scripts/heat_probes.py {product,centre,tilings,portals,through,straight,social} [--powers 0 0.5 1 2]
        [--seeds 3] [--model PATH] [--lengths 10 25]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared" / "datasets"
SCENES = ("eth", "hotel", "zara01", "zara02")
RING = 4  # cells per ring of the positional bias
TILINGS = ("all samples (the node's)", "fine alone", "coarse alone", "sum", "product", "minimum", "maximum")


def ring_bias(size: int) -> np.ndarray:
    """Return ``(size // 2 // RING,)``: training trajectories' density per free cell, by ring from the map centre."""
    from octnet_core.datasets import load_environments, read_ids

    envs = load_environments(SHARED / "occtraj120", read_ids(ROOT / "config/splits/occtraj120_train.txt"))
    h = w = envs[0].map.shape[0]
    visits, free = np.zeros((h, w)), np.zeros((h, w))
    for e in envs:  # each map weighs one, its visits and its free cells each normalised
        c = np.clip(np.floor(np.concatenate(e.trajectories)).astype(int), 0, h - 1)
        v = np.bincount(c[:, 1] * w + c[:, 0], minlength=h * w).reshape(h, w)
        visits += v / v.sum()
        f = e.map.data == 0
        free += f / f.sum()
    rr, cc = np.mgrid[0:h, 0:w]
    ring = (np.maximum(np.abs(rr + 0.5 - h / 2), np.abs(cc + 0.5 - w / 2)) // RING).astype(int)
    out = np.array([visits[ring == k].sum() / free[ring == k].sum() for k in range(ring.max() + 1)])
    return out[: max(1, size // 2 // RING)]


def portal_paths(m, n: int, seed: int) -> list[np.ndarray]:
    """Return ``n`` shortest paths (metres) between random free 0.25 m cells next to unknown ones."""
    from scipy import ndimage
    from scipy.sparse.csgraph import dijkstra

    from octnet_core.track_eval import _coarse, _grid_graph, _walk_back
    from octnet_core.windows import resample_blocked

    blocked, cell, _ = _coarse(m, 0.25, 65)
    unknown = blocked & ~resample_blocked(m, cell, 65, unknown=False)  # (the outside counts: border_value)
    near = ndimage.binary_dilation(unknown, ndimage.generate_binary_structure(2, 1), border_value=1)
    portals = np.flatnonzero((~blocked & near).ravel())
    rng = np.random.default_rng(seed)
    sources = rng.choice(portals, min(40, len(portals)), replace=False)
    dist, pred = dijkstra(_grid_graph(blocked, cell), indices=sources, return_predecessors=True)
    out = []
    for i, s in enumerate(sources):
        ends = portals[np.isfinite(dist[i, portals]) & (dist[i, portals] > 3)]
        for e in rng.choice(ends, min(len(ends), n // len(sources)), replace=False):
            out.append(_walk_back(m, pred[i], int(s), int(e), blocked.shape[1], cell))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("probe", choices=("product", "centre", "tilings", "portals", "through", "straight", "social"))
    ap.add_argument("--lengths", type=float, nargs="+", default=[10.0, 25.0], help="social: route lengths (m)")
    ap.add_argument("--powers", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--model", help="model path (default: the shipped default model)")
    args = ap.parse_args()
    import torch

    import octnet_core.prediction as prediction
    from octnet_core.heatmap import heat_map, visits
    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.track_eval import auc, clearance, clearance_paths, hull_mask
    from octnet_core.tracks import read_tracks

    torch.set_num_threads(1)
    model = None if args.probe in ("portals", "social") else load_model(args.model or default_model_path())
    bias = ring_bias(model.window_shape[0]) if args.probe == "centre" else None
    if bias is not None:
        print("training trajectories' density per free cell by ring from the centre:", np.round(bias, 2))
    means = []
    for scene in SCENES:
        m = read_map_server_yaml(SHARED / "realtracks-dev" / scene / "map.yaml")
        held = [t.xy for t in read_tracks(SHARED / "realtracks-dev" / scene / "tracks.csv", "reference")]
        free = ~m.blocked(65)
        walked = (visits(m, held) > 0) & free
        inside = hull_mask(m, np.concatenate(held)) & free
        cl = clearance(m)
        score = lambda h: auc(h[inside], walked[inside])  # noqa: E731
        if args.probe == "social":
            row = [np.mean([score(heat_map(m, clearance_paths(m, np.full(150, L), seed, keep_off=a), 0.5))
                            for seed in range(args.seeds)]) for a in args.powers for L in args.lengths]
            print(f"{scene}: clearance {score(cl):.3f}, " + ", ".join(
                f"a {a:g} L {L:g}: {v:.3f}" for (a, L), v in zip([(a, L) for a in args.powers for L in args.lengths],
                                                                  row)), flush=True)
            means.append(row)
            continue
        if args.probe == "portals":
            row = [score(heat_map(m, portal_paths(m, 200, seed), 0.5)) for seed in range(args.seeds)]
            print(f"{scene}: portal paths {np.mean(row):.3f}, clearance {score(cl):.3f}", flush=True)
            means.append([np.mean(row)])
            continue
        rows = []
        for seed in range(args.seeds):
            local = []
            to_world = prediction.window_to_world

            def capture(m_, win, which, pts, _f=to_world):  # the samples' window-local points, in order
                local.append(pts)
                return _f(m_, win, which, pts)

            prediction.window_to_world = capture
            try:
                p = prediction.predict(model, m, prediction.PredictionSettings(), seed)
            finally:
                prediction.window_to_world = to_world
            if args.probe == "product":
                h = heat_map(m, list(p.trajectories), 0.5, p.weights)
                rows.append([score(h * cl ** a) for a in args.powers])
            elif args.probe == "tilings":
                coarse = p.window >= p.n_windows - p.n_coarse_windows
                fine_h, coarse_h = (heat_map(m, list(p.trajectories[k]), 0.5) for k in (~coarse, coarse))
                fine_h, coarse_h = fine_h / fine_h[free].mean(), coarse_h / coarse_h[free].mean()
                joins = (heat_map(m, list(p.trajectories), 0.5), fine_h, coarse_h, fine_h + coarse_h,
                         (fine_h + 0.05) * (coarse_h + 0.05), np.minimum(fine_h, coarse_h),
                         np.maximum(fine_h, coarse_h))
                rows.append([score(h) for h in joins])
            elif args.probe == "through":  # samples that cross their window (ends at its border) weigh g ** ends
                pts = np.concatenate(local)  # (K, P, 2) window cells, in the trajectories' order
                size = model.window_shape[0]
                edge = np.minimum(pts, size - pts).min(axis=-1)[:, [0, -1]] < prediction.EDGE_CELLS
                n_edge = edge.sum(axis=1)
                rows.append([score(heat_map(m, list(p.trajectories), 0.5, g ** n_edge)) for g in args.powers])
            elif args.probe == "straight":  # samples weigh (chord / arc length) ** b: people walk straight
                t = p.trajectories
                chord = np.linalg.norm(t[:, -1] - t[:, 0], axis=-1)
                arc = np.linalg.norm(np.diff(t, axis=1), axis=-1).sum(axis=1)
                ratio = chord / np.maximum(arc, 1e-9)
                rows.append([score(heat_map(m, list(t), 0.5, ratio ** b)) for b in args.powers])
            else:
                pts = np.concatenate(local)  # (K, P, 2) window cells
                size = model.window_shape[0]
                ring = np.minimum((np.abs(pts - size / 2).max(axis=-1) // RING).astype(int), len(bias) - 1)
                along = bias[ring].mean(axis=-1)  # (K,)
                rows.append([score(heat_map(m, list(p.trajectories), 0.5, along ** -b)) for b in args.powers])
        r = np.mean(rows, axis=0)
        means.append(r)
        names = TILINGS if args.probe == "tilings" else [f"{args.probe} {a:g}" for a in args.powers]
        print(f"{scene}: clearance {score(cl):.3f}, " + ", ".join(f"{k}: {v:.3f}" for k, v in zip(names, r)),
              flush=True)
    print("mean:", ", ".join(f"{v:.3f}" for v in np.mean(means, axis=0)))


if __name__ == "__main__":
    main()
