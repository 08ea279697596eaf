"""What a live robot offers the GD-IL loop, whatever the transport (ROS 1 today).

A :class:`RobotLink` is the thin layer a middleware adapter implements
(:mod:`gdil.live.ros1.node` for ROS 1; a ROS 2 adapter would be one more):
the robot's clock, the latest joint state and depth frame as they arrive, tf
lookups, a joint-trajectory goal, the gripper's move and grasp, an optional
contact signal, and publishing what the loop did as plain data
(:mod:`gdil.live.markers`, :class:`~gdil.live.task.Status`). Everything
above it (timeouts, stale frames, outcomes, the task) is
:mod:`gdil.live.environment` and :mod:`gdil.live.task`, transport-neutral.

Times: ``stamp`` is the robot's clock (s; simulated time behind ``gdil ros
sim``, wall time on a robot, as the messages' header stamps say);
``received`` is this process's :func:`time.monotonic` when the data arrived,
which timeouts are measured on (a robot clock that stops must not stop them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..perception.camera import Intrinsics

__all__ = [
    "ACTIVE",
    "DONE",
    "Cloud",
    "GoalStatus",
    "GoalHandle",
    "DepthSample",
    "JointSample",
    "RobotLink",
    "TrajectoryGoal",
]

#: Goal states (actionlib's, by name): still running ...
ACTIVE = ("pending", "active", "cancelling")
#: ... and terminal.
DONE = ("succeeded", "aborted", "rejected", "cancelled", "lost")


@dataclass(frozen=True)
class JointSample:
    """One joint state message: names, positions, velocities at ``stamp``."""

    stamp: float
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    received: float


@dataclass(frozen=True)
class DepthSample:
    """One depth image (metres, 0 = no return) with its camera and frame."""

    stamp: float
    frame_id: str
    depth: np.ndarray
    intrinsics: Intrinsics
    received: float


@dataclass(frozen=True)
class TrajectoryGoal:
    """A joint trajectory for the arm's trajectory controller.

    Attributes:
        joint_names: the arm's joints, in the columns' order.
        t: array, shape (n,): time from the start (s), strictly increasing, t[0] = 0.
        q, qd, qdd: arrays, shape (n, dof): positions, velocities, accelerations.
        start: when to start, on the robot's clock (s).
        path_tolerance, goal_tolerance: per-joint position tolerances (rad; 0 =
            the controller's default); goal_time_tolerance (s).
    """

    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    start: float
    path_tolerance: float = 0.0
    goal_tolerance: float = 0.0
    goal_time_tolerance: float = 0.5


@dataclass
class GoalStatus:
    """Where a goal is: one of :data:`ACTIVE` or :data:`DONE`, and what the server said.

    ``success`` is the gripper actions' own result flag (a grasp that closed
    on nothing succeeds as a goal but not as a grasp); ``width`` the gap then.
    """

    state: str
    message: str = ""
    success: bool | None = None
    width: float | None = None

    @property
    def done(self) -> bool:
        return self.state in DONE


@runtime_checkable
class GoalHandle(Protocol):
    """A goal sent to an action server."""

    def status(self) -> GoalStatus: ...

    def cancel(self) -> None: ...


@runtime_checkable
class RobotLink(Protocol):
    """The robot as a middleware shows it (see the module docstring)."""

    def now(self) -> float:
        """The robot's clock (s)."""
        ...

    def joints(self) -> JointSample | None:
        """The latest joint state, or None before the first."""
        ...

    def depth(self) -> DepthSample | None:
        """The latest depth frame (with its CameraInfo), or None before the first."""
        ...

    def transform(self, target: str, source: str, stamp: float) -> np.ndarray | None:
        """^target T_source (4, 4) at ``stamp``, or None when tf cannot tell (yet)."""
        ...

    def send_trajectory(self, goal: TrajectoryGoal) -> GoalHandle:
        """Send ``goal`` to the arm's trajectory controller."""
        ...

    def gripper_move(self, width: float, speed: float) -> GoalHandle:
        """Move the jaws to ``width`` (m) at ``speed`` (m/s), without force control."""
        ...

    def gripper_grasp(
        self, width: float, inner: float, outer: float, speed: float, force: float
    ) -> GoalHandle:
        """Close on an object ``width`` wide; success when the gap ends in
        [width − inner, width + outer]."""
        ...

    def contact(self) -> bool | None:
        """The held object touches something (a guarded move's signal), or None: no signal."""
        ...

    def publish(self, what: str, data: object) -> None:
        """Publish plain data: ``"markers"`` (the latest detection's) and ``"paths"``
        (the task's TCP paths), each a list of :class:`~gdil.live.markers.Marker`;
        ``"cloud"`` (:class:`Cloud`), ``"plan"`` (a :class:`TrajectoryGoal`),
        ``"status"`` (a :class:`~gdil.live.task.Status`)."""
        ...


@dataclass(frozen=True)
class Cloud:
    """A colored point cloud in ``frame``: points (n, 3) m, colors (n, 3) uint8."""

    frame: str
    points: np.ndarray
    colors: np.ndarray
    stamp: float = 0.0
