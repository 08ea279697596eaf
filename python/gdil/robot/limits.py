"""Joint limits as data: position, velocity, acceleration and jerk per joint.

A :class:`RobotLimits` is what a trajectory is checked against
(:meth:`gdil.JointTrajectory.check`) and what the time parameterisation
scales to (:func:`gdil.plan.timing.time_scale`). :attr:`gdil.Robot.limits`
returns the model's; the Panda ships two named profiles
(:data:`gdil.robot.franka.PANDA_LIMIT_PROFILES`): Franka's published limits
and a conservative one with the accelerations of MoveIt's
``panda_moveit_config/config/joint_limits.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError, ShapeError

__all__ = ["RobotLimits"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class RobotLimits:
    """Per-joint limits of an arm (arrays of shape (dof,), read-only).

    Attributes:
        lower, upper: position limits (rad), finite, ``lower < upper``.
        velocity: |q̇| limits (rad/s), > 0.
        acceleration: |q̈| limits (rad/s²), > 0 (``inf`` = not limited).
        jerk: |q⃛| limits (rad/s³), > 0 (``inf`` = not limited).
        name: the profile's name (``"franka"``, ``"conservative"``, ``"urdf"``, ...).

    Raises:
        ShapeError: the arrays do not all have the same shape (dof,).
        InvalidInputError: a limit is NaN, not positive, or ``lower >= upper``.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    name: str = field(default="custom")

    def __post_init__(self) -> None:
        lower = as_float_array("lower", self.lower, ndim=1)
        dof = lower.shape[0]
        if dof == 0:
            raise InvalidInputError("lower: needs at least one joint")
        arrays = {"lower": lower}
        for name in ("upper", "velocity", "acceleration", "jerk"):
            a = as_float_array(name, getattr(self, name), finite=False)
            if a.shape != (dof,):
                raise ShapeError(f"{name} must have shape ({dof},) like lower, got {a.shape}")
            arrays[name] = a
        if not np.isfinite(arrays["upper"]).all():
            raise InvalidInputError("upper: position limits must be finite")
        bad = np.flatnonzero(lower >= arrays["upper"])
        if bad.size:
            j = int(bad[0])
            raise InvalidInputError(
                f"lower, upper: joint {j + 1} has lower >= upper "
                f"({lower[j]} >= {arrays['upper'][j]})"
            )
        for name in ("velocity", "acceleration", "jerk"):
            a = arrays[name]
            bad = np.flatnonzero(~(a > 0))
            if bad.size:
                j = int(bad[0])
                raise InvalidInputError(
                    f"{name}: every limit must be > 0 (inf = unlimited), joint {j + 1} is {a[j]}"
                )
        for name, a in arrays.items():
            object.__setattr__(self, name, _readonly(a))

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.lower.shape[0])

    def scaled(self, factor: float, *, name: str | None = None) -> RobotLimits:
        """The same position limits with velocity, acceleration and jerk times ``factor`` (> 0)."""
        f = float(factor)
        if not (np.isfinite(f) and f > 0):
            raise InvalidInputError(f"factor: must be finite and > 0, got {factor!r}")
        return RobotLimits(
            self.lower,
            self.upper,
            self.velocity * f,
            self.acceleration * f,
            self.jerk * f,
            name=name or f"{self.name}×{f:g}",
        )

    def __repr__(self) -> str:
        return f"RobotLimits({self.name!r}, dof={self.dof})"
