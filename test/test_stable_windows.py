"""stable_windows: windows on a lattice fixed in the map frame, each drawing from a stream of its own."""
import dataclasses

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from octnet_core.maps import OccupancyMap
from octnet_core.methods import default_model_path, load_model
from octnet_core.prediction import (PredictionSettings, StableWindowsError, predict, prediction_grid,
                                    prediction_heat)
from octnet_core.streams import KeyedNoise, window_keys
from octnet_core.windows import tile


def test_a_windows_numbers_depend_on_its_key_and_draw_alone_not_on_the_calls_or_the_batch():
    keys = window_keys(7, 0, np.array([[0, 0], [3, -2], [40, 8]]))
    a, b = KeyedNoise(keys), KeyedNoise(keys)
    first = a.uniform(np.array([0, 1, 2]), 3, 4, "draw normal")
    rest = a.uniform(np.array([2, 0]), 5, 4, "draw normal")
    whole = b.uniform(np.array([2]), 8, 4, "draw normal")[0]  # window 2 alone, in one call
    assert np.array_equal(np.concatenate([first[2], rest[0]]), whole)
    assert not np.array_equal(first[0], first[1])  # windows differ
    other = KeyedNoise(keys).uniform(np.array([2]), 8, 4, "draw components")[0]
    assert not np.isclose(other, whole).any()  # purposes never share numbers
    assert len(set(window_keys(7, 0, np.array([[0, 0], [0, 1], [1, 0]])).tolist())
               | set(window_keys(8, 0, np.array([[0, 0]]))) | set(window_keys(7, 1, np.array([[0, 0]])))) == 5
    big = KeyedNoise(keys).normal(np.arange(3), 20000, 2, "draw normal")
    u = KeyedNoise(keys).uniform(np.arange(3), 20000, 2, "pilot normal")
    assert 0 < u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.01
    assert abs(big.mean()) < 0.02 and abs(big.std() - 1) < 0.02


def test_anchored_windows_lie_on_the_lattice_but_at_the_edges_cover_every_free_cell_and_stay_as_the_grid_grows():
    blocked = np.ones((90, 130), bool)
    blocked[5:83, 9:121] = False
    blocked[30:32, 20:100] = True
    anchor, size, stride = (-13, 6), 40, 20
    win = tile(blocked, size, stride, 0.0, 1.0, anchor=anchor)
    cols, rows = sorted(set(win.offsets[:, 0].tolist())), sorted(set(win.offsets[:, 1].tolist()))
    assert cols[0] == 9 and cols[-1] == 121 - size and rows[0] == 5 and rows[-1] == 83 - size  # flush at the edges
    assert all((c + anchor[0]) % stride == 0 for c in cols[1:-1]) and len(cols) > 3  # on the lattice between
    assert all((r + anchor[1]) % stride == 0 for r in rows[1:-1]) and len(rows) > 2
    covered = np.zeros_like(blocked)
    for c, r in win.offsets:
        covered[r:r + size, c:c + size] = True
    assert covered[~blocked].all()
    grown = np.pad(blocked, ((7, 0), (11, 3)), constant_values=True)  # 11 columns and 7 rows more
    grown[:12, 11:60] = False  # seen there: free, below and beside the old free space
    later = tile(grown, size, stride, 0.0, 1.0, anchor=(anchor[0] - 11, anchor[1] - 7))
    inner = {(c, r) for c, r in win.offsets.tolist() if c in cols[1:-1] and r in rows[1:-1]}
    moved = {tuple(o) for o in (later.offsets - (11, 7)).tolist()}
    assert inner <= moved  # every inner window is still there, with its content
    for c, r in inner:
        i = np.flatnonzero((later.offsets == (c + 11, r + 7)).all(axis=1))[0]
        assert np.array_equal(later.blocked[i], win.blocked[np.flatnonzero((win.offsets == (c, r)).all(axis=1))[0]])


def test_a_free_extent_smaller_than_a_window_gets_the_window_it_gets_without_an_anchor():
    room = np.ones((14, 14), bool)
    room[1:13, 1:13] = False  # a 3 x 3 m room at 0.25 m cells: smaller than a window
    big = np.ones((90, 90), bool)
    big[50:62, 30:42] = False  # the same room on a larger grid
    for grid in (room, big):
        a, b = tile(grid, 40, 20, 0.05, 1.0), tile(grid, 40, 20, 0.05, 1.0, anchor=(7, -3))
        assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.blocked, b.blocked)


def _halls() -> OccupancyMap:
    """Return a 60 x 14 m building at 0.05 m: a long hall with rooms off it, walls with doors."""
    data = np.full((280, 1200), 100, np.int8)
    data[20:260, 20:1180] = 0
    for c in range(160, 1180, 160):  # cross walls with a door
        data[20:260, c:c + 4] = 100
        data[120:160, c:c + 4] = 0
    data[100:104, 20:1180] = 100  # the rooms' wall along the hall, a door into each
    for c in range(80, 1180, 160):
        data[100:104, c:c + 30] = 0
    return OccupancyMap(data, 0.05, (-3.0, 2.0, 0.0), "halls")


@pytest.fixture(scope="module")
def shipped():
    return load_model(default_model_path())


def _far(p, x_min: float) -> np.ndarray:
    return p.trajectories[(p.trajectories[..., 0] > x_min).all(axis=1)]


def test_stable_windows_keep_the_samples_and_heat_far_from_a_change_and_a_growth(shipped):
    s = dataclasses.replace(PredictionSettings(), stable_windows=True)
    m = _halls()
    a = predict(shipped, m, s, seed=4)
    changed = m.data.copy()
    changed[40:80, 60:100] = 100  # a 2 m block in the first room, x about 0-2 m
    b = predict(shipped, OccupancyMap(changed, m.resolution, m.origin, m.name), s, seed=4)
    # a SLAM map grows: unknown all round what was seen; seen first only the part beyond x = 12 m, the map's
    # grid then starting 17.2 m further right (not whole model cells: slam_toolbox moves the origin). Windows that
    # reach past the map (the coarse ones here, taller than it) would also change where its margin of unknown grew.
    after = OccupancyMap(np.pad(m.data, 37, constant_values=-1), m.resolution,
                         (m.origin[0] - 37 * 0.05, m.origin[1] - 37 * 0.05, 0.0), m.name)
    seen = after.data[:, 344:].copy()
    seen[:, :37] = -1
    before = OccupancyMap(seen, m.resolution, (after.origin[0] + 344 * 0.05, after.origin[1], 0.0), m.name)
    c, d = predict(shipped, before, s, seed=4), predict(shipped, after, s, seed=4)
    for one, other, x in ((a, b, 22.0), (c, d, 37.0)):  # samples 20 m (two coarse windows) from the change
        mine, theirs = _far(one, x), _far(other, x)
        assert len(mine) > 100
        twin = cdist(mine.reshape(len(mine), -1), theirs.reshape(len(theirs), -1), "chebyshev").min(axis=1)
        assert np.mean(twin < 1e-4) > 0.95  # the same sample there (but for the network's float32 rounding)
    heat_a, heat_b = prediction_heat(a, s, resolution=0.25), prediction_heat(b, s, resolution=0.25)
    xs = m.origin[0] + (np.arange(heat_a.shape[1]) + 0.5) * 0.25
    far = np.broadcast_to((xs > 22.0 + 3 * s.consensus_blur)[None, :], heat_a.shape)  # beyond the consensus's reach
    ha, hb = heat_a[far] / heat_a[far].sum(), heat_b[far] / heat_b[far].sum()  # up to the total's rescaling
    assert 0.5 * np.abs(ha - hb).sum() < 0.005  # total variation: the same heat there
    assert prediction_grid(a, s, 0.25)[0].shape == heat_a.shape


@pytest.mark.parametrize("name", ["octnet-normal", "cvae", "gan", "nearest-map", "unconditional"])
def test_every_shipped_models_keyed_draws_depend_on_the_window_alone(name):
    """Draw j of a window: the same in another batch of windows and in calls of other sizes (symmetry average on)."""
    from octnet_core.prediction import _draws

    model = load_model(default_model_path().parent / f"{name}.json")
    size = model.window_shape[0]
    blocked = np.zeros((3, size, size), bool)
    blocked[:, :, :2] = blocked[:, :2, :] = True
    blocked[1, 10:20, 5:30] = True
    blocked[2, 25:, 12:14] = True
    opened = blocked.copy()
    opened[2, 25:, 12:14] = False  # window 2's wall is unknown: read both ways
    keys = window_keys(3, 0, np.array([[0, 0], [1, 0], [0, 1]]))
    s = PredictionSettings()
    batch = _draws(model, blocked, 3, s, opened, keys)
    got = np.concatenate([batch(np.array([0, 1, 2]), 7)[2], batch(np.array([2, 0]), 5)[0]])
    alone = _draws(model, blocked[2:], 3, s, opened[2:], keys[2:])(np.array([0]), 12)[0]
    finite = np.isfinite(alone).all(axis=1)
    assert finite.sum() >= 6 and np.array_equal(np.isfinite(got).all(axis=1), finite)
    np.testing.assert_allclose(got[finite], alone[finite], atol=1e-4)  # float32 rounding of a network's batch
    other = _draws(model, blocked[2:], 4, s, opened[2:], window_keys(4, 0, np.array([[0, 1]])))(np.array([0]), 12)[0]
    assert not np.allclose(other[finite], alone[finite], atol=1e-4)  # another seed, other draws


def test_stable_windows_are_refused_for_a_model_without_keyed_draws_and_one_stream_is_reproducible(shipped):
    class OneStream:  # a model whose draws take no keys
        def __init__(self, model):
            self._model = model

        def __getattr__(self, name):
            if name == "_model":  # not set yet (copy.copy builds the copy without __init__)
                raise AttributeError(name)
            return getattr(self._model, name)

        def draws(self, blocked, seed, temperature=None):
            return self._model.draws(blocked, seed, temperature)

    m = _halls()
    nearest = load_model(default_model_path().parent / "nearest-map.json")
    with pytest.raises(StableWindowsError, match="stable_windows"):
        predict(OneStream(nearest), m, dataclasses.replace(PredictionSettings(), stable_windows=True), seed=0)
    assert PredictionSettings().stable_windows  # the default since 2026-12-25
    s = PredictionSettings(trajectories_per_window=5, stable_windows=False)
    assert np.array_equal(predict(shipped, m, s, seed=1).trajectories, predict(shipped, m, s, seed=1).trajectories)
    assert len(predict(OneStream(nearest), m, s, seed=0).trajectories)  # one stream: any model
