import numpy as np
from scipy.spatial.distance import directed_hausdorff

from octnet_core.features import HausdorffEncoder, similarity


def _brute(a: np.ndarray, b: np.ndarray) -> float:
    pa, pb = np.argwhere(a).astype(float), np.argwhere(b).astype(float)
    return 0.5 * (directed_hausdorff(pa, pb)[0] + directed_hausdorff(pb, pa)[0])


def test_distance_transform_hausdorff_matches_pairwise_points():
    rng = np.random.default_rng(0)
    refs = rng.random((7, 12, 9)) < rng.uniform(0.05, 0.6, (7, 1, 1))
    queries = rng.random((5, 12, 9)) < 0.3
    enc = HausdorffEncoder(refs)
    d = enc.distances(queries)
    expect = np.array([[_brute(q, r) for r in refs] for q in queries])
    assert np.allclose(d, expect, atol=1e-5)
    phi = enc.encode(queries)
    assert phi.shape == (5, 7) and phi.dtype == np.float32
    assert np.allclose(phi, np.exp(-expect ** 2 / 100.0), atol=1e-5)  # l_H = 50


def test_a_map_is_most_similar_to_itself_and_empty_maps_are_handled():
    rng = np.random.default_rng(1)
    refs = rng.random((4, 10, 10)) < 0.3
    refs[3] = False  # an empty reference map
    enc = HausdorffEncoder(refs)
    phi = enc.encode(refs[:3])
    assert np.allclose(np.diag(phi[:, :3]), 1.0)
    assert np.all(phi[:, 3] < phi[:, :3].min())
    assert np.isclose(enc.distances(np.zeros((10, 10), bool))[0, 3], 0.0)


def test_query_shape_must_match_references():
    enc = HausdorffEncoder(np.ones((2, 5, 5), bool))
    try:
        enc.encode(np.ones((4, 4), bool))
    except ValueError as e:
        assert "4x4" in str(e) and "5x5" in str(e)
    else:
        raise AssertionError("a wrong shape must be rejected")


def test_similarity_formula():
    assert np.isclose(similarity(np.array([10.0]), 50.0)[0], np.exp(-1.0))


def test_a_few_queries_and_a_batch_give_the_same_distances():
    """Up to FEW_QUERIES query grids are gathered one by one; more go in blocks: the same figures."""
    from octnet_core.features import FEW_QUERIES

    rng = np.random.default_rng(2)
    refs = rng.random((30, 16, 16)) < rng.uniform(0.02, 0.5, (30, 1, 1))
    refs[7] = False  # an empty reference
    queries = rng.random((FEW_QUERIES + 4, 16, 16)) < rng.uniform(0.02, 0.5, (FEW_QUERIES + 4, 1, 1))
    queries[3] = False  # an empty query
    enc = HausdorffEncoder(refs)
    batch = enc.distances(queries)
    one_by_one = np.concatenate([enc.distances(q) for q in queries])
    assert np.array_equal(batch, one_by_one)
    full = [i for i in range(len(queries)) if queries[i].any()][:3]
    assert np.allclose(one_by_one[full][:, [0, 1, 2]], [[_brute(queries[i], refs[j]) for j in (0, 1, 2)] for i in full],
                       atol=1e-5)
