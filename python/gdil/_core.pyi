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
    "score_starts",
    "curve_limit_ratios",
    "box_filter",
    "surface_normals_f32",
    "depth_jumps_f32",
    "creases",
    "color_edges",
    "label_boxes",
    "pair_counts",
    "region_contacts",
    "ring_pairs",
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

# --- start postures (crates/gdil-py/src/posture.rs): the loop's look posture ---

def score_starts(
    chain: Chain,
    targets: list[_Array],
    directions: list[_Array],
    starts: _Array,
    *,
    limit_margin: float = 0.05,
    kind: str = "dynamic",
    rcond: float = 1e-6,
    damping: float = 0.05,
    max_iter: int = 300,
    pos_tol: float = 1e-4,
    rot_tol: float = 1e-3,
    max_step: float = 0.2,
    rotation_weight: float = 1.0,
    rest: _Array | None = None,
    null_gain: float = 0.0,
) -> tuple[
    _Array,
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
]:
    """DLS continuations of every task (targets[k] (n_k, 4, 4), directions[k]
    (n_k, 3)) from every start (c, dof), each start stopped at its first
    refusal, GIL released. Returns (manipulability (c, n_0): D along the first
    task, NaN rows where refused; refused (c,): 0 scored, 1 not converged
    within max_iter, 2 within limit_margin of a joint limit, 3 D = 0 along a
    task; task, waypoint (c,): where (-1 when scored); iterations, solves (c,)).
    """

# --- joint curve limit check (crates/gdil-py/src/timing.rs): the time scaling ---

def curve_limit_ratios(
    knots: list[_Array],
    coefs: list[_Array],
    degrees: list[int],
    starts: _Array,
    span: tuple[float, float],
    ts: _Array,
    velocity: _Array,
    acceleration: _Array,
    jerk: _Array,
) -> tuple[_Array, _Array, _Array]:
    """Per sample time of ts (m,): max_j |d^nu q_j| / limit_j for nu = 1, 2, 3 of a
    curve of B-spline pieces (knots[i] (n_i + k_i + 1,), coefs[i] (n_i, dof),
    degrees[i]; piece i from starts[i]; at rest outside span), evaluated bit for
    bit as scipy's BSpline; returns (velocity, acceleration, jerk) ratios, each (m,).
    """

# --- organised-image segmentation kernels (crates/gdil-py/src/image.rs) ---
# Bit for bit the numpy/scipy code of gdil.perception.normals / organized (float32).

def box_filter(image: _Array, size: int) -> _Array:
    """scipy.ndimage.uniform_filter(image, size, mode="nearest") of a float32 or
    float64 image (h, w), bit for bit; same dtype."""

def surface_normals_f32(
    depth: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    window: int,
    step: int,
    scale_u: float,
    scale_v: float,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """(normals (3, h, w), smoothed points (3, h, w)) of normals.surface_normals;
    scale_u, scale_v: fx / 2 step, fy / 2 step as numpy applies them."""

def depth_jumps_f32(
    depth: npt.NDArray[np.float32], valid: npt.NDArray[np.bool_], relative: float
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(far, both) of normals.depth_jumps on float32 depth (h, w)."""

def creases(
    points: npt.NDArray[np.float32],
    normals: npt.NDArray[np.float32],
    step: int,
    threshold: float,
) -> npt.NDArray[np.bool_]:
    """organized._below(threshold) of normals.concavity along either axis, (h, w)."""

def color_edges(rgb: npt.NDArray[np.uint8], threshold: float, step: int) -> npt.NDArray[np.bool_]:
    """organized._color_edges of an (h, w, 3) uint8 image."""

def label_boxes(labels: npt.NDArray[np.int32]) -> npt.NDArray[np.int64]:
    """(max, 4) bounding boxes (r0, r1, c0, c1) of labels 1..max; -1 rows: no pixels."""

def pair_counts(
    a: npt.NDArray[np.int64],
    b: npt.NDArray[np.int64],
    n1: int,
    weights: npt.NDArray[np.int64] | None = None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Distinct pairs (a, b) in 0..n1, sorted, and their counts (or summed weights)."""

def region_contacts(
    labels: npt.NDArray[np.int32], depth: npt.NDArray[np.float32], jump: float
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """organized._contacts: continuous-depth 4-neighbour region pairs, both ways."""

def ring_pairs(
    labels: npt.NDArray[np.int32], blind: npt.NDArray[np.bool_] | None = None
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """organized._enclosed's ring: (region, label 2 px away, count); max + 1: unseen."""
