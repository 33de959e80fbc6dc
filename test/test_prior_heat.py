"""The prediction's heat map: the model's density shaped by clearance, people seen added as they are."""
import numpy as np
import pytest
from scipy import ndimage

from octnet_core.heatmap import clearance_grid, crossed_cells, density_grid, heat_map, prior_heat
from octnet_core.maps import OccupancyMap


def _corridor() -> OccupancyMap:
    """Return a 20 m long, 4 m wide corridor at 0.05 m (free rows 40..119: y 2..6 m, centre line y = 4 m)."""
    data = np.full((160, 400), 100, np.int8)
    data[40:120, :] = 0
    return OccupancyMap(data, 0.05)


def _lanes(ys) -> list[np.ndarray]:
    x = np.linspace(1.0, 19.0, 40)
    return [np.stack([x, np.full_like(x, y)], axis=1) for y in ys]


def test_crossed_cells_are_each_polylines_cells_once_sorted_as_a_plain_set_gives_them():
    """Paths that turn back over their own cells, leave the map, or are empty: each (path, cell) once."""
    m = OccupancyMap(np.zeros((30, 40), np.int8), 0.1)
    rng = np.random.default_rng(3)
    lines = [np.cumsum(rng.normal(0, 0.25, (int(k), 2)), axis=0) + [2.0, 1.5] for k in rng.integers(0, 60, 40)]
    lines[5] = np.array([[0.5, 0.5], [3.5, 0.5], [0.52, 0.55], [3.5, 0.6]])  # back and forth over one row
    lines[6] = np.zeros((0, 2))
    owner, cell = crossed_cells(m, lines)
    h, w = m.shape
    want = set()
    for i, p in enumerate(lines):  # every segment sampled every half cell, as the docstring says, one path at a time
        for a, b in zip(p[:-1], p[1:]):
            ga, gb = m.world_to_grid(np.array([a, b]))
            n = max(1, int(np.ceil(2 * np.linalg.norm(gb - ga))))
            for t in np.arange(n) / n:
                c, r = np.floor(ga + (gb - ga) * t).astype(int)
                if 0 <= c < w and 0 <= r < h:
                    want.add((i, r * w + c))
        for c, r in np.floor(m.world_to_grid(p)).astype(int) if len(p) else []:
            if 0 <= c < w and 0 <= r < h:
                want.add((i, r * w + c))
    got = list(zip(owner.tolist(), cell.tolist()))
    assert got == sorted(want)  # once each, sorted by path (and cell)
    assert len(got) > 500 and 6 not in owner


def test_clearance_grid_is_the_free_space_distance_on_the_map_and_conservative_on_coarser_cells():
    m = _corridor()
    own = clearance_grid(m)
    assert np.array_equal(own, ndimage.distance_transform_edt(~m.blocked()) * 0.05)
    coarse = clearance_grid(m, 0.25)
    assert coarse.shape == (32, 80)
    assert coarse[:8].max() == 0 and coarse[24:].max() == 0  # the walls' cells
    assert np.isclose(coarse[15:17, 40].max(), 2.0) and coarse[8, 40] == 0.25  # centre line, cell by the wall
    with pytest.raises(ValueError, match="resolution"):
        clearance_grid(m, -1.0)


def test_the_shaped_density_moves_toward_the_middle_and_keeps_its_total():
    m = _corridor()
    paths = _lanes(np.linspace(2.3, 5.7, 12))  # people spread evenly across the corridor
    plain = prior_heat(m, paths, 0.5)
    assert np.array_equal(plain, heat_map(m, paths, 0.5))  # power 0: the samples' density alone
    shaped = prior_heat(m, paths, 0.5, clearance_power=1.0)
    assert np.isclose(shaped.sum(), plain.sum())

    def off_centre(h):  # mean distance from the centre line (m), weighted by the heat
        rows = np.arange(m.shape[0]) * 0.05 + 0.025
        return (h.sum(axis=1) * np.abs(rows - 4.0)).sum() / h.sum()
    assert off_centre(shaped) < off_centre(plain) - 0.2
    steeper = prior_heat(m, paths, 0.5, clearance_power=2.0)
    assert off_centre(steeper) < off_centre(shaped)
    col = shaped[:, 200]
    assert 76 <= np.argmax(col) <= 83  # the peak on the centre line, rows 80 +- the lanes' spacing


def test_people_seen_are_added_as_they_are_and_keep_their_weight():
    m = _corridor()
    model, seen = _lanes([3.0, 4.0, 5.0]), _lanes([2.5])
    w = np.array([1.0, 2.0, 1.0, 3.0])
    got = prior_heat(m, model + seen, 0.5, w, n_observed=1, clearance_power=1.0)
    want = prior_heat(m, model, 0.5, w[:3], clearance_power=1.0) + heat_map(m, seen, 0.5, w[3:])
    assert np.allclose(got, want)
    assert np.allclose(prior_heat(m, seen, 0.5, w[3:], n_observed=1, clearance_power=1.0),
                       heat_map(m, seen, 0.5, w[3:]))  # people seen alone: nothing is reshaped
    with pytest.raises(ValueError, match="n_observed"):
        prior_heat(m, model, 0.5, n_observed=4)
    with pytest.raises(ValueError, match="clearance power"):
        prior_heat(m, model, 0.5, clearance_power=-1.0)


def test_density_grid_publishes_the_shaped_prior():
    m = _corridor()
    paths = _lanes(np.linspace(2.3, 5.7, 12))
    plain, res = density_grid(m, paths, 0.25, 0.5)
    shaped, _ = density_grid(m, paths, 0.25, 0.5, clearance_power=1.0)
    assert res == 0.25 and shaped.shape == plain.shape == (32, 80)
    assert (shaped[:8] == 0).all() and (shaped[24:] == 0).all()  # no people in the walls
    assert ((shaped > 0) == (plain > 0)).all()  # the same cells have people, in other proportions
    assert shaped[9, 40] < plain[9, 40] and shaped[15:17, 40].max() == 100  # less by the wall, the peak mid-way


def test_the_cap_keeps_a_free_exterior_from_drawing_the_heat_out_of_the_building():
    data = np.zeros((400, 400), np.int8)  # a 20 m field at 0.05 m, free all round
    data[180:220, 100:300] = 100  # two walls 2 m apart make a 10 m long corridor...
    data[190:210, 100:300] = 0  # ...y 9.5..10.5 m: 1 m wide (rows 190..209)
    m = OccupancyMap(data, 0.05)
    inside, outside = _lanes([10.0])[0] * [0.5, 1.0] + [5.0, 0.0], _lanes([3.0])[0]  # along the corridor; in the field
    paths = [inside] * 3 + [outside]
    corridor = np.zeros(m.shape, bool)
    corridor[190:210, 100:300] = True

    def share(**kw):
        h = prior_heat(m, paths, 0.2, clearance_power=1.0, **kw)
        return h[corridor].sum() / h.sum()
    plain = prior_heat(m, paths, 0.2)
    base = plain[corridor].sum() / plain.sum()
    uncapped, capped = share(), share(clearance_cap=0.5)
    assert uncapped < 0.5 * base  # uncapped, the field's 5-7 m of clearance outweigh the corridor's 0.5 m
    assert capped > 0.8 * base and capped > 2 * uncapped  # capped at the corridor's half width: near as drawn
    c = clearance_grid(m)
    h = plain * np.minimum(np.maximum(c, 0.025), 2.0)  # a blocked cell counts half a cell (0.025 m)
    assert np.allclose(prior_heat(m, paths, 0.2, clearance_power=1.0, clearance_cap=2.0), h * plain.sum() / h.sum())
    with pytest.raises(ValueError, match="clearance cap"):
        prior_heat(m, paths, 0.2, clearance_power=1.0, clearance_cap=-1.0)


def _hall() -> OccupancyMap:
    """Return a 20 x 20 m free hall at 0.1 m with a wall along its bottom edge (rows 0..4)."""
    data = np.zeros((200, 200), np.int8)
    data[:5] = 100
    return OccupancyMap(data, 0.1)


def test_the_blur_grows_with_the_clearance_in_open_space_and_stays_by_the_walls():
    from octnet_core.heatmap import MAX_GROWN_BLUR, grown_blur, visits

    m = _hall()
    by_wall = _lanes([1.0])[0]  # y = 1 m: 0.5 m from the wall's face
    middle = _lanes([4.0])[0]  # y = 4 m: 3.5 m from it (the map's edge is not a wall)
    plain = prior_heat(m, [by_wall, middle], 0.3)
    grown = prior_heat(m, [by_wall, middle], 0.3, blur_per_clearance=0.25)
    assert np.array_equal(prior_heat(m, [by_wall, middle], 0.3, blur_per_clearance=0.0), plain)
    clear = clearance_grid(m)
    near = 0.25 * clear <= 0.3  # cells whose grown blur is the plain one
    assert near[5:15].all() and not near[35:45].any()
    assert np.allclose(grown[near], plain[near])
    col = 100  # across the middle lane: a lower, wider peak (about 0.9 m of blur there, not 0.3)
    assert grown[40, col] < 0.5 * plain[40, col]
    assert grown[55, col] > 100 * plain[55, col]  # 1.5 m off the lane
    assert np.isclose(grown[20:60, col].sum(), plain[20:60, col].sum(), rtol=0.15)  # about the same mass
    # the growth stops at MAX_GROWN_BLUR: a huge factor blurs the middle as a plain 2 m blur does
    counts = visits(m, [middle])
    capped = grown_blur(counts, clear, 0.3, 100.0, m.resolution)
    wide = ndimage.gaussian_filter(counts, MAX_GROWN_BLUR / m.resolution, mode="constant")
    far = 100.0 * clear >= MAX_GROWN_BLUR
    assert np.allclose(capped[far], wide[far])
    with pytest.raises(ValueError, match="blur per clearance"):
        prior_heat(m, [middle], 0.3, blur_per_clearance=-1.0)
    assert np.allclose(grown_blur(counts, clear, 0.3, 0.0, m.resolution),
                       ndimage.gaussian_filter(counts, 3.0, mode="constant"))  # no growth: the plain blur
