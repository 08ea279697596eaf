# Hand-written stubs of the Rust extension gdil._core (crates/gdil-py).
# Arrays are float64, C order; shapes are given in each docstring.

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]

# --- DMP (crates/gdil-py/src/dmp.rs; spec §4.3–4.7) ---------------------------

class DmpModel:
    """A fitted DMP: weights (d, n_basis), τ, demonstrated start/goal."""

    @property
    def weights(self) -> Array: ...
    @property
    def centers(self) -> Array: ...
    @property
    def widths(self) -> Array: ...
    @property
    def tau(self) -> float: ...
    @property
    def dim(self) -> int: ...
    @property
    def start(self) -> Array: ...
    @property
    def goal(self) -> Array: ...
    @property
    def degenerate(self) -> list[bool]: ...
    @property
    def times(self) -> Array: ...
    @property
    def phase(self) -> Array: ...
    @property
    def forcing_target(self) -> Array: ...
    @property
    def mean_demo(self) -> Array: ...
    def rollout(
        self,
        start: Array,
        goal: Array,
        tau: float | None = None,
        dt: float = 0.002,
        integrator: str = "euler",
    ) -> tuple[Array, Array, Array, Array]:
        """(t (n,), Y (n, d), Yd (n, d), Ydd (n, d))."""
    def forcing(self, s: float, start: Array, goal: Array) -> Array: ...

def dmp_imitate(
    t: Array,
    y: Array,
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
) -> DmpModel:
    """Fit a DMP to aligned demonstrations y (n_demos, T, d) on the grid t (T,)."""
# --- DTW (crates/gdil-py/src/dtw.rs; spec §4.2) ---
def dtw(
    a: Array, b: Array, window: int | None = None, metric: str = "euclidean"
) -> tuple[float, npt.NDArray[np.int64]]:
    """a (n, d), b (m, d) -> (distance, path (k, 2) int64)."""

def dtw_distance(a: Array, b: Array, window: int | None = None, metric: str = "euclidean") -> float:
    """a (n, d), b (m, d) -> distance (O(min(n, m)) memory)."""

def align(
    demos: list[Array],
    reference: int | None = None,
    window: int | None = None,
    metric: str = "euclidean",
) -> Array:
    """demos: list of (n_i, d) -> (n_demos, T, d) on the reference's grid."""
