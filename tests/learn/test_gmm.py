"""gdil.GaussianMixture: parity with scikit-learn, determinism, bad input, degenerate data."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import warnings

import gdil
import numpy as np
import pytest
from gdil.errors import InvalidInputError, NonFiniteError, NotFittedError, ShapeError
from gdil.learn.gmm import ConvergenceWarning

sk_mixture = pytest.importorskip("sklearn.mixture")

pytestmark = pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")


def _datasets():
    rng = np.random.default_rng(0)
    out = {}
    out["blobs2d"] = (
        np.vstack([rng.normal(c, 0.5, (150, 2)) for c in [(0, 0), (3, 1), (-2, 4)]]),
        3,
    )
    a = np.diag([5.0, 0.1, 0.01])
    out["elongated3d"] = (
        rng.normal(size=(400, 3)) @ a + rng.integers(0, 3, (400, 1)) * np.array([1.0, 2, 3]),
        4,
    )
    t = rng.uniform(-1, 1, 300)
    out["near_degenerate2d"] = (np.c_[t, 2 * t + 1e-4 * rng.normal(size=300)], 2)
    out["near_degenerate3d"] = (np.c_[t, -t, 3 * t + 1e-3 * rng.normal(size=300)] + 10, 3)
    out["anisotropic3d"] = (
        rng.normal(size=(500, 3)) @ np.array([[1.0, 0.9, 0.0], [0.0, 0.3, 0.5], [0.2, 0, 0.1]]),
        5,
    )
    return out


DATASETS = _datasets()


def _rel(a, b):
    scale = np.max(np.abs(b))
    return float(np.max(np.abs(np.asarray(a) - b)) / scale)


@pytest.mark.parametrize("name", sorted(DATASETS))
@pytest.mark.parametrize("max_iter", [1, 7, 40])
def test_parity_with_sklearn(name, max_iter):
    X, k = DATASETS[name]
    rng = np.random.default_rng(1)
    m0 = X[rng.choice(len(X), k, replace=False)] + 0.05
    ref = sk_mixture.GaussianMixture(
        k, means_init=m0, init_params="k-means++", tol=0, max_iter=max_iter, random_state=0
    ).fit(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = gdil.GaussianMixture(k, means_init=m0, tol=0, max_iter=max_iter).fit(X)
    np.testing.assert_allclose(gm.weights_, ref.weights_, rtol=1e-8)
    assert _rel(gm.means_, ref.means_) < 1e-8
    for c_g, c_r in zip(gm.covariances_, ref.covariances_, strict=True):
        assert _rel(c_g, c_r) < 1e-8
    s_g, s_r = gm.score(X), ref.score(X)
    assert abs(s_g - s_r) <= 1e-10 * max(1.0, abs(s_r))
    assert abs(gm.lower_bound_ - ref.lower_bound_) <= 1e-10 * max(1.0, abs(ref.lower_bound_))
    assert gm.n_iter_ == ref.n_iter_ == max_iter
    assert gm.converged_ == ref.converged_
    np.testing.assert_allclose(gm.precisions_, ref.precisions_, rtol=1e-6, atol=0)
    np.testing.assert_allclose(
        gm.precisions_cholesky_, ref.precisions_cholesky_, rtol=1e-6, atol=1e-12
    )
    np.testing.assert_allclose(gm.score_samples(X), ref.score_samples(X), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(gm.predict_proba(X), ref.predict_proba(X), atol=1e-8)
    assert gm.bic(X) == pytest.approx(ref.bic(X), rel=1e-10)
    assert gm.aic(X) == pytest.approx(ref.aic(X), rel=1e-10)


def _footprint(seed: int = 0) -> np.ndarray:
    """A grasp detector's planar input: an L-shaped footprint, one point per 2 mm
    cell (2,336 points: two whole chunks and a ragged third)."""
    i, j = np.meshgrid(np.arange(60), np.arange(45), indexing="ij")
    keep = ~((i > 40) & (j > 25))
    xy = np.c_[0.4 + 0.002 * i[keep], -0.05 + 0.002 * j[keep]]
    return xy + np.random.default_rng(seed).normal(0.0, 2e-4, xy.shape)


@pytest.mark.parametrize("k", [2, 5, 8])
def test_parity_with_sklearn_on_a_planar_footprint(k):
    """K = 2…8 on 2,300 table-plane points (metres), as the K loop fits them: the
    one-pass E-step gives sklearn's numbers to rounding."""
    X = _footprint()
    rng = np.random.default_rng(k)
    m0 = X[rng.choice(len(X), k, replace=False)]
    ref = sk_mixture.GaussianMixture(
        k, means_init=m0, init_params="k-means++", tol=0, max_iter=25, random_state=0
    ).fit(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = gdil.GaussianMixture(k, means_init=m0, tol=0, max_iter=25).fit(X)
    np.testing.assert_allclose(gm.weights_, ref.weights_, rtol=1e-7)
    assert _rel(gm.means_, ref.means_) < 1e-9
    for c_g, c_r in zip(gm.covariances_, ref.covariances_, strict=True):
        assert _rel(c_g, c_r) < 1e-6
    assert abs(gm.lower_bound_ - ref.lower_bound_) <= 1e-9 * abs(ref.lower_bound_)


def test_parity_with_all_inits_given_and_convergence_rule():
    X, k = DATASETS["blobs2d"]
    ref0 = sk_mixture.GaussianMixture(k, random_state=0).fit(X)
    kw = dict(
        weights_init=ref0.weights_,
        means_init=ref0.means_ + 0.1,
        precisions_init=ref0.precisions_ * 0.8,
        tol=1e-6,
        max_iter=500,
    )
    ref = sk_mixture.GaussianMixture(k, **kw).fit(X)
    gm = gdil.GaussianMixture(k, **kw).fit(X)
    assert gm.n_iter_ == ref.n_iter_
    assert gm.converged_ and ref.converged_
    np.testing.assert_allclose(gm.means_, ref.means_, rtol=1e-8)
    np.testing.assert_allclose(gm.covariances_, ref.covariances_, rtol=1e-8)
    assert gm.lower_bound_ == pytest.approx(ref.lower_bound_, rel=1e-12)


def test_weights_init_is_used():
    X, k = DATASETS["blobs2d"]
    m0 = X[:k] + 0.1
    w0 = np.array([0.5, 0.3, 0.2])
    ref = sk_mixture.GaussianMixture(
        k, weights_init=w0, means_init=m0, init_params="k-means++", tol=0, max_iter=5
    ).fit(X)
    gm = gdil.GaussianMixture(k, weights_init=w0, means_init=m0, tol=0, max_iter=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm.fit(X)
    np.testing.assert_allclose(gm.weights_, ref.weights_, rtol=1e-8)
    np.testing.assert_allclose(gm.covariances_, ref.covariances_, rtol=1e-8, atol=1e-14)


def test_max_iter_zero_keeps_initial_parameters():
    X, k = DATASETS["blobs2d"]
    m0 = X[:k]
    gm = gdil.GaussianMixture(k, means_init=m0, max_iter=0).fit(X)
    np.testing.assert_array_equal(gm.means_, m0)
    assert gm.n_iter_ == 0 and not gm.converged_
    assert gm.lower_bound_ == -np.inf
    np.testing.assert_allclose(gm.covariances_, np.stack([np.eye(2) * 1e-6] * k), atol=1e-15)


def test_fit_quality_default_init():
    X, k = DATASETS["blobs2d"]
    gm = gdil.GaussianMixture(k, n_init=3, random_state=3).fit(X)
    assert gm.converged_
    ref = sk_mixture.GaussianMixture(k, n_init=3, random_state=0).fit(X)
    assert gm.score(X) == pytest.approx(ref.score(X), abs=1e-3)
    labels = gm.fit_predict(X)
    assert labels.shape == (len(X),)
    assert set(np.unique(labels)) == set(range(k))


@pytest.mark.parametrize("init", ["k-means++", "kmeans", "random", "random_from_data"])
def test_every_init_method_is_deterministic(init):
    X, k = DATASETS["elongated3d"]
    a = gdil.GaussianMixture(k, init_params=init, random_state=5).fit(X)
    b = gdil.GaussianMixture(k, init_params=init, random_state=5).fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)
    assert a.lower_bound_ == b.lower_bound_
    assert np.isfinite(a.score(X))


def test_random_state_changes_init():
    X, k = DATASETS["anisotropic3d"]
    a = gdil.GaussianMixture(k, max_iter=0, random_state=1).fit(X)
    b = gdil.GaussianMixture(k, max_iter=0, random_state=2).fit(X)
    assert not np.array_equal(a.means_, b.means_)


def test_n_init_keeps_the_best_lower_bound():
    X, k = DATASETS["anisotropic3d"]
    singles = [
        gdil.GaussianMixture(k, random_state=7, n_init=i).fit(X).lower_bound_ for i in (1, 2, 4)
    ]
    assert singles[0] <= singles[1] <= singles[2]


def test_one_dimensional_and_high_dimensional():
    rng = np.random.default_rng(4)
    x1 = np.r_[rng.normal(0, 1, 200), rng.normal(6, 0.5, 200)][:, None]
    m0 = np.array([[0.5], [5.0]])
    ref = sk_mixture.GaussianMixture(
        2, means_init=m0, init_params="k-means++", tol=0, max_iter=20
    ).fit(x1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = gdil.GaussianMixture(2, means_init=m0, tol=0, max_iter=20).fit(x1)
    np.testing.assert_allclose(gm.covariances_, ref.covariances_, rtol=1e-8)
    x4 = rng.normal(size=(600, 4)) @ rng.normal(size=(4, 4))
    m0 = x4[:3] * 0.5
    ref = sk_mixture.GaussianMixture(
        3, means_init=m0, init_params="k-means++", tol=0, max_iter=25
    ).fit(x4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = gdil.GaussianMixture(3, means_init=m0, tol=0, max_iter=25).fit(x4)
    np.testing.assert_allclose(gm.means_, ref.means_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(gm.covariances_, ref.covariances_, rtol=1e-8, atol=1e-12)
    assert gm.score(x4) == pytest.approx(ref.score(x4), rel=1e-10)
    x7 = rng.normal(size=(300, 7))
    m0 = x7[:3] * 0.5
    ref = sk_mixture.GaussianMixture(
        3, means_init=m0, init_params="k-means++", tol=0, max_iter=15
    ).fit(x7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = gdil.GaussianMixture(3, means_init=m0, tol=0, max_iter=15).fit(x7)
    np.testing.assert_allclose(gm.means_, ref.means_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(gm.covariances_, ref.covariances_, rtol=1e-8, atol=1e-12)


def test_degenerate_data_converges_without_nan():
    same = np.full((30, 3), 2.5)
    collinear = np.c_[np.arange(40.0), 2 * np.arange(40.0)]
    few_distinct = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 15, axis=0)
    for X, k in [(same, 3), (collinear, 2), (few_distinct, 4)]:
        gm = gdil.GaussianMixture(k, random_state=0).fit(X)
        for attr in ("weights_", "means_", "covariances_", "precisions_"):
            assert np.all(np.isfinite(getattr(gm, attr)))
        assert np.isfinite(gm.lower_bound_)
        assert np.all(np.isfinite(gm.score_samples(X)))
        assert gm.converged_


def test_fortran_and_strided_input_give_the_same_answer():
    X, k = DATASETS["elongated3d"]
    a = gdil.GaussianMixture(k, random_state=0).fit(X)
    b = gdil.GaussianMixture(k, random_state=0).fit(np.asfortranarray(X))
    big = np.zeros((X.shape[0] * 2, 6))
    big[::2, ::2] = X
    c = gdil.GaussianMixture(k, random_state=0).fit(big[::2, ::2])
    d = gdil.GaussianMixture(k, random_state=0).fit(X.astype(np.float32).astype(np.float64))
    for m in (b, c):
        np.testing.assert_array_equal(a.means_, m.means_)
        np.testing.assert_array_equal(a.covariances_, m.covariances_)
    assert np.isfinite(d.lower_bound_)
    np.testing.assert_array_equal(a.predict_proba(np.asfortranarray(X)), a.predict_proba(X))


def test_bad_input():
    X, k = DATASETS["blobs2d"]
    bad = X.copy()
    bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError, match="X"):
        gdil.GaussianMixture(2).fit(bad)
    bad[3, 1] = np.inf
    with pytest.raises(NonFiniteError, match="X"):
        gdil.GaussianMixture(2).fit(bad)
    with pytest.raises(InvalidInputError, match="X"):
        gdil.GaussianMixture(2).fit(np.empty((0, 2)))
    with pytest.raises(InvalidInputError, match="n_components"):
        gdil.GaussianMixture(5).fit(X[:4])
    with pytest.raises(ShapeError, match="X"):
        gdil.GaussianMixture(2).fit(X[:, 0])
    with pytest.raises(ShapeError, match="X"):
        gdil.GaussianMixture(2).fit(X[None])
    with pytest.raises(InvalidInputError, match="X"):
        gdil.GaussianMixture(2).fit(X.astype(complex))
    with pytest.raises(InvalidInputError, match="X"):
        gdil.GaussianMixture(2).fit(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(InvalidInputError, match="n_components"):
        gdil.GaussianMixture(0).fit(X)
    with pytest.raises(InvalidInputError, match="init_params"):
        gdil.GaussianMixture(2, init_params="nope").fit(X)
    with pytest.raises(InvalidInputError, match="tol"):
        gdil.GaussianMixture(2, tol=-1).fit(X)
    with pytest.raises(InvalidInputError, match="random_state"):
        gdil.GaussianMixture(2, random_state="x").fit(X)
    with pytest.raises(ShapeError, match="means_init"):
        gdil.GaussianMixture(2, means_init=np.zeros((3, 2))).fit(X)
    with pytest.raises(InvalidInputError, match="weights_init"):
        gdil.GaussianMixture(2, weights_init=[0.7, 0.7]).fit(X)
    with pytest.raises(InvalidInputError, match="precisions_init"):
        gdil.GaussianMixture(2, precisions_init=-np.stack([np.eye(2)] * 2)).fit(X)
    gm = gdil.GaussianMixture(2)
    with pytest.raises(NotFittedError):
        gm.predict(X)
    with pytest.raises(NotFittedError):
        gm.score(X)
    gm.fit(X)
    with pytest.raises(ShapeError, match="X"):
        gm.predict(np.zeros((3, 5)))
    with pytest.raises(NonFiniteError, match="X"):
        gm.score_samples(bad)
    # core-level checks (the glue validates again)
    with pytest.raises(InvalidInputError, match="X"):
        gdil._core.gmm_fit(
            X.astype(np.float32), 2, 1e-3, 10, 1e-6, 1, "k-means++", None, None, None, 0
        )
    with pytest.raises(ShapeError, match="X"):
        gdil._core.gmm_fit(X[0], 2, 1e-3, 10, 1e-6, 1, "k-means++", None, None, None, 0)


def test_reg_covar_zero_on_singular_data_never_gives_nan():
    """Without regularisation a collapsed component either fails cleanly or stays finite."""
    for X in (np.full((10, 2), 1.0), np.c_[np.arange(10.0), 2 * np.arange(10.0)]):
        try:
            gm = gdil.GaussianMixture(2, reg_covar=0.0, random_state=0).fit(X)
        except gdil.errors.NumericalError as exc:
            assert "reg_covar" in str(exc)
        else:
            assert np.all(np.isfinite(gm.covariances_))


def test_convergence_warning_and_sample():
    X, k = DATASETS["blobs2d"]
    with pytest.warns(ConvergenceWarning):
        gm = gdil.GaussianMixture(k, max_iter=1, random_state=0).fit(X)
    gm = gdil.GaussianMixture(k, random_state=0).fit(X)
    s, labels = gm.sample(500, random_state=1)
    assert s.shape == (500, 2) and labels.shape == (500,)
    s2, _ = gm.sample(500, random_state=1)
    np.testing.assert_array_equal(s, s2)


def test_two_python_threads_get_the_serial_answers():
    sets = [DATASETS["elongated3d"], DATASETS["anisotropic3d"]]
    serial = [gdil.GaussianMixture(k, random_state=2).fit(X).means_ for X, k in sets]
    got: list = [None, None]

    def work(i):
        X, k = sets[i]
        for _ in range(3):
            got[i] = gdil.GaussianMixture(k, random_state=2).fit(X).means_

    th = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    for a, b in zip(serial, got, strict=True):
        np.testing.assert_array_equal(a, b)


_SUBPROC = """
import numpy as np, gdil
rng = np.random.default_rng(0)
# more points than the pool threshold (8 chunks): the passes run on 2 workers
X = rng.normal(size=(9000, 3)) @ np.diag([1.0, 2.0, 0.3])
gm = gdil.GaussianMixture(4, tol=0, max_iter=30, n_init=2, random_state=11).fit(X)
print(np.concatenate([gm.weights_, gm.means_.ravel(), gm.covariances_.ravel(),
                      [gm.lower_bound_]]).tobytes().hex())
"""


def test_bit_identical_across_thread_counts():
    outs = []
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads, PYTHONWARNINGS="ignore")
        r = subprocess.run(
            [sys.executable, "-c", _SUBPROC], env=env, capture_output=True, text=True, check=True
        )
        outs.append(r.stdout.strip())
    assert outs[0] == outs[1] and len(outs[0]) > 100
