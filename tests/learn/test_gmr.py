"""gdil.GMR: parity with the gmr package, covariance options, bad input, threads."""

from __future__ import annotations

import threading

import gdil
import numpy as np
import pytest
from gdil.errors import InvalidInputError, NonFiniteError, NotFittedError, ShapeError

gmr = pytest.importorskip("gmr")


def _mixture(rng, k, d):
    w = rng.dirichlet(np.ones(k))
    m = rng.normal(size=(k, d)) * 3
    a = rng.normal(size=(k, d, d))
    c = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(d)
    return w, m, c


CASES = [(2, [0]), (2, [1]), (4, [0]), (4, [1, 3]), (4, [2, 0, 1]), (4, [3])]


@pytest.mark.parametrize("d,in_dims", CASES)
@pytest.mark.parametrize("k", range(1, 11))
def test_parity_with_gmr(d, in_dims, k):
    rng = np.random.default_rng(100 * k + d + len(in_dims))
    w, m, c = _mixture(rng, k, d)
    ref = gmr.GMM(k, priors=w, means=m, covariances=c)
    X = rng.normal(size=(40, len(in_dims))) * 3
    model = gdil.GMR.from_parameters(w, m, c)
    mu, cov = model.predict(X, in_dims, return_covariance=True)
    ref_mu = ref.predict(np.array(in_dims), X)
    ref_cov = np.stack([ref.condition(in_dims, x).to_mvn().covariance for x in X])
    assert mu.shape == (40, d - len(in_dims))
    assert cov.shape == (40, d - len(in_dims), d - len(in_dims))
    np.testing.assert_allclose(mu, ref_mu, rtol=1e-8, atol=1e-8 * np.abs(ref_mu).max())
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-8, atol=1e-8 * np.abs(ref_cov).max())
    np.testing.assert_array_equal(model.predict(X, in_dims), mu)


def test_paper_covariance_is_eq47():
    rng = np.random.default_rng(3)
    w, m, c = _mixture(rng, 4, 3)
    model = gdil.GMR.from_parameters(w, m, c)
    X = rng.normal(size=(20, 1))
    _, cov = model.predict(X, [0], return_covariance=True, covariance="paper")
    ref = gmr.GMM(4, priors=w, means=m, covariances=c)
    for x, cv in zip(X, cov, strict=True):
        cond = ref.condition([0], x)
        expected = np.einsum("k,kij->ij", cond.priors**2, cond.covariances)
        np.testing.assert_allclose(cv, expected, rtol=1e-9, atol=1e-12)


def test_far_queries_have_finite_normalised_weights():
    w = np.array([0.5, 0.5])
    m = np.array([[0.0, 0.0], [1.0, 5.0]])
    c = np.stack([np.eye(2) * 0.01] * 2)
    model = gdil.GMR.from_parameters(w, m, c)
    mu, cov = model.predict(np.array([-1e5, 1e5, 0.5]), 0, return_covariance=True)
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))
    # far left → nearest (first) component only, far right → second
    assert mu[0, 0] == pytest.approx(0.0, abs=1e-6)
    assert mu[1, 0] == pytest.approx(5.0, abs=1e-6)


def test_fit_and_from_mixture_agree():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 1, 400)
    X = np.c_[t, np.sin(2 * np.pi * t) + 0.05 * rng.normal(size=400), t**2]
    a = gdil.GMR(6, random_state=0).fit(X)
    gm = gdil.GaussianMixture(6, random_state=0).fit(X)
    b = gdil.GMR.from_mixture(gm)
    np.testing.assert_array_equal(a.predict(t, [0]), b.predict(t[:, None], [0]))
    pred = a.predict(t, [0])
    assert np.max(np.abs(pred[:, 0] - np.sin(2 * np.pi * t))) < 0.2
    assert a.out_dims([0]) == [1, 2]
    # sklearn mixtures and gmr.GMM are accepted too
    from sklearn.mixture import GaussianMixture as SkGM

    sk = SkGM(3, random_state=0).fit(X)
    np.testing.assert_allclose(
        gdil.GMR.from_mixture(sk).predict(t, [0]),
        gmr.GMM(3, priors=sk.weights_, means=sk.means_, covariances=sk.covariances_).predict(
            np.array([0]), t[:, None]
        ),
        rtol=1e-8,
        atol=1e-10,
    )


def test_fortran_and_strided_queries():
    rng = np.random.default_rng(8)
    w, m, c = _mixture(rng, 5, 4)
    model = gdil.GMR.from_parameters(w, m, c)
    X = rng.normal(size=(30, 2))
    a = model.predict(X, [1, 2])
    b = model.predict(np.asfortranarray(X), [1, 2])
    big = np.zeros((60, 4))
    big[::2, ::2] = X
    cc = model.predict(big[::2, ::2], [1, 2])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, cc)
    np.testing.assert_array_equal(model.predict(X.astype(np.float32), [1, 2]).shape, (30, 2))


def test_bad_input():
    rng = np.random.default_rng(9)
    w, m, c = _mixture(rng, 3, 3)
    model = gdil.GMR.from_parameters(w, m, c)
    X = rng.normal(size=(10, 1))
    with pytest.raises(NotFittedError):
        gdil.GMR(3).predict(X, [0])
    with pytest.raises(InvalidInputError, match="in_dims"):
        model.predict(X, [3])
    with pytest.raises(InvalidInputError, match="in_dims"):
        model.predict(np.zeros((10, 2)), [0, 0])
    with pytest.raises(InvalidInputError, match="in_dims"):
        model.predict(np.zeros((10, 3)), [0, 1, 2])
    with pytest.raises(InvalidInputError, match="in_dims"):
        model.predict(X, [])
    with pytest.raises(ShapeError, match="X_in"):
        model.predict(np.zeros((10, 2)), [0])
    with pytest.raises(ShapeError, match="X_in"):
        model.predict(np.zeros((2, 2, 2)), [0])
    bad = X.copy()
    bad[2] = np.nan
    with pytest.raises(NonFiniteError, match="X_in"):
        model.predict(bad, [0])
    with pytest.raises(InvalidInputError, match="covariance"):
        model.predict(X, [0], return_covariance=True, covariance="exact")
    with pytest.raises(InvalidInputError, match="covariances"):
        gdil.GMR.from_parameters(w, m, -c)
    with pytest.raises(InvalidInputError, match="weights"):
        gdil.GMR.from_parameters(w * 2, m, c)
    with pytest.raises(ShapeError, match="covariances"):
        gdil.GMR.from_parameters(w, m, c[:, :2, :2])
    with pytest.raises(InvalidInputError, match="X_in"):
        gdil._core.gmr_predict(w, m, c, X.astype(np.float32), [0])


def test_two_python_threads_get_the_serial_answers():
    rng = np.random.default_rng(11)
    models = [gdil.GMR.from_parameters(*_mixture(rng, 10, 4)) for _ in range(2)]
    X = rng.normal(size=(20000, 1))
    serial = [mdl.predict(X, [0], return_covariance=True) for mdl in models]
    got: list = [None, None]

    def work(i):
        for _ in range(3):
            got[i] = models[i].predict(X, [0], return_covariance=True)

    th = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in th:
        t.start()
    for t in th:
        t.join()
    for (sm, sc), (gm_, gc) in zip(serial, got, strict=True):
        np.testing.assert_array_equal(sm, gm_)
        np.testing.assert_array_equal(sc, gc)
