"""Paths that run on into unknown space or off the map are cut there, not rejected (``cut_at_unknown``)."""
import numpy as np

from octnet_core.embedding import RBFEmbedding
from octnet_core.maps import OccupancyMap
from octnet_core.prediction import PredictionSettings, predict
from octnet_core.sampler import curves_spans, curves_valid, sample_windows, span_taus
from octnet_core.synthetic import corridor_environment
from octnet_core.interface import Draws
from octnet_core.windows import resample_blocked


def _line(emb, a, b):
    tau = np.linspace(0, 1, 100)
    return emb.fit([np.outer(1 - tau, a) + np.outer(tau, b)])[0]


def _grid_with_unknown_right() -> tuple[np.ndarray, np.ndarray]:
    """Return a 40 x 40 window, free, a wall row at y 30-31, unknown from x = 25 on: (blocked, soft)."""
    blocked = np.zeros((40, 40), bool)
    blocked[30:32, :] = True  # a wall
    soft = np.zeros((40, 40), bool)
    soft[:, 25:] = True
    soft[30:32, :] = False  # the wall stays a wall where it crosses the unknown part
    return blocked | soft, soft


def test_a_curve_into_unknown_is_cut_at_its_edge():
    emb = RBFEmbedding()
    blocked, soft = _grid_with_unknown_right()
    into = _line(emb, [5.5, 10.5], [35.5, 10.5])  # two thirds free, then unknown
    wall = _line(emb, [5.5, 20.5], [20.5, 36.5])  # crosses the wall
    mostly = _line(emb, [23.0, 5.5], [38.5, 5.5])  # 2 of 15.5 cells visible: too little kept
    free = _line(emb, [5.5, 5.5], [20.5, 25.5])  # wholly free
    w = np.stack([into, wall, mostly, free])[None]
    ok, spans = curves_spans(emb, w, blocked[None], soft[None], output_points=20)
    assert ok[0].tolist() == [True, False, False, True]
    assert 0.5 < spans[0, 0, 1] < 0.7 and spans[0, 0, 0] == 0.0  # cut near x = 25 (tau 0.65)
    assert spans[0, 3].tolist() == [0.0, 1.0]
    pts = emb.evaluate(w[0, [0]], span_taus(spans[0, [0]], 20))[0]
    assert (pts[:, 0] < 25).all() and pts[-1, 0] > 24  # kept: the free part, up to the unknown
    # with nothing soft, the same check as curves_valid
    ok2, spans2 = curves_spans(emb, w, blocked[None], np.zeros_like(soft)[None], output_points=20)
    assert np.array_equal(ok2, curves_valid(emb, w, blocked[None], output_points=20))
    assert (spans2[ok2] == [0.0, 1.0]).all()


def test_the_sampler_returns_the_kept_parts():
    emb = RBFEmbedding()
    blocked, soft = _grid_with_unknown_right()
    into = _line(emb, [5.5, 10.5], [35.5, 10.5])
    draws = Draws(lambda a, b: np.tile(into, (len(a), b, 1)))
    r = sample_windows(draws, emb, blocked[None], 3, n_points=15, soft=soft[None])
    assert len(r.weights) == 3 and r.spans.shape == (3, 2)
    pts = r.evaluate(emb, 15)
    assert (pts[..., 0] < 25).all()
    assert len(sample_windows(draws, emb, blocked[None], 3, max_attempts=50).weights) == 0  # rejected without


def test_resample_blocked_can_leave_the_outside_free():
    m = OccupancyMap(np.zeros((8, 8), np.int8), 0.05)
    assert resample_blocked(m, 0.15)[:, -1].all()  # 8 cells / 3: the last model cell is partly outside
    assert not resample_blocked(m, 0.15, outside=False).any()


def test_predict_cuts_paths_at_unknown_and_never_enters_it(tiny_model):
    occ = corridor_environment(13).map.occupied()
    data = np.where(occ, 100, 0).astype(np.int8)
    data[:, 28:] = np.where(occ[:, 28:], 100, -1)  # the corridor's right end unknown
    m = OccupancyMap(data, 0.25)
    kw = dict(body_radius=0.0, align_to_walls=False, symmetry_average=0.0)
    assert PredictionSettings().cut_at_unknown
    on = predict(tiny_model, m, PredictionSettings(**kw), seed=1)
    off = predict(tiny_model, m, PredictionSettings(cut_at_unknown=False, **kw), seed=1)
    assert len(on.trajectories)
    blocked = m.blocked()
    for p in (on, off):
        cells = np.floor(p.trajectories / 0.25).astype(int)
        assert not blocked[cells[..., 1].clip(0, 39), cells[..., 0].clip(0, 39)].any()  # free cells only
    ends = np.concatenate([on.trajectories[:, 0, 0], on.trajectories[:, -1, 0]])
    assert (ends > 27.0 * 0.25).any()  # some run up to the unknown end and are cut there
    assert len(on.trajectories) > len(off.trajectories)  # fewer rejected
    assert 0 < on.n_cut <= len(on.trajectories) and off.n_cut == 0


def test_a_closed_map_predicts_the_same_either_way(tiny_model):
    data = np.zeros((44, 44), np.int8)  # 44 cells: the windows reach beyond the map, walls keep paths in
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[18:26, 10:34] = 100
    m = OccupancyMap(data, 0.25)
    kw = dict(body_radius=0.0, align_to_walls=False, symmetry_average=0.0)
    a = predict(tiny_model, m, PredictionSettings(**kw), seed=3)
    b = predict(tiny_model, m, PredictionSettings(cut_at_unknown=False, **kw), seed=3)
    assert len(a.trajectories) and np.array_equal(a.trajectories, b.trajectories)
    assert a.n_cut == b.n_cut == 0
