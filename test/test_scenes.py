"""Training windows cut from larger maps: Occ-Traj120 maps drawn larger (``zoomed_environments``)."""
import numpy as np
import pytest

from octnet_core.scenes import is_zoomed, zoomed_environments


def test_a_zoomed_window_is_the_map_drawn_larger_with_its_trajectories(synthetic_envs):
    envs = synthetic_envs[:6]
    out = zoomed_environments(envs, (2, 3), seed=0)
    assert 0 < len(out) <= len(envs)
    by_id = {e.id: e for e in envs}
    for z in out:
        source, rest = z.id.split("#")
        f = int(rest[1:].split(":")[0])
        c, r = map(int, rest.split(":")[1].split(","))
        assert f in (2, 3) and z.map.shape == (40, 40) and len(z.trajectories) >= 3
        big = np.kron(by_id[source].map.occupied(), np.ones((f, f), bool))  # each map cell f x f model cells
        padded = np.ones((max(40, big.shape[0]) + 40, max(40, big.shape[1]) + 40), bool)
        padded[:big.shape[0], :big.shape[1]] = big
        assert np.array_equal(z.map.occupied(), padded[r:r + 40, c:c + 40])
        for t in z.trajectories:  # the runs stay inside the window, on its free cells
            col, row = np.floor(t[:, 0]).astype(int), np.floor(t[:, 1]).astype(int)
            assert ((col >= 0) & (col < 40) & (row >= 0) & (row < 40)).all()
            assert not z.map.occupied()[row, col].any()
    # the same seed draws the same windows
    assert [e.id for e in zoomed_environments(envs, (2, 3), seed=0)] == [e.id for e in out]
    # --zoom-weight finds them by their ids; the maps themselves, their symmetries and scene windows are not
    assert all(is_zoomed(z.id) for z in out)
    assert not any(is_zoomed(i) for i in [e.id for e in envs] + [f"{envs[0].id}#3", "eth@20,0"])


def test_several_zoomed_windows_per_map_are_distinct(synthetic_envs):
    envs = synthetic_envs[:6]
    one = zoomed_environments(envs, (2, 3), seed=0)
    two = zoomed_environments(envs, (2, 3), seed=0, per_map=2)
    ids = [e.id for e in two]
    assert len(set(ids)) == len(ids) > len(one)  # more windows, none twice
    sources = [i.split("#")[0] for i in ids]
    assert max(sources.count(s) for s in set(sources)) == 2 and all(len(e.trajectories) >= 3 for e in two)
    assert ids[0] == one[0].id  # the first map's first window is drawn as with one per map


def test_zoom_factors_must_be_whole_numbers_of_at_least_two(synthetic_envs):
    for bad in ((), (1,), (2.5,)):
        with pytest.raises(ValueError, match="zoom factors"):
            zoomed_environments(synthetic_envs[:1], bad)
