"""Core benchmarks, each against a baseline measured in the same process.

(a) encoding one 40x40 map against N reference maps: distance transforms vs a naive loop of
    scipy.spatial.distance.directed_hausdorff over every pair, for N in {64, 256, 1024};
(a2) K windows against 512 references: the run gathers vs one gather per occupied cell (the second
    way) and masked products over blocks (the first way), both kept here as baselines, for K in
    {1, 16, 240}, on random grids (salt and pepper: short runs) and on the shipped model's own
    references and windows of the 2000 x 2000 bench map in their 8 symmetries (walls: long runs);
(b) generating 50 valid trajectories for one map with the shipped model;
(c) training time per epoch (a short run of the default recipe on synthetic maps, or on
    --dataset if given).

    python bench/bench_core.py [--dataset ../shared/datasets/occtraj120]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.distance import directed_hausdorff

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from octnet_core.features import HausdorffEncoder, similarity  # noqa: E402


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def naive_encode(query: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """Encode naively (the baseline): per-pair directed_hausdorff on occupied cell coordinates."""
    q = np.argwhere(query).astype(float)
    out = np.empty(len(refs))
    for i, r in enumerate(refs):
        p = np.argwhere(r).astype(float)
        out[i] = 0.5 * (directed_hausdorff(q, p)[0] + directed_hausdorff(p, q)[0])
    return similarity(out)


def bench_encoding() -> None:
    rng = np.random.default_rng(0)
    print("(a) encode one 40x40 map against N reference maps (best of 3)")
    print("| N | distance transform (ms) | naive directed_hausdorff loop (ms) | speed-up |")
    print("|---|---|---|---|")
    for n in (64, 256, 1024):
        refs = rng.random((n, 40, 40)) < rng.uniform(0.3, 0.7, (n, 1, 1))
        query = rng.random((40, 40)) < 0.5
        enc = HausdorffEncoder(refs)  # reference transforms are computed once, at model load
        fast = _best(lambda: enc.encode(query), 3)
        slow = _best(lambda: naive_encode(query, refs), 1 if n > 256 else 3)
        assert np.allclose(enc.encode(query)[0], naive_encode(query, refs), atol=1e-5)
        print(f"| {n} | {1000 * fast:.2f} | {1000 * slow:.1f} | {slow / fast:.0f}x |")


def masked_products(query_occ: np.ndarray, query_dt: np.ndarray, ref_occ: np.ndarray, ref_dt: np.ndarray,
                    max_elements: int = 16_000_000) -> np.ndarray:
    """Symmetrised Hausdorff distances the earlier way (the baseline): max of mask x distance products in blocks."""
    k, n = query_occ.shape[0], ref_occ.shape[0]
    h, w = query_occ.shape[1:]
    diag = np.float32(np.hypot(h, w))
    qo, ro = query_occ.reshape(k, -1).astype(np.float32), ref_occ.reshape(n, -1).astype(np.float32)
    qd, rd = np.minimum(query_dt.reshape(k, -1), diag), np.minimum(ref_dt.reshape(n, -1), diag)
    out = np.empty((k, n))
    rb = max(1, min(n, max_elements // (h * w)))
    qb = max(1, max_elements // (rb * h * w))
    for qs in range(0, k, qb):
        for rs in range(0, n, rb):
            q_to_r = (qo[qs:qs + qb, None, :] * rd[None, rs:rs + rb, :]).max(axis=-1)
            r_to_q = (ro[None, rs:rs + rb, :] * qd[qs:qs + qb, None, :]).max(axis=-1)
            out[qs:qs + qb, rs:rs + rb] = 0.5 * (q_to_r + r_to_q)
    return out


def cell_gathers(query_occ: np.ndarray, query_dt: np.ndarray, rc) -> np.ndarray:
    """Symmetrised Hausdorff distances the second way (a baseline): one gather per occupied cell, per query.

    ``rc``: the references' :class:`~octnet_core.features.ReferenceCells` (built once, as the encoder's).
    """
    from octnet_core.features import _root, squared_cells

    k, n = query_occ.shape[0], len(rc.empty)
    h, w = query_occ.shape[1:]
    diag = float(np.hypot(h, w))
    qsq = squared_cells(query_dt.reshape(k, -1), diag)
    out = np.empty((k, n), dtype=np.float64)
    for i in range(k):
        occ = np.flatnonzero(query_occ[i].reshape(-1))
        q_to_r = _root(rc.sq_by_cell[occ].max(axis=0)) if len(occ) else np.zeros(n, np.float32)
        r_to_q = np.zeros(n, np.float32)
        if len(rc.starts):
            r_to_q[~rc.empty] = _root(np.maximum.reduceat(qsq[i][rc.cells], rc.starts))
        out[i] = 0.5 * (q_to_r + r_to_q)
    q_empty = ~query_occ.reshape(k, -1).any(axis=1)[:, None]
    out = np.where(q_empty | rc.empty[None, :], np.float32(diag), out)
    return np.where(q_empty & rc.empty[None, :], 0.0, out)


def _wall_windows() -> tuple[np.ndarray, np.ndarray]:
    """Return the shipped model's 512 references, and its windows of the bench map (bench_ros) in their 8 symmetries."""
    from bench_ros import corridors

    from octnet_core.methods import load_model, shipped_model_path
    from octnet_core.symmetry import symmetric_windows
    from octnet_core.windows import windows_for_map

    model = load_model(shipped_model_path("octnet-normal"))
    win = windows_for_map(corridors(2000, 0.05), 0.25, model.window_shape[0], 20).blocked
    return model.reference_occupied, symmetric_windows(win).reshape(-1, *win.shape[1:])


def bench_batches() -> None:
    from octnet_core.features import distance_transforms

    rng = np.random.default_rng(1)
    random_refs = rng.random((512, 40, 40)) < rng.uniform(0.3, 0.7, (512, 1, 1))
    wall_refs, wall_windows = _wall_windows()
    print("\n(a2) K 40x40 windows against 512 references (best of 3): the run gathers on squared distances")
    print("| grids | K | run gathers (ms) | a gather per cell (ms) | masked products in blocks (ms) | "
          "speed-up over cells | over blocks |")
    print("|---|---|---|---|---|---|---|")
    for name, refs in (("random", random_refs), ("walls (the shipped references, the bench map's windows)", wall_refs)):
        enc = HausdorffEncoder(refs)
        enc.distances(refs[:1])  # lays the references out for the gathers (once per model)
        rc = enc._reference_cells
        for k in (1, 16, 240):
            if name == "random":
                q = rng.random((k, 40, 40)) < rng.uniform(0.3, 0.7, (k, 1, 1))
            else:
                q = wall_windows[rng.choice(len(wall_windows), k, replace=False)]
            qdt = distance_transforms(q)
            fast = _best(lambda: enc.distances(q, dt=qdt), 3)  # every column given the queries' transforms
            cells = _best(lambda: cell_gathers(q, qdt, rc), 3)
            slow = _best(lambda: masked_products(q, qdt, enc.reference, enc._ref_dt), 3)
            d = enc.distances(q)
            assert np.array_equal(d, cell_gathers(q, qdt, rc))
            full = q.reshape(k, -1).any(axis=1)  # masked products know no empty grid (the bench map's open windows)
            ref = enc.reference.reshape(len(refs), -1).any(axis=1)
            assert np.array_equal(d[np.ix_(full, ref)],
                                  masked_products(q[full], qdt[full], enc.reference, enc._ref_dt)[:, ref])
            print(f"| {name} | {k} | {1000 * fast:.1f} | {1000 * cells:.1f} | {1000 * slow:.1f} | "
                  f"{cells / fast:.1f}x | {slow / fast:.1f}x |")


def bench_generation() -> None:
    from octnet_core.maps import read_map
    from octnet_core.methods import load_model, sample_map, shipped_model_path

    model = load_model(shipped_model_path("octnet-normal"))  # OCTNet's own generation
    m = read_map(ROOT / "octnet_core" / "data" / "example_office.yaml")
    sample_map(model, m, 5, seed=0)  # warm-up
    times, rates = [], []
    for seed in range(5):
        t = time.perf_counter()
        r = sample_map(model, m, 50, 50, seed=seed)
        times.append(time.perf_counter() - t)
        rates.append(r.accept_rate)
    enc = _best(lambda: model.features(m.blocked()[None]), 3)
    print(f"\n(b) 50 valid trajectories on the example map, shipped model ({len(model.reference_ids)} reference maps): "
          f"median {1000 * np.median(times):.0f} ms over 5 seeds (of which encoding {1000 * enc:.0f} ms), "
          f"acceptance {100 * np.mean(rates):.0f} %")


def bench_training(dataset: str | None) -> None:
    from octnet_core.methods import method_named
    from octnet_core.octnet import OCTNetConfig
    from octnet_core.octnet_fit import fit_octnet

    if dataset:
        from octnet_core.datasets import load_environments, read_ids

        envs = load_environments(dataset, read_ids(ROOT / "config/splits/occtraj120_train.txt"))
        label = f"{len(envs)} Occ-Traj120 maps"
    else:
        from octnet_core.synthetic import corridor_environment

        envs = [corridor_environment(s, n_traj=250) for s in range(64)]
        label = "64 synthetic maps x 250 trajectories"
    cfg = method_named("octnet-normal").make_config(epochs=3, dropout=0.0)
    model = fit_octnet(envs, None, cfg, progress=False, log=lambda s: None)
    h = model.info
    aug = " x 8 symmetries" if cfg.augment else ""
    print(f"\n(c) training, default recipe (Q={cfg.mdn.n_components}, {cfg.maps_per_batch} maps x "
          f"{cfg.trajectories_per_map} trajectories per step) on {label}{aug}: {h['seconds_per_epoch']:.2f} s per "
          f"pass over the maps (mean of {cfg.epochs}); the shipped model takes {OCTNetConfig().epochs} passes; "
          f"total with features and embedding {h['train_seconds']:.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="Occ-Traj120 folder for (c) (default: synthetic maps)")
    args = ap.parse_args()
    bench_encoding()
    bench_batches()
    bench_generation()
    bench_training(args.dataset)


if __name__ == "__main__":
    main()
