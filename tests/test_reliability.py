"""Hostile-input property tests for every public kernel (issue 7).

Contract checked on every example: a call either returns finite results of
the documented shape, or raises a documented :mod:`gdil.errors` exception
(a ``ValueError`` subclass). It never crashes the interpreter, never hangs
and never returns NaN/inf silently.

Inputs vary in shape (including empty), dtype (float64, float32, int; bool,
complex, object and str must be rejected), memory layout (C, Fortran, strided
views) and value (NaN, ±inf, ±1e±300, exact duplicates). The default run keeps
``max_examples`` modest; ``-m slow`` runs the same properties with more.
"""

from __future__ import annotations

import os
import warnings

import gdil
import numpy as np
import pytest
from gdil import errors
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

N_EX = int(os.environ.get("GDIL_RELIABILITY_EXAMPLES", "100"))
FAST = settings(
    max_examples=N_EX,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SLOW = settings(
    max_examples=20 * N_EX,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# Exceptions a kernel may raise on bad input (all documented in gdil.errors).
DOCUMENTED = (errors.InvalidInputError, errors.NumericalError)

SPECIALS = [np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300, -1e-300, 0.0, -0.0]


# --------------------------------------------------------------------------- strategies
@st.composite
def values(draw, shape, *, scale=1.0, hostile=True):
    """A float64 array of ``shape``: mostly moderate values, sometimes specials/duplicates."""
    size = int(np.prod(shape)) if len(shape) else 1
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    arr = rng.normal(scale=scale, size=size)
    mode = draw(
        st.sampled_from(
            ["plain", "plain", "dup", "special", "huge"] if hostile else ["plain", "dup"]
        )
    )
    if mode == "dup" and size > 1:
        # exact duplicates: repeat a few rows/values
        k = max(1, size // 3)
        arr[:k] = arr[0]
    elif mode == "special" and size:
        idx = draw(st.integers(0, size - 1))
        arr[idx] = draw(st.sampled_from(SPECIALS))
    elif mode == "huge" and size:
        arr *= draw(st.sampled_from([1e300, 1e-300, 1e150, 1e-150]))
    return arr.reshape(shape)


@st.composite
def presented(draw, arr):
    """``arr`` under a random dtype and layout (values kept when the dtype allows)."""
    dtype = draw(st.sampled_from(["f8", "f8", "f4", "i8"]))
    if dtype == "i8":
        with np.errstate(invalid="ignore", over="ignore"):
            clean = np.where(np.isfinite(arr), np.clip(arr, -1e6, 1e6), 0.0)
        out = np.round(clean).astype(np.int64)
    elif dtype == "f4":
        with np.errstate(over="ignore"):
            out = arr.astype(np.float32)
    else:
        out = arr.copy()
    layout = draw(st.sampled_from(["C", "F", "strided"]))
    if layout == "F":
        out = np.asfortranarray(out)
    elif layout == "strided" and out.ndim >= 1:
        big = np.zeros((2 * out.shape[0],) + out.shape[1:], dtype=out.dtype)
        big[::2] = out
        out = big[::2]
    return out


def bad_dtype(arr: np.ndarray, kind: str) -> np.ndarray:
    if kind == "bool":
        return np.zeros(arr.shape, dtype=bool)
    if kind == "complex":
        return arr.astype(np.complex128)
    if kind == "object":
        return arr.astype(object)
    return arr.astype(str)


BAD_KINDS = ["bool", "complex", "object", "str"]


def check_finite(*outs) -> None:
    for o in outs:
        a = np.asarray(o)
        if a.dtype.kind in "fc":
            assert np.isfinite(a).all(), f"non-finite output returned silently: {a}"


def call(fn, *args, **kw):
    """Run ``fn``; return its value, or None when it raised a documented error."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return fn(*args, **kw)
        except DOCUMENTED:
            return None


def _all_finite(a) -> bool:
    a = np.asarray(a, dtype=float)
    return bool(np.isfinite(a).all())


# --------------------------------------------------------------------------- GMM / GMR
def _gmm_props(data, k, d, n):
    X = data.draw(values((n, d)))
    Xp = data.draw(presented(X))
    seed = data.draw(st.integers(0, 2**31 - 1))
    gm = gdil.GaussianMixture(k, max_iter=30, random_state=seed)
    r = call(gm.fit, Xp)
    finite_in = _all_finite(X)
    if finite_in and n >= max(k, 2) and np.abs(X).max(initial=0) < 1e100:
        assert r is not None, "moderate finite data with n >= k must fit"
    if r is None:
        return
    check_finite(gm.weights_, gm.means_, gm.covariances_, gm.lower_bound_)
    assert gm.means_.shape == (k, d) and gm.covariances_.shape == (k, d, d)
    np.testing.assert_allclose(gm.weights_.sum(), 1.0, rtol=1e-9)
    Q = data.draw(values((data.draw(st.integers(0, 20)), d)))
    p = call(gm.predict_proba, data.draw(presented(Q)))
    if p is not None:
        assert p.shape == (Q.shape[0], k)
        check_finite(p)
    s = call(gm.score_samples, data.draw(presented(Q)))
    if s is not None:
        assert s.shape == (Q.shape[0],)
        # log-densities may legitimately be -inf far out only if documented: require finite
        check_finite(s)
    return gm


@FAST
@given(st.data(), st.integers(1, 3), st.integers(1, 4), st.integers(0, 60))
def test_gmm_fit_hostile(data, k, d, n):
    _gmm_props(data, k, d, n)


@pytest.mark.slow
@SLOW
@given(st.data(), st.integers(1, 5), st.integers(1, 6), st.integers(0, 400))
def test_gmm_fit_hostile_slow(data, k, d, n):
    _gmm_props(data, k, d, n)


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_gmm_rejects_bad_dtypes(kind):
    X = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(errors.InvalidInputError):
        gdil.GaussianMixture(2).fit(bad_dtype(X, kind))
    gm = gdil.GaussianMixture(2, random_state=0).fit(X)
    for f in (gm.predict_proba, gm.score_samples, gm.predict):
        with pytest.raises(errors.InvalidInputError):
            f(bad_dtype(X, kind))


@FAST
@given(st.data(), st.integers(1, 3), st.integers(2, 4), st.integers(0, 30))
def test_gmr_predict_hostile(data, k, d, n):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**31 - 1)))
    X = rng.normal(size=(40, d))
    gmr = gdil.GMR(n_components=k, random_state=0).fit(X) if _gmr_has_fit() else None
    if gmr is None:
        gm = gdil.GaussianMixture(k, random_state=0).fit(X)
        gmr = gdil.GMR.from_mixture(gm)
    n_in = data.draw(st.integers(1, d - 1))
    in_dims = data.draw(st.permutations(list(range(d))))[:n_in]
    Q = data.draw(values((n, n_in)))
    cov = data.draw(st.booleans())
    kind = data.draw(st.sampled_from(["total", "paper"]))
    r = call(gmr.predict, data.draw(presented(Q)), in_dims, return_covariance=cov, covariance=kind)
    if _all_finite(Q) and np.abs(Q).max(initial=0) < 1e10:
        assert r is not None
    if r is None:
        return
    if cov:
        m, c = r
        assert c.shape == (n, d - n_in, d - n_in)
        check_finite(m, c)
    else:
        m = r
        check_finite(m)
    assert m.shape == (n, d - n_in)


def _gmr_has_fit() -> bool:
    return True


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_gmr_rejects_bad_dtypes(kind):
    X = np.random.default_rng(0).normal(size=(30, 3))
    gmr = gdil.GMR(n_components=2, random_state=0).fit(X)
    with pytest.raises(errors.InvalidInputError):
        gmr.predict(bad_dtype(X[:, :1], kind), [0])


# --------------------------------------------------------------------------- DTW
@FAST
@given(st.data(), st.integers(0, 40), st.integers(0, 40), st.integers(1, 3))
def test_dtw_hostile(data, n, m, d):
    a = data.draw(values((n, d)))
    b = data.draw(values((m, d)))
    window = data.draw(st.one_of(st.none(), st.integers(0, 45)))
    metric = data.draw(st.sampled_from(["euclidean", "sqeuclidean"]))
    ap, bp = data.draw(presented(a)), data.draw(presented(b))
    r = call(gdil.dtw, ap, bp, window=window, metric=metric)
    dd = call(gdil.dtw_distance, ap, bp, window=window, metric=metric)
    ok = (
        n > 0
        and m > 0
        and _all_finite(a)
        and _all_finite(b)
        and (window is None or window >= abs(n - m))
        and max(np.abs(a).max(), np.abs(b).max()) < 1e100
    )
    if ok:
        assert r is not None and dd is not None
    assert (r is None) == (dd is None)
    if r is None:
        return
    dist, path = r
    check_finite(dist)
    assert dist >= 0 and dd == pytest.approx(dist, rel=1e-12, abs=0)
    assert path.ndim == 2 and path.shape[1] == 2
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(axis=1) >= 1).all()


@FAST
@given(st.data(), st.integers(0, 5), st.integers(1, 3))
def test_align_hostile(data, n_demos, d):
    lens = [data.draw(st.integers(1, 30)) for _ in range(n_demos)]
    demos = [data.draw(presented(data.draw(values((L, d))))) for L in lens]
    r = call(gdil.align, demos)
    if r is None:
        return
    check_finite(r)
    assert r.ndim == 3 and r.shape[0] == n_demos and r.shape[2] == d


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_dtw_rejects_bad_dtypes(kind):
    a = np.random.default_rng(0).normal(size=(10, 2))
    for f in (gdil.dtw, gdil.dtw_distance):
        with pytest.raises(errors.InvalidInputError):
            f(bad_dtype(a, kind), a)
        with pytest.raises(errors.InvalidInputError):
            f(a, bad_dtype(a, kind))
    with pytest.raises(errors.InvalidInputError):
        gdil.align([a, bad_dtype(a, kind)])


# --------------------------------------------------------------------------- DMP
@FAST
@given(st.data(), st.integers(1, 3), st.integers(0, 60), st.integers(1, 3))
def test_dmp_hostile(data, d, T, n_demos):
    t = np.linspace(0.0, 1.0, T)
    if data.draw(st.booleans()) and T > 1:
        t = t * data.draw(st.sampled_from([1e-300, 1e300, 1e-6, 10.0]))
    Y = data.draw(values((n_demos, T, d)))
    forcing = data.draw(st.sampled_from(["gmr", "lwr"]))
    dmp = gdil.DMP(
        n_dims=d, n_basis=data.draw(st.integers(1, 12)), forcing=forcing, n_gmm_components=3
    )
    r = call(dmp.imitate, data.draw(presented(t)), data.draw(presented(Y)))
    if r is None:
        return
    start = data.draw(st.one_of(st.none(), values((d,))))
    goal = data.draw(st.one_of(st.none(), values((d,))))
    tau = data.draw(
        st.one_of(st.none(), st.sampled_from([0.5, 1.0, 2.0, 1e-300, 1e300, np.nan, 0.0, -1.0]))
    )
    out = call(dmp.rollout, start, goal, tau=tau, dt=data.draw(st.sampled_from([None, 0.01, 0.05])))
    if out is None:
        return
    ts, y, yd, ydd = out
    check_finite(ts, y, yd, ydd)
    assert y.shape == yd.shape == ydd.shape == (ts.shape[0], d)


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_dmp_rejects_bad_dtypes(kind):
    t = np.linspace(0, 1, 20)
    Y = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(errors.InvalidInputError):
        gdil.DMP(n_dims=2).imitate(t, bad_dtype(Y, kind))
    with pytest.raises(errors.InvalidInputError):
        gdil.DMP(n_dims=2).imitate(bad_dtype(t, kind), Y)


# --------------------------------------------------------------------------- robot
@pytest.fixture(scope="module")
def panda():
    return gdil.robots.panda()


@FAST
@given(st.data(), st.sampled_from([None, 0, 1, 5]))
def test_robot_hostile(panda, data, batch):
    shape = (7,) if batch is None else (batch, 7)
    q = data.draw(values(shape, scale=1.0))
    qp = data.draw(presented(q))
    n = 1 if batch is None else batch
    for name, f, tail in (
        ("fk", panda.fk, (4, 4)),
        ("jacobian", panda.jacobian, (6, 7)),
        ("mass_matrix", panda.mass_matrix, (7, 7)),
    ):
        r = call(f, qp)
        if _all_finite(q) and np.abs(q).max(initial=0) < 1e6:
            assert r is not None, name
        if r is not None:
            check_finite(r)
            assert r.shape == (tail if batch is None else (n, *tail)), name
    direction = data.draw(st.one_of(st.none(), values((3,))))
    kind = data.draw(st.sampled_from(["dynamic", "yoshikawa", "chiacchio"]))
    r = call(panda.manipulability, qp, direction=direction, kind=kind)
    if r is not None:
        check_finite(r)
        assert (np.asarray(r) >= 0).all()
        assert np.shape(r) == (() if batch is None else (n,))


@FAST
@given(st.data())
def test_robot_ik_hostile(panda, data):
    T = np.eye(4)
    T[:3, 3] = data.draw(values((3,), scale=0.5))
    if data.draw(st.booleans()):
        T[:3, :3] = data.draw(values((3, 3)))  # usually not a rotation: must be rejected
    q0 = data.draw(st.one_of(st.none(), values((7,))))
    r = call(panda.ik, data.draw(presented(T)), q0)
    if r is None:
        return
    check_finite(np.asarray(r.q))
    assert np.asarray(r.q).shape[-1] == 7


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_robot_rejects_bad_dtypes(panda, kind):
    q = np.zeros(7)
    for f in (panda.fk, panda.jacobian, panda.mass_matrix, panda.manipulability):
        with pytest.raises(errors.InvalidInputError):
            f(bad_dtype(q, kind))


# --------------------------------------------------------------------------- PSO
@FAST
@given(st.data(), st.integers(0, 4))
def test_pso_minimize_hostile(data, d):
    lo = data.draw(values((d,)))
    width = data.draw(values((d,), hostile=False))
    hi = lo + np.abs(width) * data.draw(st.sampled_from([1.0, 0.0, -1.0, 1e300]))
    mode = data.draw(st.sampled_from(["sphere", "nan", "inf", "const"]))

    def fn(X):
        if mode == "sphere":
            return (X**2).sum(axis=1)
        if mode == "nan":
            return np.full(X.shape[0], np.nan)
        if mode == "inf":
            return (
                np.where(X[:, 0] > 0, np.inf, (X**2).sum(axis=1))
                if X.shape[1]
                else np.zeros(len(X))
            )
        return np.ones(X.shape[0])

    bounds = np.stack([lo, hi], axis=1) if d else np.zeros((0, 2))
    seed = data.draw(st.integers(0, 2**31 - 1))
    bp = data.draw(presented(bounds))
    n_particles = data.draw(st.integers(1, 20))
    r = call(gdil.pso.minimize, fn, bp, n_particles=n_particles, max_iter=15, seed=seed)
    if r is None:
        return
    assert r.x.shape == (d,)
    check_finite(r.x)
    lo_, hi_ = np.asarray(bp, dtype=float).reshape(d, 2).T
    assert (r.x >= lo_).all() and (r.x <= hi_).all()


def test_pso_rejects_bad_dtypes():
    for kind in BAD_KINDS:
        with pytest.raises(errors.InvalidInputError):
            gdil.pso.minimize(lambda X: X.sum(1), bad_dtype(np.array([[0.0, 1.0]]), kind))


@pytest.fixture(scope="module")
def optimizer(panda):
    cfg = gdil.PoseOptimizerConfig(swarm=gdil.SwarmConfig(n_particles=8, max_iter=5))
    return gdil.PoseOptimizer(panda, cfg)


@settings(max_examples=max(10, N_EX // 3), deadline=None)
@given(st.data())
def test_pose_optimizer_hostile(panda, optimizer, data):
    q = panda.random_configurations(1, seed=data.draw(st.integers(0, 1000)))[0]
    T = panda.fk(q)
    if data.draw(st.booleans()):
        T = T.copy()
        T[:3, 3] += data.draw(values((3,)))
    direction = data.draw(values((3,)))
    q_prev = data.draw(values((7,), scale=0.5))
    r = call(optimizer.solve, data.draw(presented(T)), data.draw(presented(direction)), q_prev)
    if r is None:
        return
    check_finite(r.q, r.manipulability)
    assert r.q.shape == (7,)


# --------------------------------------------------------------------------- demos
@FAST
@given(st.data(), st.integers(1, 3))
def test_synthetic_demos_hostile(data, d):
    start = data.draw(values((d,)))
    goal = data.draw(values((d,)))
    n = data.draw(st.integers(0, 4))
    r = call(
        gdil.demos.synthetic,
        data.draw(presented(start)),
        data.draw(presented(goal)),
        n,
        duration=data.draw(st.sampled_from([0.0, 0.05, 1.0, -1.0, np.nan])),
        rate_hz=50.0,
        seed=data.draw(st.integers(0, 2**31 - 1)),
    )
    if r is None:
        return
    assert len(r) == n
    for demo in r:
        check_finite(demo.positions, demo.times)


# --------------------------------------------------------------------------- degenerate data
# (all-equal, collinear, few-distinct GMM data, DTW length 1, DMP goal = start and
# manipulability at a singularity are covered in test_gmm/test_dtw/test_dmp/test_robot)
@pytest.mark.parametrize("init", ["k-means++", "kmeans", "random", "random_from_data"])
@pytest.mark.parametrize("same", [False, True])
def test_gmm_one_point_per_component(init, same):
    X = np.zeros((4, 3)) if same else np.random.default_rng(0).normal(size=(4, 3))
    gm = gdil.GaussianMixture(4, init_params=init, random_state=0).fit(X)
    for a in (gm.weights_, gm.means_, gm.covariances_, gm.precisions_, gm.lower_bound_):
        assert np.isfinite(a).all()
    assert gm.converged_
    np.testing.assert_allclose(gm.weights_.sum(), 1.0)
    assert np.isfinite(gm.score_samples(X)).all() and np.isfinite(gm.predict_proba(X)).all()
    # each covariance is at least reg_covar on the diagonal, never singular
    assert (np.linalg.eigvalsh(gm.covariances_) > 0).all()


def test_gmr_on_degenerate_mixture_is_finite():
    X = np.c_[np.linspace(0, 1, 50), np.full(50, 3.0)]  # constant output
    gmr = gdil.GMR(n_components=3, random_state=0).fit(X)
    m, c = gmr.predict(np.linspace(-1, 2, 7), [0], return_covariance=True)
    assert np.isfinite(m).all() and np.isfinite(c).all()
    np.testing.assert_allclose(m, 3.0, atol=1e-6)


def test_dtw_length_one_both_sides():
    a = np.array([[1.0, 2.0]])
    d, path = gdil.dtw(a, a)
    assert d == 0.0 and path.tolist() == [[0, 0]]
    b = np.array([[1.0, 2.0], [4.0, 6.0]])
    assert gdil.dtw_distance(a, b) == pytest.approx(5.0)
    assert gdil.align([a, a]).shape == (2, 1, 2)


# ------------------------------------------------------------- perception / camera / grasp
@FAST
@given(st.data(), st.integers(0, 300))
def test_perception_hostile(data, n):
    from gdil.perception import segmentation as perception

    P = data.draw(values((n, 3), scale=0.1))
    Pp = data.draw(presented(P))
    r = call(perception.fit_plane_ransac, Pp, iterations=20)
    if r is not None:
        plane, mask = r
        check_finite(plane)
        assert plane.shape == (4,) and mask.shape == (n,)
    tol = data.draw(st.sampled_from([0.01, 0.05, 1e-300, 0.0, -1.0, np.nan, 1e300]))
    cl = call(perception.euclidean_clusters, Pp, tolerance=tol, min_points=1)
    if cl is not None:
        idx = np.concatenate(cl) if cl else np.zeros(0, int)
        assert len(np.unique(idx)) == len(idx) and (idx < n).all()
    vox = data.draw(st.sampled_from([0.002, 0.05, 0.0, 1e-300, np.nan]))
    d = call(perception.voxel_downsample, Pp, voxel=vox, max_points=50)
    if d is not None:
        assert d.ndim == 2 and d.shape[1] == 3 and len(d) <= max(50, 0)


@FAST
@given(st.data(), st.integers(0, 12), st.integers(0, 12))
def test_backproject_hostile(data, h, w):
    from gdil.perception.camera import Intrinsics, backproject

    depth = data.draw(values((h, w)))
    K = Intrinsics(fx=100.0, fy=100.0, cx=w / 2, cy=h / 2, width=w, height=h)
    r = call(backproject, data.draw(presented(depth)), K, max_depth=5.0)
    if r is not None:
        check_finite(r)
        assert r.ndim == 2 and r.shape[1] == 3


@settings(max_examples=max(10, N_EX // 4), deadline=None)
@given(st.data(), st.integers(0, 200))
def test_grasp_detect_object_hostile(panda, data, n):
    pts = data.draw(values((n, 3), scale=0.02)) + np.array([0.5, 0.0, 0.05])
    det = _detector(panda)
    r = call(det.detect_object, data.draw(presented(pts)), np.zeros(7))
    if r is None:
        return
    for c in getattr(r, "candidates", []):
        check_finite(np.asarray(c.pose) if hasattr(c, "pose") else 0.0)


_DET = {}


def _detector(panda):
    if "d" not in _DET:
        _DET["d"] = gdil.GraspDetector(panda, gdil.GraspConfig())
    return _DET["d"]
