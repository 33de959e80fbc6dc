"""The registry of methods: one entry per method, and what is done with any of them by name.

An entry (:class:`Method`) gives the method's config type and defaults, its fit function, its
model class and its capabilities. Everything else (the CLI's ``train``/``generate``/
``evaluate``, :func:`load_model`, the node) goes through :data:`REGISTRY`; adding a method is
one module with its config, fit and model class (see :mod:`octnet_core.interface`) plus one
entry here (README, "Adding a method").
"""
from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import ModelFileError
from .interface import TrajectoryModel, check_windows
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .persistence import read_model
from .refine import DEFAULT_REFINEMENT, Refinement
from .routes import representative
from .sampler import GIVE_UP_AFTER, overlap_fraction, sample_windows


class UnknownSettings(ValueError):
    """Settings that a method's config does not have (``names``)."""

    def __init__(self, names: list[str], method: str):
        super().__init__(f"{', '.join(names)} do(es) not apply to {method}")
        self.names = names


@dataclass(frozen=True)
class Method:
    """One method of the registry.

    One method. ``module`` holds ``config`` and ``model``, and ``fit`` unless ``fit_module``
    names the module that does (names in them, imported when used); ``defaults`` are settings
    this entry fixes in its config (``octnet-laplace``: the distribution); ``fallback``: the
    paper's least-overlap fallback applies to it in the evaluation protocol (the GAN and CVAE);
    ``temperature``: its draws take a temperature.
    """

    name: str
    module: str
    config: str
    fit: str
    model: str
    description: str
    defaults: dict = field(default_factory=dict)
    fallback: bool = False
    temperature: bool = False  # its draws take a sampling temperature
    fit_module: str | None = None  # where ``fit`` is, if not in ``module``

    def _get(self, attr: str, module: str | None = None):
        return getattr(importlib.import_module(f"octnet_core.{module or self.module}"), attr)

    @property
    def config_type(self) -> type:
        return self._get(self.config)

    @property
    def model_type(self) -> type:
        return self._get(self.model)

    @property
    def fit_function(self) -> Callable:
        """``fit(train_envs, val_envs, config, progress, log, checkpoint) -> model``."""
        return self._get(self.fit, self.fit_module)

    def make_config(self, **settings):
        """Build the method's config from settings.

        The method's config with ``settings`` (flat names; a nested config's settings reach
        it by their own names) over its defaults; an unknown setting raises :class:`UnknownSettings`,
        an invalid value ValueError.
        """
        return _with_settings(self.config_type, {**self.defaults, **settings}, self.name)


REGISTRY: dict[str, Method] = {m.name: m for m in [
    Method("octnet-normal", "octnet", "OCTNetConfig", "fit_octnet", "OCTNet",
           "OCTNet with Normal components (the paper's method)", {"distribution": "normal"},
           temperature=True, fit_module="octnet_fit"),
    Method("octnet-laplace", "octnet", "OCTNetConfig", "fit_octnet", "OCTNet",
           "OCTNet with Laplace components", {"distribution": "laplace"}, temperature=True, fit_module="octnet_fit"),
    Method("unconditional", "octnet", "OCTNetConfig", "fit_octnet", "OCTNet",
           "OCTNet's network with phi held constant (no map information)", {"conditional": False},
           temperature=True, fit_module="octnet_fit"),
    Method("gan", "gan", "GANConfig", "fit_gan", "GANModel", "conditional WGAN-GP on the map image (paper's baseline)",
           fallback=True),
    Method("cvae", "cvae", "CVAEConfig", "fit_cvae", "CVAEModel", "conditional VAE on the map image (paper's baseline)",
           fallback=True),
    Method("nearest-map", "nearest", "NearestConfig", "fit_nearest", "NearestMapModel",
           "the trajectories of the most similar reference map (retrieval)"),
]}
METHODS = tuple(REGISTRY)

#: the method of the shipped default model: OCTNet, the mission's method (trained on Occ-Traj120 and
#: the real scenes, docs/RESULTS.md); ``octnet`` as a method name means this one
DEFAULT_METHOD = "octnet-normal"


def method_named(name: str) -> Method:
    """Return the registry entry of ``name`` (``octnet``: the default model's method)."""
    name = DEFAULT_METHOD if name == "octnet" else name
    if name not in REGISTRY:
        raise ValueError(f"unknown method '{name}'; choose from {', '.join(METHODS)}")
    return REGISTRY[name]


def shipped_model_path(method: str) -> Path:
    """Return the model of ``method`` shipped inside the package (``octnet``: the default model)."""
    from importlib.resources import files

    return Path(str(files("octnet_core") / "data" / "models" / f"{method_named(method).name}.json"))


def default_model_path() -> Path:
    """Return the shipped default model (used when no model or method is named)."""
    return shipped_model_path(DEFAULT_METHOD)


def load_model(path: str | Path) -> TrajectoryModel:
    """Any model file of the project, by the method it names."""
    f = read_model(path)
    if f.method not in REGISTRY:
        raise ModelFileError(f"{f.json_path}: unknown method '{f.method}'; this octnet knows {', '.join(METHODS)}")
    return REGISTRY[f.method].model_type.from_file(f)


def method_of(model: TrajectoryModel) -> str:
    """Return the registry name of a model's method."""
    return model.method


@dataclass(frozen=True)
class Generation:
    """One method's trajectories for one map.

    One method's trajectories for one map ``(K, P, 2)`` in the map frame (cells for
    Occ-Traj120 maps), candidates drawn and valid, and how many of the K came from the fallback.
    """

    trajectories: np.ndarray
    attempts: int
    valid: int
    fallback: int

    @property
    def accept_rate(self) -> float:
        return self.valid / self.attempts if self.attempts else 0.0


def sample_map(model: TrajectoryModel, m: OccupancyMap, n: int, n_points: int = 50, seed: int | None = 0,
               max_attempts: int = 20000, temperature: float | None = None, fallback_draws: int = 0,
               occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD, give_up_after: float = GIVE_UP_AFTER,
               refine: Refinement | None = DEFAULT_REFINEMENT, oversample: int = 1) -> Generation:
    """Sample valid trajectories for one map of the model's window shape.

    Up to ``n`` valid trajectories of ``model`` for ``m``, a map of the model's window shape:
    the sampler's loop with one window. With ``fallback_draws`` > 0 (the paper's protocol for
    the GAN and CVAE), a shortfall is filled by the least-overlap candidates of that many more
    draws; those are not valid. ``give_up_after``: as in the sampler (the node's rule by default); ``refine``:
    candidates nudged off walls first (:mod:`octnet_core.refine`; None: as drawn; not the fallback's).
    ``oversample`` R > 1: up to ``n`` x R valid candidates are drawn and the ``n`` most representative
    of them kept (:func:`~octnet_core.routes.representative`, as the node keeps its published
    paths); 1: the first ``n`` valid (the paper's protocol).
    """
    if not (isinstance(oversample, (int, np.integer)) and oversample >= 1):
        raise ValueError(f"oversample must be a whole number >= 1, got {oversample}")
    blocked = check_windows(m.blocked(occupied_threshold), model.window_shape)
    draws = model.draws(blocked, seed, temperature)
    s = sample_windows(draws, model.embedding, blocked, n * oversample, n_points, max_attempts,
                       give_up_after=give_up_after, refine=refine)
    pts, fb = model.embedding.evaluate(s.weights, n_points), 0  # (K, n_points, 2) cells, the valid ones
    if oversample > 1 and len(pts) > n:
        keep = representative(list(pts), n, seed=0 if seed is None else seed)
        # k-means may leave a centre without members: the first candidates not kept fill the set
        keep = np.sort(np.concatenate([keep, np.setdiff1d(np.arange(len(pts)), keep)[:n - len(keep)]]))
        pts = pts[keep]
    if len(pts) < n and fallback_draws > 0:
        w = draws(np.zeros(1, np.intp), fallback_draws)[0]
        pick = np.argsort(overlap_fraction(model.embedding, w, blocked[0]), kind="stable")[:n - len(pts)]
        pts, fb = np.concatenate([pts, model.embedding.evaluate(w[pick], n_points)]), len(pick)
    return Generation(m.grid_to_world(pts), s.attempts, s.n_valid, fb)


def _with_settings(config_type: type, settings: dict, method: str):
    """Build a config dataclass from flat settings.

    ``config_type`` with flat ``settings``; fields that are configs themselves take the
    settings named like their own fields.
    """
    fields = {f.name: f for f in dataclasses.fields(config_type)}
    nested = {n: f for n, f in fields.items() if isinstance(f.default_factory, type)
              and dataclasses.is_dataclass(f.default_factory)}
    own, rest = {}, dict(settings)
    for name in list(rest):
        if name in fields and name not in nested:
            own[name] = rest.pop(name)
    for name, f in nested.items():
        sub = {k: rest.pop(k) for k in list(rest) if k in {g.name for g in dataclasses.fields(f.default_factory)}}
        own[name] = f.default_factory(**sub)
    if rest:
        raise UnknownSettings(sorted(rest), method)
    return config_type(**own)
