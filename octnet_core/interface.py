"""The one interface every trajectory model has: OCTNet and each baseline alike.

Verbs: a method's ``fit`` (in the registry, :mod:`octnet_core.methods`) returns a model;
``model.draws(blocked, seed)`` gives raw candidates for a batch of windows; the sampler
(:func:`octnet_core.sampler.sample_windows`) keeps the valid ones; ``predict``
(:mod:`octnet_core.prediction`) does that over a whole map. ``save`` / ``from_file`` persist
a model (:mod:`octnet_core.persistence`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar, Protocol

import numpy as np

from .embedding import RBFEmbedding
from .persistence import ModelFile


@dataclass(frozen=True)
class Draws:
    """Raw candidate weights for a batch of windows.

    Raw candidates for K windows: ``draws(active (A,) window indices, b) -> (A, b, 2M)`` RBF
    weights in window cells, b from each active window's distribution, reproducible from the
    seed the draws were made with. ``capacity`` ``(K,)``: how many draws each window can give at
    most (a finite store, as the nearest-map baseline's), or None for no limit.
    """

    fn: Callable[[np.ndarray, int], np.ndarray]
    capacity: np.ndarray | None = None
    #: a second proposal of the same model for the windows marked in ``alternative_for`` ``(K,)``
    #: bool; where the first is failing in a probe there, the sampler probes the second and
    #: switches the window to it if it does better (:func:`octnet_core.sampler.settle_proposals`)
    alternative: Callable[[np.ndarray, int], np.ndarray] | None = None
    alternative_for: np.ndarray | None = None

    def __call__(self, active: np.ndarray, b: int) -> np.ndarray:
        return self.fn(np.asarray(active, dtype=np.intp), int(b))


class TrajectoryModel(Protocol):
    """What the sampler, the evaluation, the CLI and the node use of a model."""

    method: ClassVar[str]  # registry name of the model's class; OCTNet's instances refine it
    config: object  # the method's config dataclass
    info: dict  # training record (ids, history, seconds); saved with the model
    embedding: RBFEmbedding  # the weights' basis: weights -> curves

    @property
    def window_shape(self) -> tuple[int, int]:
        """(H, W) cells of the windows (maps) the model takes."""

    @property
    def reference_clearance(self) -> float:
        """Median clearance (cells) of the free space of the model's training maps; NaN if unknown."""

    def draws(self, blocked: np.ndarray, seed: int | None, temperature: float | None = None) -> Draws:
        """Return raw candidates for windows.

        Raw candidates for windows ``(K, H, W)`` bool (True: occupied, unknown or padding);
        ``temperature`` None: the model's default (ignored by models without one). Every shipped
        model's ``draws`` also takes ``keys`` ``(K,)`` uint64 (:func:`~octnet_core.streams.window_keys`):
        each window then draws from a stream of its own (:class:`~octnet_core.streams.KeyedNoise`),
        as the node's default ``stable_windows`` asks; for a model without it the node turns that
        off (one warning) and ``prediction.predict`` refuses it by name.
        """

    def save(self, path) -> tuple:
        """Write the model file pair; returns (safetensors path, JSON path)."""

    @classmethod
    def from_file(cls, f: ModelFile) -> "TrajectoryModel":
        """Build the model in a validated model file."""


def check_windows(blocked: np.ndarray, window_shape: tuple[int, int]) -> np.ndarray:
    """Check windows against a model's window shape.

    ``(K, H, W)`` (or one ``(H, W)``) grids of the model's window shape as bool ``(K, H, W)``;
    the one shape check of every model.
    """
    g = np.asarray(blocked, dtype=bool)
    if g.ndim == 2:
        g = g[None]
    if g.ndim != 3 or tuple(g.shape[1:]) != tuple(window_shape):
        got = "x".join(str(v) for v in g.shape[-2:]) if g.ndim >= 2 else str(g.shape)
        raise ValueError(f"the map is {got} cells; this model takes {window_shape[0]}x{window_shape[1]}-cell "
                         "maps (larger maps are tiled by octnet_core.prediction.predict)")
    return g


def check_ensemble(models: list, differences: Callable[[object, object], dict[str, bool]], what: str = "") -> None:
    """ValueError unless ``models`` are two or more trainings of one recipe.

    ``differences(first, other)`` names what must match and whether it does; the error names the
    model and what of it does not (``what``: words after "recipe" in the message).
    """
    if len(models) < 2:
        raise ValueError(f"an ensemble needs at least two models, got {len(models)}")
    for k, m in enumerate(models[1:], 1):
        same = differences(models[0], m)
        if not all(same.values()):
            raise ValueError(f"model {k + 1} is not a training of model 1's recipe{what}: its "
                             f"{', '.join(n for n, v in same.items() if not v)} differ")


def torch_generator(seed: int | None):
    """Return a torch.Generator seeded with ``seed`` (None: a fresh random seed)."""
    import torch

    return torch.Generator().manual_seed(int(seed) if seed is not None else int(torch.seed() % 2**63))
