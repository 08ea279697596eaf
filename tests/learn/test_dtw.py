"""DTW parity with tslearn and dtaidistance, alignment, bad input (spec §4.2)."""

from __future__ import annotations

import threading

import gdil
import numpy as np
import pytest
from dtaidistance import dtw as dtw1
from dtaidistance import dtw_ndim
from gdil import errors
from gdil.learn.dtw import median_reference
from scipy.spatial.distance import cdist
from tslearn.metrics import dtw_path, dtw_path_from_metric

# (d, n, m): many short cases, a handful of long ones.
SHORT = [(d, n, m) for d in range(1, 7) for n, m in [(2, 2), (2, 5), (7, 3), (17, 17), (40, 33)]]
LONG = [(3, 1000, 1000), (1, 2000, 2000), (6, 600, 900), (2, 2000, 1500)]


def _pair(rng, d, n, m):
    # Random walks: smooth-ish, like trajectories, with a non-trivial path.
    a = np.cumsum(rng.standard_normal((n, d)), axis=0)
    b = np.cumsum(rng.standard_normal((m, d)), axis=0)
    return a, b


def _tslearn_sq(a, b, radius=None):
    if radius is None:
        path, dist = dtw_path(a, b)
    else:
        path, dist = dtw_path(a, b, global_constraint="sakoe_chiba", sakoe_chiba_radius=radius)
    return dist, np.asarray(path)


def _tslearn_euc(a, b, radius=None):
    kw = (
        {} if radius is None else {"global_constraint": "sakoe_chiba", "sakoe_chiba_radius": radius}
    )
    path, dist = dtw_path_from_metric(cdist(a, b), metric="precomputed", **kw)
    return dist, np.asarray(path)


def _dtai(a, b, radius=None, metric="sqeuclidean"):
    """dtaidistance's (path distance, distance(), path); entries may be None.

    Its C ``warping_path`` ignores ``inner_dist="euclidean"`` in the returned
    distance (dtaidistance 2.5.1), so for that metric the path comes from the
    pure-Python implementation (short series only) and the distance from the
    C ``distance``, which is correct.
    """
    kw = {} if radius is None else {"window": radius + 1}
    mod = dtw_ndim
    if a.shape[1] == 1:  # dtaidistance's C ndim code wants d > 1; use its 1-D module
        mod, a, b = dtw1, a[:, 0].copy(), b[:, 0].copy()
    if metric == "sqeuclidean":
        path, dist = mod.warping_path(a, b, use_c=True, include_distance=True, **kw)
        dist_only = mod.distance(a, b, use_c=True, **kw)
        return dist, dist_only, np.asarray(path)
    dist_only = mod.distance(a, b, use_c=True, inner_dist="euclidean", **kw)
    if len(a) * len(b) > 5000:
        return None, dist_only, None
    path, dist = mod.warping_path(
        a, b, use_c=False, include_distance=True, inner_dist="euclidean", **kw
    )
    return dist, dist_only, np.asarray(path)


def _check(dist, path, d_ref, p_ref):
    if d_ref is not None:
        np.testing.assert_allclose(dist, d_ref, rtol=1e-9)
    if p_ref is not None:
        np.testing.assert_array_equal(path, p_ref)


@pytest.mark.parametrize("d,n,m", SHORT + LONG)
def test_parity_full_window(rng, d, n, m):
    a, b = _pair(rng, d, n, m)
    # Squared-Euclidean convention: tslearn dtw_path and dtaidistance.
    dist, path = gdil.dtw(a, b, metric="sqeuclidean")
    t_dist, t_path = _tslearn_sq(a, b)
    np.testing.assert_allclose(dist, t_dist, rtol=1e-9)
    np.testing.assert_array_equal(path, t_path)
    dd, dd_only, d_path = _dtai(a, b)
    _check(dist, path, dd, d_path)
    np.testing.assert_allclose(gdil.dtw_distance(a, b, metric="sqeuclidean"), dd_only, rtol=1e-9)
    # Euclidean (paper Eq. 29): tslearn from a metric and dtaidistance's inner_dist.
    dist, path = gdil.dtw(a, b)
    t_dist, t_path = _tslearn_euc(a, b)
    np.testing.assert_allclose(dist, t_dist, rtol=1e-9)
    np.testing.assert_array_equal(path, t_path)
    dd, dd_only, d_path = _dtai(a, b, metric="euclidean")
    _check(dist, path, dd, d_path)
    np.testing.assert_allclose(gdil.dtw_distance(a, b), dd_only, rtol=1e-9)


def test_parity_tslearn_metric_euclidean(rng):
    # tslearn's own pairwise distances (sklearn's dot-product formula) too.
    a, b = _pair(rng, 3, 80, 65)
    path, dist = dtw_path_from_metric(a, b, metric="euclidean")
    g_dist, g_path = gdil.dtw(a, b)
    np.testing.assert_allclose(g_dist, dist, rtol=1e-9)
    np.testing.assert_array_equal(g_path, np.asarray(path))


@pytest.mark.parametrize("d,n", [(1, 2), (1, 30), (2, 50), (3, 120), (4, 9), (5, 64), (6, 33)])
@pytest.mark.parametrize("radius", [0, 1, 3, 10])
def test_parity_window_equal_lengths(rng, d, n, radius):
    a, b = _pair(rng, d, n, n)
    for metric, ts in (("sqeuclidean", _tslearn_sq), ("euclidean", _tslearn_euc)):
        dist, path = gdil.dtw(a, b, window=radius, metric=metric)
        t_dist, t_path = ts(a, b, radius)
        np.testing.assert_allclose(dist, t_dist, rtol=1e-9)
        np.testing.assert_array_equal(path, t_path)
        dd, dd_only, d_path = _dtai(a, b, radius, metric)
        _check(dist, path, dd, d_path)
        np.testing.assert_allclose(
            gdil.dtw_distance(a, b, window=radius, metric=metric), dd_only, rtol=1e-9
        )


def test_parity_window_long(rng):
    a, b = _pair(rng, 3, 1500, 1500)
    dist, path = gdil.dtw(a, b, window=150, metric="sqeuclidean")
    t_dist, t_path = _tslearn_sq(a, b, 150)
    np.testing.assert_allclose(dist, t_dist, rtol=1e-9)
    np.testing.assert_array_equal(path, t_path)


def test_window_unequal_lengths_symmetric_band(rng):
    # gdil's band is |i - j| <= r; compare with the full-matrix DP on a mask.
    a, b = _pair(rng, 2, 30, 24)
    for r in (6, 7, 12):
        cost = cdist(a, b)
        mask = np.abs(np.arange(30)[:, None] - np.arange(24)[None, :]) <= r
        acc = np.full((31, 25), np.inf)
        acc[0, 0] = 0.0
        for i in range(30):
            for j in range(24):
                if mask[i, j]:
                    acc[i + 1, j + 1] = cost[i, j] + min(acc[i, j + 1], acc[i + 1, j], acc[i, j])
        assert gdil.dtw(a, b, window=r)[0] == pytest.approx(acc[-1, -1], rel=1e-12)
        assert gdil.dtw_distance(a, b, window=r) == pytest.approx(acc[-1, -1], rel=1e-12)
        path = gdil.dtw(a, b, window=r)[1]
        assert np.all(np.abs(path[:, 0] - path[:, 1]) <= r)


def test_ties_prefer_diagonal():
    a = np.zeros((6, 2))
    dist, path = gdil.dtw(a, a)
    assert dist == 0.0
    np.testing.assert_array_equal(path, np.stack([np.arange(6)] * 2, axis=1))
    # Integer-valued series have many exact ties: must still match tslearn.
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.integers(0, 3, size=(12, 1)).astype(float)
        b = rng.integers(0, 3, size=(15, 1)).astype(float)
        _, path = gdil.dtw(a, b, metric="sqeuclidean")
        np.testing.assert_array_equal(path, _tslearn_sq(a, b)[1])


def test_length_one_and_1d_input():
    a = np.array([1.0, 2.0, 4.0])
    dist, path = gdil.dtw([0.0], a)
    assert dist == pytest.approx(1 + 2 + 4)
    np.testing.assert_array_equal(path, [[0, 0], [0, 1], [0, 2]])
    dist, path = gdil.dtw(a, [[0.0]])
    np.testing.assert_array_equal(path, [[0, 0], [1, 0], [2, 0]])
    assert gdil.dtw_distance([[3.0]], [[0.0]], metric="sqeuclidean") == pytest.approx(3.0)
    assert path.dtype == np.int64 and path.shape == (3, 2)
    # 1-D series are (n, 1); int input is converted.
    assert gdil.dtw_distance(a, a[:, None]) == 0.0
    assert gdil.dtw_distance([1, 2, 3], [1, 2, 3, 3]) == 0.0


def test_layouts_give_same_answer(rng):
    a, b = _pair(rng, 3, 50, 40)
    ref = gdil.dtw(a, b)
    fa, fb = np.asfortranarray(a), np.asfortranarray(b)
    big = np.zeros((100, 6))
    big[::2, ::2] = a
    strided = big[::2, ::2]
    assert not strided.flags.c_contiguous
    for x, y in ((fa, fb), (strided, b), (a[::-1][::-1], np.asfortranarray(b)[:, :])):
        dist, path = gdil.dtw(x, y)
        assert dist == ref[0]
        np.testing.assert_array_equal(path, ref[1])
    # float32 input is converted (same answer as converting by hand).
    a32 = a.astype(np.float32)
    assert gdil.dtw(a32, b)[0] == gdil.dtw(a32.astype(np.float64), b)[0]
    # The Rust glue accepts non-contiguous arrays directly too.
    d_core, p_core = gdil._core.dtw(strided, fb, None, "euclidean")
    assert d_core == ref[0]
    np.testing.assert_array_equal(p_core, ref[1])


def test_symmetry_and_distance_only(rng):
    a, b = _pair(rng, 4, 70, 90)
    for metric in ("euclidean", "sqeuclidean"):
        d_ab = gdil.dtw_distance(a, b, metric=metric)
        assert d_ab == gdil.dtw_distance(b, a, metric=metric)
        assert d_ab == gdil.dtw(a, b, metric=metric)[0]


BAD_SERIES = [
    (np.array([[0.0, np.nan]]), errors.NonFiniteError),
    (np.array([[np.inf, 0.0]]), errors.NonFiniteError),
    (np.zeros((0, 2)), errors.InvalidInputError),
    (np.zeros((2, 0)), errors.ShapeError),
    (np.zeros((2, 2, 2)), errors.ShapeError),
    (np.float64(1.0), errors.ShapeError),
    (np.array([["a", "b"]]), errors.InvalidInputError),
    (np.array([[1 + 2j, 0]]), errors.InvalidInputError),
]


@pytest.mark.parametrize("bad,exc", BAD_SERIES)
@pytest.mark.parametrize("fn", [gdil.dtw, gdil.dtw_distance])
def test_bad_series(fn, bad, exc):
    good = np.zeros((3, 2))
    with pytest.raises(exc, match="^a"):
        fn(bad, good)
    with pytest.raises(exc, match="^b"):
        fn(good, bad)
    assert issubclass(exc, ValueError)


@pytest.mark.parametrize("fn", [gdil.dtw, gdil.dtw_distance])
def test_bad_arguments(fn):
    a, b = np.zeros((5, 2)), np.zeros((3, 3))
    with pytest.raises(errors.ShapeError, match="b has 3 dimension"):
        fn(a, b)
    b = np.zeros((3, 2))
    with pytest.raises(errors.InvalidInputError, match="window.*smaller than the length"):
        fn(a, b, window=1)
    fn(a, b, window=2)
    for w in (-1, 1.5, True, "3"):
        with pytest.raises(errors.InvalidInputError, match="^window"):
            fn(a, b, window=w)
    with pytest.raises(errors.InvalidInputError, match="^metric"):
        fn(a, b, metric="manhattan")


def test_core_glue_checks_again():
    core = gdil._core
    with pytest.raises(errors.InvalidInputError, match="^a: must be a float64"):
        core.dtw(np.zeros((3, 2), dtype=np.float32), np.zeros((3, 2)), None, "euclidean")
    with pytest.raises(errors.NonFiniteError, match="^b"):
        core.dtw_distance(np.zeros((3, 2)), np.full((3, 2), np.nan), None, "euclidean")
    with pytest.raises(errors.InvalidInputError, match="^window"):
        core.dtw(np.zeros((5, 1)), np.zeros((2, 1)), 2, "euclidean")
    with pytest.raises(errors.InvalidInputError, match="^metric"):
        core.dtw(np.zeros((5, 1)), np.zeros((2, 1)), None, "cosine")
    with pytest.raises(errors.InvalidInputError, match="^b"):
        core.dtw(np.zeros((5, 2)), np.zeros((2, 1)), None, "euclidean")
    with pytest.raises(errors.InvalidInputError, match="^a"):
        core.dtw(np.zeros((0, 2)), np.zeros((2, 2)), None, "euclidean")


def test_threads_match_serial(rng):
    pairs = [_pair(rng, 3, 300 + 10 * k, 280) for k in range(6)]
    demos = [p[0] for p in pairs]
    serial = [gdil.dtw(a, b) for a, b in pairs]
    serial_d = [gdil.dtw_distance(a, b, metric="sqeuclidean") for a, b in pairs]
    serial_align = gdil.align(demos)
    out: dict[int, object] = {}

    def work(k):
        res = []
        for _ in range(3):
            res.append(
                (
                    [gdil.dtw(a, b) for a, b in pairs],
                    [gdil.dtw_distance(a, b, metric="sqeuclidean") for a, b in pairs],
                    gdil.align(demos),
                )
            )
        out[k] = res

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for res in out.values():
        for paths, dists, aligned in res:
            for (d0, p0), (d1, p1) in zip(serial, paths, strict=True):
                assert d0 == d1
                np.testing.assert_array_equal(p0, p1)
            assert dists == serial_d
            np.testing.assert_array_equal(aligned, serial_align)


# ---------------------------------------------------------------- alignment


def _align_reference(demos, ref, metric="euclidean"):
    """Spec §4.2 steps 1-4 with tslearn paths (reference first)."""
    r = demos[ref]
    out = []
    for x in demos:
        if metric == "sqeuclidean":
            path, _ = dtw_path(r, x)
        else:
            path, _ = dtw_path_from_metric(cdist(r, x), metric="precomputed")
        acc = np.zeros_like(r)
        cnt = np.zeros(len(r))
        for i, j in path:
            acc[i] += x[j]
            cnt[i] += 1
        out.append(acc / cnt[:, None])
    return np.stack(out)


def test_align_matches_reference_construction(rng):
    lengths = [90, 120, 75, 100, 110, 95]
    demos = [np.cumsum(rng.standard_normal((n, 3)), axis=0) for n in lengths]
    ref = median_reference(lengths)
    assert lengths[ref] == 95  # sorted: 75 90 95 100 110 120 -> lower median 95
    aligned = gdil.align(demos)
    assert aligned.shape == (6, 95, 3)
    np.testing.assert_allclose(aligned, _align_reference(demos, ref), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(aligned[ref], demos[ref])
    a2 = gdil.align(demos, reference=1, metric="sqeuclidean")
    assert a2.shape == (6, 120, 3)
    np.testing.assert_allclose(a2, _align_reference(demos, 1, "sqeuclidean"), atol=1e-12)
    np.testing.assert_array_equal(gdil.align(demos, reference=-1), gdil.align(demos, 5))


def test_align_recovers_time_warped_copies():
    def path(s):
        return np.stack([np.sin(2 * np.pi * s), np.cos(np.pi * s), s**2], axis=1)

    base = path(np.linspace(0, 1, 200))
    demos = [base]
    for k in range(1, 5):
        tw = np.linspace(0, 1, 150 + 40 * k)
        demos.append(path(tw ** (0.7 + 0.15 * k)))  # same path, monotone time warping
    aligned = gdil.align(demos, reference=0)
    assert aligned.shape == (5, 200, 3)
    # Warped copies land on the reference path; plain resampling does not.
    err = np.abs(aligned[1:] - base).max()
    naive = max(
        np.abs(
            np.stack(
                [
                    np.interp(np.linspace(0, 1, 200), np.linspace(0, 1, len(x)), x[:, c])
                    for c in range(3)
                ],
                axis=1,
            )
            - base
        ).max()
        for x in demos[1:]
    )
    assert err < 0.05 < naive


def test_align_median_tie_rule_and_single_demo():
    demos = [np.zeros((5, 2)), np.ones((7, 2)), np.zeros((7, 2)), np.ones((9, 2))]
    assert median_reference([5, 7, 7, 9]) == 1
    assert gdil.align(demos).shape == (4, 7, 2)
    one = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(gdil.align([one]), one[None])
    # 1-D series are (n, 1); an (n_demos, n, d) array is a list of demos.
    assert gdil.align([np.arange(4.0), np.arange(6.0)]).shape == (2, 4, 1)
    assert gdil.align(np.zeros((3, 5, 2))).shape == (3, 5, 2)
    # Length-1 reference: every sample maps onto it (the mean).
    out = gdil.align([np.array([[0.0]]), np.array([[1.0], [2.0], [6.0]])], reference=0)
    np.testing.assert_allclose(out[:, 0, 0], [0.0, 3.0])


def test_align_bad_input():
    good = np.zeros((5, 3))
    with pytest.raises(errors.InvalidInputError, match="^demos: needs at least one"):
        gdil.align([])
    with pytest.raises(errors.ShapeError, match=r"demos\[1\] has 2 dimension"):
        gdil.align([good, np.zeros((5, 2))])
    with pytest.raises(errors.NonFiniteError, match=r"^demos\[1\]"):
        gdil.align([good, np.full((4, 3), np.nan)])
    with pytest.raises(errors.InvalidInputError, match=r"^demos\[0\]: needs at least 1"):
        gdil.align([np.zeros((0, 3)), good])
    with pytest.raises(errors.InvalidInputError, match="^reference"):
        gdil.align([good, good], reference=2)
    with pytest.raises(errors.InvalidInputError, match="^reference"):
        gdil.align([good, good], reference=1.0)
    with pytest.raises(errors.InvalidInputError, match=r"^window.*demos\[1\]"):
        gdil.align([good, np.zeros((9, 3))], reference=0, window=3)
    with pytest.raises(errors.InvalidInputError, match="^demos: must be a list"):
        gdil.align("abc")
    # The glue checks again.
    with pytest.raises(errors.InvalidInputError, match="^demos"):
        gdil._core.align([good, np.zeros((5, 2))], None, None, "euclidean")
    with pytest.raises(errors.InvalidInputError, match="^reference"):
        gdil._core.align([good, good], 7, None, "euclidean")
    with pytest.raises(errors.InvalidInputError, match="^demos"):
        gdil._core.align([], None, None, "euclidean")


def test_align_accepts_demonstrations():
    from gdil.learn import demos as D

    ds = D.synthetic([0.3, 0.0, 0.5], [0.5, 0.2, 0.2], 3, seed=5)
    np.testing.assert_array_equal(gdil.align(ds), gdil.align([d.positions for d in ds]))
