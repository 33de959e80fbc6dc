import math

import numpy as np
import pytest
from PIL import Image

from conftest import FIXTURES
from octnet_core.datasets import SYMMETRIES, read_trajectories, transform_grid, transform_points
from octnet_core.errors import DatasetError, MapFormatError
from octnet_core.maps import (OccupancyMap, from_occupancy_grid, read_map, read_map_server_yaml, without_specks,
                              without_unknown_holes,
                              write_map_server_yaml)


def test_occtraj_map_and_trajectories_follow_the_dataset_convention():
    m = read_map(FIXTURES / "occtraj_0123456789_map.txt")
    assert m.name == "0123456789" and m.shape == (5, 6) and m.resolution == 1.0
    assert m.data[2, 2] == 100 and m.data[1, 1] == 0  # row r of the file is grid row r
    trajs = read_trajectories(FIXTURES / "occtraj_0123456789_trajs.txt")
    assert [t.shape for t in trajs] == [(4, 2), (3, 2)]
    for t in trajs:  # (x, y) lies in map[floor(y)][floor(x)]: every waypoint is free
        assert not m.cells_blocked(t).any()


def _write_yaml(tmp_path, pixels, mode=None, negate=0, alpha=None, origin=(1.0, 2.0, 0.0), suffix=".pgm"):
    img = np.asarray(pixels, dtype=np.uint8)
    if alpha is not None:
        Image.fromarray(np.stack([img, img, img, np.asarray(alpha, np.uint8)], -1), "RGBA").save(tmp_path / "m.png")
        name = "m.png"
    else:
        Image.fromarray(img).save(tmp_path / f"m{suffix}")
        name = f"m{suffix}"
    lines = [f"image: {name}", "resolution: 0.05", f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]",
             f"negate: {negate}", "occupied_thresh: 0.65", "free_thresh: 0.25"]
    if mode:
        lines.append(f"mode: {mode}")
    (tmp_path / "m.yaml").write_text("\n".join(lines) + "\n")
    return tmp_path / "m.yaml"


def test_map_server_trinary_thresholds_and_bottom_left_origin(tmp_path):
    # v = 1 - gray/255: 0 -> 1.0 occupied, 254 -> ~0 free, 205 -> 0.196 free (<= 0.25), 128 -> 0.498 unknown
    px = [[0, 254, 128], [205, 89, 192]]  # 89 -> 0.651 occupied; 192 -> 0.247 free
    m = read_map_server_yaml(_write_yaml(tmp_path, px))
    # the image's first row is the grid's top (last) row
    assert m.data.tolist() == [[0, 100, 0], [100, 0, -1]]
    assert m.resolution == 0.05 and m.origin == (1.0, 2.0, 0.0)


def test_map_server_negate_scale_raw_and_alpha(tmp_path):
    neg = read_map_server_yaml(_write_yaml(tmp_path, [[0, 255]], negate=1))
    assert neg.data.tolist() == [[0, 100]]
    scale = read_map_server_yaml(_write_yaml(tmp_path, [[0, 255, 140]], mode="scale"))
    v = 1 - 140 / 255
    assert scale.data.tolist() == [[100, 0, round(100 * (v - 0.25) / 0.4)]]
    raw = read_map_server_yaml(_write_yaml(tmp_path, [[0, 42, 100, 200]], mode="raw"))
    assert raw.data.tolist() == [[0, 42, 100, -1]]
    alpha = read_map_server_yaml(_write_yaml(tmp_path, [[0, 254]], alpha=[[255, 100]]))
    assert alpha.data.tolist() == [[100, -1]]


def test_map_server_round_trip(tmp_path):
    data = np.array([[0, 100, -1], [100, 0, 0]], dtype=np.int8)
    m = OccupancyMap(data, 0.1, (2.0, 3.0, 1.0), "x")
    write_map_server_yaml(m, tmp_path / "x.yaml")
    back = read_map_server_yaml(tmp_path / "x.yaml")
    assert np.array_equal(back.data, data) and back.origin == (2.0, 3.0, 1.0) and back.resolution == 0.1


@pytest.mark.parametrize("content, message", [
    ("resolution: 0.05\norigin: [0, 0, 0]\n", "missing 'image'"),
    ("image: nope.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "cannot read image"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", "origin"),
    ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\nmode: trinary\n", "resolution"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: fancy\n", "mode"),
    ("[unclosed", "not valid YAML"),
])
def test_map_server_errors_name_the_problem(tmp_path, content, message):
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "bad.yaml").write_text(content)
    with pytest.raises(MapFormatError, match=message):
        read_map_server_yaml(tmp_path / "bad.yaml")


def test_occupancy_grid_arrays_and_unknown_is_never_free():
    m = from_occupancy_grid(np.array([-1, 0, 64, 65, 100, 0], np.int8), width=3, height=2, resolution=0.5)
    assert m.blocked().tolist() == [[True, False, False], [True, True, False]]
    with pytest.raises(MapFormatError, match="expected width\\*height"):
        from_occupancy_grid(np.zeros(5, np.int8), 3, 2, 0.5)
    with pytest.raises(MapFormatError, match="resolution"):
        from_occupancy_grid(np.zeros(6, np.int8), 3, 2, float("nan"))
    with pytest.raises(MapFormatError, match="origin"):
        from_occupancy_grid(np.zeros(6, np.int8), 3, 2, 0.5, origin=(0.0, math.inf, 0.0))


def test_specks_under_the_area_are_read_as_free_and_nothing_else_changes():
    data = np.zeros((12, 12), np.int8)
    data[0, :] = 100  # a wall: 12 cells, 0.12 m^2 at 0.1 m
    data[5, 5] = 100  # a speck of one cell (0.01 m^2)
    data[8:10, 2:4] = 70  # a 2 x 2 block (0.04 m^2), occupied at the default threshold 65
    data[3, 9], data[4, 10] = 100, 100  # two cells touching at a corner: one 8-connected speck (0.02 m^2)
    data[10:, 8:] = -1  # unknown stays unknown
    m = OccupancyMap(data, 0.1, (1.0, 2.0, 0.3), "specks")
    out, n = without_specks(m, 0.03)  # the one-cell and the corner-touching pair; not the block, not the wall
    assert n == 2 and out.origin == m.origin and out.resolution == m.resolution and out.name == m.name
    expected = data.copy()
    expected[5, 5] = expected[3, 9] = expected[4, 10] = 0
    assert np.array_equal(out.data, expected)
    assert without_specks(m, 0.05)[1] == 3 and (without_specks(m, 0.05)[0].data[8:10, 2:4] == 0).all()
    assert without_specks(m, 0.05, occupied_threshold=80)[1] == 2  # the 70s are not occupied at 80
    assert without_specks(m, 0.0) == (m, 0) and without_specks(m, 0.005) == (m, 0)  # off / nothing that small


def test_holes_of_unknown_in_free_space_are_read_as_free_and_nothing_else_changes():
    data = np.zeros((16, 16), np.int8)
    data[5, 5] = -1  # a hole of one cell (0.01 m^2 at 0.1 m), free all round
    data[2, 9], data[3, 10] = -1, -1  # two cells touching at a corner: one 8-connected hole (0.02 m^2)
    data[9, 2] = -1  # unknown beside an occupied cell at a corner: a wall's edge, not a hole
    data[10, 3] = 100
    data[8:11, 10:13] = 100  # a pillar whose inside nobody saw
    data[9, 11] = -1
    data[13, 6] = -1  # beside a cell at 70: occupied at the default threshold 65, not at 80
    data[14, 7] = 70
    data[0, 13:15] = -1  # on the map's edge: where the explored space ends
    data[12:14, 12:14] = -1  # a 2 x 2 group (0.04 m^2), free all round
    m = OccupancyMap(data, 0.1, (1.0, 2.0, 0.3), "holes")
    out, n = without_unknown_holes(m, 0.03)  # the one-cell and the corner-touching pair; not the 2 x 2
    assert n == 2 and out.origin == m.origin and out.resolution == m.resolution and out.name == m.name
    expected = data.copy()
    expected[5, 5] = expected[2, 9] = expected[3, 10] = 0
    assert np.array_equal(out.data, expected)
    assert without_unknown_holes(m, 0.05)[1] == 3 and (without_unknown_holes(m, 0.05)[0].data[12:14, 12:14] == 0).all()
    at80, n80 = without_unknown_holes(m, 0.05, occupied_threshold=80)  # the 70 is free at 80: its neighbour a hole
    assert n80 == 4 and at80.data[13, 6] == 0 and at80.data[9, 2] == -1 and at80.data[9, 11] == -1
    assert (at80.data[0, 13:15] == -1).all()
    assert without_unknown_holes(m, 0.0) == (m, 0) and without_unknown_holes(m, 0.005) == (m, 0)
    assert without_unknown_holes(OccupancyMap(np.zeros((4, 4), np.int8), 0.1), 1.0)[1] == 0  # no unknown at all


def test_a_hole_beside_an_occupied_cell_that_borders_other_holes_stays():
    data = np.zeros((9, 9), np.int8)
    data[4, 4] = 100  # one occupied cell with four separate unknown groups at its corners
    for r, c in ((3, 3), (3, 5), (5, 3), (5, 5)):
        data[r, c] = -1
    data[1, 7] = -1  # and a hole away from it
    out, n = without_unknown_holes(OccupancyMap(data, 0.1), 0.05)
    assert n == 1 and out.data[1, 7] == 0 and all(out.data[r, c] == -1 for r, c in ((3, 3), (3, 5), (5, 3), (5, 5)))


def test_world_grid_transforms_honour_origin_and_yaw():
    m = OccupancyMap(np.zeros((10, 10), np.int8), 0.1, (2.0, 3.0, math.pi / 2))
    # with yaw 90 deg the grid's x axis points along the map's +y
    assert np.allclose(m.grid_to_world(np.array([1.0, 0.0])), [2.0, 3.1])
    pts = np.random.default_rng(0).uniform(-5, 5, (20, 2))
    assert np.allclose(m.grid_to_world(m.world_to_grid(pts)), pts)
    assert m.cells_blocked(np.array([[-0.1, 5.0], [5.0, 10.0], [5.0, 5.0]])).tolist() == [True, True, False]


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(MapFormatError, match="not found"):
        read_map(tmp_path / "nope.txt")
    (tmp_path / "bad.txt").write_text("hello")
    with pytest.raises(MapFormatError, match="not an Occ-Traj120 map"):
        read_map(tmp_path / "bad.txt")
    (tmp_path / "t.txt").write_text("traj-0:\n1 2 3\n1 2\n")
    with pytest.raises(DatasetError, match="3 x and 2 y"):
        read_trajectories(tmp_path / "t.txt")


def test_symmetries_move_map_and_points_together():
    m = read_map(FIXTURES / "occtraj_0123456789_map.txt")
    trajs = read_trajectories(FIXTURES / "occtraj_0123456789_trajs.txt")
    seen = set()
    for sym in SYMMETRIES:
        g = transform_grid(m.data, sym)
        mm = OccupancyMap(g)
        seen.add(g.tobytes() + bytes(g.shape))
        for t in trajs:
            p = transform_points(t, sym, m.shape)
            assert not mm.cells_blocked(p).any()
            # each point lands in the transformed image of its original cell
            orig = np.floor(t).astype(int)
            new = np.floor(p).astype(int)
            for (cx, cy), (nx, ny) in zip(orig, new):
                assert g[ny, nx] == m.data[cy, cx]
    assert len(seen) == 2  # the fixture is mirror-symmetric: only its transposition differs
    asym = np.random.default_rng(1).integers(0, 2, (5, 6))
    assert len({transform_grid(asym, s).tobytes() + bytes(transform_grid(asym, s).shape)
                for s in SYMMETRIES}) == 8
