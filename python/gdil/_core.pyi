# Hand-written stubs of the Rust extension gdil._core (crates/gdil-py).
# Arrays are float64, C order; shapes are given in each docstring.

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]

# --- gmm (crates/gdil-py/src/gmm.rs) -------------------------------------------------
def gmm_fit(
    x: Array,
    n_components: int,
    tol: float,
    max_iter: int,
    reg_covar: float,
    n_init: int,
    init_params: str,
    weights_init: Array | None,
    means_init: Array | None,
    precisions_init: Array | None,
    seed: int,
) -> tuple[Array, Array, Array, Array, bool, int, float]:
    """EM fit: (weights (K,), means (K,d), covariances (K,d,d), precisions_cholesky (K,d,d),
    converged, n_iter, lower_bound)."""

def gmm_weighted_log_prob(weights: Array, means: Array, covariances: Array, x: Array) -> Array:
    """ln w_k + ln N(x | mu_k, Sigma_k), shape (n, K)."""

def gmm_score_samples(weights: Array, means: Array, covariances: Array, x: Array) -> Array:
    """ln p(x) of every row, shape (n,)."""

def gmm_predict_proba(weights: Array, means: Array, covariances: Array, x: Array) -> Array:
    """Responsibilities, shape (n, K)."""

def gmm_precisions_cholesky(weights: Array, means: Array, covariances: Array) -> Array:
    """Upper-triangular U_k with inv(Sigma_k) = U_k U_k^T, shape (K, d, d)."""

# --- gmr (crates/gdil-py/src/gmr.rs) -------------------------------------------------
def gmr_predict(
    weights: Array,
    means: Array,
    covariances: Array,
    x_in: Array,
    in_dims: list[int],
    covariance: str | None = None,
) -> tuple[Array, Array | None]:
    """Conditional means (n, d_out) and, if covariance is "total"/"paper", covariances
    (n, d_out, d_out)."""
