"""Completing observed tracks, learning from finished ones, and scoring both (core and CLI, no ROS)."""
import json

import numpy as np
import pytest

from octnet_core.cli import main
from octnet_core.completion import (CompletionSettings, MapFrame, Observation, _complete_chunk, complete,
                                    prior_completions, walk, walk_on)
from octnet_core.completion_eval import (constant_velocity, fit_velocity_noise, min_ade_fde, noisy_velocity,
                                         track_cases)
from octnet_core.heatmap import heat_map, visits
from octnet_core.maps import OccupancyMap, same_building, write_map_server_yaml
from octnet_core.methods import default_model_path, load_model
from octnet_core.prediction import PredictionSettings, predict
from octnet_core.sampler import sample_windows
from octnet_core.tracks import Track


@pytest.fixture(scope="module")
def model():
    return load_model(default_model_path())


def _hall():
    """Build a 30 x 12 m hall at 0.1 m: a 4 m corridor along y = 6 m, across it a wall at x = 20 m with a door."""
    data = np.full((120, 300), 100, np.int8)
    data[40:80, 5:295] = 0
    data[40:80, 199:202] = 100
    data[56:64, 199:202] = 0  # the door, y 5.6..6.4 m
    return OccupancyMap(data, 0.1)


def _walker(x0=4.0, y=6.0, v=1.2, n=8, heading=0.0):
    t = 10.0 + 0.4 * np.arange(n)
    d = np.array([np.cos(heading), np.sin(heading)])
    return Observation(t, np.array([x0, y]) + v * (t - t[0])[:, None] * d)


def test_observations_are_validated():
    with pytest.raises(ValueError, match="at least 2"):
        Observation([0.0], [[0.0, 0.0]])
    with pytest.raises(ValueError, match="increase strictly"):
        Observation([0.0, 0.0], [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        Observation([0.0, 1.0], [[0.0, np.nan], [1.0, 0.0]])
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        Observation([0.0, 1.0], [0.0, 1.0])


def test_completions_start_at_the_person_walk_at_their_speed_and_stay_free(model):
    m = _hall()
    frame = MapFrame.build(m)
    s = CompletionSettings()
    obs = [_walker(), _walker(x0=15.0), _walker(x0=25.0, heading=np.pi)]
    out = complete(model, frame, obs, s, seed=0)
    assert len(out) == 3
    for o, c in zip(obs, out):
        assert c.paths.shape == (20, 13, 2) and np.allclose(c.times, 0.4 * np.arange(13))
        assert np.allclose(c.paths[:, 0], o.xy[-1])
        assert not m.cells_blocked(m.world_to_grid(c.paths)).any()
        assert frame.first_blocked(c.paths).min() == 12  # whole segments free too, not only the poses
        assert c.speed == pytest.approx(1.2)
        walked = np.linalg.norm(np.diff(c.paths, axis=1), axis=-1).sum(axis=1) / 4.8
        assert 0.8 < np.median(walked) < 1.6
    # the walker heading at the wall (door at y 5.6..6.4 m, 5 m ahead) goes through the door or
    # stops short: none crosses the wall beside it
    ahead = out[1].paths
    a, b = ahead[:, :-1], ahead[:, 1:]
    crossing = (a[..., 0] < 19.9) & (b[..., 0] > 20.2)
    y_at_wall = a[..., 1] + (b[..., 1] - a[..., 1]) * (20.0 - a[..., 0]) / np.where(crossing, b[..., 0] - a[..., 0], 1)
    assert (np.abs(y_at_wall[crossing] - 6.0) < 0.4).all()
    # reproducible from the seed
    again = complete(model, frame, obs, s, seed=0)
    assert all(np.array_equal(a.paths, b.paths) for a, b in zip(out, again))


def test_conditioning_recovers_a_curve_of_the_model_from_its_first_part(model):
    """Condition on the first 8 points of one of the model's own curves (in the same window).

    The posterior follows that curve much more closely than the prior's samples do.
    """
    m = _hall()
    frame = MapFrame.build(m, align_to_walls=False)
    off = np.array([[0, 4]])  # a window over the corridor
    padded = np.pad(frame.model_blocked, 40, constant_values=True)
    win = padded[44:84, 40:80][None]
    r = sample_windows(model.draws(win, 3), model.embedding, win, 12, max_attempts=5000)
    assert len(r.weights) >= 6
    s = CompletionSettings(kinematic_share=0.0, log_speed_sd=0.0)
    post_err, prior_err = [], []
    rng = np.random.default_rng(0)
    for w in r.weights:
        world = frame.to_world(model.embedding.evaluate(w[None], np.linspace(0, 1, 400))[0] + off[0])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(world, axis=0), axis=1))])
        a = 0.4 * arc[-1] + 0.4 * 0.8 * np.arange(-7, 13)  # 8 observed and 12 future points at 0.8 m/s
        if a[0] < 0 or a[-1] > arc[-1]:
            continue
        pts = np.stack([np.interp(a, arc, world[:, 0]), np.interp(a, arc, world[:, 1])], axis=1)
        obs = Observation(0.4 * np.arange(8), pts[:8])
        c = _complete_chunk(model, frame, [obs], s, rng, off)[0]
        post_err.append(np.linalg.norm(c.paths[:, 1:] - pts[8:], axis=-1).mean())
        p = prior_completions(model, frame, [obs], s, seed=1)[0]
        prior_err.append(np.linalg.norm(p.paths[:, 1:] - pts[8:], axis=-1).mean())
    assert len(post_err) >= 3
    assert np.mean(post_err) < 0.6 * np.mean(prior_err), (np.mean(post_err), np.mean(prior_err))


def test_walk_follows_a_curve_at_a_speed_and_goes_straight_on_past_its_end():
    curve = np.stack([np.linspace(0, 2, 21), np.zeros(21)], axis=1)[None]
    poses = walk(curve, np.array([[5.0, 1.0]]), np.array([1.0]), np.arange(5.0))
    assert np.allclose(poses[0], [[5, 1], [6, 1], [7, 1], [8, 1], [9, 1]])


def test_first_blocked_passes_segments_in_the_open_exactly_and_looks_along_the_rest():
    """Segments passed by their ends' clearance are free at 400 looks each.

    The whole check agrees with 400 looks per segment but where a look every half cell misses a corner.
    """
    rng = np.random.default_rng(5)
    m = _hall()
    data = m.data.copy()
    data[rng.random(data.shape) < 0.003] = 100  # scattered single-cell obstacles: thin things to miss
    m = OccupancyMap(data, 0.1, origin=(-1.0, 2.0, 0.3))  # turned: cells are not the map's axes
    frame = MapFrame.build(m, align_to_walls=False)
    start = m.grid_to_world(np.stack([rng.uniform(-20, 320, 300), rng.uniform(30, 90, 300)], axis=1))
    steps = rng.normal(0, 0.4, (300, 7, 2)) * rng.uniform(0.2, 3.0, (300, 1, 1))  # some walk off the map
    poses = np.concatenate([start[:, None], start[:, None] + np.cumsum(steps, axis=1)], axis=1)  # (300, 8, 2)
    f = np.linspace(0, 1, 401)
    pts = poses[:, :-1, None] + np.diff(poses, axis=1)[:, :, None] * f[None, None, :, None]  # (300, 7, 401, 2)
    g = m.world_to_grid(poses)
    passed = frame._in_the_open(g, np.linalg.norm(np.diff(g, axis=1), axis=-1))
    assert 0.2 < passed.mean() < 0.95
    assert not m.cells_blocked(m.world_to_grid(pts))[passed].any()  # exact: nothing blocked on them
    for tolerance in (0.0, rng.uniform(0, 0.3, 300)):
        if np.ndim(tolerance):
            bad = frame.depth_at(pts[:, :, 1:]) > tolerance[:, None, None]
        else:
            bad = m.cells_blocked(m.world_to_grid(pts[:, :, 1:]))
        hit = bad.any(axis=2)
        expect = np.where(hit.any(axis=1), hit.argmax(axis=1), 7)
        got = frame.first_blocked(poses, tolerance)
        assert (got == expect).mean() > 0.97 and 0.2 < (got == 7).mean() < 0.9
    poses[5, 3] = np.nan
    assert frame.first_blocked(poses)[5] <= 2  # a segment with a non-finite end is blocked


def test_a_person_inside_an_obstacle_may_walk_out_of_it():
    """Annotated heads over a shop facade: a track inside blocked cells still gets completions."""
    m = _hall()
    data = m.data.copy()
    data[58:62, 50:150] = 100  # a thin "facade" the track runs along, inside it
    m2 = OccupancyMap(data, 0.1)
    frame = MapFrame.build(m2)
    obs = Observation(0.4 * np.arange(8), np.stack([6.0 + 0.5 * np.arange(8), np.full(8, 6.0)], axis=1))
    tol = frame.depth_at(obs.xy).max()
    assert 0 < tol < 0.3
    out = complete(load_model(default_model_path()), frame, [obs], seed=0)[0]
    walked = np.linalg.norm(out.paths[:, -1] - out.paths[:, 0], axis=1)
    assert np.median(walked) > 2.0  # not all stopped where they stand
    assert (frame.depth_at(out.paths) <= tol + 0.1 + 1e-9).all()


def test_one_completion_walks_on_around_an_obstacle(model):
    """walk_on: the last completion keeps the person's heading, turning only round a pillar, then on the same way."""
    m = _hall()
    data = m.data.copy()
    data[55:65, 100:104] = 100  # a pillar across the walker's line, x 10.0..10.4 m, y 5.5..6.5 m
    m = OccupancyMap(data, 0.1)
    frame = MapFrame.build(m)
    obs = _walker()  # last seen at x 7.36 m, y 6 m, heading +x at 1.2 m/s: 5.76 m more in 4.8 s
    out = complete(model, frame, [obs], seed=0)[0]
    on = out.paths[-1]
    assert frame.first_blocked(on[None])[0] == 12 and not out.cut[-1]  # free all the way
    step = np.linalg.norm(np.diff(on, axis=0), axis=1)
    assert np.allclose(step, 1.2 * 0.4)  # at the person's speed
    assert on[-1, 0] > 11.0 and abs(on[-1, 1] - 6.0) > 0.5  # past the pillar, beside its line
    assert np.allclose(np.diff(on[-3:], axis=0)[:, 1], 0.0)  # and on the observed heading again
    assert np.allclose(walk_on(frame, obs.xy[-1:], np.zeros(1), np.array([1.2]), out.times)[0][0], on)
    off = complete(model, frame, [obs], CompletionSettings(walk_on=False), seed=0)[0]
    assert np.array_equal(off.paths[:-1], out.paths[:-1])  # in place of the last completion only
    # boxed in (nothing free within 90 degrees of the heading): the person stops
    box = np.zeros((40, 40), np.int8)
    box[:, 25] = 100
    box[[18, 22], :] = 100  # and a wall 0.2 m to either side
    poses, stopped = walk_on(MapFrame.build(OccupancyMap(box, 0.1), align_to_walls=False), np.array([[2.4, 2.0]]),
                             np.zeros(1), np.array([1.2]), out.times)
    assert stopped[0] and np.allclose(poses[0], [2.4, 2.0])


def test_own_motion_completions_cover_their_heading_and_speed_evenly(model):
    """The own-motion candidates' noise is a shifted Sobol net: 16 of them, one in each 16th of each Normal."""
    from scipy.stats import norm

    frame = MapFrame.build(OccupancyMap(np.zeros((300, 300), np.int8), 0.1))  # 30 m of open floor
    s = CompletionSettings(conditioned_per_track=16, kinematic_share=1.0, walk_on=False)
    obs = _walker(x0=8.0, y=15.0, v=1.0)
    for seed in range(3):
        c = complete(model, frame, [obs], s, seed=seed)[0]
        assert not c.cut.any()  # all free: the first 16 drawn are the ones kept
        go = c.paths[:, 1] - c.paths[:, 0]
        z_heading = np.arctan2(go[:, 1], go[:, 0]) / s.heading_sd
        z_speed = np.log(np.linalg.norm(go, axis=1) / (0.4 * c.speed)) / s.log_speed_sd
        for z in (z_heading, z_speed):
            assert sorted(np.floor(16 * norm.cdf(z)).astype(int)) == list(range(16))


def test_other_models_say_completions_need_a_mixture():
    from octnet_core.errors import OctnetError
    from octnet_core.methods import shipped_model_path

    cvae = load_model(shipped_model_path("cvae"))
    with pytest.raises(OctnetError, match="Gaussian mixture"):
        complete(cvae, MapFrame.build(_hall()), [_walker()])


def test_constant_velocity_baselines_and_min_ade_fde():
    t = 0.4 * np.arange(30)
    tracks = [Track("a", t, np.stack([1.0 * t, 0 * t], 1)), Track("b", t, np.stack([0 * t, 0.5 * t], 1))]
    cases = track_cases(tracks)
    assert len(cases.observations) == 2 * 11 and cases.future.shape == (22, 12, 2)
    ade, fde = min_ade_fde(constant_velocity(cases), cases.future)
    assert np.allclose(ade, 0) and np.allclose(fde, 0)  # straight lines: exact
    heading_sd, speed_sd = fit_velocity_noise(cases)
    assert heading_sd < 1e-6 and speed_sd < 1e-6
    noisy = noisy_velocity(cases, 0.3, 0.2, k=20, seed=0)
    assert noisy.shape == (22, 20, 12, 2)
    ade_n, _ = min_ade_fde(noisy, cases.future)
    assert (ade_n > 0).all() and ade_n.mean() < 0.5


def test_finished_tracks_move_the_prediction_towards_them(model):
    m = _hall()
    s = PredictionSettings(trajectories_per_window=10, consensus_power=0.0)  # the posterior's arithmetic alone
    lane = [np.stack([np.linspace(1.0, 19.0, 60), np.full(60, 4.5) + 0.05 * np.sin(np.arange(60) + k)], 1)
            for k in range(30)]
    base = predict(model, m, s, seed=0)
    learnt = predict(model, m, s, seed=0, observed=lane)
    assert base.weights is None
    assert learnt.n_observed > 0 and len(learnt.weights) == len(learnt.trajectories)
    runs = learnt.trajectories[-learnt.n_observed:]
    assert np.abs(runs[..., 1] - 4.5).max() < 0.3  # the runs are the observed lane, in metres
    # the posterior a G0 + runs in units of one model sample (a / T): the model's samples weigh 1 in
    # every window (a window the lane crosses gains mass, none is renormalised), each run T / a = 1
    # (30 runs per window, under the cap of 4 T)
    assert np.allclose(learnt.weights[:-learnt.n_observed], 1.0)
    assert np.allclose(learnt.weights[-learnt.n_observed:], 10 / 10)
    on_lane = (np.abs(np.arange(m.shape[0]) * 0.1 + 0.05 - 4.5) < 0.3)[:, None] & (np.arange(m.shape[1]) < 190)[None]
    free = ~m.blocked()

    def share(p):
        h = heat_map(m, list(p.trajectories), 0.5, p.weights)
        return h[on_lane & free].sum() / h[free].sum()

    assert share(learnt) > 2 * share(base)
    # observed_weight 0: windows the lane crosses take their density from it alone
    alone = predict(model, m, PredictionSettings(trajectories_per_window=10, observed_weight=0.0), seed=0,
                    observed=lane)
    assert share(alone) > share(learnt)
    # with the defaults' consensus weights on the model's samples (the runs keep theirs), the same
    s = PredictionSettings(trajectories_per_window=10)
    base, learnt = predict(model, m, s, seed=0), predict(model, m, s, seed=0, observed=lane)
    assert np.allclose(learnt.weights[-learnt.n_observed:], 10 / 10) and not np.allclose(base.weights, 1)
    assert share(learnt) > 2 * share(base)


def test_weighted_visits():
    m = OccupancyMap(np.zeros((10, 10), np.int8), 1.0)
    lines = [np.array([[0.5, 0.5], [0.5, 5.5]]), np.array([[0.5, 0.5], [5.5, 0.5]])]
    v = visits(m, lines, np.array([2.0, 0.5]))
    assert v[0, 0] == 2.5 and v[3, 0] == 2.0 and v[0, 3] == 0.5


def test_same_building_keeps_a_growing_map_and_drops_another():
    m = _hall()
    grown = OccupancyMap(np.pad(m.data, ((0, 30), (0, 50)), constant_values=-1), 0.1)  # more unknown around
    assert same_building(m, grown)
    refined = m.data.copy()
    refined[45:50, 100:110] = 100  # a new obstacle seen
    assert same_building(m, OccupancyMap(refined, 0.1))
    other = OccupancyMap(np.where(m.data == 0, 100, 0).astype(np.int8), 0.1)
    assert not same_building(m, other)
    assert not same_building(m, OccupancyMap(m.data, 0.05))
    assert not same_building(m, OccupancyMap(m.data, 0.1, (40.0, 0.0, 0.0)))  # somewhere else entirely


def _scene(tmp_path):
    m = _hall()
    write_map_server_yaml(m, tmp_path / "hall.yaml")
    rows = ["t,person,x,y,split"]
    rng = np.random.default_rng(0)
    for k in range(12):
        y = (5.0 if k % 4 < 2 else 7.0) + 0.1 * rng.random()  # two lanes, both in both halves
        x = np.arange(3.0, 18.0, 0.5)
        rows += [f"{0.4 * i:.1f},{k},{xx:.3f},{y:.3f},{'reference' if k % 2 else 'test'}" for i, xx in enumerate(x)]
    (tmp_path / "tracks.csv").write_text("\n".join(rows) + "\n")
    return tmp_path / "hall.yaml", tmp_path / "tracks.csv"


def test_complete_reads_specks_as_free_with_min_obstacle_area(tmp_path):
    yaml, csv = _scene(tmp_path)
    noisy = _hall()
    data = noisy.data.copy()
    for r, c in ((70, 185), (70, 190), (68, 195), (72, 195)):  # one-cell specks ahead of person 3 (y = 7 m)
        data[r, c] = 100
    write_map_server_yaml(OccupancyMap(data, noisy.resolution), tmp_path / "noisy.yaml")
    got = {}
    for name, map_yaml, area in (("clean", yaml, "0"), ("walls", tmp_path / "noisy.yaml", "0"),
                                 ("free", tmp_path / "noisy.yaml", "0.02")):  # one cell is 0.01 m^2
        out = tmp_path / f"{name}.json"
        assert main(["complete", "--map", str(map_yaml), "--track", str(csv), "--person", "3", "--out", str(out),
                     "--min-obstacle-area", area]) == 0
        got[name] = np.array(json.loads(out.read_text())["people"]["3"]["paths"])
    assert np.array_equal(got["clean"], got["free"])
    assert not (got["walls"].shape == got["clean"].shape and np.array_equal(got["walls"], got["clean"]))


def test_complete_reads_holes_of_unknown_as_free_by_default(tmp_path):
    yaml, csv = _scene(tmp_path)
    holey = _hall()
    data = holey.data.copy()
    for r, c in ((70, 185), (70, 190), (68, 195), (72, 195)):  # one-cell holes ahead of person 3 (y = 7 m)
        data[r, c] = -1
    write_map_server_yaml(OccupancyMap(data, holey.resolution), tmp_path / "holey.yaml")
    got = {}
    for name, map_yaml, flag in (("clean", yaml, []), ("free", tmp_path / "holey.yaml", []),
                                 ("unknown", tmp_path / "holey.yaml", ["--unknown-hole-area", "0"])):
        out = tmp_path / f"{name}.json"
        assert main(["complete", "--map", str(map_yaml), "--track", str(csv), "--person", "3", "--out", str(out)]
                    + flag) == 0
        got[name] = np.array(json.loads(out.read_text())["people"]["3"]["paths"])
    assert np.array_equal(got["clean"], got["free"])
    assert not (got["unknown"].shape == got["clean"].shape and np.array_equal(got["unknown"], got["clean"]))


def test_complete_and_evaluate_completions_commands(tmp_path, capsys):
    yaml, csv = _scene(tmp_path)
    out = tmp_path / "c.json"
    assert main(["complete", "--map", str(yaml), "--track", str(csv), "--person", "3", "--out", str(out),
                 "--plot", str(tmp_path / "c.png")]) == 0
    data = json.loads(out.read_text())
    assert list(data["people"]) == ["3"] and np.array(data["people"]["3"]["paths"]).shape == (20, 13, 2)
    assert (tmp_path / "c.png").stat().st_size > 1000
    off = tmp_path / "off.json"
    assert main(["complete", "--map", str(yaml), "--track", str(csv), "--person", "3", "--out", str(off),
                 "--walk-on", "off"]) == 0
    on_paths, off_paths = (np.array(json.loads(f.read_text())["people"]["3"]["paths"]) for f in (out, off))
    assert np.allclose(on_paths[:-1], off_paths[:-1]) and not np.allclose(on_paths[-1], off_paths[-1])
    assert main(["complete", "--map", str(yaml), "--track", str(csv), "--person", "99", "--out", str(out)]) == 2
    assert "no person '99'" in capsys.readouterr().err
    js = tmp_path / "e.json"
    assert main(["evaluate-completions", "--map", str(yaml), "--tracks", str(csv), "--split", "test",
                 "--noise-from", str(csv), "--stride", "5", "--json", str(js)]) == 0
    table = capsys.readouterr().out
    for name in ("completions (K = 20)", "posterior alone", "prior without conditioning", "constant velocity (K = 1)",
                 "heading/speed noise"):
        assert name in table
    rows = json.loads(js.read_text())["rows"]
    cv = rows["constant velocity (K = 1)"]
    assert cv["min_ade_m"] < 1e-6  # these people walk straight: constant velocity is exact
    ours = rows["octnet-normal completions (K = 20)"]
    assert ours["min_ade_m"] < 0.3


def test_evaluate_tracks_learns_from_observed_tracks(tmp_path, capsys):
    yaml, csv = _scene(tmp_path)
    js0, js1 = tmp_path / "0.json", tmp_path / "1.json"
    name = "octnet-normal (the node's defaults)"
    # the posterior alone (every model sample counting 1, the density unshaped), with the node's consensus
    # weights, then the node's defaults (clearance shaping too); the heat map moves toward the people: more
    # of their cells among its highest 10 % (the path measures are not monotone in this: the observed runs
    # join the routes and change the segment length). Shaped by clearance, the model's density peaks on
    # the 4 m hall's centre line, between the two lanes, and 6 people (the prior counts as 10) do not
    # take the top 10 % from it: AUC alone there
    node = PredictionSettings().consensus_power
    arms = ((["--consensus-power", "0", "--clearance-power", "0", "--blur-per-clearance", "0"], 0, 0.1),
            (["--clearance-power", "0"], node, 0.02), ([], node, None))
    for flags, power, gain in arms:
        base = ["evaluate-tracks", "--map", str(yaml), "--tracks", str(csv), "--split", "test"] + flags
        assert main(base + ["--json", str(js0)]) == 0
        assert main(base + ["--observed", str(csv), "--observed-split", "reference", "--json", str(js1)]) == 0
        r0, r1 = (json.loads(p.read_text()) for p in (js0, js1))
        assert r1["observed_tracks"] == 6 and r1["prediction"]["consensus_power"] == power
        assert r1["prediction"]["consensus_blur"] == PredictionSettings().consensus_blur
        assert r1["prediction"]["clearance_power"] == (1.0 if not flags else 0.0)
        assert r1["prediction"]["blur_per_clearance"] == (0.0 if power == 0 else 0.25)
        changed = {"consensus_power": 0.0, "clearance_power": 0.0, "blur_per_clearance": 0.0} if power == 0 \
            else ({"clearance_power": 0.0} if flags else {})
        assert r1["changed_from_node_defaults"] == changed  # the model's row keeps its name; the JSON says
        assert r1["rows"][name]["auc_tracked"] > r0["rows"][name]["auc_tracked"] + 0.05
        if gain is not None:
            assert r1["rows"][name]["top10_share"] > r0["rows"][name]["top10_share"] + gain
    assert main(base + ["--observed-fraction", "0.5"]) == 2
    assert "need --observed" in capsys.readouterr().err


def test_batched_cholesky_and_solves_match_numpy():
    from octnet_core.completion import backward, cholesky, forward

    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 3, 8, 8))
    spd = a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(8)
    b = rng.normal(size=(5, 3, 8))
    low = cholesky(spd)
    assert np.allclose(low, np.linalg.cholesky(spd))
    assert np.allclose(backward(low, forward(low, b)), np.linalg.solve(spd, b[..., None])[..., 0])


def test_finished_tracks_of_the_building_lead_the_completions_their_way(model):
    """At a junction where every finished track turned left, completions turn left more often."""
    data = np.full((200, 200), 100, np.int8)
    data[90:110, 5:195] = 0  # a corridor along y = 10 m
    data[5:110, 90:110] = 0  # a branch down from its middle, x = 10 m
    m = OccupancyMap(data, 0.1)
    frame = MapFrame.build(m)
    obs = Observation(0.4 * np.arange(8), np.stack([5.0 + 0.5 * np.arange(8), np.full(8, 10.0)], axis=1))  # to x 8.5
    turned = [np.concatenate([np.stack([np.linspace(2.0, 10.0, 40), np.full(40, 10.0)], 1),
                              np.stack([np.full(40, 10.0), np.linspace(9.8, 2.0, 40)], 1)]) for _ in range(30)]
    from octnet_core.completion import History

    def down(c):
        return float((c.paths[:, -1, 1] < 8.0).mean())

    alone = complete(model, frame, [obs], seed=0)[0]
    led = complete(model, frame, [obs], seed=0, history=History(turned))[0]
    assert down(led) > down(alone) + 0.3, (down(alone), down(led))
    assert not m.cells_blocked(m.world_to_grid(led.paths)).any()
    # tracks heading the other way do not count
    back = History([t[::-1] for t in turned])
    assert len(back.continuations(obs.xy[-1], 0.0, 1.0, 6.0)) == 0
    assert len(History(turned).continuations(obs.xy[-1], 0.0, 1.0, 6.0)) == 30


def test_finished_tracks_through_a_blocked_cell_open_it_for_completions(model):
    """People seen walking through what the map calls a wall (a door shut when it was mapped) show it open."""
    from octnet_core.completion import WALKED_RADIUS, History

    data = np.full((120, 300), 100, np.int8)
    data[40:80, 5:295] = 0  # the 4 m corridor of _hall, y 4..8 m
    data[40:80, 199:202] = 100  # and a wall across it at x = 20 m, no door in the map
    m = OccupancyMap(data, 0.1)
    frame = MapFrame.build(m)
    through = [np.stack([np.linspace(14.0, 26.0, 31), np.full(31, 6.0 + 0.1 * i)], 1) for i in range(-3, 4)]
    along = [np.stack([np.linspace(5.0, 19.0, 30), np.full(30, 4.05)], 1)]  # hugs the corridor's edge
    opened = History(along + through).opened(frame)
    freed = frame.blocked & ~opened.blocked
    rows, cols = np.nonzero(freed)
    assert (cols >= 199).all() and (cols <= 201).all(), "only the wall's cells open, nothing along the corridor"
    assert rows.min() * 0.1 >= 5.7 - WALKED_RADIUS - 0.1 and (rows.max() + 1) * 0.1 <= 6.3 + WALKED_RADIUS + 0.1
    assert History(along).opened(frame) is frame  # a track that never enters a blocked cell opens nothing
    # a History built on from this one gives the same (its tracks' cells kept), and one more track adds its own
    h = History(along + through)
    h.opened(frame)
    more = History(along + through + [np.stack([np.linspace(14.0, 26.0, 31), np.full(31, 7.5)], 1)], previous=h)
    assert (more.opened(frame).blocked <= opened.blocked).all() and (more.opened(frame).blocked != opened.blocked).any()
    assert (History(along + through, previous=more).opened(frame).blocked == opened.blocked).all()

    walker = _walker(x0=15.0, y=6.0, v=1.2)  # reaches x 18.4 m, 1.6 m before the wall, heading to it
    alone = complete(model, frame, [walker], seed=0)[0]
    led = complete(model, frame, [walker], seed=0, history=History(through))[0]
    assert alone.paths[..., 0].max() < 20.0 and alone.cut.any()  # the map's wall stops them
    assert (led.paths[:, -1, 0] > 20.5).mean() > 0.5 and not led.cut.any()  # the walked door lets them on
    assert not opened.blocked[tuple(np.floor(m.world_to_grid(led.paths)[..., ::-1]).astype(int).reshape(-1, 2).T)].any()
