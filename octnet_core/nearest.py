"""The nearest-map baseline as a model: the reference maps and (the RBF weights of) their
trajectories; for a query map, the trajectories of the most similar reference map by S_H, then
of the next most similar, in random order within a map, kept where they are valid in the query
map (rejection as for OCTNet). A reference map with the query's name is never retrieved.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file, save_file

from .datasets import Environment
from .embedding import RBFEmbedding
from .errors import ModelFileError
from .features import HausdorffEncoder
from .generators import FORMAT, FORMAT_VERSION
from .maps import OccupancyMap


@dataclass
class NearestMapModel:
    """``reference_occupied`` ``(N, H, W)`` bool, ``weights`` ``(R, 2M)`` cells of the stored
    trajectories, ``owner`` ``(R,)`` the reference map of each."""

    method = "nearest-map"

    reference_occupied: np.ndarray
    reference_ids: list[str]
    weights: np.ndarray
    owner: np.ndarray
    n_basis: int = 20
    ridge: float = 1e-3
    length_scale: float = 50.0
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.embedding = RBFEmbedding(self.n_basis, None, self.ridge)
        self.encoder = HausdorffEncoder(self.reference_occupied, self.length_scale)

    @property
    def window_shape(self) -> tuple[int, int]:
        return self.encoder.shape

    def map_drawer(self, m: OccupancyMap, seed: int | None, temperature: float | None = None):
        """``k -> (next k stored weights (k', 2M) cells, their reference map (k',))`` in order of
        the reference maps' similarity to ``m``; fewer (finally none) when the store runs out."""
        if m.shape != self.window_shape:
            raise ValueError(f"map is {m.shape[0]}x{m.shape[1]} cells; this model takes "
                             f"{self.window_shape[0]}x{self.window_shape[1]}-cell maps")
        rng = np.random.default_rng(seed)
        sim = self.encoder.encode(m.occupied())[0]
        sim[[i for i, r in enumerate(self.reference_ids) if r == m.name]] = -np.inf  # never the query itself
        rank = np.empty(len(sim), np.intp)
        rank[np.argsort(-sim, kind="stable")] = np.arange(len(sim))
        # stored trajectories sorted by their map's rank, shuffled within each map
        order = np.lexsort((rng.random(len(self.owner)), rank[self.owner]))
        order = order[np.isfinite(sim[self.owner[order]])]
        pos = 0

        def draw(k: int) -> tuple[np.ndarray, np.ndarray]:
            nonlocal pos
            take = order[pos:pos + k]
            pos += len(take)
            return self.weights[take], self.owner[take]

        return draw

    def save(self, path: str | Path) -> tuple[Path, Path]:
        from .model import model_paths

        st, js = model_paths(path)
        st.parent.mkdir(parents=True, exist_ok=True)
        save_file({"reference_occupied": np.packbits(self.reference_occupied, axis=-1),
                   "weights": np.ascontiguousarray(self.weights, np.float32),
                   "owner": np.ascontiguousarray(self.owner, np.int32)}, str(st))
        js.write_text(json.dumps({
            "format": FORMAT, "format_version": FORMAT_VERSION, "method": self.method,
            "config": {"n_basis": self.n_basis, "ridge": self.ridge, "length_scale": self.length_scale},
            "window_shape": list(self.window_shape), "reference_ids": self.reference_ids, "info": self.info}, indent=1))
        return st, js

    @classmethod
    def from_files(cls, meta: dict, st: Path) -> "NearestMapModel":
        try:
            a = load_file(str(st))
            h, w = meta["window_shape"]
            ref = np.unpackbits(a["reference_occupied"], axis=-1)[..., :w].astype(bool)
            weights, owner = a["weights"].astype(np.float64), a["owner"].astype(np.intp)
        except (OSError, KeyError, ValueError, Exception) as e:
            raise ModelFileError(f"{st}: not a nearest-map model ({type(e).__name__}: {e})") from None
        ids = meta["reference_ids"]
        if ref.shape != (len(ids), h, w) or len(weights) != len(owner) or (len(owner) and owner.max() >= len(ids)):
            raise ModelFileError(f"{st}: arrays do not match the metadata")
        c = meta["config"]
        return cls(ref, ids, weights, owner, c["n_basis"], c["ridge"], c["length_scale"], meta.get("info", {}))


def fit_nearest(train_envs: list[Environment], per_map: int = 100, n_basis: int = 20, ridge: float = 1e-3,
                seed: int = 0) -> NearestMapModel:
    """Store up to ``per_map`` random trajectories of each training map as RBF weights."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    emb = RBFEmbedding(n_basis, None, ridge)
    trajs, owner = [], []
    for i, e in enumerate(train_envs):
        keep = rng.permutation(len(e.trajectories))[:per_map]
        trajs += [e.trajectories[j] for j in keep]
        owner += [i] * len(keep)
    weights = emb.fit(trajs) if trajs else np.zeros((0, 2 * n_basis))
    info = {"train_ids": [e.id for e in train_envs], "per_map": per_map, "train_seconds": time.perf_counter() - t0}
    return NearestMapModel(np.stack([e.map.occupied() for e in train_envs]), [e.id for e in train_envs],
                           weights, np.asarray(owner, np.intp), n_basis, ridge, 50.0, info)
