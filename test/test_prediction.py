
import numpy as np
import pytest

from octnet_core.maps import OccupancyMap
from octnet_core.prediction import NoFreeSpaceError, PredictionSettings, predict


def _corridors(h, w, res, origin):
    """A large map of walls with a grid of free corridors, unknown border strip."""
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
    p = predict(tiny_model, m, PredictionSettings(cell_size=0.5, per_window=3, max_attempts=300), seed=1)
    assert p.n_windows > 1 and len(p.trajectories) > 0
    assert p.trajectories.shape[1:] == (50, 2)
    grid = m.world_to_grid(p.trajectories)
    assert not m.cells_blocked(grid).any()
    assert np.array_equal(p.trajectories, predict(tiny_model, m, PredictionSettings(
        cell_size=0.5, per_window=3, max_attempts=300), seed=1).trajectories)


def test_maps_without_free_windows_raise_a_named_error(tiny_model):
    m = OccupancyMap(np.full((50, 50), 100, np.int8), 0.05)
    with pytest.raises(NoFreeSpaceError, match="free space"):
        predict(tiny_model, m)
    unknown = OccupancyMap(np.full((50, 50), -1, np.int8), 0.05)
    with pytest.raises(NoFreeSpaceError):
        predict(tiny_model, unknown)
