"""Scoring completions of observed tracks against where the people went: minADE / minFDE.

The usual protocol of the ETH/UCY scenes: every run of ``n_obs`` observed points followed by
``n_future`` points of one person (consecutive frames, evenly spaced in time) is one case; a
predictor gives K futures at the future points' times; ADE is the mean distance over the future
points, FDE the distance at the last, each minimised over the K (minADE and minFDE separately),
then averaged over cases, metres.

Baselines: constant velocity (K = 1: the last observed step, continued), and constant velocity
with sampled heading and speed noise (K = 20), the noise's spread fitted on other scenes' tracks
(:func:`fit_velocity_noise`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .completion import Observation
from .tracks import Track

N_OBS, N_FUTURE = 8, 12


@dataclass(frozen=True)
class Cases:
    """Observed runs and their futures.

    ``observations`` (list), ``future`` ``(N, F, 2)`` metres, ``future_t`` ``(N, F)`` seconds
    after the last observation, ``person`` ``(N,)``.
    """

    observations: list
    future: np.ndarray
    future_t: np.ndarray
    person: np.ndarray


def track_cases(tracks: list[Track], n_obs: int = N_OBS, n_future: int = N_FUTURE, stride: int = 1) -> Cases:
    """Cut tracks into cases: every ``n_obs + n_future`` consecutive points (evenly spaced in time, 5 %)."""
    obs, fut, ft, who = [], [], [], []
    n = n_obs + n_future
    for tr in tracks:  # a loop over people; each person's cases at once
        if len(tr.t) < n:
            continue
        starts = np.arange(0, len(tr.t) - n + 1, stride)
        idx = starts[:, None] + np.arange(n)[None]
        t = tr.t[idx]
        dt = np.diff(t, axis=1)
        even = (np.abs(dt - dt.mean(axis=1, keepdims=True)) <= 0.05 * dt.mean(axis=1, keepdims=True)).all(axis=1)
        for i in np.flatnonzero(even):
            obs.append(Observation(t[i, :n_obs], tr.xy[idx[i, :n_obs]]))
            fut.append(tr.xy[idx[i, n_obs:]])
            ft.append(t[i, n_obs:] - t[i, n_obs - 1])
            who.append(tr.person)
    return Cases(obs, np.array(fut).reshape(-1, n_future, 2), np.array(ft).reshape(-1, n_future), np.array(who))


def straight_walkers(m, n: int, seed: int = 0, speed: float = 1.2, points: int = 8, step: float = 0.4) -> list:
    """Return ``n`` synthetic observed tracks on the free cells of map ``m``: people walking straight.

    Each: ``points`` poses ``step`` s apart at ``speed`` m/s from a random free cell in a random
    direction, every pose on a free cell (for demos and benches; tries at most 1000 n starts).
    """
    rng = np.random.default_rng(seed)
    free = np.argwhere(~m.blocked())
    out = []
    for _ in range(1000 * n):  # rejection of starts that run into obstacles
        if len(out) == n or not len(free):
            break
        r, c = free[rng.integers(len(free))]
        a = rng.uniform(0, 2 * np.pi)
        start = m.grid_to_world(np.array([c + 0.5, r + 0.5]))
        xy = start + speed * step * np.arange(points)[:, None] * np.array([np.cos(a), np.sin(a)])
        if not m.cells_blocked(m.world_to_grid(xy)).any():
            out.append(Observation(100.0 + step * np.arange(points), xy))
    return out


def last_velocity(observations: list) -> np.ndarray:
    """``(N, 2)`` m/s: each observation's last step."""
    return np.array([(o.xy[-1] - o.xy[-2]) / (o.t[-1] - o.t[-2]) for o in observations]).reshape(-1, 2)


def constant_velocity(cases: Cases) -> np.ndarray:
    """``(N, 1, F, 2)``: the last observed step continued at the future's times."""
    last = np.array([o.xy[-1] for o in cases.observations]).reshape(-1, 2)
    v = last_velocity(cases.observations)
    return (last[:, None] + v[:, None] * cases.future_t[..., None])[:, None]


def fit_velocity_noise(cases: Cases) -> tuple[float, float]:
    """Fit heading and speed noise to cases.

    Return (sd of the heading change, radians; sd of the log speed ratio): from each case's last
    observed step to its mean velocity over the future (cases standing still are left out).
    """
    last = np.array([o.xy[-1] for o in cases.observations]).reshape(-1, 2)
    v = last_velocity(cases.observations)
    u = (cases.future[:, -1] - last) / cases.future_t[:, -1:]
    sv, su = np.linalg.norm(v, axis=1), np.linalg.norm(u, axis=1)
    moving = (sv > 0.2) & (su > 0.2)
    if moving.sum() < 2:
        raise ValueError("too few moving cases to fit velocity noise to")
    turn = np.angle(np.exp(1j * (np.arctan2(u[:, 1], u[:, 0]) - np.arctan2(v[:, 1], v[:, 0]))))[moving]
    return float(np.sqrt(np.mean(turn ** 2))), float(np.std(np.log(su[moving] / sv[moving])))


def noisy_velocity(cases: Cases, heading_sd: float, log_speed_sd: float, k: int = 20, seed: int = 0) -> np.ndarray:
    """``(N, k, F, 2)``: constant velocity with each sample's heading and speed drawn around the last step."""
    rng = np.random.default_rng(seed)
    last = np.array([o.xy[-1] for o in cases.observations]).reshape(-1, 2)
    v = last_velocity(cases.observations)
    n = len(v)
    a = np.arctan2(v[:, 1], v[:, 0])[:, None] + heading_sd * rng.standard_normal((n, k))
    s = np.linalg.norm(v, axis=1)[:, None] * np.exp(log_speed_sd * rng.standard_normal((n, k)))
    vel = np.stack([s * np.cos(a), s * np.sin(a)], axis=-1)  # (N, k, 2)
    return last[:, None, None] + vel[:, :, None] * cases.future_t[:, None, :, None]


def at_times(paths: np.ndarray, times: np.ndarray, future_t: np.ndarray) -> np.ndarray:
    """Completions ``(K, P + 1, 2)`` at their ``times`` ``(P + 1,)`` -> positions at ``future_t`` ``(F,)``."""
    return np.stack([np.stack([np.interp(future_t, times, p[:, d]) for d in range(2)], axis=-1) for p in paths]) \
        if len(paths) else np.zeros((0, len(future_t), 2))


def min_ade_fde(pred: np.ndarray, future: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predictions ``(N, K, F, 2)`` against futures ``(N, F, 2)`` -> (minADE ``(N,)``, minFDE ``(N,)``) metres."""
    d = np.linalg.norm(pred - future[:, None], axis=-1)  # (N, K, F)
    return d.mean(axis=2).min(axis=1), d[:, :, -1].min(axis=1)
