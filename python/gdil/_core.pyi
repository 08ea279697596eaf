# Hand-written stubs of the Rust extension gdil._core (crates/gdil-py).
# Arrays are float64, C order; shapes are given in each docstring.

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]

# --- robot (crates/gdil-py/src/robot.rs) -----------------------------------
class Chain:
    """Serial revolute chain: q (dof,) or (n, dof) → stacked results."""

    def __init__(
        self,
        rotations: Array,  # (n, 3, 3) joint placement rotations (parent joint frame)
        translations: Array,  # (n, 3)
        axes: Array,  # (n, 3) unit axes in the joint frame
        lower: Array,  # (n,)
        upper: Array,  # (n,)
        velocity_limits: Array,  # (n,)
        effort_limits: Array,  # (n,)
        masses: Array,  # (n,)
        coms: Array,  # (n, 3) in the joint frame
        inertias: Array,  # (n, 3, 3) about the com
        ee_rotation: Array,  # (3, 3) in the last joint frame
        ee_translation: Array,  # (3,)
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    @property
    def lower(self) -> Array: ...
    @property
    def upper(self) -> Array: ...
    @property
    def velocity_limits(self) -> Array: ...
    @property
    def effort_limits(self) -> Array: ...
    def fk(self, q: Array) -> Array:
        """(4, 4) or (n, 4, 4)."""
    def jacobian(self, q: Array) -> Array:
        """(6, dof) or (n, 6, dof), linear rows first, LOCAL_WORLD_ALIGNED."""
    def mass_matrix(self, q: Array) -> Array:
        """(dof, dof) or (n, dof, dof)."""
    def manipulability(
        self, q: Array, direction: Array | None = None, kind: str = "dynamic", rcond: float = 1e-6
    ) -> float | Array: ...
    def evaluate(
        self, q: Array, direction: Array | None = None, kind: str | None = None, rcond: float = 1e-6
    ) -> tuple[Array, Array, Array, float | Array | None]: ...
    def ik(
        self,
        target: Array,
        q0: Array,
        damping: float = 0.05,
        max_iter: int = 300,
        pos_tol: float = 1e-4,
        rot_tol: float = 1e-3,
        max_step: float = 0.2,
        rotation_weight: float = 1.0,
        rest: Array | None = None,
        null_gain: float = 0.0,
    ) -> tuple[Array, bool | Array, float | Array, float | Array, int | Array]: ...

# --- pso (spec §4.8): A-PSO and the waypoint pose optimiser -----------------

def pso_minimize(
    func: object,
    lower: Array,
    upper: Array,
    x0: Array | None,
    config: dict[str, object],
) -> tuple[Array, float, int, int, bool]:
    """Box-constrained A-PSO of a Python batch objective.

    func(X (n_particles, d)) -> costs (n_particles,); lower, upper (d,);
    x0 (d,) or (k, d) warm starts or None; config: A-PSO fields (see
    gdil.pso.minimize). Returns (x (d,), fun, nit, nfev, stalled).
    """

def pose_solve_path(
    chain: Chain,
    targets: Array,
    directions: Array,
    q0: Array,
    config: dict[str, object],
) -> tuple[
    Array,
    Array,
    Array,
    Array,
    Array,
    npt.NDArray[np.int64],
    npt.NDArray[np.int64],
    npt.NDArray[np.bool_],
    npt.NDArray[np.bool_],
]:
    """Waypoint pose optimiser (Eqs. 52-54) along a path, GIL released.

    targets (n, 4, 4) rigid poses, directions (n, 3) non-zero, q0 (dof,);
    config: dataclasses.asdict(PoseOptimizerConfig). Returns (q (n, dof),
    manipulability, pose_error, position_error, orientation_error,
    iterations, evaluations, stalled, converged), each (n,) after q.
    """
