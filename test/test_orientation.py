"""Buildings at an angle to the map axes: the wall direction, the turned grid, prediction along walls."""
import math

import numpy as np
import pytest

from octnet_core.maps import OccupancyMap
from octnet_core.orientation import aligned, wall_angle


def _building():
    data = np.full((200, 300), 100, np.int8)  # 15 x 10 m at 0.05 m
    data[60:140, 20:280] = 0  # a 4 m hall along x
    data[20:180, 100:140] = 0  # crossed by a 2 m corridor along y
    return OccupancyMap(data, 0.05, (1.0, 2.0, 0.3))


@pytest.mark.parametrize("deg", [0.0, 17.0, 40.0, -30.0])
def test_the_wall_direction_is_found_and_undone(deg):
    m = _building()
    assert abs(wall_angle(m)) < 1e-6
    turned = aligned(m, math.radians(deg))  # the same building on a grid turned by deg
    assert turned.origin[2] == pytest.approx(0.3 + math.radians(deg))
    assert math.degrees(wall_angle(turned)) == pytest.approx(-deg, abs=1.0)
    # the same map frame: a free point and a wall point of m are free and occupied in the turned grid
    for g, want in (([150.5, 100.5], 0), ([10.5, 10.5], 100)):
        w = m.grid_to_world(np.array([g]))
        c, r = np.floor(turned.world_to_grid(w)[0]).astype(int)
        assert turned.data[r, c] == want
    assert (turned.data == 0).sum() == pytest.approx((m.data == 0).sum(), rel=0.02)


def test_prediction_on_a_turned_building_stays_in_free_space():
    from octnet_core.methods import load_model, shipped_model_path
    from octnet_core.prediction import PredictionSettings, predict

    model = load_model(shipped_model_path("nearest-map"))
    m = _building()
    turned = aligned(m, math.radians(40.0))
    flat = OccupancyMap(turned.data, turned.resolution, (0.0, 0.0, 0.0))  # drawn at 40 degrees to its axes
    s = dict(model_cell_size=0.25, trajectories_per_window=5, max_attempts=2000)
    p = predict(model, flat, PredictionSettings(**s), seed=0)
    q = predict(model, flat, PredictionSettings(**s, align_to_walls=False), seed=0)
    for r in (p, q):
        pts = np.concatenate(r.paths) if r.paths else np.zeros((0, 2))
        assert not flat.cells_blocked(flat.world_to_grid(pts)).any()
    assert len(p.trajectories) > 0
