"""The one gradient-training loop (OCTNet, GAN, CVAE) and batching by map.

:func:`train_loop` runs a method's ``step`` function a given number of times with a progress bar;
every ``record_every`` steps it averages the step losses, adds the method's ``evaluate`` figures
(e.g. validation NLL), appends the record to the history, logs one line and calls
``checkpoint``. A non-finite loss stops training with :class:`TrainingDivergedError` (no model
is written). :class:`MapBatches` draws batches as groups of maps with some of their
trajectories, so a map encoder or the Hausdorff features run once per map, not per trajectory.
"""
from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np
from tqdm import tqdm

from .errors import TrainingDivergedError

Log = Callable[[str], None]


class MapBatches:
    """Row indices of P trajectories grouped by the map each belongs to (``owner`` ``(P,)``)."""

    def __init__(self, owner: np.ndarray, n_maps: int):
        self.owner = np.asarray(owner)
        self.order = np.argsort(self.owner, kind="stable")
        self.starts = np.searchsorted(self.owner[self.order], np.arange(n_maps + 1))

    def rows(self, rng: np.random.Generator, maps: np.ndarray, per_map: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the rows of some trajectories of the given maps.

        For maps ``(m,)``: ``per_map`` of each one's trajectories drawn with replacement (0: all
        of them) -> (trajectory rows ``(B,)``, the position of each row's map in ``maps`` ``(B,)``).
        """
        counts = self.starts[maps + 1] - self.starts[maps]
        if per_map:
            pick = (rng.random((len(maps), per_map)) * counts[:, None]).astype(np.intp)
            return self.order[(self.starts[maps][:, None] + pick).ravel()], np.repeat(np.arange(len(maps)), per_map)
        rows = np.concatenate([self.order[self.starts[i]:self.starts[i + 1]] for i in maps])
        return rows, np.repeat(np.arange(len(maps)), counts)


def gradient_step(loss, opt, params, sched=None, clip: float = 10.0) -> float:
    """Take one Adam-style step on ``loss`` (gradient norm clipped to ``clip``) and return its value.

    A non-finite loss takes no step: the value goes back to :func:`train_loop`, which stops.
    """
    import torch

    if torch.isfinite(loss):
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, clip)
        opt.step()
        if sched is not None:
            sched.step()
    return loss.item()


def train_loop(step: Callable[[int], dict[str, float] | None], steps: int, record_every: int, *,
               name: str, evaluate: Callable[[], dict[str, float]] | None = None,
               checkpoint: Callable[[list[dict]], None] | None = None, progress: bool = True,
               log: Log = print, hint: str = "") -> tuple[list[dict], list[float]]:
    """Run a training loop.

    Run ``step(i)`` for i in 0..steps-1; it returns its losses as floats (None: a step that
    did nothing). Returns (history: one record per ``record_every`` steps with the mean losses
    and ``evaluate()``'s figures; seconds per record period). ``hint`` ends the divergence error.
    """
    history: list[dict] = []
    periods: list[float] = []
    sums: dict[str, float] = {}
    count = 0
    t = time.perf_counter()
    n_records = math.ceil(steps / record_every)
    bar = tqdm(range(steps), desc=name, disable=not progress, leave=False, unit="step")
    for i in bar:
        losses = step(i)
        if losses is not None:
            bad = {k: v for k, v in losses.items() if not math.isfinite(v)}
            if bad:
                raise TrainingDivergedError(f"{name} training diverged at step {i + 1}: "
                                            + ", ".join(f"{k} is {v}" for k, v in bad.items())
                                            + f"; no model was written{hint}")
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + v
            count += 1
            if i % 20 == 0:
                bar.set_postfix({k: f"{v / count:.3f}" for k, v in sums.items()})
        if (i + 1) % record_every == 0 or i + 1 == steps:
            rec = {"step": i + 1, **{k: v / max(count, 1) for k, v in sums.items()}}
            if evaluate is not None:
                rec.update(evaluate())
            if not all(math.isfinite(v) for v in rec.values()):
                raise TrainingDivergedError(f"{name} training diverged by step {i + 1}: {rec}; no model was written")
            periods.append(time.perf_counter() - t)
            history.append(rec)
            log(f"{name} {len(history)}/{n_records} (step {i + 1}/{steps}): "
                + ", ".join(f"{k} {v:.3f}" for k, v in rec.items() if k != "step")
                + f" ({periods[-1]:.1f} s)")
            if checkpoint is not None:
                checkpoint(history)
            sums, count, t = {}, 0, time.perf_counter()
    return history, periods
