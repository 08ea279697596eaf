"""Timed joint trajectories: what TS-RIL plans and what an executor runs (spec §4.7–4.8)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class GripperEvent:
    """A gripper command at ``time`` (after waypoint ``index``, end of ``segment``)."""

    time: float
    action: Literal["open", "close"]
    width: float | None
    segment: str
    index: int


@dataclass
class JointTrajectory:
    """A timed joint trajectory with everything needed to inspect or plot it.

    Attributes:
        times: array, shape (n,): time stamps (s), strictly increasing.
        q: array, shape (n, dof): joint positions at the waypoints.
        qd: array, shape (n, dof): joint velocities (central differences,
            zero at both ends).
        labels: list of n segment names.
        segments: ``{name: slice}`` of each segment's waypoints.
        target_poses: array, shape (n, 4, 4): waypoint targets (p*, R*).
        ee_path: array, shape (n, 3): target end-effector positions Γ_Gen.
        ee_actual: array, shape (n, 3): FK positions of ``q``.
        directions: array, shape (n, 3): p_ee (unit) per waypoint.
        manipulability: array, shape (n,): D (Eq. 26) along the path.
        position_error, orientation_error: arrays, shape (n,): per waypoint (m, rad).
        pose_error: array, shape (n,): F2 (Eq. 52c).
        converged: array of bool, shape (n,).
        gripper_events: list of :class:`GripperEvent`.
        time_scale: ``{segment: factor}`` applied to respect velocity limits (≥ 1).
        rollouts: ``{segment: (t, Y, Yd, Ydd)}`` dense DMP rollouts (segment-local time).
        max_joint_step: largest |Δq| between consecutive waypoints (rad).
    """

    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    labels: list[str]
    segments: dict[str, slice]
    target_poses: np.ndarray
    ee_path: np.ndarray
    ee_actual: np.ndarray
    directions: np.ndarray
    manipulability: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    pose_error: np.ndarray
    converged: np.ndarray
    gripper_events: list[GripperEvent]
    time_scale: dict[str, float]
    rollouts: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    max_joint_step: float

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def rmse(self) -> float:
        """Eq. 55: RMSE between the actual and target waypoint positions (m)."""
        d = self.ee_actual - self.ee_path
        return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))

    @property
    def mean_manipulability(self) -> float:
        return float(np.mean(self.manipulability))

    def plot(self, axes=None):
        """Plot the end-effector path (3-D), D and the position error over time."""
        import matplotlib.pyplot as plt

        if axes is None:
            fig = plt.figure(figsize=(12, 4))
            axes = [
                fig.add_subplot(1, 3, 1, projection="3d"),
                fig.add_subplot(1, 3, 2),
                fig.add_subplot(1, 3, 3),
            ]
        ax3, axd, axe = axes
        for name, sl in self.segments.items():
            p = self.ee_path[sl]
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], label=name)
            axd.plot(self.times[sl], self.manipulability[sl], label=name)
            axe.plot(self.times[sl], 1e3 * self.position_error[sl], label=name)
        a = self.ee_actual
        ax3.plot(a[:, 0], a[:, 1], a[:, 2], "k.", ms=3, label="actual")
        ax3.set_title("end-effector path")
        axd.set_title("dynamic manipulability D")
        axd.set_xlabel("t (s)")
        axe.set_title("position error (mm)")
        axe.set_xlabel("t (s)")
        ax3.legend(fontsize=7)
        return axes


__all__ = ["GripperEvent", "JointTrajectory"]
