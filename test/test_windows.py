import math

import numpy as np
import pytest

from octnet_core.maps import OccupancyMap
from octnet_core.windows import resample_blocked, tile, window_to_world, windows_for_map


def test_conservative_resampling_blocks_any_touched_cell():
    data = np.zeros((10, 10), np.int8)
    data[4, 7] = 100
    data[0, 0] = -1
    m = OccupancyMap(data, 0.1)
    b = resample_blocked(m, 0.3)  # 3 source cells per model cell -> 4x4, last row/col partly outside
    assert b.shape == (4, 4)
    assert b[1, 2] and b[0, 0]  # source cell (4, 7) lies in model cell (1, 2); unknown blocks
    assert b[3, :].all() and b[:, 3].all()  # partly outside the map
    assert b.sum() == 2 + 7
    half = resample_blocked(m, 0.25)  # 2.5 source cells per model cell: cell 7 touches cols 2 and 3
    assert half.shape == (4, 4) and half[1, 2] and half[1, 3] and half.sum() == 3
    exact = resample_blocked(OccupancyMap(np.zeros((8, 8), np.int8), 0.05), 0.1)
    assert exact.shape == (4, 4) and not exact.any()


def test_resampled_free_cells_are_free_in_the_source():
    rng = np.random.default_rng(0)
    data = np.where(rng.random((57, 83)) < 0.1, 100, 0).astype(np.int8)
    m = OccupancyMap(data, 0.05, (1.0, -2.0, 0.3))
    b = resample_blocked(m, 0.13)
    f = 0.13 / 0.05
    rows, cols = np.nonzero(~b)
    for r, c in zip(rows, cols):  # every source cell a free model cell touches is free
        r0, r1 = int(math.floor(r * f)), int(math.ceil((r + 1) * f))
        c0, c1 = int(math.floor(c * f)), int(math.ceil((c + 1) * f))
        assert (data[r0:r1, c0:c1] == 0).all()


def test_tiling_covers_every_cell_pads_small_maps_and_skips_blocked_windows():
    b = np.zeros((50, 95), bool)
    b[:, 60:] = True
    w = tile(b, 40, 30, min_free_fraction=0.05)
    covered = np.zeros_like(b)
    for (c, r) in w.offsets:
        covered[r:r + 40, c:c + 40] = True
    assert covered[:, :60].all()
    assert all(not win.all() for win in w.blocked)
    small = tile(np.zeros((10, 12), bool), 40, 20)
    assert small.blocked.shape == (1, 40, 40) and small.blocked[0, 10:, :].all() and small.blocked[0, :, 12:].all()
    assert len(tile(np.ones((80, 80), bool), 40, 20).offsets) == 0


def test_window_points_map_back_to_the_map_frame():
    m = OccupancyMap(np.zeros((100, 100), np.int8), 0.05, (2.0, 3.0, math.pi / 2))
    w = windows_for_map(m, 0.1, 40, 20)
    k = int(np.argmax((w.offsets[:, 0] == 10) & (w.offsets[:, 1] == 0)))
    assert tuple(w.offsets[k]) == (10, 0)
    p = window_to_world(m, w, np.array(k), np.array([[0.0, 0.0], [1.0, 0.0]]))
    # window corner is model cell (10, 0) = 1.0 m along the grid x axis, which points along +y (yaw 90 deg)
    assert np.allclose(p[0], [2.0, 4.0]) and np.allclose(p[1], [2.0, 4.1])
    with pytest.raises(ValueError, match="cell size"):
        resample_blocked(m, 0.0)


def test_matched_cell_size_follows_the_corridors_not_the_resolution():
    from octnet_core.windows import matched_cell_size, median_clearance

    def corridor_map(res):  # 1.2 m corridors every 6 m, at any resolution
        n = int(30 / res)
        data = np.full((n, n), 100, np.int8)
        step, width = int(round(6 / res)), int(round(1.2 / res))
        for k in range(0, n, step):
            data[k:k + width, :] = 0
        return OccupancyMap(data, res)

    coarse, fine = matched_cell_size(corridor_map(0.1), 2.0), matched_cell_size(corridor_map(0.025), 2.0)
    assert abs(coarse - fine) <= 0.03  # same metres, whatever the cells
    assert 0.1 <= fine <= 0.2  # the corridor's half width 0.6 m is ~2 cells of the model
    # a corridor 1 cell wide: median clearance 1 cell; never finer than the map's cells
    one = np.ones((9, 9), bool)
    one[4] = False
    assert median_clearance(one) == 1.0
    assert matched_cell_size(OccupancyMap(np.where(one, 100, 0).astype(np.int8), 0.05), 4.0) == 0.05


def test_resampling_is_not_thrown_off_by_float32_resolutions():
    # an OccupancyGrid carries its resolution as float32: 0.05 arrives as 0.0500000007
    data = np.zeros((60, 60), np.int8)
    data[:, :30] = 100  # a wall up to source column 30: model cells (6 source cells) 5-9 are free
    exact = resample_blocked(OccupancyMap(data, 0.05), 0.3)
    rounded = resample_blocked(OccupancyMap(data, float(np.float32(0.05))), 0.3)
    assert np.array_equal(exact, rounded)
    assert exact[:, :5].all() and not exact[:, 5:].any()


def test_blockwise_resampling_agrees_with_the_summed_area_table():
    import math

    from octnet_core.windows import _blockwise_any, _summed_area_any

    rng = np.random.default_rng(0)
    for shape, f in [((200, 200), 6.0), ((97, 131), 5.0), ((50, 61), 1.0), ((333, 222), 0.3 / 0.05000000074505806),
                     ((7, 9), 4.0)]:
        b = rng.random(shape) < 0.03
        h, w = max(1, math.ceil(shape[0] / f - 1e-6)), max(1, math.ceil(shape[1] / f - 1e-6))
        assert np.array_equal(_blockwise_any(b, round(f), h, w), _summed_area_any(b, f, h, w)), (shape, f)


def test_windows_start_where_the_free_space_starts():
    from octnet_core.windows import tile

    grid = np.ones((100, 120), bool)
    grid[33:73, 51:91] = False  # a 40 x 40 building somewhere in a larger, blocked grid
    w = tile(grid, 40, 20)
    assert len(w.offsets) == 1 and tuple(w.offsets[0]) == (51, 33) and not w.blocked[0].any()
    grid[33:73, 51:111] = False  # 60 cells wide: two windows, the last flush with the free space's far edge
    w = tile(grid, 40, 20)
    assert sorted(map(tuple, w.offsets)) == [(51, 33), (71, 33)]
    small = np.ones((100, 100), bool)
    small[50:60, 10:20] = False  # smaller than a window: one window centred on it, inside the grid
    assert tuple(tile(small, 40, 20).offsets[0]) == (0, 35)


def test_free_shares_count_every_free_cell_once():
    from octnet_core.windows import free_shares, tile

    grid = np.ones((60, 100), bool)
    grid[10:50, 5:95] = False
    grid[20:30, 60:95] = True  # less free space on the right
    w = tile(grid, 40, 20)
    share = free_shares(w)
    assert len(share) == len(w.offsets) and share.sum() == pytest.approx((~grid).sum())
    left, right = np.argmin(w.offsets[:, 0]), np.argmax(w.offsets[:, 0])
    assert share[left] > share[right]


def test_inflate_blocks_cells_within_the_radius_and_windows_like_cuts_the_same_windows():
    from octnet_core.windows import inflate, windows_like

    g = np.zeros((60, 60), bool)
    g[30, 30] = True
    assert (inflate(g, 0.9) == g).all()  # under one cell: centre-to-centre distances are >= 1
    one = inflate(g, 1.0)
    assert one[29:32, 30].all() and one[30, 29:32].all() and not one[29, 29]  # a cross: diagonals are 1.41 away
    two = inflate(g, 2.0)
    assert two[29, 29] and two[28, 30] and not two[28, 29]  # sqrt(5) > 2
    assert two[0].all() and two[:, -1].all()  # beyond the grid counts as blocked
    w = tile(g, 40, 20)
    cut = windows_like(one, w)
    assert cut.shape == w.blocked.shape
    for k, (c, r) in enumerate(w.offsets):
        assert (cut[k] == one[r:r + 40, c:c + 40]).all()
