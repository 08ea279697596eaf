"""GMM fit (gdil vs scikit-learn, single BLAS thread) and GMR predict (gdil vs gmr).

Run through ``python benches/compare.py --only gmm`` (or ``run(quick)`` directly).
"""

from __future__ import annotations

import warnings

import numpy as np
from compare import Row, median_time


def _data(n: int, d: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=3.0, size=(4, d))
    return centres[rng.integers(0, 4, n)] + rng.normal(size=(n, d))


def _mixture(k: int, d: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.ones(k))
    m = rng.normal(size=(k, d)) * 2
    a = rng.normal(size=(k, d, d))
    return w, m, a @ a.transpose(0, 2, 1) + 0.1 * np.eye(d)


def run(quick: bool) -> list[Row]:
    import gdil
    from gmr import GMM
    from sklearn.mixture import GaussianMixture as SkGM
    from threadpoolctl import threadpool_limits

    rows: list[Row] = []
    repeat = 3 if quick else 7
    n = 4000 if quick else 20_000
    X = _data(n, 3)
    m0 = X[:4].copy()
    kw = dict(tol=0.0, max_iter=100, init_params="k-means++", means_init=m0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_g = median_time(lambda: gdil.GaussianMixture(4, **kw).fit(X), repeat=repeat)
        with threadpool_limits(1):
            t_s = median_time(
                lambda: SkGM(4, random_state=0, **kw).fit(X), repeat=max(3, repeat // 2)
            )
    rows.append(
        Row(
            f"GMM fit {n}x3, K=4, 100 EM iterations",
            t_g,
            "scikit-learn (1 BLAS thread)",
            t_s,
            "same means_init, tol=0",
        )
    )

    gm = gdil.GaussianMixture(4, random_state=0).fit(X)
    sk = SkGM(4, random_state=0).fit(X)
    with threadpool_limits(1):
        t_s = median_time(lambda: sk.score_samples(X), repeat=repeat)
    t_g = median_time(lambda: gm.score_samples(X), repeat=repeat)
    rows.append(Row(f"GMM score_samples {n}x3, K=4", t_g, "scikit-learn (1 BLAS thread)", t_s))

    nq = 20_000 if quick else 100_000
    w, m, c = _mixture(10, 4)
    model = gdil.GMR.from_parameters(w, m, c)
    ref = GMM(10, priors=w, means=m, covariances=c)
    q = np.random.default_rng(2).normal(size=(nq, 1))
    t_g = median_time(lambda: model.predict(q, [0]), repeat=repeat)
    t_r = median_time(lambda: ref.predict(np.array([0]), q), repeat=repeat)
    rows.append(Row(f"GMR predict {nq} queries, K=10, 1->3 dims", t_g, "gmr", t_r))
    t_c = median_time(lambda: model.predict(q, [0], return_covariance=True), repeat=repeat)
    rows.append(
        Row(
            f"GMR predict + covariance {nq} queries, K=10, 1->3",
            t_c,
            "gmr (means only)",
            t_r,
            "peer has no batched covariance",
        )
    )
    return rows
