"""Routes joined across windows, the representative selection, and real scenes as training data."""
import numpy as np

from octnet_core.maps import OccupancyMap, write_map_server_yaml
from octnet_core.routes import join_routes, representative
from octnet_core.tracks import path_length


def _line(a, b, n=10):
    return np.linspace(a, b, n)


def test_paths_that_meet_heading_on_become_one_route():
    a = _line([0.0, 0.0], [5.0, 0.0])
    b = _line([5.2, 0.0], [10.0, 0.0])  # starts where a ends, same heading
    c = _line([15.0, 0.1], [10.3, 0.1])  # ends near b's end, walked the other way: reversed, still one route
    turn = _line([5.1, 0.1], [5.1, -5.0])  # starts where a ends but turns back 90 degrees: stays apart from a
    far = _line([0.0, 20.0], [5.0, 20.0])
    routes = join_routes([a, b, c, turn, far], join_distance=0.5, max_length=100.0)
    assert len(routes) == 3
    longest = routes[0]
    assert path_length(longest) > 14.5 and (np.allclose(longest[0], [0, 0]) or np.allclose(longest[-1], [0, 0]))
    d = np.linalg.norm(np.diff(longest, axis=0), axis=1)
    assert d.max() < 0.6  # no jumps: each link is within the join distance
    # the length cap and 0 (no joining) are honoured
    assert len(join_routes([a, b, c], 0.5, max_length=10.0)) == 2  # a+b (9.8 m), not c too
    assert len(join_routes([a, b, c], 0.0, max_length=100.0)) == 3


def test_no_route_closes_on_itself():
    square = [_line([0.0, 0.0], [4.0, 0.0]), _line([4.2, 0.0], [4.2, 4.0]), _line([4.2, 4.2], [0.0, 4.2]),
              _line([0.0, 4.0], [0.0, 0.2])]
    routes = join_routes(square, 0.5, 100.0, max_turn=np.pi / 2 + 0.1)
    assert len(routes) == 1 and sum(len(r) for r in routes) == 40  # every piece once, a chain, not a ring


def test_representative_keeps_the_flows_in_proportion():
    rng = np.random.default_rng(0)
    lane = [_line([0, 0], [10, 0]) + rng.normal(0, 0.05, (10, 2)) for _ in range(90)]
    side = [_line([0, 5], [0, 15]) + rng.normal(0, 0.05, (10, 2)) for _ in range(10)]
    keep = representative(lane + side, 10, seed=0)
    assert len(keep) <= 10 and len(set(keep)) == len(keep)
    n_side = int((keep >= 90).sum())
    assert 1 <= n_side <= 3  # the small flow is kept, in about its share
    assert np.array_equal(representative(lane[:5], 10), np.arange(5))


def test_real_scenes_become_training_windows(tmp_path):
    from octnet_core.scenes import read_scene, scene_environments

    data = np.full((200, 300), 100, np.int8)  # 15 x 10 m at 0.05 m
    data[60:140, :] = 0  # a 4 m street along x
    m = OccupancyMap(data, 0.05, (-2.0, 1.0, 0.0))
    write_map_server_yaml(m, tmp_path / "street.yaml")
    rows = ["t,person,x,y"]
    for k in range(12):
        y = 1.0 + 3.5 + 0.25 * (k % 8)
        rows += [f"{0.4 * i:.1f},{k},{-2.0 + 0.5 * i:.2f},{y:.2f}" for i in range(30)]  # 15 m walks along x
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    envs = scene_environments(read_scene(tmp_path / "street.yaml", tmp_path / "t.csv"), 0.25, size=40, stride=10)
    assert envs and all(e.map.shape == (40, 40) for e in envs)
    for e in envs:
        blocked = e.map.data >= 65
        for t in e.trajectories:  # window cells, inside and on free cells, at least 8 cells long
            c = np.floor(t).astype(int)
            assert (c >= 0).all() and (c < 40).all() and not blocked[c[:, 1], c[:, 0]].any()
            assert path_length(t) >= 8.0
            assert np.ptp(t[:, 1]) < 1.0  # walks along x stay along x in the window


def test_routes_continue_only_where_a_path_leaves_its_window():
    a = _line([0.0, 0.0], [5.0, 0.0])
    b = _line([5.2, 0.0], [10.0, 0.0])
    both_open = np.ones((2, 2), bool)
    assert len(join_routes([a, b], 0.5, 100.0, window=np.array([0, 1]), open_ends=both_open)) == 1
    assert len(join_routes([a, b], 0.5, 100.0, window=np.array([0, 0]), open_ends=both_open)) == 2  # one window
    inside = np.array([[True, False], [True, True]])  # a (the longer, joined first) ends inside its window
    assert len(join_routes([a, b], 0.5, 100.0, window=np.array([0, 1]), open_ends=inside)) == 2


def test_resampling_all_polylines_at_once_gives_each_ones_numbers_to_the_bit():
    from octnet_core.tracks import resample_all_by_length, resample_by_length

    rng = np.random.default_rng(5)
    lines = [np.cumsum(rng.normal(size=(int(rng.integers(2, 120)), 2)), axis=0) for _ in range(300)]
    lines += [np.repeat(rng.normal(size=(6, 2)), 2, axis=0),  # repeated vertices: zero-length steps
              np.zeros((4, 2)),  # no length at all (np.linspace's other branch, were it asked for all rows)
              np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]])]
    for n in (1, 2, 8, 50):
        one_by_one = np.array([resample_by_length(x, n) for x in lines])
        assert np.array_equal(resample_all_by_length(lines, n), one_by_one)
    assert np.array_equal(resample_all_by_length([np.ones((1, 2)), lines[0]], 8),
                          np.array([resample_by_length(np.ones((1, 2)), 8), resample_by_length(lines[0], 8)]))
    assert resample_all_by_length([], 8).shape == (0, 8, 2)


def test_lasting_representatives_keep_the_paths_far_from_a_change():
    from octnet_core.routes import lasting_representative

    rng = np.random.default_rng(2)

    def walk():
        start, heading = rng.uniform(0, 100, 2), rng.uniform(0, 2 * np.pi)
        return start + np.outer(np.linspace(0, rng.uniform(3, 15), 20), [np.cos(heading), np.sin(heading)])

    paths = [walk() for _ in range(3000)]
    first, centres = lasting_representative(paths, 100, seed=1)
    # with no history and at most 20 k paths, the clustering of representative
    assert np.array_equal(lasting_representative(paths[:1500], 100, seed=1)[0], representative(paths[:1500], 100, 1))
    assert len(first) > 90 and centres.shape == (100, 16)
    again, _ = lasting_representative(paths, 100, seed=1, last=centres)
    assert len(set(again) & set(first)) >= 0.95 * len(first)  # nothing changed: the same paths
    changed = list(paths)
    for i in range(0, 3000, 20):  # 5 % of the paths replaced (a map update's change)
        changed[i] = walk()
    later, _ = lasting_representative(changed, 100, seed=1, last=centres)
    fresh, _ = lasting_representative(changed, 100, seed=1)
    same = {i for i in first if i % 20} & set(later)
    assert len(same) >= 0.6 * len(first)  # the unchanged paths chosen before are chosen again (71 of 92 measured)
    assert len(same) > len({i for i in first if i % 20} & set(fresh)) + 20  # without the last centres: 19
