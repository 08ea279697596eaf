"""Gaussian mixture model fitted by EM (spec §3.2, Eqs. 2–12; K = 1: Eqs. 14–15).

:class:`GaussianMixture` mirrors scikit-learn's ``GaussianMixture`` with
``covariance_type="full"``: same parameter names, meanings and defaults, same
fitted attributes and methods. The EM iterations run in the Rust core
(``gdil._core.gmm_fit``), parallel over fixed chunks of points, so the result
is bit-identical for any number of threads.

Differences from scikit-learn, on purpose:

* ``init_params`` defaults to ``"k-means++"`` (sklearn: ``"kmeans"``, whose
  unseeded k-means makes the fit hard to reproduce). ``"kmeans"`` is accepted
  and runs a Lloyd k-means seeded by k-means++ from ``random_state``;
  ``"random"`` and ``"random_from_data"`` mean what they mean in sklearn.
* ``random_state=None`` means seed 0 (reproducible), not fresh entropy; only
  ``None`` or an ``int`` are accepted.
* Only full covariances; no ``warm_start`` / ``verbose``.

Starting point (as sklearn): responsibilities are drawn by ``init_params``
(one-hot at the k-means++ seeds for ``"k-means++"``), weights, means and
covariances are estimated from them (so covariances start at
``reg_covar·I`` and weights at ``1/n`` each for one-hot inits), and
``weights_init`` / ``means_init`` / ``precisions_init`` replace the
corresponding estimate. With the same ``means_init``, ``tol=0`` and a fixed
``max_iter`` the fit equals sklearn's to rounding.
"""

from __future__ import annotations

import math
import numbers
import warnings

import numpy as np

from .. import _core
from .._validation import as_float_array, check_random_state
from ..errors import InvalidInputError, NotFittedError

__all__ = ["ConvergenceWarning", "GaussianMixture"]

_INITS = ("k-means++", "kmeans", "random", "random_from_data")


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before the lower bound changed by less than ``tol``."""


def _int_param(name: str, value: object, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InvalidInputError(f"{name}: must be an int >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise InvalidInputError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def _float_param(name: str, value: object) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{name}: must be a non-negative number, got {value!r}")
    v = float(value)
    if not (v >= 0.0 and math.isfinite(v)):
        raise InvalidInputError(f"{name}: must be a finite non-negative number, got {value}")
    return v


class GaussianMixture:
    """Full-covariance Gaussian mixture fitted by EM (spec Eqs. 2–12).

    Parameters
    ----------
    n_components : int, default 1
        Number of components K.
    tol : float, default 1e-3
        EM stops when the lower bound (mean log-likelihood per sample) changes
        by less than ``tol`` between two iterations.
    reg_covar : float, default 1e-6
        Added to the diagonal of every covariance (units of X²).
    max_iter : int, default 100
        EM iterations per initialisation (0: initialise only).
    n_init : int, default 1
        Number of initialisations; the one with the best lower bound is kept.
    init_params : {"k-means++", "kmeans", "random", "random_from_data"}, default "k-means++"
        How the starting responsibilities are drawn (see the module notes).
    weights_init : array, shape (K,), optional
        Initial weights (non-negative, summing to 1).
    means_init : array, shape (K, d), optional
        Initial means.
    precisions_init : array, shape (K, d, d), optional
        Initial precision matrices (inverse covariances), symmetric positive definite.
    random_state : int or None, default None
        Seed of the initialisation (None = 0). Same seed → bit-identical fit.

    Attributes
    ----------
    weights_ : array, shape (K,)
    means_ : array, shape (K, d)
    covariances_ : array, shape (K, d, d)
    precisions_ : array, shape (K, d, d)
    precisions_cholesky_ : array, shape (K, d, d)
        Upper-triangular ``U`` with ``precisions_[k] = U @ U.T`` (sklearn convention).
    converged_ : bool
    n_iter_ : int
    lower_bound_ : float
        Mean log-likelihood per sample of the best run, as computed in its last
        E-step (i.e. of the parameters before the last M-step), like sklearn.
    n_features_in_ : int
    """

    def __init__(
        self,
        n_components: int = 1,
        *,
        tol: float = 1e-3,
        reg_covar: float = 1e-6,
        max_iter: int = 100,
        n_init: int = 1,
        init_params: str = "k-means++",
        weights_init: object = None,
        means_init: object = None,
        precisions_init: object = None,
        random_state: int | None = None,
    ) -> None:
        self.n_components = n_components
        self.tol = tol
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.init_params = init_params
        self.weights_init = weights_init
        self.means_init = means_init
        self.precisions_init = precisions_init
        self.random_state = random_state

    def __repr__(self) -> str:
        return (
            f"GaussianMixture(n_components={self.n_components}, tol={self.tol}, "
            f"reg_covar={self.reg_covar}, max_iter={self.max_iter}, n_init={self.n_init}, "
            f"init_params={self.init_params!r}, random_state={self.random_state!r})"
        )

    # ------------------------------------------------------------------ fit
    def fit(self, X: object, y: object = None) -> GaussianMixture:
        """Estimate the parameters by EM.

        Parameters
        ----------
        X : array, shape (n, d)
            Samples (n ≥ max(2, n_components), finite).
        y : ignored

        Returns
        -------
        self
        """
        k = _int_param("n_components", self.n_components, 1)
        tol = _float_param("tol", self.tol)
        reg = _float_param("reg_covar", self.reg_covar)
        max_iter = _int_param("max_iter", self.max_iter, 0)
        n_init = _int_param("n_init", self.n_init, 1)
        if self.init_params not in _INITS:
            raise InvalidInputError(
                f"init_params: must be one of {', '.join(map(repr, _INITS))}, "
                f"got {self.init_params!r}"
            )
        seed = check_random_state(self.random_state)
        X = as_float_array("X", X, ndim=2, min_rows=2)
        n, d = X.shape
        if d < 1:
            raise InvalidInputError(f"X: needs at least one feature, got shape {X.shape}")
        if n < k:
            raise InvalidInputError(
                f"X: needs n_samples >= n_components, got n_samples = {n}, n_components = {k}"
            )
        w0 = m0 = p0 = None
        if self.weights_init is not None:
            w0 = as_float_array("weights_init", self.weights_init, shape=(k,))
        if self.means_init is not None:
            m0 = as_float_array("means_init", self.means_init, shape=(k, d))
        if self.precisions_init is not None:
            p0 = as_float_array("precisions_init", self.precisions_init, shape=(k, d, d))
        w, m, c, pc, conv, n_iter, lb = _core.gmm_fit(
            X, k, tol, max_iter, reg, n_init, self.init_params, w0, m0, p0, seed
        )
        self.weights_ = w
        self.means_ = m
        self.covariances_ = c
        self.precisions_cholesky_ = pc
        self.precisions_ = np.einsum("kij,klj->kil", pc, pc)
        self.converged_ = bool(conv)
        self.n_iter_ = int(n_iter)
        self.lower_bound_ = float(lb)
        self.n_features_in_ = d
        if not self.converged_ and max_iter > 0:
            warnings.warn(
                "Best performing initialization did not converge. Try different init "
                "parameters, or increase max_iter, tol, or check for degenerate data.",
                ConvergenceWarning,
                stacklevel=2,
            )
        return self

    def fit_predict(self, X: object, y: object = None) -> np.ndarray:
        """Fit, then return the most responsible component of every sample, shape (n,)."""
        return self.fit(X).predict(X)

    # ----------------------------------------------------------- evaluation
    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise NotFittedError(
                "This GaussianMixture instance is not fitted yet; call fit(X) first."
            )

    def _points(self, X: object) -> np.ndarray:
        self._check_fitted()
        return as_float_array("X", X, shape=(None, self.n_features_in_), min_rows=1)

    def _estimate_weighted_log_prob(self, X: object) -> np.ndarray:
        X = self._points(X)
        return _core.gmm_weighted_log_prob(self.weights_, self.means_, self.covariances_, X)

    def score_samples(self, X: object) -> np.ndarray:
        """Log-density ``ln p(x)`` of every sample (Eq. 2), shape (n,)."""
        X = self._points(X)
        return _core.gmm_score_samples(self.weights_, self.means_, self.covariances_, X)

    def score(self, X: object, y: object = None) -> float:
        """Mean log-likelihood per sample of ``X`` (Eq. 5 divided by n)."""
        return float(np.mean(self.score_samples(X)))

    def predict_proba(self, X: object) -> np.ndarray:
        """Responsibilities γ(n, k) (Eq. 7), shape (n, K)."""
        X = self._points(X)
        return _core.gmm_predict_proba(self.weights_, self.means_, self.covariances_, X)

    def predict(self, X: object) -> np.ndarray:
        """Index of the most responsible component of every sample, shape (n,)."""
        return np.argmax(self._estimate_weighted_log_prob(X), axis=1)

    def _n_parameters(self) -> int:
        k, d = self.means_.shape
        return int(k * d * (d + 1) // 2 + k * d + k - 1)

    def bic(self, X: object) -> float:
        """Bayesian information criterion ``−2 n score + p ln n`` (lower is better)."""
        n = self._points(X).shape[0]
        return -2 * self.score(X) * n + self._n_parameters() * math.log(n)

    def aic(self, X: object) -> float:
        """Akaike information criterion ``−2 n score + 2 p`` (lower is better)."""
        n = self._points(X).shape[0]
        return -2 * self.score(X) * n + 2 * self._n_parameters()

    def sample(
        self, n_samples: int = 1, random_state: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw samples from the fitted mixture.

        Parameters
        ----------
        n_samples : int
        random_state : int or None
            Seed of numpy's generator (default: the estimator's ``random_state``, None = 0).

        Returns
        -------
        X : array, shape (n_samples, d)
        labels : array of int, shape (n_samples,)
        """
        self._check_fitted()
        n = _int_param("n_samples", n_samples, 1)
        seed = check_random_state(self.random_state if random_state is None else random_state)
        rng = np.random.default_rng(seed)
        counts = rng.multinomial(n, self.weights_ / self.weights_.sum())
        xs = [
            rng.multivariate_normal(mu, cov, int(c))
            for mu, cov, c in zip(self.means_, self.covariances_, counts, strict=True)
        ]
        labels = np.repeat(np.arange(len(counts)), counts)
        return np.vstack(xs), labels
