"""Core benchmarks, each against a baseline measured in the same process.

(a) encoding one 40x40 map against N reference maps: distance transforms vs a naive loop of
    scipy.spatial.distance.directed_hausdorff over every pair, for N in {64, 256, 1024};
(a2) K windows against 512 references: the gathers vs masked products over blocks (the earlier way,
    kept here as the baseline), for K in {1, 16, 240};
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


def bench_batches() -> None:
    from octnet_core.features import distance_transforms

    rng = np.random.default_rng(1)
    refs = rng.random((512, 40, 40)) < rng.uniform(0.3, 0.7, (512, 1, 1))
    enc = HausdorffEncoder(refs)
    enc.distances(refs[:1])  # lays the references out for the gathers (once per model)
    print("\n(a2) K 40x40 windows against 512 references (best of 3): the gathers on squared distances")
    print("| K | gathers (ms) | masked products in blocks, the earlier way (ms) | speed-up |")
    print("|---|---|---|---|")
    for k in (1, 16, 240):
        q = rng.random((k, 40, 40)) < rng.uniform(0.3, 0.7, (k, 1, 1))
        qdt = distance_transforms(q)
        fast = _best(lambda: enc.distances(q), 3)
        slow = _best(lambda: masked_products(q, qdt, enc.reference, enc._ref_dt), 3)
        assert np.array_equal(enc.distances(q), masked_products(q, qdt, enc.reference, enc._ref_dt))
        print(f"| {k} | {1000 * fast:.1f} | {1000 * slow:.1f} | {slow / fast:.1f}x |")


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
    from octnet_core.octnet import OCTNetConfig, fit_octnet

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
