"""Shared parts of the GAN and CVAE baselines.

What the GAN and CVAE baselines share: the training set in weight space, dense layers, and
the model class that draws RBF weights for windows and saves itself.

Both baselines condition on the binary map image (as in the paper, through
:class:`~octnet_core.map_encoder.MapEncoder`), not on OCTNet's S_H features.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from .datasets import Environment
from .embedding import RBFEmbedding
from .errors import DatasetError
from .interface import Draws, check_ensemble, check_windows, torch_generator
from .persistence import ModelFile, module_arrays, write_model
from .streams import KeyedNoise
from .training import MapBatches


def check_positive(config, names: tuple[str, ...]) -> None:
    """Raise ValueError naming the first of ``names`` that is not a positive number in ``config``."""
    for name in names:
        v = getattr(config, name)
        if not v > 0:
            raise ValueError(f"{name} must be > 0, got {v}")


@dataclass
class TrainingSet:
    """Training data of a map-image generator, in weight space.

    Training maps as images ``(N, 1, H, W)`` float (1 = occupied), their trajectories' RBF
    weights standardised ``(P, 2M)`` and the map of each ``(P,)``; the standardisation in cells.
    """

    images: torch.Tensor
    z: torch.Tensor
    owner: np.ndarray
    w_mean: np.ndarray
    w_std: np.ndarray

    def __post_init__(self) -> None:
        self._batches = MapBatches(self.owner, len(self.images))

    def batch(self, rng: np.random.Generator, n_maps: int, per_map: int
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Draw a batch of maps with some of their trajectories.

        ``n_maps`` random maps with ``per_map`` of their trajectories each (with replacement) ->
        (their images ``(m, 1, H, W)``, the row of each trajectory's map among them ``(B,)``,
        standardised weights ``(B, 2M)``): the map encoder runs once per map, not per trajectory.
        """
        maps = rng.choice(len(self.images), size=min(n_maps, len(self.images)), replace=False)
        rows, local = self._batches.rows(rng, maps, per_map)
        return self.images[torch.from_numpy(maps)], torch.from_numpy(local), self.z[torch.from_numpy(rows)]


def training_set(envs: list[Environment], embedding: RBFEmbedding) -> TrainingSet:
    """Fit the embedding's weights to every trajectory of ``envs`` (one map shape)."""
    if not envs or any(not e.trajectories for e in envs):
        raise DatasetError("every training map needs trajectories")
    if len({e.map.shape for e in envs}) != 1:
        raise DatasetError("all maps must have one shape")
    trajs = [t for e in envs for t in e.trajectories]
    owner = np.concatenate([np.full(len(e.trajectories), i) for i, e in enumerate(envs)])
    w = embedding.fit(trajs)
    w_mean, w_std = w.mean(axis=0), w.std(axis=0) + 1e-6
    images = torch.from_numpy(np.stack([e.map.occupied() for e in envs]).astype(np.float32)[:, None])
    return TrainingSet(images, torch.from_numpy(((w - w_mean) / w_std).astype(np.float32)), owner, w_mean, w_std)


def start_training(train_envs: list[Environment], config) -> tuple[np.random.Generator, TrainingSet]:
    """Start a GAN or CVAE fit: seed everything and embed the trajectories.

    Seed torch and numpy from ``config.seed`` and fit the embedding (``config.n_basis``,
    ``config.ridge``) to the training trajectories: the common start of the GAN's and CVAE's fits.
    """
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    return rng, training_set(train_envs, RBFEmbedding(config.n_basis, None, config.ridge))


def training_info(train_envs: list[Environment], history: list[dict], seconds: float) -> dict:
    """Return the training record stored in a generator's metadata."""
    from .windows import median_clearance

    return {"train_ids": [e.id for e in train_envs], "history": history,
            "reference_clearance": median_clearance(np.stack([e.map.occupied() for e in train_envs])),
            "train_seconds": seconds, "torch": torch.__version__}


def mlp(sizes: list[int], final_activation: bool = False) -> nn.Sequential:
    """Dense layers ``sizes[0] -> ... -> sizes[-1]`` with LeakyReLU between them."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or final_activation:
            layers.append(nn.LeakyReLU(0.2))
    return nn.Sequential(*layers)


def _fused_layers(seq: nn.Sequential, w_std: np.ndarray, w_mean: np.ndarray) -> list:
    """Return a decoder's layers prepared for sampling.

    ``(weight.T, bias)`` per Linear, ``(None, None)`` per LeakyReLU, with the standardisation
    (``* w_std + w_mean``, cells) folded into the last Linear so the output needs no further
    arithmetic.
    """
    mods = list(seq)
    if not mods or not all(isinstance(m, (nn.Linear, nn.LeakyReLU)) for m in mods) \
            or not isinstance(mods[-1], nn.Linear) \
            or any(isinstance(m, nn.LeakyReLU) and m.negative_slope != 0.2 for m in mods):
        raise TypeError("the decoder must be Linear layers with LeakyReLU(0.2) between them")
    std = torch.from_numpy(np.asarray(w_std, np.float32))
    mean = torch.from_numpy(np.asarray(w_mean, np.float32))
    out = []
    with torch.no_grad():
        for i, m in enumerate(mods):
            if isinstance(m, nn.LeakyReLU):
                out.append((None, None))
            elif i == len(mods) - 1:
                out.append(((m.weight * std[:, None]).T.contiguous(), m.bias * std + mean))
            else:
                out.append((m.weight.T.contiguous(), m.bias.detach().clone()))
    return out


def _member_draws(net: nn.Module, images: torch.Tensor, gen: torch.Generator, w_mean: np.ndarray,
                  w_std: np.ndarray):
    """Return one generator network's draw function for map images ``(K, 1, H, W)``.

    ``draw(active (A,), b) -> (A, b, 2M)`` weights in cells; the map encoder runs once here.
    """
    first, rest = net.decoder[0], net.decoder[1:]  # the first layer acts on cat([z, condition])
    layers = _fused_layers(rest, w_std, w_mean)
    with torch.no_grad():
        cond = net.condition(images)
        # the condition's share of the first layer, once per map instead of once per draw
        from_cond = cond @ first.weight[:, net.latent:].T + first.bias  # (K, hidden)
        w_z = first.weight[:, :net.latent].T.contiguous()  # (latent, hidden)

    def rest_of(h: torch.Tensor) -> torch.Tensor:
        for weight, bias in layers:  # Linear layers, LeakyReLU(0.2) in place between them
            if weight is None:
                torch.nn.functional.leaky_relu_(h, 0.2)
            else:
                h = torch.addmm(bias, h, weight)
        return h

    @torch.no_grad()
    def draw(active: np.ndarray, b: int) -> np.ndarray:
        a = torch.from_numpy(np.asarray(active, np.int64))
        z = torch.randn(len(a) * b, net.latent, generator=gen)
        h = (z @ w_z).view(len(a), b, -1).add_(from_cond[a][:, None, :]).view(len(a) * b, -1)
        return rest_of(h).view(len(a), b, -1).double().numpy()  # (A, b, 2M) cells

    @torch.no_grad()
    def decode(windows: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``(N,)`` windows and their ``(N, latent)`` latent draws -> ``(N, 2M)`` weights in cells."""
        a = torch.from_numpy(np.asarray(windows, np.int64))
        return rest_of((torch.from_numpy(np.asarray(z, np.float32)) @ w_z).add_(from_cond[a])).double().numpy()

    draw.decode, draw.latent = decode, net.latent  # for keyed draws (:meth:`WeightGenerator.draws`)
    return draw


class GeneratorEnsemble(nn.Module):
    """Trainings of one generator recipe as one model: the equal-weight mixture of ``members``' distributions.

    Saved as the members' arrays under ``members.N.`` (:meth:`WeightGenerator.save`); each draw
    comes from one member, the members taking turns in a random order (:meth:`WeightGenerator.draws`).
    """

    def __init__(self, members: list[nn.Module]):
        super().__init__()
        if len(members) < 2 or any(isinstance(m, GeneratorEnsemble) for m in members):
            raise ValueError("an ensemble joins two or more single trainings (not ensembles)")
        self.members = nn.ModuleList(members)


@dataclass
class WeightGenerator:
    """A trained generator of RBF weights conditioned on a map image (subclassed per method).

    Subclasses set ``method``, ``config_type`` and ``build(config, out_dim) -> nn.Module`` with
    ``latent``, ``condition(images (K, 1, H, W)) -> (K, C)`` and ``decoder``, a Sequential
    whose first layer is Linear on ``cat([z, condition])`` and whose output is standardised
    weights ``(B, 2M)``. ``network`` may also be a :class:`GeneratorEnsemble` of such networks
    (:meth:`ensemble`).
    """

    method: ClassVar[str] = ""
    config_type: ClassVar[type] = object

    config: object
    network: nn.Module
    w_mean: np.ndarray  # (2M,) cells
    w_std: np.ndarray  # (2M,) cells
    window_shape: tuple[int, int]
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.embedding = RBFEmbedding(self.config.n_basis, None, self.config.ridge)
        self.network.eval()

    @classmethod
    def build(cls, config, out_dim: int) -> nn.Module:
        raise NotImplementedError

    @property
    def reference_clearance(self) -> float:
        """Median clearance (cells) of the training maps' free space, if training recorded it."""
        return float(self.info.get("reference_clearance", float("nan")))

    def draws(self, blocked: np.ndarray, seed: int | None, temperature: float | None = None,
              keys: np.ndarray | None = None) -> Draws:
        """Return raw candidates for windows from the generator.

        Draws for windows ``(K, H, W)``; the map encoder runs once here. ``temperature`` is
        accepted for the common interface and ignored. Of an ensemble, each of a window's b draws
        comes from one member: b // E from each, the remainder from members chosen at random, in
        an order shuffled per window (so any draw is one from the equal-weight mixture).

        ``keys`` ``(K,)`` (:func:`~octnet_core.streams.window_keys`): each window draws from its own
        stream instead (:class:`~octnet_core.streams.KeyedNoise`): draw j's latent from it, and of
        an ensemble its member too (each draw's member chosen at random, equally).
        """
        blocked = check_windows(blocked, self.window_shape)
        gen = torch_generator(seed)
        images = torch.from_numpy(blocked.astype(np.float32)[:, None])
        if keys is not None:
            return self._keyed_draws(images, KeyedNoise(keys))
        if not isinstance(self.network, GeneratorEnsemble):
            return Draws(_member_draws(self.network, images, gen, self.w_mean, self.w_std))
        fns = [_member_draws(net, images, gen, self.w_mean, self.w_std) for net in self.network.members]
        rng = np.random.default_rng(None if seed is None else [int(seed) % 2**63, len(fns)])  # the members' turns

        def draw(active: np.ndarray, b: int) -> np.ndarray:
            e = len(fns)
            counts = np.full(e, b // e)
            counts[rng.permutation(e)[:b % e]] += 1
            w = np.concatenate([fn(active, int(n)) for fn, n in zip(fns, counts) if n], axis=1)  # (A, b, 2M)
            order = np.argsort(rng.random((len(active), b)), axis=1)
            return np.take_along_axis(w, order[..., None], axis=1)

        return Draws(draw)

    def _keyed_draws(self, images: torch.Tensor, noise: KeyedNoise) -> Draws:
        """Draws from each window's own stream (:meth:`draws` with ``keys``)."""
        if len(noise.keys) != len(images):
            raise ValueError(f"keys: {len(noise.keys)} for {len(images)} windows")
        nets = self.network.members if isinstance(self.network, GeneratorEnsemble) else [self.network]
        fns = [_member_draws(net, images, None, self.w_mean, self.w_std) for net in nets]

        def draw(active: np.ndarray, b: int) -> np.ndarray:
            active = np.asarray(active, np.intp)
            z = noise.normal(active, b, fns[0].latent, "draw normal").reshape(len(active) * b, -1)
            rows = np.repeat(active, b)
            if len(fns) == 1:
                return fns[0].decode(rows, z).reshape(len(active), b, -1)
            member = np.minimum((noise.uniform(active, b, 1, "draw components") * len(fns)).astype(np.intp),
                                len(fns) - 1).reshape(-1)
            out = np.empty((len(rows), len(self.w_mean)))
            for i, fn in enumerate(fns):
                at = np.flatnonzero(member == i)
                if len(at):
                    out[at] = fn.decode(rows[at], z[at])
            return out.reshape(len(active), b, -1)

        return Draws(draw)

    @classmethod
    def ensemble(cls, models: list["WeightGenerator"], info: dict | None = None) -> "WeightGenerator":
        """Return one model whose distribution is the equal-weight mixture of ``models``' (a deep ensemble).

        The models must be single trainings of one recipe (``octnet train --seed``): one class,
        the same config but for the seed, window shape, training maps and weight standardisation
        (ValueError naming what differs). The networks are shared, not copied; the config is
        the first model's.
        """
        def differences(first: WeightGenerator, m: WeightGenerator) -> dict[str, bool]:
            kind = type(m) is type(first)
            return {"method": kind,
                    "config": kind and dataclasses.replace(m.config, seed=first.config.seed) == first.config,
                    "window shape": tuple(m.window_shape) == tuple(first.window_shape),
                    "training maps": m.info.get("train_ids") == first.info.get("train_ids"),
                    "target units": np.array_equal(m.w_mean, first.w_mean) and np.array_equal(m.w_std, first.w_std),
                    "network kind": not any(isinstance(x.network, GeneratorEnsemble) for x in (first, m))}

        check_ensemble(models, differences)
        first = models[0]
        record = {k: first.info[k] for k in ("train_ids", "reference_clearance") if k in first.info}
        record.update(ensemble_of=[m.info.get("command") for m in models], **(info or {}))
        return cls(first.config, GeneratorEnsemble([m.network for m in models]), first.w_mean, first.w_std,
                   first.window_shape, record)

    @property
    def n_members(self) -> int:
        """How many trainings the model joins (1: a single training)."""
        return len(self.network.members) if isinstance(self.network, GeneratorEnsemble) else 1

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``path.safetensors`` (network, standardisation) and ``path.json`` (metadata).

        The arrays written are the network's own, not the fused ones of :meth:`draws`.
        """
        arrays = {**module_arrays(self.network), "w_mean": self.w_mean.astype(np.float64),
                  "w_std": self.w_std.astype(np.float64)}
        return write_model(path, self.method, self.config, self.window_shape, arrays, self.info)

    @classmethod
    def from_file(cls, f: ModelFile) -> "WeightGenerator":
        config = f.config(cls.config_type)
        d = 2 * config.n_basis
        members = f.members("net.members.")  # an ensemble's arrays are its members' under net.members.N.
        net = GeneratorEnsemble([cls.build(config, d) for _ in range(members)]) if members else cls.build(config, d)
        f.load_state(net)
        return cls(config, net, f.array("w_mean", (d,)), f.array("w_std", (d,)), f.window_shape,
                   f.meta.get("info", {}))
