"""The window cache: with stable_windows, a map update draws only the windows it changed."""
import dataclasses

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from octnet_core.maps import OccupancyMap
from octnet_core.methods import default_model_path, load_model
from octnet_core.prediction import PredictionSettings, predict, prediction_heat
from octnet_core.window_cache import WindowCache, window_rows
from test_stable_windows import _halls

STABLE = dataclasses.replace(PredictionSettings(), stable_windows=True)


@pytest.fixture(scope="module")
def shipped():
    return load_model(default_model_path())


def test_a_windows_row_changes_with_each_thing_it_reads():
    rng = np.random.default_rng(0)
    grids = [rng.random((3, 40, 40)) < 0.3 for _ in range(2)]
    keys, per = np.array([1, 2, 3], np.uint64), np.array([20, 20, 20])
    base = window_rows(keys, per, *grids, None)
    assert base == window_rows(keys.copy(), per.copy(), *(g.copy() for g in grids), None)
    assert len(set(base)) == 3
    flipped = grids[1].copy()
    flipped[2, 39, 39] ^= True  # one cell of one grid of one window
    assert window_rows(keys, per, grids[0], flipped, None)[:2] == base[:2]
    assert window_rows(keys, per, grids[0], flipped, None)[2] != base[2]
    assert window_rows(np.array([1, 2, 4], np.uint64), per, *grids, None)[2] != base[2]  # another key
    assert window_rows(keys, np.array([20, 20, 10]), *grids, None)[2] != base[2]  # another count
    # a grid absent is not a grid of no cells
    assert window_rows(keys, per, *grids, np.zeros((3, 40, 40), bool)) != base


def _boxed(m: OccupancyMap) -> OccupancyMap:
    data = m.data.copy()
    data[40:80, 60:100] = 100  # a 2 m block in the first room
    return OccupancyMap(data, m.resolution, m.origin, m.name)


def test_a_map_update_draws_only_the_windows_it_changed_and_gives_what_a_fresh_prediction_gives(shipped):
    m, cache = _halls(), WindowCache()
    first = predict(shipped, m, STABLE, seed=4, cache=cache)
    assert first.n_cached == 0 and len(cache) == first.n_windows
    boxed = _boxed(m)
    update = predict(shipped, boxed, STABLE, seed=4, cache=cache)
    fresh = predict(shipped, boxed, STABLE, seed=4)
    assert fresh.n_cached == 0
    assert 0.6 * update.n_windows < update.n_cached < update.n_windows  # the windows about the block drawn again
    assert update.n_windows == fresh.n_windows and len(update.trajectories) == len(fresh.trajectories)
    assert np.array_equal(update.window, fresh.window)
    # the same samples, but for float32 rounding where a window's network ran in another batch
    twin = cdist(update.trajectories.reshape(len(update.trajectories), -1),
                 fresh.trajectories.reshape(len(fresh.trajectories), -1), "chebyshev").min(axis=1)
    assert np.mean(twin < 1e-4) > 0.99
    a, b = prediction_heat(update, STABLE), prediction_heat(fresh, STABLE)
    assert 0.5 * np.abs(a / a.sum() - b / b.sum()).sum() < 1e-3
    # the windows kept are the first prediction's to the bit: far from the block, the same samples
    far = (first.trajectories[..., 0] > 22.0).all(axis=1)
    kept = (update.trajectories[..., 0] > 22.0).all(axis=1)
    assert far.sum() > 100 and np.array_equal(first.trajectories[far], update.trajectories[kept])
    again = predict(shipped, boxed, STABLE, seed=4, cache=cache)  # the same map again: every window kept
    assert again.n_cached == again.n_windows and np.array_equal(again.trajectories, update.trajectories)
    # the published paths are chosen from the last ones' clusters: most of them published again
    published = [{np.round(x, 9).tobytes() for x in p.paths} for p in (first, update, fresh)]
    assert len(published[0] & published[1]) >= 65  # 75 of 100 measured; 46 without the last clusters


def test_other_settings_or_seed_draw_again_and_a_prediction_cut_short_leaves_the_cache_as_it_was(shipped):
    m, cache = _halls(), WindowCache()
    predict(shipped, m, STABLE, seed=4, cache=cache)
    n = len(cache)
    assert predict(shipped, m, STABLE, seed=5, cache=cache).n_cached == 0  # another seed: other streams
    other = dataclasses.replace(STABLE, trajectories_per_window=10)
    assert predict(shipped, m, other, seed=5, cache=cache).n_cached == 0  # other settings empty it
    assert predict(shipped, m, other, seed=5, cache=cache).n_cached == n
    calls = []
    predict(shipped, _boxed(m), other, seed=5, cache=cache, cancelled=lambda: calls.append(1) or len(calls) > 2)
    assert predict(shipped, m, other, seed=5, cache=cache).n_cached == n  # the cut-short one was not kept
    plain = predict(shipped, m, dataclasses.replace(other, stable_windows=False), seed=5, cache=cache)
    assert plain.n_cached == 0  # without stable_windows the cache is not read


def test_the_observed_runs_join_the_windows_kept(shipped):
    m, cache = _halls(), WindowCache()
    walk = np.stack([np.linspace(1.0, 50.0, 200), np.full(200, 9.0)], axis=1)  # along the hall, metres
    a = predict(shipped, m, STABLE, seed=4, cache=cache)
    b = predict(shipped, m, STABLE, seed=4, cache=cache, observed=[walk])
    fresh = predict(shipped, m, STABLE, seed=4, observed=[walk])
    assert b.n_cached == b.n_windows and b.n_observed > 0 and b.n_observed == fresh.n_observed
    assert np.array_equal(b.trajectories[:len(a.trajectories)], a.trajectories)
    np.testing.assert_allclose(b.weights, fresh.weights, atol=1e-9)


def test_unknown_seen_to_be_wall_draws_again_the_windows_whose_paths_could_run_on_into_it(shipped):
    """The same blocked cells, the same walkable ones: only where a path may run on into (unknown) differs."""
    m = _halls()
    data = np.pad(m.data, 37, constant_values=-1)
    data[37:57, 400:600] = -1  # a stretch of the hall's wall not seen yet: paths may run on into it
    data[37:57, 1000:1100] = -1  # another, still not seen after the update (a SLAM map has such frontiers)
    before = OccupancyMap(data, 0.05, (m.origin[0] - 1.85, m.origin[1] - 1.85, 0.0), m.name)
    seen = data.copy()
    seen[37:57, 400:600] = 100  # ... now seen: wall
    after = OccupancyMap(seen, 0.05, before.origin, m.name)
    s = dataclasses.replace(STABLE, unknown_as_open=False)  # unknown reads as wall for the model too
    cache = WindowCache()
    predict(shipped, before, s, seed=4, cache=cache)
    update, fresh = predict(shipped, after, s, seed=4, cache=cache), predict(shipped, after, s, seed=4)
    assert 0 < update.n_cached < update.n_windows
    assert len(update.trajectories) == len(fresh.trajectories) and update.n_cut == fresh.n_cut
    np.testing.assert_allclose(update.trajectories, fresh.trajectories, atol=1e-4)


def test_a_turned_building_keeps_its_angle_and_windows_as_its_map_grows(shipped):
    """A SLAM map's frame is where the robot started: its building at any angle, re-estimated at every update."""
    import math

    from octnet_core.orientation import aligned, wall_angle

    m = _halls()
    data = np.pad(m.data, 37, constant_values=-1)
    data[37:57, 1000:1100] = -1  # a stretch of the hall's wall not seen (a frontier, in both maps)
    turned = aligned(OccupancyMap(data, 0.05, (0.0, 0.0, 0.0), m.name), math.radians(30))
    after = OccupancyMap(turned.data, 0.05, (-10.0, 4.0, 0.0), m.name)  # mapped at 30 degrees to the building
    seen = after.data.copy()
    seen[:, :500] = -1  # first seen: all but its left part
    before = OccupancyMap(seen, 0.05, after.origin, m.name)
    a, b = wall_angle(before), wall_angle(after)
    assert abs(math.degrees(a - b)) > 0.01  # the estimate moves as the map grows
    cache = WindowCache()
    predict(shipped, before, STABLE, seed=4, cache=cache)
    update = predict(shipped, after, STABLE, seed=4, cache=cache)
    assert update.n_cached > 0.3 * update.n_windows  # turned by the first map's angle: its windows are there
    far = (update.trajectories[..., 0] > 30.0).all(axis=1)  # 30 m from where the map grew
    assert far.sum() > 100


def test_with_stable_windows_a_windows_observed_runs_do_not_change_with_another_windows(shipped):
    """More runs than a window keeps (4 x trajectories_per_window): which it keeps is its own draw."""
    m = _halls()
    xs = np.linspace(35.0, 55.0, 60)
    walks = [np.stack([xs, np.full(60, 4.5 + 0.01 * i)], axis=1) for i in range(100)]  # 100 people, far right
    near = np.stack([np.linspace(0.0, 10.0, 30), np.full(30, 5.0)], axis=1)  # one more, far left
    s = dataclasses.replace(STABLE, trajectories_per_window=5)  # keeps 20 runs of a window's 100

    def far_runs(observed):
        p = predict(shipped, m, s, seed=4, observed=observed)
        runs = p.trajectories[len(p.trajectories) - p.n_observed:]
        return runs[(runs[..., 0] > 30.0).all(axis=1)]

    a, b = far_runs(walks), far_runs([near] + walks)
    assert len(a) > 50 and a.shape == b.shape
    assert np.array_equal(np.sort(a.reshape(len(a), -1), axis=0), np.sort(b.reshape(len(b), -1), axis=0))


def test_a_kept_window_holds_its_own_samples_not_a_view_of_the_batch_it_was_drawn_in(shipped):
    cache = WindowCache()
    predict(shipped, _halls(), STABLE, seed=4, cache=cache)
    stored = [w for store in cache._store.values() for w in store.values()]
    assert stored and all(w.points.base is None and w.cut.base is None for w in stored)
