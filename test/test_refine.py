"""Candidates nudged off walls before the validity check (octnet_core.refine)."""
import numpy as np
import pytest

import octnet_core.sampler as sampler

from octnet_core.embedding import RBFEmbedding
from octnet_core.interface import Draws
from octnet_core.refine import Refinement, field_at, nudge, refined, signed_distance
from octnet_core.sampler import curves_valid, sample_windows

EMB = RBFEmbedding()


def corridor(k: int = 1) -> np.ndarray:
    """``(k, 40, 40)`` windows: a vertical corridor, free columns 10..29."""
    b = np.zeros((k, 40, 40), bool)
    b[:, :, :10] = True
    b[:, :, 30:] = True
    return b


def vertical(x: float) -> np.ndarray:
    """``(1, 2M)`` weights of a straight vertical curve at column ``x`` from y = 2 to 38."""
    return EMB.fit([np.stack([np.full(50, x), np.linspace(2.0, 38.0, 50)], axis=1)])


def test_signed_distance_is_the_distance_to_the_walls_faces_per_window():
    b = corridor(2)
    b[1] = False  # the second window has no wall at all
    b[1, 0, 0] = True
    sd = signed_distance(b)
    np.testing.assert_allclose(sd[0, 5, 8:13], [-1.5, -0.5, 0.5, 1.5, 2.5])
    np.testing.assert_allclose(sd[0, 5, 29:32], [0.5, -0.5, -1.5])
    # each window's distances are its own: the other window's walls are not seen
    assert sd[1, 5, 10] == pytest.approx(np.hypot(5, 10) - 0.5)


def test_field_at_interpolates_and_differentiates():
    rng = np.random.default_rng(0)
    f = rng.normal(size=(2, 6, 7))
    pts = rng.uniform(0.6, 5.4, size=(2, 5, 2))
    owner = np.array([1, 0])
    v, g = field_at(f, owner, pts)
    # at a cell centre the value is the cell's
    centre = np.array([[[3.5, 2.5]]])
    assert field_at(f, np.array([1]), centre)[0][0, 0] == pytest.approx(f[1, 2, 3])
    eps = 1e-6
    for d in range(2):
        step = np.zeros(2)
        step[d] = eps
        num = (field_at(f, owner, pts + step)[0] - field_at(f, owner, pts - step)[0]) / (2 * eps)
        np.testing.assert_allclose(g[..., d], num, atol=1e-5)
    assert v.shape == (2, 5) and g.shape == (2, 5, 2)


@pytest.mark.parametrize("x", [10.2, 9.0, 28.0])
def test_a_curve_grazing_or_in_a_wall_is_moved_to_the_clearance(x):
    b = corridor()
    w = vertical(x)
    out = nudge(EMB, w, signed_distance(b), np.zeros(1, np.intp), Refinement(steps=8, clearance=1.5, reach=np.inf))
    pts = EMB.evaluate(out, 100)[0]
    assert curves_valid(EMB, out[None], b)[0, 0]
    assert pts[:, 0].min() >= 11.5 - 0.05 and pts[:, 0].max() <= 28.5 + 0.05
    # along the corridor it is the same curve
    np.testing.assert_allclose(pts[:, 1], EMB.evaluate(w, 100)[0, :, 1], atol=0.05)


def test_a_curve_with_enough_clearance_does_not_move():
    w = vertical(20.0)
    out = nudge(EMB, w, signed_distance(corridor()), np.zeros(1, np.intp), Refinement(steps=5))
    np.testing.assert_array_equal(out, w)


def test_a_curve_beyond_its_window_is_pulled_back_in():
    b = np.zeros((1, 40, 40), bool)
    w = EMB.fit([np.stack([np.linspace(5.0, 20.0, 50), np.linspace(-3.0, 20.0, 50)], axis=1)])
    assert not curves_valid(EMB, w[None], b)[0, 0]
    np.testing.assert_array_equal(nudge(EMB, w, signed_distance(b), np.zeros(1, np.intp), Refinement(steps=8)), w)
    out = nudge(EMB, w, signed_distance(b), np.zeros(1, np.intp), Refinement(steps=8, reach=np.inf))
    assert curves_valid(EMB, out[None], b)[0, 0]


def test_refined_draws_nudge_both_proposals_and_the_sampler_keeps_them():
    b = corridor(2)
    b[1, :, 20:] = True  # the second window's corridor is 10..19
    calls = []

    def fn(active, n):
        calls.append("own")
        x = np.where(np.asarray(active) == 0, 9.7, 20.3)  # each just inside its window's wall
        return np.stack([np.repeat(vertical(v), n, axis=0) for v in x])

    def alt(active, n):
        calls.append("alt")
        return fn(active, n)

    d = Draws(fn, None, alt, np.array([True, True]))
    r = Refinement(steps=8, reach=np.inf)  # rescues curves in walls
    w = refined(d, EMB, b, r)
    for draw in (w.fn, w.alternative):
        out = draw(np.array([0, 1]), 3)
        assert out.shape == (2, 3, 2 * EMB.n_basis)
        assert curves_valid(EMB, out, b).all()
    assert refined(d, EMB, b, Refinement(steps=0)) is d
    plain = sample_windows(Draws(fn), EMB, b, 5, max_attempts=64)
    nudged = sample_windows(Draws(fn), EMB, b, 5, max_attempts=64, refine=r)
    assert plain.n_valid == 0 and (np.bincount(nudged.window, minlength=2) == 5).all()


def test_soft_cells_are_not_walls_to_the_nudge(monkeypatch):
    b = corridor()
    soft = np.zeros_like(b)
    soft[:, :, :10] = True  # the left side is unknown, not a wall
    seen = {}
    original = sampler.refined

    def spy(draws, embedding, walls, r):
        seen["walls"] = walls.copy()
        return original(draws, embedding, walls, r)

    monkeypatch.setattr(sampler, "refined", spy)

    def fn(active, n):
        return np.repeat(vertical(10.2)[None], len(active), axis=0).repeat(n, axis=1)

    sample_windows(Draws(fn), EMB, b, 1, max_attempts=32, soft=soft, refine=Refinement(steps=2))
    np.testing.assert_array_equal(seen["walls"], b & ~soft)


def test_bad_refinements_are_rejected():
    for bad in (dict(steps=-1), dict(clearance=0), dict(max_step=0), dict(points=1)):
        with pytest.raises(ValueError):
            Refinement(**bad)


def test_the_default_sampler_nudges_and_steps_0_draws_as_the_paper(tiny_model, synthetic_envs):
    """sample_map (the CLI) nudges by default; steps 0 or None give the paper's sampler; the node the same."""
    from octnet_core.maps import OccupancyMap
    from octnet_core.methods import sample_map
    from octnet_core.prediction import PredictionSettings, predict
    from octnet_core.refine import DEFAULT_REFINEMENT

    assert DEFAULT_REFINEMENT.active and PredictionSettings().refine_steps == DEFAULT_REFINEMENT.steps
    env = synthetic_envs[9]
    nudged = sample_map(tiny_model, env.map, 10, n_points=30, seed=1)
    plain = sample_map(tiny_model, env.map, 10, n_points=30, seed=1, refine=None)
    off = sample_map(tiny_model, env.map, 10, n_points=30, seed=1, refine=Refinement(steps=0))
    np.testing.assert_array_equal(plain.trajectories, off.trajectories)
    assert not np.array_equal(nudged.trajectories, plain.trajectories)
    m = OccupancyMap(env.map.data, 0.25, (0.0, 0.0, 0.0), env.id)
    common = dict(model_cell_size=0.25, trajectories_per_window=10, points_per_trajectory=30, body_radius=0.0,
                  symmetry_average=0.0, coarse_scale=0.0, stable_windows=False)  # sample_map: one stream
    for node, cli in ((PredictionSettings(refine_steps=0, **common), None), (PredictionSettings(**common),
                                                                             DEFAULT_REFINEMENT)):
        p = predict(tiny_model, m, node, seed=1)
        g = sample_map(tiny_model, m, 10, n_points=30, seed=1, max_attempts=node.max_attempts, refine=cli)
        np.testing.assert_array_equal(p.trajectories, g.trajectories)


def test_reach_nudges_exactly_the_candidates_that_lie_that_far_in():
    """Reach 0: candidates with every read point in free space (and in the window) move; the others stay as drawn."""
    rng = np.random.default_rng(3)
    b = corridor(3)
    b[1, 15:18, 12:16] = True  # a pillar
    xs = rng.uniform(5.0, 35.0, size=60)
    w = np.concatenate([vertical(x) for x in xs]) + rng.normal(0.0, 0.3, size=(60, 2 * EMB.n_basis))
    owner = rng.integers(0, 3, size=60)
    field = signed_distance(b)
    r = Refinement(steps=5, reach=0.0)
    pts = EMB.evaluate(w, r.points)
    value, _ = field_at(field, owner, pts)
    inside = ((pts >= 0.5) & (pts <= 39.5)).all(axis=(1, 2))
    free = (value >= 0).all(axis=1) & inside
    assert 0 < free.sum() < len(w)  # both kinds are in the batch
    got = nudge(EMB, w, field, owner, r)
    np.testing.assert_array_equal(got[~free], w[~free])
    every = Refinement(steps=5, reach=np.inf)
    np.testing.assert_allclose(got[free], nudge(EMB, w[free], field, owner[free], every), atol=1e-9)
