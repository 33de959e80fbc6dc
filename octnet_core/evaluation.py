"""Scoring methods under one protocol, and the floor.

Protocol: for each held-out map, K accepted trajectories at P evenly spaced tau; ground truth at
its raw waypoints; MTD and coverage per map under each metric, then averaged over maps.
"""
from __future__ import annotations

import time
from typing import Callable, Protocol

import numpy as np

from .datasets import Environment
from .embedding import resample
from .maps import OccupancyMap
from .interface import TrajectoryModel
from .methods import Generation, method_named, sample_map
from .refine import DEFAULT_REFINEMENT, Refinement
from .metrics import METRICS, distance_matrix, score

FALLBACK_DRAWS = 3000  # the paper's fallback: least-overlap candidates among this many more draws


class Method(Protocol):
    name: str

    def sample(self, m: OccupancyMap, n: int, n_points: int, seed: int) -> Generation: ...


class ModelMethod:
    """A trained model under the evaluation protocol.

    A trained model of any method under the evaluation protocol (with the paper's fallback
    where its registry entry says so: the GAN and CVAE).
    """

    def __init__(self, model: TrajectoryModel, name: str | None = None, temperature: float | None = None,
                 max_attempts: int = 20000, refine: Refinement | None = DEFAULT_REFINEMENT, oversample: int = 1):
        self.model, self.name, self.refine, self.oversample = model, name or model.method, refine, oversample
        self.temperature, self.max_attempts = temperature, max_attempts
        self.fallback_draws = FALLBACK_DRAWS if method_named(model.method).fallback else 0

    def sample(self, m, n, n_points, seed) -> Generation:
        # the protocol spends each map's whole budget: no early stop on a map that is hard to fit
        return sample_map(self.model, m, n, n_points, seed, self.max_attempts, self.temperature, self.fallback_draws,
                          give_up_after=1.0, refine=self.refine, oversample=self.oversample)


def floor_scores(env: Environment, n: int, n_points: int, seed: int, metrics=METRICS) -> dict[str, float]:
    """Score the floor of a map.

    The floor: ``n`` true trajectories of the map, resampled at ``n_points`` tau like every
    method's output, scored against the map's other true trajectories (raw waypoints).
    """
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(env.trajectories))
    chosen = resample([env.trajectories[i] for i in perm[:n]], n_points)
    rest = [env.trajectories[i] for i in perm[n:]]
    return {**score(list(chosen), rest, metrics), "diversity_hausdorff": diversity(list(chosen))}


def diversity(trajectories: list[np.ndarray]) -> float:
    """Return the mean Hausdorff distance between two different trajectories of a set (cells; NaN below 2)."""
    if len(trajectories) < 2:
        return float("nan")
    d = distance_matrix(trajectories, trajectories, "hausdorff")
    return float(d[~np.eye(len(d), dtype=bool)].mean())


def evaluate(method: Method | str, envs: list[Environment], n: int = 50, n_points: int = 50, seed: int = 0,
             metrics=METRICS, progress: Callable[[str], None] | None = None) -> dict[str, float]:
    """Score a method on maps under the protocol.

    Mean over maps of each score, plus accept_rate, seconds per map and how many maps produced
    no trajectory at all (those are left out of the distance means and counted in 'failed_maps');
    'per_map': one dict per map (id, MTD and coverage under Hausdorff, trajectories returned,
    whether all were valid; NaN distances where none) for the tails (:func:`tails_table`).
    """
    rows, per_map = [], []
    failed = 0
    seconds, gen_seconds = [], []
    generated = fallback = fallback_maps = full = 0
    for env in envs:
        t = time.perf_counter()
        if method == "floor":
            s = floor_scores(env, n, n_points, seed, metrics)
            s["accept_rate"] = 1.0
            full += 1
            gen_seconds.append(0.0)
        else:
            g = method.sample(env.map, n, n_points, seed)
            gen_seconds.append(time.perf_counter() - t)
            generated += len(g.trajectories)
            fallback += g.fallback
            fallback_maps += g.fallback > 0
            if len(g.trajectories) == 0:
                failed += 1
                seconds.append(time.perf_counter() - t)
                per_map.append({"id": env.id, "mtd_hausdorff": float("nan"), "coverage_hausdorff": float("nan"),
                                "n_generated": 0, "all_valid": False})
                continue
            s = score(list(g.trajectories), env.trajectories, metrics)
            s["accept_rate"] = g.accept_rate
            s["n_generated"] = len(g.trajectories)
            s["diversity_hausdorff"] = diversity(list(g.trajectories))
            full += len(g.trajectories) == n and g.fallback == 0
        seconds.append(time.perf_counter() - t)
        rows.append(s)
        per_map.append({"id": env.id, "mtd_hausdorff": float(s.get("mtd_hausdorff", float("nan"))),
                        "coverage_hausdorff": float(s.get("coverage_hausdorff", float("nan"))),
                        "n_generated": int(s.get("n_generated", n)),
                        "all_valid": bool(method == "floor" or (len(g.trajectories) == n and g.fallback == 0))})
        if progress:
            progress(env.id)
    # diversity is NaN on a map with fewer than two trajectories: averaged over the maps that have it
    out = {k: float(np.nanmean([r[k] for r in rows]) if k == "diversity_hausdorff" else np.mean([r[k] for r in rows]))
           for k in rows[0]} if rows else {}
    out["maps"] = len(envs)
    out["failed_maps"] = failed
    out["seconds_per_map"] = float(np.mean(seconds)) if seconds else 0.0
    out["generation_seconds_per_map"] = float(np.mean(gen_seconds)) if gen_seconds else 0.0
    out["fallback_rate"] = fallback / generated if generated else 0.0  # of the returned trajectories
    out["fallback_maps"] = int(fallback_maps)
    out["full_maps"] = int(full)  # maps that got all n trajectories, every one valid
    out["per_map"] = per_map
    return out


def tails_table(results: dict[str, dict], worst: int = 3) -> str:
    """Format the per-map tails of :func:`evaluate` results as a markdown table.

    One row per method: MTD-H over the maps (median, 90th percentile, largest) and the ``worst``
    maps by MTD-H with theirs; maps with no trajectory count as the worst (MTD inf).
    """
    lines = ["| method | MTD-H median | 90th percentile | largest | worst maps (MTD-H) |", "|---|---|---|---|---|"]
    for name, r in results.items():
        rows = r.get("per_map") or []
        if not rows:
            continue
        v = np.array([x["mtd_hausdorff"] for x in rows], float)
        v = np.where(np.isnan(v), np.inf, v)
        order = np.argsort(-v, kind="stable")[:worst]
        worst_maps = ", ".join(f"{rows[i]['id']} ({v[i]:.2f})" for i in order)
        p90 = np.percentile(v, 90, method="higher")  # no interpolation: a map without trajectories is inf
        lines.append(f"| {name} | {np.median(v):.2f} | {p90:.2f} | {v.max():.2f} | {worst_maps} |")
    return "\n".join(lines)


def markdown_table(results: dict[str, dict[str, float]], metrics=METRICS) -> str:
    """Format results as a markdown table.

    One row per method: MTD and coverage for each metric, acceptance, fallback share of the
    returned trajectories (and on how many maps it fired), generation seconds per map (scoring
    excluded), maps with any trajectory, maps with all their trajectories valid, and diversity
    (mean Hausdorff distance between two of a map's trajectories; the floor's: the truth's own).
    """
    head = ["method"] + [f"MTD {m}" for m in metrics] + [f"coverage {m}" for m in metrics] + \
        ["accept", "fallback", "generation s/map", "maps", "all valid", "diversity"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in results.items():
        cells = [name] + [f"{r.get(f'mtd_{m}', float('nan')):.2f}" for m in metrics] + \
            [f"{r.get(f'coverage_{m}', float('nan')):.2f}" for m in metrics] + \
            [f"{100 * r.get('accept_rate', float('nan')):.1f} %",
             f"{100 * r.get('fallback_rate', 0.0):.1f} % ({r.get('fallback_maps', 0)} maps)",
             f"{r.get('generation_seconds_per_map', float('nan')):.3f}",
             f"{r['maps'] - r['failed_maps']}/{r['maps']}", f"{r.get('full_maps', 0)}/{r['maps']}",
             f"{r.get('diversity_hausdorff', float('nan')):.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
