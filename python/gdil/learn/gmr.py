"""Gaussian mixture regression (spec §4.5, Eqs. 42–48).

:class:`GMR` conditions a full-covariance Gaussian mixture on any subset of
its dimensions. For a query ``x`` on the input dimensions ``I`` the outputs
``O`` (the remaining dimensions, ascending) are predicted as

* ``η = Σ_k φ_k(x) η_k(x)`` with ``η_k = μ_O + Σ_OI Σ_II⁻¹ (x − μ_I)`` (Eqs. 43, 47–48),
* ``φ_k ∝ π_k N(x | μ_I, Σ_II)`` (Eq. 45), computed in log space, so queries
  far from every component still get finite, normalised weights.

Covariances (on request): ``covariance="total"`` (default) is the moment-matched
covariance of the conditional mixture, ``Σ φ_k (σ̂²_k + (η_k − η)(η_k − η)ᵀ)``
(law of total covariance; what ``gmr``'s ``condition(...).to_mvn()`` gives);
``covariance="paper"`` is Eq. 47 as printed, ``Σ φ_k² σ̂²_k`` (Calinon's
independence approximation), with ``σ̂²_k = Σ_OO − Σ_OI Σ_II⁻¹ Σ_IO`` (Eq. 44).
"""

from __future__ import annotations

import numbers

import numpy as np

from .. import _core
from .._validation import as_float_array
from ..errors import InvalidInputError, NotFittedError, ShapeError
from .gmm import GaussianMixture

__all__ = ["GMR"]


class GMR:
    """Gaussian mixture regression over a full-covariance mixture.

    Parameters
    ----------
    n_components : int, default 1
        Components of the mixture fitted by :meth:`fit`.
    **gmm_kwargs
        Passed to :class:`gdil.GaussianMixture` (``tol``, ``reg_covar``,
        ``max_iter``, ``n_init``, ``init_params``, ``random_state``, ...).

    Attributes
    ----------
    weights_ : array, shape (K,)
    means_ : array, shape (K, d)
    covariances_ : array, shape (K, d, d)
    mixture_ : GaussianMixture or None
        The fitted mixture when built by :meth:`fit`.
    """

    def __init__(self, n_components: int = 1, **gmm_kwargs: object) -> None:
        self.n_components = n_components
        self.gmm_kwargs = dict(gmm_kwargs)
        self.mixture_: GaussianMixture | None = None

    @classmethod
    def from_mixture(cls, gm: object) -> GMR:
        """Wrap a fitted mixture: a :class:`gdil.GaussianMixture`, a scikit-learn
        ``GaussianMixture(covariance_type="full")``, or anything with ``weights_``,
        ``means_`` and ``covariances_`` (``gmr.GMM``'s ``priors``/``means``/``covariances``
        also work)."""
        if hasattr(gm, "weights_"):
            w, m, c = gm.weights_, gm.means_, gm.covariances_
        elif hasattr(gm, "priors"):
            w, m, c = gm.priors, gm.means, gm.covariances
        else:
            raise NotFittedError(
                "gm: expected a fitted mixture with weights_, means_, covariances_"
            )
        return cls.from_parameters(
            w, m, c, _mixture=gm if isinstance(gm, GaussianMixture) else None
        )

    @classmethod
    def from_parameters(
        cls, weights: object, means: object, covariances: object, *, _mixture=None
    ) -> GMR:
        """Build from raw parameters: weights (K,), means (K, d), covariances (K, d, d)."""
        w = as_float_array("weights", weights, ndim=1, min_rows=1)
        k = w.shape[0]
        m = as_float_array("means", means, ndim=2, shape=(k, None))
        d = m.shape[1]
        c = as_float_array("covariances", covariances, shape=(k, d, d))
        # validates weights, symmetry and positive definiteness now, not at predict time
        _core.gmm_precisions_cholesky(w, m, c)
        obj = cls(k)
        obj.weights_, obj.means_, obj.covariances_ = w, m, c
        obj.mixture_ = _mixture
        return obj

    def fit(self, X: object, y: object = None) -> GMR:
        """Fit the joint mixture to ``X`` (n, d) with :class:`gdil.GaussianMixture`."""
        gm = GaussianMixture(self.n_components, **self.gmm_kwargs).fit(X)
        self.mixture_ = gm
        self.weights_, self.means_, self.covariances_ = gm.weights_, gm.means_, gm.covariances_
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise NotFittedError("This GMR instance is not fitted yet; call fit(X) first.")

    def _in_dims(self, in_dims: object) -> list[int]:
        d = self.means_.shape[1]
        if isinstance(in_dims, numbers.Integral) and not isinstance(in_dims, bool):
            in_dims = [in_dims]
        try:
            dims = [int(i) for i in np.asarray(in_dims).ravel()]
            ok = all(
                isinstance(i, numbers.Integral) and not isinstance(i, bool)
                for i in np.asarray(in_dims).ravel().tolist()
            )
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"in_dims: must be a sequence of ints ({exc})") from exc
        if not ok:
            raise InvalidInputError(f"in_dims: must be a sequence of ints, got {in_dims!r}")
        dims = [i + d if i < 0 else i for i in dims]
        if not dims:
            raise InvalidInputError("in_dims: needs at least one input dimension")
        if any(i < 0 or i >= d for i in dims):
            raise InvalidInputError(f"in_dims: indices must lie in [0, {d}), got {list(dims)}")
        if len(set(dims)) != len(dims):
            raise InvalidInputError(f"in_dims: indices must be distinct, got {dims}")
        if len(dims) >= d:
            raise InvalidInputError("in_dims: must leave at least one output dimension")
        return dims

    def out_dims(self, in_dims: object) -> list[int]:
        """The output dimensions (ascending) for the given input dimensions."""
        self._check_fitted()
        dims = set(self._in_dims(in_dims))
        return [i for i in range(self.means_.shape[1]) if i not in dims]

    def predict(
        self,
        X_in: object,
        in_dims: object,
        return_covariance: bool = False,
        covariance: str = "total",
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Conditional means (and covariances) of the other dimensions given ``X_in``.

        Parameters
        ----------
        X_in : array, shape (n, len(in_dims)) or (n,) when one input dimension
            Query values, columns in the order of ``in_dims``.
        in_dims : int or sequence of int
            Indices of the conditioning dimensions.
        return_covariance : bool
            Also return the conditional covariances.
        covariance : {"total", "paper"}
            Moment-matched (law of total covariance) or Eq. 47's ``Σ φ² σ̂²``.

        Returns
        -------
        means : array, shape (n, d_out)
        covariances : array, shape (n, d_out, d_out), only if ``return_covariance``
        """
        self._check_fitted()
        dims = self._in_dims(in_dims)
        if covariance not in ("total", "paper"):
            raise InvalidInputError(f"covariance: must be 'total' or 'paper', got {covariance!r}")
        X = as_float_array("X_in", X_in, ndim=(1, 2))
        if X.ndim == 1:
            if len(dims) != 1:
                raise InvalidInputError(
                    f"X_in: a 1-D X_in needs exactly one input dimension, got {len(dims)}"
                )
            X = X[:, None]
        if X.shape[1] != len(dims):
            raise ShapeError(f"X_in must have shape (n, {len(dims)}), got {X.shape}")
        means, covs = _core.gmr_predict(
            self.weights_,
            self.means_,
            self.covariances_,
            X,
            dims,
            covariance if return_covariance else None,
        )
        return (means, covs) if return_covariance else means
