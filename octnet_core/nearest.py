"""The nearest-map baseline: retrieval instead of generation.

The model stores the reference maps and (the RBF weights of) up to ``per_map`` trajectories of
each. For a window it offers the trajectories of the most similar reference map by S_H, then of
the next most similar, in random order within a map; the sampler keeps those valid in the window
(rejection as for OCTNet). A reference identical to the window (its own map, when a training
map is evaluated) is never retrieved. The store is finite: :class:`~octnet_core.interface.Draws`
carries each window's capacity.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .datasets import Environment
from .embedding import RBFEmbedding
from .features import HausdorffEncoder
from .interface import Draws, check_windows
from .persistence import ModelFile, write_model
from .streams import KeyedNoise
from .symmetry import chosen_windows, encode_versions, turned_back
from .training import Log


@dataclass(frozen=True)
class NearestConfig:
    per_map: int = 100  # trajectories stored per reference map
    n_basis: int = 20
    ridge: float = 1e-3
    length_scale: float = 50.0  # l_H of the similarity
    seed: int = 0
    symmetry_search: bool = False  # retrieve for each window's symmetry nearest a reference (octnet_core.symmetry)

    def __post_init__(self) -> None:
        if self.per_map < 1 or self.n_basis < 3 or self.ridge < 0 or not self.length_scale > 0:
            raise ValueError("need per_map >= 1, n_basis >= 3, ridge >= 0 and length_scale > 0")


@dataclass
class NearestMapModel:
    """The nearest-map model: reference maps and their stored trajectories.

    ``reference_occupied`` ``(N, H, W)`` bool, ``weights`` ``(R, 2M)`` cells of the stored
    trajectories, ``owner`` ``(R,)`` the reference map of each.
    """

    method = "nearest-map"

    config: NearestConfig
    reference_occupied: np.ndarray
    reference_ids: list[str]
    weights: np.ndarray
    owner: np.ndarray
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.embedding = RBFEmbedding(self.config.n_basis, None, self.config.ridge)
        self.encoder = HausdorffEncoder(self.reference_occupied, self.config.length_scale)

    @property
    def window_shape(self) -> tuple[int, int]:
        return self.encoder.shape

    @property
    def reference_clearance(self) -> float:
        from .windows import median_clearance

        return median_clearance(self.reference_occupied)

    def draws(self, blocked: np.ndarray, seed: int | None, temperature: float | None = None,
              keys: np.ndarray | None = None) -> Draws:
        """Return stored weights for windows, most similar map first.

        Stored weights for windows ``(K, H, W)``, most similar reference map first; each
        window can give as many as are stored for the maps other than itself (``capacity``).
        ``keys`` ``(K,)`` (:func:`~octnet_core.streams.window_keys`): each window shuffles within
        each map by its own stream, not the seed's.
        """
        blocked = check_windows(blocked, self.window_shape)
        rng = np.random.default_rng(seed)
        if keys is not None and len(keys) != len(blocked):
            raise ValueError(f"keys: {len(keys)} for {len(blocked)} windows")
        choice = None
        if self.config.symmetry_search:  # the version of each window nearest a reference other than itself
            every = encode_versions(self.encoder.distances, blocked)  # (8, K, N) cells
            choice = np.where(every > 0, every, np.inf).min(axis=2).argmin(axis=0)  # (K,)
            delta = chosen_windows(every, choice)
        else:
            delta = self.encoder.distances(blocked)  # (K, N) cells; 0: the same occupied set
        to_owner = delta[:, self.owner]  # (K, R) cells
        usable = to_owner > 0
        # per window: the stored trajectories by their map's distance (then map), shuffled within
        # each map, the window's own map's last
        key = np.where(usable, to_owner, np.inf)
        owner = np.broadcast_to(self.owner, key.shape)
        shuffle = rng.random(key.shape) if keys is None else \
            KeyedNoise(keys).uniform(np.arange(len(blocked)), key.shape[1], 1, "order")[..., 0]
        order = np.lexsort((shuffle, owner, key), axis=-1).astype(np.int32)  # (K, R)
        capacity = usable.sum(axis=1)
        pos = np.zeros(len(blocked), np.intp)

        def draw(active: np.ndarray, b: int) -> np.ndarray:
            idx = pos[active, None] + np.arange(b)  # (A, b)
            pos[active] += b
            inside = idx < capacity[active, None]
            take = order[active[:, None], np.minimum(idx, order.shape[1] - 1)]
            return np.where(inside[..., None], self.weights[take], np.nan)  # (A, b, 2M); NaN past the store

        if choice is None:
            return Draws(draw, capacity)
        return turned_back(Draws(draw, capacity), choice, self.window_shape[0], self.embedding)

    def save(self, path: str | Path) -> tuple[Path, Path]:
        arrays = {"reference_occupied": np.packbits(self.reference_occupied, axis=-1),
                  "weights": self.weights.astype(np.float32), "owner": self.owner.astype(np.int32)}
        return write_model(path, self.method, self.config, self.window_shape, arrays, self.info,
                           reference_ids=self.reference_ids)

    @classmethod
    def from_file(cls, f: ModelFile) -> "NearestMapModel":
        from .errors import ModelFileError

        config = f.config(NearestConfig)
        ids = [str(i) for i in f.field("reference_ids", list)]
        h, w = f.window_shape
        ref = np.unpackbits(f.array("reference_occupied", (len(ids), h, (w + 7) // 8)), axis=-1)[..., :w]
        weights = f.array("weights").astype(np.float64)
        owner = f.array("owner", (len(weights),)).astype(np.intp)
        if weights.ndim != 2 or weights.shape[1] != 2 * config.n_basis or (len(owner) and not
                                                                            0 <= owner.min() <= owner.max() < len(ids)):
            raise ModelFileError(f"{f.weights_path}: stored weights or owners do not match the metadata")
        return cls(config, ref.astype(bool), ids, weights, owner, f.meta.get("info", {}))


def fit_nearest(train_envs: list[Environment], val_envs: list[Environment] | None = None,
                config: NearestConfig = NearestConfig(), progress: bool = True, log: Log = print,
                checkpoint=None) -> NearestMapModel:
    """Store up to ``config.per_map`` random trajectories of each training map as RBF weights."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    emb = RBFEmbedding(config.n_basis, None, config.ridge)
    trajs, owner = [], []
    for i, e in enumerate(train_envs):
        keep = rng.permutation(len(e.trajectories))[:config.per_map]
        trajs += [e.trajectories[j] for j in keep]
        owner += [i] * len(keep)
    weights = emb.fit(trajs) if trajs else np.zeros((0, 2 * config.n_basis))
    info = {"train_ids": [e.id for e in train_envs], "per_map": config.per_map,
            "train_seconds": time.perf_counter() - t0}
    log(f"nearest map: {len(trajs)} trajectories of {len(train_envs)} maps stored")
    return NearestMapModel(config, np.stack([e.map.occupied() for e in train_envs]), [e.id for e in train_envs],
                           weights, np.asarray(owner, np.intp), info)
