import functools

import numpy as np
import pytest
from scipy.spatial.distance import directed_hausdorff

from octnet_core.metrics import coverage, distance_matrix, mtd, paired_hausdorff, score


def _frechet(a, b):
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)

    @functools.lru_cache(None)
    def c(i, j):
        if i == 0 and j == 0:
            return d[0, 0]
        options = []
        if i > 0:
            options.append(c(i - 1, j))
        if j > 0:
            options.append(c(i, j - 1))
        if i > 0 and j > 0:
            options.append(c(i - 1, j - 1))
        return max(min(options), d[i, j])

    return c(len(a) - 1, len(b) - 1)


def _dtw(a, b):
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    acc = np.full((len(a) + 1, len(b) + 1), np.inf)
    acc[0, 0] = 0
    for i in range(len(a)):
        for j in range(len(b)):
            acc[i + 1, j + 1] = d[i, j] + min(acc[i, j], acc[i + 1, j], acc[i, j + 1])
    return acc[-1, -1]


def _hausdorff(a, b):
    return max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0])


@pytest.mark.parametrize("seed", range(4))
def test_batched_distances_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    a = [rng.normal(scale=5, size=(int(rng.integers(1, 12)), 2)) for _ in range(6)]
    b = [rng.normal(scale=5, size=(int(rng.integers(1, 15)), 2)) for _ in range(5)]
    for name, brute in (("hausdorff", _hausdorff), ("frechet", _frechet), ("dtw", _dtw)):
        got = distance_matrix(a, b, name)
        want = np.array([[brute(x, y) for y in b] for x in a])
        assert np.allclose(got, want, rtol=1e-5, atol=1e-4), name
    got = paired_hausdorff(a[:5], b)
    assert np.allclose(got, [_hausdorff(x, y) for x, y in zip(a[:5], b)], atol=1e-6)


def test_metric_properties():
    rng = np.random.default_rng(9)
    t = rng.normal(size=(10, 2))
    for name in ("hausdorff", "frechet", "dtw"):
        assert distance_matrix([t], [t], name)[0, 0] == pytest.approx(0, abs=1e-5)
    shifted = t + np.array([3.0, 4.0])
    assert distance_matrix([t], [shifted], "frechet")[0, 0] == pytest.approx(5.0, rel=1e-5)
    assert distance_matrix([t], [shifted], "dtw")[0, 0] >= 5.0 * 10 - 1e-3
    with pytest.raises(ValueError, match="unknown metric"):
        distance_matrix([t], [t], "euclid")


def test_mtd_and_coverage_expose_collapse():
    line = lambda y: np.stack([np.linspace(0, 10, 11), np.full(11, y)], axis=1)  # noqa: E731
    truth = [line(0.0), line(10.0)]
    collapsed = [line(0.0)] * 4
    spread = [line(0.0), line(10.0)] * 2
    s_c, s_s = score(collapsed, truth, ["hausdorff"]), score(spread, truth, ["hausdorff"])
    assert s_c["mtd_hausdorff"] == pytest.approx(0) and s_s["mtd_hausdorff"] == pytest.approx(0)
    assert s_c["coverage_hausdorff"] == pytest.approx(5.0) and s_s["coverage_hausdorff"] == pytest.approx(0)
    d = np.array([[1.0, 4.0], [3.0, 2.0], [5.0, 6.0]])
    assert mtd(d) == pytest.approx((1 + 2 + 5) / 3) and coverage(d) == pytest.approx((1 + 2) / 2)
