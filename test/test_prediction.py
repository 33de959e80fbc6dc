
import dataclasses

import numpy as np
import pytest

from octnet_core.maps import OccupancyMap
from octnet_core.prediction import NoFreeSpaceError, PredictionSettings, predict


def _corridors(h, w, res, origin):
    """Build a large map of walls with a grid of free corridors and an unknown border strip."""
    data = np.full((h, w), 100, np.int8)
    step, width = int(6 / res), int(2 / res)  # corridors 2 m wide every 6 m
    for r in range(step // 2, h, step):
        data[r:r + width, :] = 0
    for c in range(step // 2, w, step):
        data[:, c:c + width] = 0
    data[: h // 20] = -1
    return OccupancyMap(data, res, origin, "big")


@pytest.mark.parametrize("shape, res, origin", [
    ((2000, 2000), 0.05, (-50.0, -50.0, 0.0)),
    ((300, 450), 0.1, (3.0, -7.0, 0.7)),  # rotated origin
])
def test_every_pose_lies_in_free_space_of_the_input_map(tiny_model, shape, res, origin):
    m = _corridors(*shape, res, origin)
    s = PredictionSettings(model_cell_size=0.5, trajectories_per_window=3, max_attempts=300)
    p = predict(tiny_model, m, s, seed=1)
    assert p.n_windows > 1 and len(p.trajectories) > 0
    assert p.trajectories.shape[1:] == (50, 2)
    grid = m.world_to_grid(p.trajectories)
    assert not m.cells_blocked(grid).any()
    assert np.array_equal(p.trajectories, predict(tiny_model, m, PredictionSettings(
        model_cell_size=0.5, trajectories_per_window=3, max_attempts=300), seed=1).trajectories)


def _dotted_corridors(value: int, seed: int) -> tuple[OccupancyMap, OccupancyMap]:
    """Return a corridor map at 0.1 m and the same with 60 one-cell dots of ``value``, free all round, apart."""
    clean = _corridors(300, 450, 0.1, (3.0, -7.0, 0.0))
    data = clean.data.copy()
    rows, cols = np.nonzero(data[1:-1, 1:-1] == 0)
    apart = np.array([(data[r:r + 3, c:c + 3] == 0).all() and r % 3 == c % 3 == 0 for r, c in zip(rows, cols)])
    pick = np.random.default_rng(seed).choice(np.flatnonzero(apart), 60, replace=False)  # none touches another
    data[rows[pick] + 1, cols[pick] + 1] = value
    return clean, OccupancyMap(data, clean.resolution, clean.origin, "dotted")


def test_specks_read_as_free_give_the_clean_maps_prediction_and_heat_map(tiny_model):
    from octnet_core.prediction import prediction_heat

    clean, noisy = _dotted_corridors(100, 3)  # 60 one-cell specks of SLAM noise in the corridors
    s = PredictionSettings(model_cell_size=0.5, trajectories_per_window=3, max_attempts=300)
    cleaned = dataclasses.replace(s, min_obstacle_area=0.02)  # one cell is 0.01 m^2
    a, b = predict(tiny_model, clean, s, seed=1), predict(tiny_model, noisy, cleaned, seed=1)
    assert b.n_specks == 60
    assert a.n_specks == 0 and len(a.trajectories) > 0
    assert np.array_equal(a.trajectories, b.trajectories) and np.array_equal(a.window, b.window)
    heat = prediction_heat(a, s, resolution=0.5)
    assert np.array_equal(heat, prediction_heat(b, cleaned, resolution=0.5))
    as_walls = predict(tiny_model, noisy, s, seed=1)  # read as walls, the specks move the samples
    assert as_walls.n_specks == 0 and not np.array_equal(as_walls.trajectories, a.trajectories)


def test_holes_of_unknown_read_as_free_give_the_clean_maps_prediction_and_heat_map(tiny_model):
    from octnet_core.prediction import prediction_heat

    clean, holey = _dotted_corridors(-1, 4)  # 60 one-cell holes: cells a SLAM map's beams passed between
    s = PredictionSettings(model_cell_size=0.5, trajectories_per_window=3, max_attempts=300)  # holes under 0.1 m^2
    a, b = predict(tiny_model, clean, s, seed=1), predict(tiny_model, holey, s, seed=1)
    assert b.n_holes == 60 and a.n_holes == 0 and len(a.trajectories) > 0
    assert np.array_equal(a.trajectories, b.trajectories) and np.array_equal(a.window, b.window)
    assert np.array_equal(prediction_heat(a, s, resolution=0.5), prediction_heat(b, s, resolution=0.5))
    blocking = dataclasses.replace(s, unknown_hole_area=0.0)  # read as unknown, the holes move the samples
    as_unknown = predict(tiny_model, holey, blocking, seed=1)
    assert as_unknown.n_holes == 0 and not np.array_equal(as_unknown.trajectories, a.trajectories)
    assert predict(tiny_model, holey, dataclasses.replace(s, unknown_hole_area=0.005), seed=1).n_holes == 0


def test_maps_without_free_windows_raise_a_named_error(tiny_model):
    m = OccupancyMap(np.full((50, 50), 100, np.int8), 0.05)
    with pytest.raises(NoFreeSpaceError, match="free space"):
        predict(tiny_model, m)
    unknown = OccupancyMap(np.full((50, 50), -1, np.int8), 0.05)
    with pytest.raises(NoFreeSpaceError):
        predict(tiny_model, unknown)
    # a free map smaller than the share of a window it would need: the message says how much there is
    small = OccupancyMap(np.zeros((10, 10), np.int8), 0.05)  # 0.5 m square: 2 x 2 cells of 0.25 m
    with pytest.raises(NoFreeSpaceError, match=r"0.25 m\^2 of free space at that cell size, 5 m\^2 needed.*"
                                              r"nor at a finer cell size down to 0.1 m \(min_cell_size"):
        predict(tiny_model, small, PredictionSettings(model_cell_size=0.25))
    # no finer try: the error at the size asked for alone
    with pytest.raises(NoFreeSpaceError, match=r"needed in one window$"):
        predict(tiny_model, small, PredictionSettings(model_cell_size=0.25, min_cell_size=0.0))


def test_attempt_budget_per_window_and_hopeless_windows_stop_early(tiny_model, synthetic_envs):
    # window 0 is a map like the model's training maps; the other two are free only in a 3x3
    # pocket where no curve fits, so each gives up after a quarter of its attempts
    data = np.full((40, 120), 100, np.int8)
    data[:, :40] = synthetic_envs[0].map.data
    for c in (40, 80):
        data[10:13, c + 10:c + 13] = 0
    m = OccupancyMap(data, 0.5)
    s = PredictionSettings(model_cell_size=0.5, window_stride=40, min_free_fraction=0.005, trajectories_per_window=5,
                           max_attempts=2000, coarse_scale=0.0)
    p = predict(tiny_model, m, s, seed=0)
    assert p.n_windows == 3
    assert set(p.window.tolist()) == {0}  # paths only where they fit
    assert p.attempts <= 3 * s.max_attempts
    # each pocket stops after a quarter of its budget, overshooting by less than a round (512);
    # without the early stop they would draw all 2 x 2000
    assert p.attempts < s.max_attempts + 2 * (s.max_attempts // 4 + 512)


def test_valid_never_exceeds_attempts_and_paths_per_window_are_capped(tiny_model):
    m = _corridors(400, 400, 0.1, (0.0, 0.0, 0.0))
    s = PredictionSettings(model_cell_size=0.5, trajectories_per_window=4, max_attempts=500)
    p = predict(tiny_model, m, s, seed=3)
    assert p.valid <= p.attempts <= p.n_windows * 500
    assert np.bincount(p.window, minlength=p.n_windows).max() <= 4


def test_settings_are_range_checked():
    with pytest.raises(ValueError, match="window_stride"):
        PredictionSettings(window_stride=0)
    with pytest.raises(ValueError, match="model_cell_size"):
        PredictionSettings(model_cell_size=float("nan"))


def test_the_cli_path_and_the_node_path_give_identical_trajectories(tiny_model, synthetic_envs):
    """The CLI's path and the node's path give identical trajectories.

    One map of the model's window shape: sample_map (what `octnet generate` runs) and predict at
    the map's own cell size (what the node runs) are the same loop with one window (with no body
    radius: the window path checks the model's cells, as the training maps are drawn; with no
    symmetry average: the window path draws as the model is saved, a real map's windows average;
    without stable_windows: sample_map draws every window from one stream, the node's default from
    each window's own).
    """
    from octnet_core.methods import sample_map

    got = 0
    for env in synthetic_envs[8:]:
        m = OccupancyMap(env.map.data, 0.25, (1.5, -2.0, 0.3), env.id)
        g = sample_map(tiny_model, m, 10, n_points=30, seed=4, max_attempts=20000)
        p = predict(tiny_model, m, PredictionSettings(model_cell_size=0.25, trajectories_per_window=10,
                                                      points_per_trajectory=30, max_attempts=20000,
                                                      body_radius=0.0, symmetry_average=0.0, coarse_scale=0.0,
                                                      stable_windows=False),
                    seed=4)
        assert p.n_windows == 1
        assert np.array_equal(g.trajectories, p.trajectories)
        assert (g.attempts, g.valid) == (p.attempts, p.valid)
        got += len(g.trajectories)
    assert got > 0


def test_default_parameters_give_paths_on_a_large_map_with_a_free_exterior():
    """A 140 x 60 m mall whose car park is free space: the default cell size is not fooled by it."""
    from octnet_core.methods import default_model_path, load_model
    from octnet_core.synthetic import mall_map

    m = mall_map()
    p = predict(load_model(default_model_path()), m, PredictionSettings(), seed=0)
    assert p.cell_size == 0.25 and p.n_windows > 200
    assert 50 <= len(p.paths) <= PredictionSettings().max_paths < p.n_routes
    assert p.n_specks > 1000  # its laser speckle, single cells, is read as free (min_obstacle_area's default)...
    assert not p.map.cells_blocked(p.map.world_to_grid(np.concatenate(p.paths))).any()  # ...and nothing else
    assert np.array_equal(p.map.data != m.data, (m.data == 100) & (p.map.data == 0))
    inside = [q for q in p.paths if ((q[:, 0] > 21) & (q[:, 0] < 119) & (q[:, 1] > 13) & (q[:, 1] < 47)).all()]
    assert inside  # the building's concourse and shops, not only the car park


def _arena() -> OccupancyMap:
    """Return a 5 m square arena walled all round, 3 x 3 pillars 0.3 m square 1.2 m apart (a TurtleBot3 sandbox)."""
    d = np.full((160, 160), -1, np.int8)
    d[30:130, 30:130] = 100
    d[32:128, 32:128] = 0
    for y in (56, 80, 104):
        for x in (56, 80, 104):
            d[y - 3:y + 3, x - 3:x + 3] = 100
    return OccupancyMap(d, 0.05, (-4.0, -4.0, 0.0), "arena")


def test_a_map_too_small_for_people_sized_windows_is_drawn_at_half_the_cell_size():
    """Nothing fits at 0.25 m cells between the pillars; min_cell_size draws it again at 0.125 m, as asked for there."""
    from octnet_core.methods import default_model_path, load_model

    model, m = load_model(default_model_path()), _arena()
    none = predict(model, m, PredictionSettings(min_cell_size=0.0), seed=0)
    assert len(none.trajectories) == 0 and none.cell_size == 0.25 and none.requested_cell_size == 0.0
    p = predict(model, m, PredictionSettings(), seed=0)
    assert PredictionSettings().min_cell_size == 0.1 and p.cell_size == 0.125 and p.requested_cell_size == 0.25
    direct = predict(model, m, PredictionSettings(model_cell_size=0.125), seed=0)
    assert len(p.paths) > 0 and np.array_equal(p.trajectories, direct.trajectories)
    assert direct.requested_cell_size == 0.0  # something drew at the size asked for: no finer try
    assert not p.map.cells_blocked(p.map.world_to_grid(np.concatenate(p.paths))).any()
    # a floor above the next half: no finer try, the prediction at the size asked for as it is
    floor = predict(model, m, PredictionSettings(min_cell_size=0.2), seed=0)
    assert len(floor.trajectories) == 0 and floor.requested_cell_size == 0.0


def test_samples_in_proportion_to_free_area_when_asked(tiny_model):
    from octnet_core.prediction import samples_per_window
    from octnet_core.windows import tile

    grid = np.ones((40, 80), bool)
    grid[5:35, 2:78] = False
    grid[5:30, 45:78] = True  # the right half has far less free space
    w = tile(grid, 40, 20, cell_size=0.25)
    n = samples_per_window(w, 10)
    assert n.mean() == pytest.approx(10, abs=1) and n[np.argmin(w.offsets[:, 0])] > n[np.argmax(w.offsets[:, 0])]
    m = OccupancyMap(np.where(grid, 100, 0).astype(np.int8), 0.25)
    s = PredictionSettings(model_cell_size=0.25, trajectories_per_window=4, max_attempts=500, samples_by_free_area=True)
    p = predict(tiny_model, m, s, seed=0)
    assert not m.cells_blocked(m.world_to_grid(p.trajectories)).any()


def test_paths_keep_body_radius_clear_of_blocked_cells(tiny_model):
    """body_radius: no pose nearer blocked space than the radius allows (to within a model cell); nearer without it."""
    from scipy.spatial import cKDTree

    m = _corridors(300, 450, 0.1, (3.0, -7.0, 0.7))  # corridors 2 m wide
    rows, cols = np.nonzero(m.blocked())
    walls = cKDTree(m.grid_to_world(np.stack([cols + 0.5, rows + 0.5], axis=1)))  # blocked cells' centres

    def nearest_wall(radius):
        s = PredictionSettings(model_cell_size=0.25, trajectories_per_window=10, max_attempts=2000, body_radius=radius,
                               align_to_walls=False)
        p = predict(tiny_model, m, s, seed=0)
        assert len(p.trajectories) > 20
        return walls.query(p.trajectories.reshape(-1, 2))[0].min()

    # a free model cell's centre lies over 2 cells (0.5 m) from every blocked one's, so a pose in
    # it is at least 0.5 m - sqrt(2) x 0.25 m from any blocked source cell inside those
    assert nearest_wall(0.5) >= 0.5 - np.sqrt(2) * 0.25
    assert nearest_wall(0.0) < 0.5 - np.sqrt(2) * 0.25


def _drawn_twice(env):
    """Draw the training-like map ``env`` with each cell as 2 x 2 cells of 0.25 m (80 x 80, a 20 m square)."""
    return OccupancyMap(np.kron(env.map.data, np.ones((2, 2), np.int8)), 0.25)


def test_a_coarse_tiling_is_pooled_with_the_model_cell_size(tiny_model, synthetic_envs):
    """coarse_scale 2: the map is also tiled at twice the cell size; both tilings' samples form one set."""
    m = _drawn_twice(synthetic_envs[0])  # at 0.5 m cells it is the training map itself
    kw = dict(model_cell_size=0.25, body_radius=0.0, align_to_walls=False, trajectories_per_window=6)
    one = predict(tiny_model, m, PredictionSettings(coarse_scale=0.0, **kw), seed=3)
    both = predict(tiny_model, m, PredictionSettings(**kw), seed=3)
    assert PredictionSettings().coarse_scale == 2.0 and one.n_coarse_windows == 0 and one.coarse_cell_size == 0.0
    assert both.coarse_cell_size == 0.5 and both.n_coarse_windows == 1  # 40 cells of 0.5 m cover the map
    assert both.n_windows == one.n_windows + 1
    fine = both.window < one.n_windows
    assert np.array_equal(both.trajectories[fine], one.trajectories)  # the fine tiling as without the coarse
    coarse = both.trajectories[~fine]
    assert len(coarse) and (both.window[~fine] == one.n_windows).all()
    assert not m.cells_blocked(m.world_to_grid(coarse)).any()  # checked on the map like the others
    # a map too small for a coarse window with enough free space: the fine tiling alone
    small = OccupancyMap(synthetic_envs[0].map.data, 0.25)  # 10 m: its coarse window is 3/4 padding
    share = float((~small.blocked()).mean())
    p = predict(tiny_model, small, PredictionSettings(min_free_fraction=0.6 * share, **kw), seed=3)
    assert p.n_coarse_windows == 0 and p.n_windows == 1


def _fields(p):
    return (p.trajectories, p.window, p.attempts, p.valid, p.n_windows, p.n_coarse_windows, p.coarse_cell_size,
            p.n_cut, p.n_read_both, p.n_observed, p.weights, p.paths, p.n_routes)


def _same(a, b):
    names = ("trajectories", "window", "attempts", "valid", "n_windows", "n_coarse_windows", "coarse_cell_size",
             "n_cut", "n_read_both", "n_observed", "weights", "paths", "n_routes")
    for name, x, y in zip(names, _fields(a), _fields(b)):
        if isinstance(x, list):
            assert len(x) == len(y) and all(np.array_equal(u, v) for u, v in zip(x, y)), name
        else:
            assert (np.array_equal(x, y) if x is not None else y is None), name


@pytest.mark.parametrize("observed", [False, True])
def test_the_tilings_on_two_threads_give_the_samples_of_one_after_the_other(tiny_model, synthetic_envs,
                                                                           observed):
    """parallel_tilings: the coarse tiling beside the first gives every sample, route and count as in turn."""
    m = _corridors(400, 500, 0.05, (1.0, 2.0, 0.0))  # unknown strip: both readings, cuts, second proposals
    walked = [np.asarray(t) * 0.5 for t in synthetic_envs[0].trajectories[:5]] if observed else None
    kw = dict(model_cell_size=0.25, trajectories_per_window=4, max_attempts=400)
    fresh = dataclasses.replace(tiny_model)  # no reference features kept yet: both threads fill them at once
    both = predict(fresh, m, PredictionSettings(**kw), seed=5, observed=walked)
    assert PredictionSettings().parallel_tilings and both.n_coarse_windows > 0
    _same(both, predict(tiny_model, m, PredictionSettings(parallel_tilings=False, **kw), seed=5, observed=walked))


def test_a_prediction_depends_on_its_map_and_seed_not_on_the_predictions_before(tiny_model, synthetic_envs,
                                                                              monkeypatch):
    """The second proposal's reference mixtures are each draws call's own (they round as their batch does)."""
    from octnet_core.octnet import ReferenceMixtures
    asked = []
    call = ReferenceMixtures.__call__
    monkeypatch.setattr(ReferenceMixtures, "__call__", lambda self, rows: asked.append(len(rows)) or call(self, rows))
    m = _corridors(400, 500, 0.05, (1.0, 2.0, 0.0))
    kw = dict(model_cell_size=0.25, trajectories_per_window=4, max_attempts=400)
    used = dataclasses.replace(tiny_model)
    predict(used, _drawn_twice(synthetic_envs[3]), PredictionSettings(**kw), seed=2)
    predict(used, m, PredictionSettings(**kw), seed=4)
    assert asked  # the second proposal was drawn
    _same(predict(used, m, PredictionSettings(**kw), seed=5),
          predict(dataclasses.replace(tiny_model), m, PredictionSettings(**kw), seed=5))


def test_a_prediction_cut_short_in_the_first_tiling_drops_the_coarse_one(tiny_model):
    m = _corridors(400, 500, 0.05, (0.0, 0.0, 0.0))
    kw = dict(model_cell_size=0.25, trajectories_per_window=4, max_attempts=400)
    calls = {"n": 0}

    def after(n):  # true from the nth question on (each tiling asks before each sampling round)
        def cancelled():
            calls["n"] += 1
            return calls["n"] > n
        return cancelled

    for parallel in (False, True):
        calls["n"] = 0
        p = predict(tiny_model, m, PredictionSettings(parallel_tilings=parallel, **kw), seed=0, cancelled=after(0))
        assert p.n_coarse_windows == 0 and p.coarse_cell_size == 0.0 and len(p.trajectories) == 0
    never = predict(tiny_model, m, PredictionSettings(**kw), seed=0, cancelled=lambda: False)
    _same(never, predict(tiny_model, m, PredictionSettings(**kw), seed=0))


def test_the_first_tilings_error_is_raised_with_the_coarse_one_on_its_thread(tiny_model, monkeypatch):
    """An error in the first tiling stops the coarse one's sampling and is raised as it is."""
    import threading

    import octnet_core.prediction as prediction
    real, seen = prediction._sample_scale, {}

    def failing(model, m, cell, s, seed, cancelled, observed, cache=None):
        if threading.current_thread() is threading.main_thread():
            raise NoFreeSpaceError("no window (a test)")
        seen["cut"] = cancelled  # the coarse tiling's stop: set once the first one failed
        return real(model, m, cell, s, seed, cancelled, observed, cache)

    monkeypatch.setattr(prediction, "_sample_scale", failing)
    m = _corridors(400, 500, 0.05, (0.0, 0.0, 0.0))
    with pytest.raises(NoFreeSpaceError, match="a test"):
        predict(tiny_model, m, PredictionSettings(model_cell_size=0.25, trajectories_per_window=4), seed=0)
    assert seen["cut"]()


def test_observed_runs_come_after_every_tilings_samples(tiny_model, synthetic_envs):
    m = _drawn_twice(synthetic_envs[0])
    walked = [np.asarray(t) * 0.5 for t in synthetic_envs[0].trajectories[:5]]  # the map's cells -> metres
    p = predict(tiny_model, m, PredictionSettings(model_cell_size=0.25, body_radius=0.0, align_to_walls=False,
                                                  consensus_power=0.0), seed=0, observed=walked)
    assert p.n_coarse_windows == 1 and p.n_observed > 0
    assert (p.window[:-p.n_observed] == p.n_windows - 1).any()  # the coarse window's samples before the runs
    assert np.allclose(p.weights[:-p.n_observed], 1.0) and (p.weights[-p.n_observed:] > 0).all()
    assert (p.window[-p.n_observed:] == p.n_windows - 1).any()  # the coarse window learnt from them too
    assert (p.window[-p.n_observed:] < p.n_windows - 1).any()  # and the fine ones


@pytest.mark.parametrize("average", [0.0, 1.0])
def test_components_are_rescued_only_when_the_node_asks(tiny_model, monkeypatch, average):
    """rescue_components (off by default) decides whether the model's rescue_temperature pilots the windows."""
    import dataclasses

    from octnet_core.octnet import OCTNet
    calls = []
    pilot = OCTNet.rescued_temperatures

    def counted(self, *args, **kwargs):
        calls.append(len(args[1]))  # the windows piloted
        return pilot(self, *args, **kwargs)

    monkeypatch.setattr(OCTNet, "rescued_temperatures", counted)
    hot = dataclasses.replace(tiny_model, config=dataclasses.replace(tiny_model.config, rescue_temperature=1.0,
                                                                    temperature=0.25))
    m = _corridors(300, 450, 0.1, (3.0, -7.0, 0.7))
    kw = dict(model_cell_size=0.5, trajectories_per_window=3, max_attempts=300, symmetry_average=average)
    assert not PredictionSettings().rescue_components
    off = predict(hot, m, PredictionSettings(**kw), seed=2)
    assert calls == [] and len(off.trajectories)
    cold = dataclasses.replace(tiny_model, config=dataclasses.replace(tiny_model.config, temperature=0.25))
    assert np.array_equal(predict(cold, m, PredictionSettings(**kw), seed=2).trajectories, off.trajectories)
    on = predict(hot, m, PredictionSettings(rescue_components=True, **kw), seed=2)
    assert calls and sum(calls) == on.n_windows  # every window piloted (3 components, 24 averaged: small enough)
    assert len(on.trajectories) and not m.cells_blocked(m.world_to_grid(on.trajectories)).any()


def test_the_node_heat_map_grows_its_blur_in_open_space_only(tiny_model):
    from octnet_core.heatmap import clearance_grid, density_grid
    from octnet_core.prediction import prediction_grid, prediction_heat

    data = np.zeros((240, 240), np.int8)  # a 24 m square hall at 0.1 m, walled
    data[:3], data[-3:], data[:, :3], data[:, -3:] = 100, 100, 100, 100
    m = OccupancyMap(data, 0.1, (1.0, 2.0, 0.0), "hall")
    s = PredictionSettings(model_cell_size=0.5, trajectories_per_window=5, max_attempts=300)
    p = predict(tiny_model, m, s, seed=0)
    assert len(p.trajectories) > 0
    flat = dataclasses.replace(s, blur_per_clearance=0.0)
    grown, res = prediction_grid(p, s, 0.25)
    plain, _ = prediction_grid(p, flat, 0.25)
    want, _ = density_grid(m, list(p.trajectories), 0.25, 0.5, p.weights, s.occupied_threshold, p.n_observed,
                           s.clearance_power, s.clearance_cap, s.blur_per_clearance)
    assert s.blur_per_clearance == 0.25 and np.array_equal(grown, want)  # the node's grid takes the setting
    open_space = clearance_grid(m, res) > 4.0  # where a quarter of the clearance is over heatmap_blur's 0.5 m
    assert open_space.any() and not np.array_equal(grown[open_space], plain[open_space])
    heat, flat_heat = prediction_heat(p, s, resolution=0.25), prediction_heat(p, flat, resolution=0.25)
    near = clearance_grid(m, 0.25) * 0.25 <= 0.5
    assert not np.allclose(heat, flat_heat)
    # by the walls the blur is heatmap_blur's; the shaping's rescaling to the total moves them alike
    ratio = heat[near & (flat_heat > 1e-9)] / flat_heat[near & (flat_heat > 1e-9)]
    assert np.allclose(ratio, ratio[0], rtol=1e-6)
