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
        self,
        q: Array,
        direction: Array | None = None,
        kind: str = "dynamic",
        rcond: float = 1e-6,
        torque_scaled: bool = False,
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
