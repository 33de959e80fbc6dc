"""Scoring priors against real tracks: the tracks reader, heat maps, AUC, baselines, the CLI."""
import json

import numpy as np
import pytest

from octnet_core.cli import main
from octnet_core.errors import DatasetError
from octnet_core.maps import OccupancyMap, write_map_server_yaml
from octnet_core.heatmap import visits
from octnet_core.track_eval import (SCORES, HeldOut, Prior, auc, baselines, bootstrap, clearance, hull_mask,
                                    random_shortest_paths, score_prior, segment_length)
from octnet_core.tracks import cut_segments, path_length, read_tracks


def _hall(res=0.1):
    """Build a 20 x 10 m hall: a 3 m corridor along y = 5 m, walled off from two rooms."""
    data = np.full((100, 200), 100, np.int8)
    data[35:65, 5:195] = 0  # corridor, y 3.5..6.5 m
    data[5:30, 20:80] = 0  # room below, not connected
    data[70:95, 120:180] = 0  # room above, not connected
    return OccupancyMap(data, res)


def _walkers(n, seed):
    """People in two lanes (y = 4.0 and 6.0 m) along the corridor, in both directions."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        x = np.linspace(1.0, 19.0, 40) if rng.random() < 0.5 else np.linspace(19.0, 1.0, 40)
        out.append(np.stack([x, (4.0 if k % 2 else 6.0) + rng.normal(0, 0.05) + 0 * x], axis=1))
    return out


def test_reading_tracks_by_split_and_its_errors(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("t,person,x,y,split\n0.4,1,1,1,test\n0.0,1,0,0,test\n0,2,5,5,reference\n0.4,2,6,5,reference\n"
                 "0,3,9,9,test\n")
    test = read_tracks(p, "test")
    assert [t.person for t in test] == ["1"] and np.allclose(test[0].xy, [[0, 0], [1, 1]])  # sorted by time
    assert len(read_tracks(p)) == 2  # person 3 has one point
    for text, match in [("a,b\n1,2\n", "columns"), ("t,person,x,y\n0,1,x,0\n", "numbers"),
                        ("t,person,x,y\n0,1,nan,0\n", "finite")]:
        p.write_text(text)
        with pytest.raises(DatasetError, match=match):
            read_tracks(p)
    with pytest.raises(DatasetError, match="split"):
        read_tracks(p, "test")


def test_cut_segments_have_the_length_asked():
    seg = cut_segments([np.array([[0.0, 0.0], [10.0, 0.0]])], 3.0, 5)
    assert seg.shape == (3, 5, 2) and np.allclose([path_length(s) for s in seg], 3.0)


def test_segments_are_as_long_as_the_paths_median():
    paths = [np.array([[0.0, 0.0], [float(n), 0.0]]) for n in (2, 3, 10)]
    assert segment_length(paths) == 3.0 and segment_length([]) == 10.0 and segment_length([], 7.0) == 7.0


def test_auc_and_visits():
    assert auc(np.array([1.0, 2, 3, 4]), np.array([False, False, True, True])) == 1.0
    assert auc(np.zeros(4), np.array([False, True, False, True])) == 0.5
    m = _hall()
    v = visits(m, [np.array([[1.0, 5.0], [2.0, 5.0]])] * 2)
    assert v.max() == 2 and (v > 0).sum() == 11  # 1 m at 0.1 m cells: 11 cells, each counted once per path


def test_baselines_and_scores_order_as_they_should():
    m = _hall()
    held, other = _walkers(30, 0), _walkers(30, 1)
    assert clearance(m)[50, 100] == pytest.approx(1.5, abs=0.11)
    paths = random_shortest_paths(m, np.full(20, 8.0), seed=0)
    assert len(paths) == 20
    for p in paths:  # in free space, never much longer than asked
        assert not m.cells_blocked(m.world_to_grid(p)).any() and path_length(p) < 11.0
    # about as long as asked, except from a room too small for 8 m (then the farthest point)
    assert np.mean([path_length(p) > 6.0 for p in paths]) > 0.5
    rows = {pr.name: score_prior(m, pr, held, 8.0) for pr in baselines(m, other, other)}
    assert rows["uniform"]["auc_free"] == 0.5 and rows["uniform"]["top10_share"] < 0.3
    assert rows["clearance"]["auc_free"] < rows["other half of the people (upper reference)"]["auc_free"]
    upper = rows["other half of the people (upper reference)"]
    assert upper["auc_tracked"] > 0.9 and upper["recall_m"] < 0.8 and upper["recall_1m"] > 0.9
    elsewhere = score_prior(m, Prior("rooms", [np.array([[3.0, 1.0], [7.0, 2.5]])]), held, 8.0)
    assert elsewhere["auc_free"] < upper["auc_free"] and elsewhere["recall_m"] > 2.0


def test_scores_are_the_plain_auc_and_shares_of_the_walked_cells():
    m = _hall()
    held = _walkers(12, 0)
    path = np.array([[2.0, 4.2], [18.0, 4.4]])
    heat = visits(m, [path]) + 1e-3 * np.arange(m.data.size).reshape(m.shape)  # no ties but the walls'
    r = score_prior(m, Prior("p", [path], heat), held, 8.0)
    free = ~m.blocked()
    walked = (visits(m, held) > 0) & free
    inside = hull_mask(m, np.concatenate(held)) & free
    assert r["auc_free"] == pytest.approx(auc(heat[free], walked[free]), abs=1e-12)
    assert r["auc_tracked"] == pytest.approx(auc(heat[inside], walked[inside]), abs=1e-12)
    top = heat[free] >= np.sort(heat[free])[::-1][int(round(0.1 * free.sum())) - 1]
    assert r["top10_share"] == pytest.approx(top[walked[free]].mean(), abs=1e-12)


def test_bootstrap_intervals_and_paired_differences():
    m = _hall()
    held = _walkers(30, 0)
    lane = [np.array([[1.0, 4.0], [19.0, 4.0]]), np.array([[19.0, 6.0], [1.0, 6.0]])]
    priors = [Prior("lanes", lane), Prior("lanes again", lane), Prior("rooms", [np.array([[3.0, 1.0], [7.0, 2.5]])]),
              Prior("uniform", [], np.zeros(m.shape))]
    out = bootstrap(m, priors, held, 8.0, resamples=100, seed=3)
    assert out["resamples"] == 100 and out["level"] == 0.95 and set(out["differences"]) == {p.name for p in priors[1:]}
    point = score_prior(m, priors[0], held, 8.0, seed=3)
    for k in SCORES:  # each interval holds its score as defined
        lo, hi = out["intervals"]["lanes"][k]
        assert lo <= point[k] <= hi
    assert np.diff(out["intervals"]["lanes"]["auc_tracked"])[0] > 0.001  # the draws move it
    same = out["differences"]["lanes again"]
    assert all(same[k]["interval"] == [0.0, 0.0] and same[k]["first_better"] == 0.0 for k in SCORES)
    rooms = out["differences"]["rooms"]  # the lanes are where people walk, the rooms not: settled on every draw
    assert rooms["auc_tracked"]["interval"][0] > 0.2 and rooms["auc_tracked"]["first_better"] == 1.0
    assert rooms["recall_m"]["interval"][1] < -1.0 and rooms["recall_m"]["first_better"] == 1.0
    assert np.isnan(out["differences"]["uniform"]["recall_m"]["first_better"])  # uniform has no paths
    assert np.allclose(out["intervals"]["uniform"]["auc_free"], 0.5)
    assert json.dumps(bootstrap(m, priors, held, 8.0, resamples=100, seed=3)) == json.dumps(out)  # seeded
    with pytest.raises(ValueError, match="resamples"):
        bootstrap(m, priors, held, 8.0, resamples=0)
    with pytest.raises(ValueError, match="a heat map of"):  # a prior of another map's cells
        bootstrap(m, [Prior("padded", [], np.zeros((m.shape[0] + 1, m.shape[1] + 1)))], held, 8.0)


def test_bootstrap_weighs_a_walked_cell_by_its_walkers_mean_count():
    m = _hall()
    held = HeldOut.build(m, _walkers(4, 0), 8.0)
    assert np.all(held.cell_weights(np.ones(4)) == 1.0)  # each person once: the scores as defined
    w = held.cell_weights(np.array([2.0, 0.0, 0.0, 0.0]))
    crossed = np.isin(np.arange(len(held.walked)), held.slot[held.owner == 0])
    assert np.all(w[~crossed] == 0.0) and np.all((w[crossed] > 0) & (w[crossed] <= 2.0))
    # a draw weighs the cells 1 on average
    rng = np.random.default_rng(0)
    mean = np.mean([held.cell_weights(rng.multinomial(4, np.full(4, 0.25)).astype(float)) for _ in range(4000)], axis=0)
    assert np.allclose(mean, 1.0, atol=0.08)


def test_evaluate_tracks_command(tmp_path, capsys):
    m = _hall(0.1)
    write_map_server_yaml(m, tmp_path / "hall.yaml")
    rows = ["t,person,x,y,split"]
    for k, xy in enumerate(_walkers(20, 3)):
        rows += [f"{0.4 * i:.1f},{k},{x:.3f},{y:.3f},{'reference' if k % 2 else 'test'}" for i, (x, y) in enumerate(xy)]
    (tmp_path / "tracks.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "r.json"
    assert main(["evaluate-tracks", "--map", str(tmp_path / "hall.yaml"), "--tracks", str(tmp_path / "tracks.csv"),
                 "--split", "test", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    for name in ("(the node's defaults)", "uniform", "clearance", "random shortest paths", "upper reference"):
        assert name in table
    data = json.loads(out.read_text())
    assert data["split"] == "test" and len(data["rows"]) == 5
    assert data["seed"] == 0 and data["method"] == "octnet-normal" and data["model"] is None  # the shipped default
    assert data["prediction"]["unknown_as_open"] is True and data["prediction"]["symmetry_average"] == 1.0
    spread = data["bootstrap"]  # by default: 200 draws of the held-out people
    assert spread["resamples"] == 200 and set(spread["intervals"]) == set(data["rows"])
    assert set(spread["differences"]) == set(data["rows"]) - {next(iter(data["rows"]))}
    assert "95 % intervals over 200 draws" in table and "minus each other row" in table
    assert main(["evaluate-tracks", "--map", str(tmp_path / "hall.yaml"), "--tracks", str(tmp_path / "tracks.csv"),
                 "--split", "test", "--bootstrap", "0", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["bootstrap"] is None and "intervals" not in capsys.readouterr().out
    # several seeds: the table is their mean, the intervals pool their draws
    assert main(["evaluate-tracks", "--map", str(tmp_path / "hall.yaml"), "--tracks", str(tmp_path / "tracks.csv"),
                 "--split", "test", "--seeds", "2", "--bootstrap", "30", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "the mean over seeds 0-1" in table and "pooled over 2 seeds, so the prediction's seed" in table
    two = json.loads(out.read_text())
    assert two["seeds"] == [0, 1] and [r["seed"] for r in two["by_seed"]] == [0, 1]
    assert json.dumps(two["by_seed"][0]["rows"]) == json.dumps(data["rows"])  # seed 0 as run alone
    for name, row in two["rows"].items():
        assert row["auc_free"] == pytest.approx(np.mean([r["rows"][name]["auc_free"] for r in two["by_seed"]]))
    assert two["bootstrap"]["resamples"] == 60 and two["bootstrap"]["seeds"] == [0, 1]
    # grid phases: placement 0 is the map as given; with stable_windows (the default) the lattice is fixed in
    # the frame, so the map and its people move in the frame (padding would give the same prediction again)
    assert main(["evaluate-tracks", "--map", str(tmp_path / "hall.yaml"), "--tracks", str(tmp_path / "tracks.csv"),
                 "--split", "test", "--grid-phases", "2", "--bootstrap", "20", "--json", str(out)]) == 0
    assert "placements 0-1" in capsys.readouterr().out
    shifted = json.loads(out.read_text())
    assert shifted["grid_phases"] == [0, 1] and [r["grid_phase"] for r in shifted["by_seed"]] == [0, 1]
    assert shifted["grid_phases_move"] == "frame"
    assert json.dumps(shifted["by_seed"][0]["rows"]) == json.dumps(data["rows"])
    model = next(iter(data["rows"]))
    assert shifted["by_seed"][1]["rows"][model] != shifted["by_seed"][0]["rows"][model]  # the lattice fell elsewhere
    for name in ("clearance", "other half of the people (upper reference)"):  # the people moved with the map
        a, b = (shifted["by_seed"][k]["rows"][name] for k in (0, 1))
        assert (a["auc_free"], a["auc_tracked"]) == pytest.approx((b["auc_free"], b["auc_tracked"]), abs=1e-9,
                                                                  nan_ok=True)
    assert shifted["bootstrap"]["resamples"] == 40 and shifted["bootstrap"]["grid_phases"] == [0, 1]
    # one stream: the map padded, the same ground on a grid that falls elsewhere
    assert main(["evaluate-tracks", "--map", str(tmp_path / "hall.yaml"), "--tracks", str(tmp_path / "tracks.csv"),
                 "--split", "test", "--grid-phases", "2", "--bootstrap", "0", "--stable-windows", "off",
                 "--json", str(out)]) == 0
    assert "grid phases 0-1" in capsys.readouterr().out
    padded = json.loads(out.read_text())
    assert padded["grid_phases_move"] == "grid"
    assert padded["by_seed"][1]["rows"][model] != padded["by_seed"][0]["rows"][model]
    assert main(["evaluate-tracks", "--map", str(tmp_path / "hall.yaml"), "--tracks", str(tmp_path / "none.csv")]) == 2


def test_a_map_moved_in_the_frame_carries_its_ground_with_it():
    from octnet_core.maps import moved_in_frame

    data = np.random.default_rng(0).choice(np.array([-1, 0, 100], np.int8), (30, 40))
    m = OccupancyMap(data, 0.05, (1.0, -2.0, 0.4))
    there, d = moved_in_frame(m, 3)
    assert there.shape == m.shape and np.array_equal(there.data, m.data) and there.origin[2] == m.origin[2]
    np.testing.assert_allclose(np.hypot(*d), 3 * 0.05 * np.sqrt(2))  # three cells along both axes
    xy = m.grid_to_world(np.array([[0.5, 0.5], [12.5, 7.5], [39.5, 29.5]]))  # cell centres, metres
    np.testing.assert_allclose(there.world_to_grid(xy + d), m.world_to_grid(xy))  # a point moved with it: the same cell
    assert moved_in_frame(m, 0)[0].origin == m.origin
    with pytest.raises(ValueError, match="cells"):
        moved_in_frame(m, -1)


def test_a_shifted_grid_is_the_same_ground():
    from octnet_core.maps import shifted_grid

    data = np.random.default_rng(0).choice(np.array([-1, 0, 100], np.int8), (30, 40))
    m = OccupancyMap(data, 0.05, (1.0, -2.0, 0.4))
    s = shifted_grid(m, 3)
    assert s.shape == (33, 43) and (s.data[:3] == -1).all() and (s.data[:, :3] == -1).all()
    xy = m.grid_to_world(np.array([[0.5, 0.5], [12.5, 7.5], [39.5, 29.5]]))  # cell centres, metres
    g, h = np.floor(m.world_to_grid(xy)).astype(int), np.floor(s.world_to_grid(xy) + 1e-9).astype(int)
    assert np.array_equal(h, g + 3) and np.array_equal(s.data[h[:, 1], h[:, 0]], m.data[g[:, 1], g[:, 0]])
    assert shifted_grid(m, 0).origin == m.origin
    with pytest.raises(ValueError, match="cells"):
        shifted_grid(m, -1)


def test_density_grid_is_an_occupancy_grid_of_the_prior():
    from octnet_core.heatmap import density_grid

    data = np.zeros((40, 60), np.int8)
    data[:, 50:] = -1  # unknown strip
    data[22:24, :50] = 100  # a wall beside the path, 0.2 m off it
    m = OccupancyMap(data, 0.1, (2.0, -1.0, 0.3))
    path = m.grid_to_world(np.stack([np.linspace(5, 45, 30), np.full(30, 20.0)], axis=1))
    grid, res = density_grid(m, [path], resolution=0.2, blur=0.2)
    assert res == 0.2 and grid.shape == (20, 30) and grid.dtype == np.int8
    assert grid.max() == 100 and (grid[:, 25:] == -1).all() and (grid[:, :25] >= 0).all()
    assert grid[10, 5:20].min() > 50 and grid[2, 5:20].max() < 10  # along the path, not beside it
    assert (grid[11, :25] == 0).all()  # no people in the wall, though the blur reaches it
    assert density_grid(m, [path], resolution=0.2, blur=0.2, occupied_threshold=101)[0][11, 5:20].min() > 10
    empty, _ = density_grid(m, [])
    assert empty.shape == m.shape and set(np.unique(empty)) == {-1, 0}
    # a path of a millionth of another's weight is still some density where it runs, none beyond its blur
    faint = m.grid_to_world(np.stack([np.linspace(5, 45, 30), np.full(30, 34.0)], axis=1))
    grid, _ = density_grid(m, [path, faint], resolution=0.2, blur=0.2, weights=np.array([1.0, 1e-6]))
    assert grid.max() == 100 and (grid[17, 5:20] == 1).all() and (grid[2, 5:20] == 0).all()


def test_density_grid_zeroes_whole_walls_and_keeps_coarse_cells_a_thin_wall_crosses():
    from octnet_core.heatmap import density_grid

    data = np.zeros((60, 60), np.int8)
    data[27, :] = 100  # a thin wall (0.1 m) through the centres of the 0.5 m cells of rows 2.5-3.0 m
    data[40:50, :] = 100  # a thick wall filling the 0.5 m rows 4.0-5.0 m
    m = OccupancyMap(data, 0.1, (0.0, 0.0, 0.0))
    path = np.stack([np.linspace(0.5, 5.5, 40), np.full(40, 2.3)], axis=1)  # beside the thin wall
    path2 = np.stack([np.linspace(0.5, 5.5, 40), np.full(40, 3.7)], axis=1)  # beside the thick one
    for power in (0.0, 1.0):  # as drawn, and shaped by clearance (the cell the thin wall crosses counts half a cell)
        grid, _ = density_grid(m, [path, path2], resolution=0.5, blur=0.4, clearance_power=power, clearance_cap=3.0)
        assert (grid[5] > 0).all()  # its centre is in the thin wall, the rest of it is open
        assert (grid[8:10] == 0).all() and (grid[4] > 0).all() and (grid[7] > 0).all()


def test_open_centres_counts_as_a_loop_does():
    from octnet_core.heatmap import _open_centres

    rng = np.random.default_rng(0)
    for hs, ws, res_m, res in ((23, 31, 0.05, 0.25), (10, 7, 0.5, 0.2), (16, 16, 0.1, 0.1), (9, 40, 0.05, 0.37)):
        m = OccupancyMap(rng.choice(np.array([-1, 0, 100], np.int8), (hs, ws)), res_m, (0.0, 0.0, 0.0))
        h, w = int(np.ceil(hs * res_m / res - 1e-9)), int(np.ceil(ws * res_m / res - 1e-9))
        want = np.zeros((h, w), int)
        for r in range(hs):
            for c in range(ws):
                if m.data[r, c] < 65:
                    want[min(int((r + 0.5) * res_m / res), h - 1), min(int((c + 0.5) * res_m / res), w - 1)] += 1
        assert (_open_centres(m, h, w, res, 65) == want).all(), (hs, ws, res_m, res)


def test_clearance_paths_keep_to_the_middle():
    from octnet_core.track_eval import clearance_paths

    m = _hall()
    paths = clearance_paths(m, np.full(10, 10.0), seed=1)
    assert len(paths) == 10
    for p in paths:
        g = m.world_to_grid(p)
        assert not m.cells_blocked(g).any()
    corridor = [p for p in paths if (p[:, 1] > 3.5).all() and (p[:, 1] < 6.5).all()]
    assert corridor and all(abs(np.median(p[:, 1]) - 5.0) < 0.4 for p in corridor)  # mid-corridor, not a wall



def test_clearance_paths_keep_off_walls_by_their_weight():
    from octnet_core.track_eval import clearance, clearance_paths
    from octnet_core.tracks import path_length

    m = _hall()
    cl = clearance(m)

    def along(paths):  # mean clearance (m) at their points, and mean length (m)
        g = np.floor(m.world_to_grid(np.concatenate(paths))).astype(int)
        return cl[g[:, 1], g[:, 0]].mean(), np.mean([path_length(p) for p in paths])

    (c0, l0), (c8, l8) = (along(clearance_paths(m, np.full(20, 10.0), seed=1, keep_off=a)) for a in (0.0, 8.0))
    assert c8 > c0 + 0.2 and l0 <= l8  # the shortest routes hug the walls; weighted ones keep off them


def test_drawn_buildings_give_each_map_at_half_a_metre_with_its_walked_free_cells(synthetic_envs):
    from octnet_core.heatmap import visits
    from octnet_core.track_eval import drawn_buildings

    got = list(drawn_buildings(synthetic_envs[:2]))
    assert len(got) == 2
    for e, (m, free, walked) in zip(synthetic_envs, got):
        assert m.resolution == 0.5 and m.shape == e.map.data.shape
        assert np.array_equal(free, ~e.map.blocked(65)) and walked.any() and not (walked & ~free).any()
        cells = OccupancyMap(e.map.data, 1.0)  # the trajectories in cells cross the same cells
        assert np.array_equal(walked, (visits(cells, [np.asarray(t) for t in e.trajectories]) > 0) & free)
