import numpy as np
from scipy.spatial.distance import directed_hausdorff

from octnet_core.features import HausdorffEncoder, region_labels, row_maxima, row_runs, run_lookups, similarity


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


def test_a_batch_and_one_query_at_a_time_give_the_pairwise_distances():
    """Empty references (first, inside, last: the last's run of cells starts past the end) and an empty query."""
    rng = np.random.default_rng(2)
    refs = rng.random((30, 16, 16)) < rng.uniform(0.02, 0.5, (30, 1, 1))
    refs[0] = refs[7] = refs[-1] = False
    queries = rng.random((20, 16, 16)) < rng.uniform(0.02, 0.5, (20, 1, 1))
    queries[3] = False
    enc = HausdorffEncoder(refs)
    batch = enc.distances(queries)
    assert np.array_equal(batch, np.concatenate([enc.distances(q) for q in queries]))
    full = [i for i in range(len(queries)) if queries[i].any()]
    some = [j for j in range(len(refs)) if refs[j].any()][::3] + [28]  # 28: the last run, before an empty one
    expect = [[_brute(queries[i], refs[j]) for j in some] for i in full]
    assert np.allclose(batch[np.ix_(full, some)], expect, atol=1e-5)
    assert np.allclose(batch[3, [0, 7, 29]], 0.0) and np.allclose(batch[full][:, [0, 7, 29]], np.hypot(16, 16))
    assert np.allclose(batch[3, some], np.hypot(16, 16))


def test_large_grids_keep_exact_distances():
    """Squared distances pass uint16 on grids over 185 cells a side: they are kept in uint32, exact."""
    refs = np.zeros((3, 200, 200), bool)
    refs[0, 0, 0] = refs[1, 0, 5] = refs[2, 3, 0] = refs[2, 10, 10] = True  # far from the queries' cells
    queries = np.zeros((2, 200, 200), bool)
    queries[0, 199, 199] = queries[1, 190, 199] = queries[1, 199, 150] = True
    d = HausdorffEncoder(refs).distances(queries)
    assert d.max() > 256  # past sqrt(65535)
    assert np.allclose(d, [[_brute(q, r) for r in refs] for q in queries], atol=1e-4)


def test_a_runs_maximum_is_two_entries_of_the_row_tables():
    """Every run of every row, at every width (powers of two, odd, 1): the two lookups give its maximum."""
    rng = np.random.default_rng(3)
    for w in (1, 2, 5, 8, 13, 40):
        h = 3
        values = rng.integers(0, 3000, (h * w,)).astype(np.uint16)
        table = row_maxima(values, h, w).reshape(-1)
        for r in range(h):
            for a in range(w):
                for b in range(a + 1, w + 1):
                    got = table[run_lookups(np.array([r * w + a]), np.array([r * w + b]), h * w)].max()
                    assert got == values[r * w + a:r * w + b].max(), (w, r, a, b)
        occ = rng.random(h * w) < 0.5
        first, end = row_runs(occ, w)
        runs = np.zeros(h * w, int)
        for f, e in zip(first, end):
            assert e > f and (f // w) == ((e - 1) // w) and occ[f:e].all()  # within one row, all occupied
            assert (f % w == 0 or not occ[f - 1]) and (e % w == 0 or not occ[e])  # maximal
            runs[f:e] += 1
        assert np.array_equal(runs, occ.astype(int))  # every occupied cell in exactly one run


def test_wall_like_maps_give_the_pairwise_distances():
    """Solid blocks, whole rows and columns, single cells, one-cell-wide grids: the run gathers are exact."""
    rng = np.random.default_rng(4)
    for h, w in ((20, 17), (9, 1), (1, 11)):
        grids = np.zeros((12, h, w), bool)
        for g in grids:
            for _ in range(rng.integers(1, 4)):
                r, c = rng.integers(0, h), rng.integers(0, w)
                g[r:r + rng.integers(1, h + 1), c:c + rng.integers(1, w + 1)] = True
        grids[0, :, :] = True
        grids[1, h // 2, :] = True
        grids[2, :, w // 2] = True
        refs, queries = grids[:7], grids[5:]
        d = HausdorffEncoder(refs).distances(queries)
        assert np.allclose(d, [[_brute(q, r) for r in refs] for q in queries], atol=1e-5), (h, w)


def _one_sided(a: np.ndarray, b: np.ndarray) -> float:
    """Return the largest distance from a cell of a to b's nearest; 0 for no cell in a, the diagonal for none in b."""
    pa, pb = np.argwhere(a).astype(float), np.argwhere(b).astype(float)
    if not len(pa):
        return 0.0
    if not len(pb):
        return float(np.hypot(*a.shape))
    return directed_hausdorff(pa, pb)[0]


def test_regional_features_are_each_blocks_hausdorff_similarity_to_every_reference():
    """With regions, phi is the whole grids' S_H, then per block the S_H of the cells in it (walls beyond count)."""
    rng = np.random.default_rng(4)
    refs = rng.random((9, 13, 11)) < rng.uniform(0.03, 0.4, (9, 1, 1))
    refs[2] = refs[-1] = False  # empty references, one last
    refs[-2] = False
    refs[-2, :4, :3] = True  # cells in one block only, the last run before the empty one
    queries = rng.random((6, 13, 11)) < rng.uniform(0.03, 0.4, (6, 1, 1))
    queries[1] = False
    queries[4] = False
    queries[4, 10:, 8:] = True
    enc = HausdorffEncoder(refs, 50.0, regions=3)
    assert enc.blocks == 10
    phi = enc.encode(queries)
    assert phi.shape == (6, 90) and phi.dtype == np.float32
    assert np.array_equal(phi[:, :9], HausdorffEncoder(refs).encode(queries))  # the whole grids' block unchanged
    lab = region_labels((13, 11), 3).reshape(13, 11)
    assert sorted(np.unique(lab)) == list(range(9)) and lab[0, 0] == 0 and lab[12, 10] == 8 and lab[0, 10] == 2
    for i, q in enumerate(queries):
        for r in range(9):
            d = [0.5 * (_one_sided(q & (lab == r), f) + _one_sided(f & (lab == r), q)) for f in refs]
            assert np.allclose(phi[i, 9 * (r + 1):9 * (r + 2)], similarity(np.array(d)), atol=1e-6), (i, r)
    assert np.array_equal(np.concatenate([enc.encode(q) for q in queries]), phi)


def test_regions_must_fit_the_grid():
    refs = np.ones((2, 5, 5), bool)
    for bad in (0, 6, 2.5):
        try:
            HausdorffEncoder(refs, regions=bad)
        except ValueError as e:
            assert "regions" in str(e)
        else:
            raise AssertionError(f"regions={bad} must be rejected")
