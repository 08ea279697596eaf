# Hand-written stubs of the Rust extension gdil._core (crates/gdil-py).
# Arrays are float64, C order; shapes are given in each docstring.

from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "gmm_fit",
    "gmm_weighted_log_prob",
    "gmm_score_samples",
    "gmm_predict_proba",
    "gmm_precisions_cholesky",
    "gmr_predict",
    "dtw",
    "dtw_distance",
    "align",
    "DmpModel",
    "dmp_imitate",
    "_dmp_from_state",
    "Chain",
    "pso_minimize",
    "pose_solve_path",
    "pose_errors",
    "self_motion_path",
    "self_motion_grid",
]

__version__: str

_Array = npt.NDArray[np.float64]

# --- DMP (crates/gdil-py/src/dmp.rs; spec §4.3–4.7) ---------------------------

@final
class DmpModel:
    """A fitted DMP: weights (d, n_basis), τ, demonstrated start/goal."""

    @property
    def weights(self) -> _Array: ...
    @property
    def centers(self) -> _Array: ...
    @property
    def widths(self) -> _Array: ...
    @property
    def tau(self) -> float: ...
    @property
    def dim(self) -> int: ...
    @property
    def start(self) -> _Array: ...
    @property
    def goal(self) -> _Array: ...
    @property
    def degenerate(self) -> list[bool]: ...
    @property
    def amplitude_ratio(self) -> _Array: ...
    @property
    def gmm_n_iter(self) -> list[int]: ...
    @property
    def times(self) -> _Array: ...
    @property
    def phase(self) -> _Array: ...
    @property
    def forcing_target(self) -> _Array: ...
    @property
    def mean_demo(self) -> _Array: ...
    def rollout(
        self,
        start: _Array,
        goal: _Array,
        tau: float | None = None,
        dt: float = 0.002,
        integrator: str = "euler",
        duration: float | None = None,
        settle: float = 0.5,
    ) -> tuple[_Array, _Array, _Array, _Array]:
        """(t (n,), Y (n, d), Yd (n, d), Ydd (n, d))."""
    def forcing(self, s: float, start: _Array, goal: _Array) -> _Array: ...
    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]: ...

def _dmp_from_state(state: dict[str, Any]) -> DmpModel:
    """Rebuild a pickled DmpModel (its ``__reduce__`` state), checking every length."""

def dmp_imitate(
    t: _Array,
    y: _Array,
    *,
    n_basis: int = 30,
    alpha_z: float = 25.0,
    beta_z: float = 6.25,
    alpha_s: float = 4.605170185988092,
    forcing: str = "gmr",
    n_gmm_components: int = 8,
    gmm_reg_covar: float = 1e-6,
    gmm_tol: float = 1e-4,
    gmm_max_iter: int = 200,
    weight_fit: str = "lwr",
    lstsq_ridge: float = 1e-10,
    normalize_amplitude: bool = False,
    eps_amp: float = 1e-3,
    smoothing: tuple[int, int] | None = None,
    spatial_scaling: bool = True,
    gmm_init: str = "time",
    gmm_max_samples: int = 200,
    amp_ratio_min: float = 0.5,
) -> DmpModel:
    """Fit a DMP to aligned demonstrations y (n_demos, T, d) on the grid t (T,)."""

# --- DTW (crates/gdil-py/src/dtw.rs; spec §4.2) ---
def dtw(
    a: _Array, b: _Array, window: int | None = None, metric: str = "euclidean"
) -> tuple[float, npt.NDArray[np.int64]]:
    """a (n, d), b (m, d) -> (distance, path (k, 2) int64)."""

def dtw_distance(
    a: _Array, b: _Array, window: int | None = None, metric: str = "euclidean"
) -> float:
    """a (n, d), b (m, d) -> distance (O(min(n, m)) memory)."""

def align(
    demos: list[_Array],
    reference: int | None = None,
    window: int | None = None,
    metric: str = "euclidean",
) -> _Array:
    """demos: list of (n_i, d) -> (n_demos, T, d) on the reference's grid."""

# --- robot (crates/gdil-py/src/robot.rs) -----------------------------------
@final
class Chain:
    """Serial revolute chain: q (dof,) or (n, dof) → stacked results."""

    def __new__(
        cls,
        rotations: _Array,  # (n, 3, 3) joint placement rotations (parent joint frame)
        translations: _Array,  # (n, 3)
        axes: _Array,  # (n, 3) unit axes in the joint frame
        lower: _Array,  # (n,)
        upper: _Array,  # (n,)
        velocity_limits: _Array,  # (n,)
        effort_limits: _Array,  # (n,)
        masses: _Array,  # (n,)
        coms: _Array,  # (n, 3) in the joint frame
        inertias: _Array,  # (n, 3, 3) about the com
        ee_rotation: _Array,  # (3, 3) in the last joint frame
        ee_translation: _Array,  # (3,)
    ) -> Chain: ...
    @property
    def dof(self) -> int: ...
    @property
    def lower(self) -> _Array: ...
    @property
    def upper(self) -> _Array: ...
    @property
    def velocity_limits(self) -> _Array: ...
    @property
    def effort_limits(self) -> _Array: ...
    def fk(self, q: _Array) -> _Array:
        """(4, 4) or (n, 4, 4)."""
    def jacobian(self, q: _Array) -> _Array:
        """(6, dof) or (n, 6, dof), linear rows first, LOCAL_WORLD_ALIGNED."""
    def mass_matrix(self, q: _Array) -> _Array:
        """(dof, dof) or (n, dof, dof)."""
    def manipulability(
        self,
        q: _Array,
        direction: _Array | None = None,
        kind: str = "dynamic",
        rcond: float = 1e-6,
        torque_scaled: bool = False,
    ) -> float | _Array: ...
    def evaluate(
        self,
        q: _Array,
        direction: _Array | None = None,
        kind: str | None = None,
        rcond: float = 1e-6,
    ) -> tuple[_Array, _Array, _Array, float | _Array | None]: ...
    def ik(
        self,
        target: _Array,
        q0: _Array,
        damping: float = 0.05,
        max_iter: int = 300,
        pos_tol: float = 1e-4,
        rot_tol: float = 1e-3,
        max_step: float = 0.2,
        rotation_weight: float = 1.0,
        rest: _Array | None = None,
        null_gain: float = 0.0,
    ) -> tuple[_Array, bool | _Array, float | _Array, float | _Array, int | _Array]: ...

# --- gmm (crates/gdil-py/src/gmm.rs) -------------------------------------------------
def gmm_fit(
    x: _Array,
    n_components: int,
    tol: float,
    max_iter: int,
    reg_covar: float,
    n_init: int,
    init_params: str,
    weights_init: _Array | None,
    means_init: _Array | None,
    precisions_init: _Array | None,
    seed: int,
) -> tuple[_Array, _Array, _Array, _Array, bool, int, float]:
    """EM fit: (weights (K,), means (K,d), covariances (K,d,d), precisions_cholesky (K,d,d),
    converged, n_iter, lower_bound)."""

def gmm_weighted_log_prob(weights: _Array, means: _Array, covariances: _Array, x: _Array) -> _Array:
    """ln w_k + ln N(x | mu_k, Sigma_k), shape (n, K)."""

def gmm_score_samples(weights: _Array, means: _Array, covariances: _Array, x: _Array) -> _Array:
    """ln p(x) of every row, shape (n,)."""

def gmm_predict_proba(weights: _Array, means: _Array, covariances: _Array, x: _Array) -> _Array:
    """Responsibilities, shape (n, K)."""

def gmm_precisions_cholesky(weights: _Array, means: _Array, covariances: _Array) -> _Array:
    """Upper-triangular U_k with inv(Sigma_k) = U_k U_k^T, shape (K, d, d)."""

# --- gmr (crates/gdil-py/src/gmr.rs) -------------------------------------------------
def gmr_predict(
    weights: _Array,
    means: _Array,
    covariances: _Array,
    x_in: _Array,
    in_dims: list[int],
    covariance: str | None = None,
) -> tuple[_Array, _Array | None]:
    """Conditional means (n, d_out) and, if covariance is "total"/"paper", covariances
    (n, d_out, d_out)."""

# --- pso (spec §4.8): A-PSO and the waypoint pose optimiser -----------------

def pso_minimize(
    func: object,
    lower: _Array,
    upper: _Array,
    x0: _Array | None,
    config: dict[str, object],
) -> tuple[_Array, float, int, int, bool]:
    """Box-constrained A-PSO of a Python batch objective.

    func(X (n_particles, d)) -> costs (n_particles,); lower, upper (d,);
    x0 (d,) or (k, d) warm starts or None; config: A-PSO fields (see
    gdil.pso.minimize). Returns (x (d,), fun, nit, nfev, stalled).
    """

def pose_solve_path(
    chain: Chain,
    targets: _Array,
    directions: _Array,
    q0: _Array,
    config: dict[str, object],
    times: _Array | None = None,
) -> tuple[
    _Array,
    _Array,
    _Array,
    _Array,
    _Array,
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
    npt.NDArray[np.bool_],
    npt.NDArray[np.bool_],
]:
    """Waypoint pose optimiser (Eqs. 52-54) along a path, GIL released.

    targets (n, 4, 4) rigid poses, directions (n, 3) non-zero, q0 (dof,);
    config: gdil.robot.swarm.core_config(PoseOptimizerConfig) plus velocity_limits /
    acceleration_limits (dof floats, for search_box="dynamic"); times (n,)
    strictly increasing waypoint times or None (fixed box). Returns (q (n, dof),
    manipulability, pose_error, position_error, orientation_error,
    iterations, evaluations, stalled, converged), each (n,) after q.
    """

# --- self-motion (crates/gdil-py/src/self_motion.rs): segment Stage-2 optimiser ---

def self_motion_path(
    chain: Chain,
    targets: _Array,
    directions: _Array,
    q0: _Array,
    phase: _Array,
    segment_starts: npt.ArrayLike,
    config: dict[str, object],
) -> tuple[_Array, _Array, _Array, _Array, npt.NDArray[np.bool_], _Array, _Array]:
    """Segment self-motion optimisation of a 7-DoF arm, GIL released.

    targets (n, 4, 4) rigid poses, directions (n, 3) non-zero (p_ee of D),
    q0 (7,), phase (n,) in [0, 1], segment_starts (k,) strictly increasing
    waypoint indices starting at 0; config: gdil.robot.swarm.core_config(SelfMotionConfig)
    (an unknown key raises InvalidInputError). Returns (q (n, 7),
    manipulability (n,), position_error (n,), orientation_error (n,),
    converged (n,) bool, nominal (n, 7) DLS-continuation path,
    coefficients (k, K) Bernstein offsets per segment).
    """

def self_motion_grid(
    chain: Chain,
    targets: _Array,
    directions: _Array,
    q_nominal: _Array,
    config: dict[str, object],
) -> tuple[_Array, _Array, npt.NDArray[np.bool_]]:
    """Traces of the self-motion manifold through each nominal configuration.

    targets (n, 4, 4), directions (n, 3), q_nominal (n, 7); with J =
    config["steps"]: returns (grid_q (n, 2J+1, 7), grid_d (n, 2J+1)
    manipulability, valid (n, 2J+1) bool); index J is the nominal, J ± j the
    j-th step along ±n (the nominal null vectors are sign-continued).
    """

def pose_errors(
    chain: Chain, q: npt.ArrayLike, targets: npt.ArrayLike, rotation_weight: float = 1.0
) -> tuple[_Array, _Array, _Array]:
    """(F2 of Eq. 52c, position error (m), orientation error (rad)), each (n,),
    of configurations q (n, dof) against rigid targets (n, 4, 4)."""
