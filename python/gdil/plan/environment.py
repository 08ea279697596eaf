"""The seam between the GD-IL task loop and the world it acts in (issue 12).

:class:`gdil.plan.loop.GDIL` knows the world only through two protocols:

- an :class:`Environment` acts and senses: the clock, the arm's joint
  configuration and TCP pose, a look at the workspace (base-frame points per
  object, plus the raw frame for plots), a joint-space move, the execution of
  a planned :class:`~gdil.plan.trajectory.JointTrajectory` (its gripper
  events included, with an optional :class:`PlaceGuard`, a timeout and a
  cancellation), the gripper, and where the k-th object (of a name and kind)
  is put down;
- a :class:`Judge` keeps the books of the task: which detection is which
  object, and where an object ended up after a pick (in the basket, still in
  the gripper, on the table, or lost).

The MuJoCo scene implements both on the simulation side
(:class:`gdil.sim.MujocoEnvironment`, :class:`gdil.sim.SceneJudge`, judging
from the simulator's true object state); a robot, or a recorded camera frame,
implements the same methods without any simulator. Neither protocol needs
MuJoCo, and nothing in :mod:`gdil.plan` imports it.

Frames: every pose and point is in the robot base frame {B} (z up), in metres
and radians; times are seconds of the environment's own clock (simulated time
in MuJoCo, wall time on a robot).

A live environment can fail in ways a simulator does not: a goal the
controller rejects or aborts, a controller that does not answer in time, a
camera that stops, missing tf or joint states. Each is a named outcome
(:data:`FAULTS`): an execution that stops carries it in
:attr:`ExecutionLog.failure`, a sensing method raises :class:`EnvironmentFault`
with it, and the loop ends the task with that outcome instead of hanging.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from ..errors import GdilError
from ..perception.camera import Intrinsics
from .trajectory import JointTrajectory

__all__ = [
    "FAULTS",
    "LOCATIONS",
    "Cancel",
    "Environment",
    "EnvironmentFault",
    "ExecutionLog",
    "Frame",
    "GripperReading",
    "Judge",
    "Location",
    "PlaceGuard",
]

#: The named outcomes of a live environment that cannot go on (see the module docstring):
#: the controller refused the goal, aborted it, or did not finish it in time; the task
#: was cancelled; no fresh camera frame, no camera pose in tf, no joint states; the
#: gripper did not answer.
FAULTS = (
    "rejected",
    "aborted",
    "timeout",
    "cancelled",
    "stale camera frame",
    "tf missing",
    "joint states missing",
    "gripper failed",
)


class EnvironmentFault(GdilError, RuntimeError):
    """The environment cannot sense or act: ``outcome`` (one of :data:`FAULTS`) says why.

    The loop ends the task on it, every object without an outcome getting
    ``outcome``; the message says what to check.
    """

    def __init__(self, outcome: str, message: str) -> None:
        self.outcome = str(outcome)
        super().__init__(f"{outcome}: {message}")

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.outcome, str(self).partition(": ")[2]))


class Cancel(Protocol):
    """What :meth:`Environment.execute` polls to stop early: a :class:`threading.Event`."""

    def is_set(self) -> bool: ...


#: Where an object can be after a pick (:meth:`Judge.locate`).
Location = Literal["basket", "gripper", "table", "outside"]
LOCATIONS: tuple[Location, ...] = ("basket", "gripper", "table", "outside")


@runtime_checkable
class Frame(Protocol):
    """One look at the workspace (:meth:`Environment.observe`).

    ``objects`` is what the loop uses; the raw frame (depth image, pinhole
    intrinsics, camera pose) is kept for plots and may be ``None`` when the
    points did not come from a depth camera. :class:`gdil.perception.Observation`
    is a ``Frame``. A frame may also carry ``sensing_s``, the seconds of
    :meth:`Environment.observe` spent capturing it (a simulator's render), which
    the loop keeps out of CT (:mod:`gdil.plan.phases`); without it, capture
    counts as 0 (a camera's frame arrives ready) and all of ``observe()`` is
    perception.

    Attributes:
        objects: per-object point sets, each an array of shape (n_i, 3) in {B}.
        depth: array, shape (h, w), metres (0 or NaN = no return), or None.
        intrinsics: the depth camera's :class:`~gdil.perception.camera.Intrinsics`, or None.
        T_base_cam: array, shape (4, 4): ^B T_C of the optical frame, or None.
    """

    @property
    def objects(self) -> Sequence[np.ndarray]: ...

    @property
    def depth(self) -> np.ndarray | None: ...

    @property
    def intrinsics(self) -> Intrinsics | None: ...

    @property
    def T_base_cam(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class PlaceGuard:
    """Stop the place descent as soon as the held object touches something.

    Like a guarded move on a contact or force sensor: from the first waypoint
    of segment ``segment`` on, the environment stops the arm when object
    ``held`` (the :class:`Judge`'s name of the object being carried) touches
    anything but the fingers; the trajectory's next gripper event (the
    release) then fires where the arm stopped, and the waypoints not reached
    count as not executed.
    """

    held: str
    segment: str = "place"


@dataclass(frozen=True)
class GripperReading:
    """What the gripper measured at one gripper event of an executed trajectory.

    What a real gripper reports (franka_gripper's width; its grasp action's
    success when the jaws stop short of their goal): the jaw gap just before
    the event and once it has settled, and the gap the jaws were driven to.

    Attributes:
        index: the waypoint of the event (``GripperEvent.index``).
        action: ``"close"`` or ``"open"``.
        before: the jaw gap just before the event (m): for an ``"open"``, what the
            jaws held when the arm got to the release.
        after: the jaw gap once the action settled (m).
        target: the gap the jaws were driven to (m): jaws that stop more than a
            few millimetres short of it are blocked by what they hold.
    """

    index: int
    action: str
    before: float
    after: float
    target: float


@dataclass
class ExecutionLog:
    """What :meth:`Environment.execute` did, for the metrics and the plots.

    Attributes:
        t: array, shape (m,): the environment's clock at every logged step (s).
        q, qd: arrays, shape (m, dof): measured joint positions and velocities.
        tcp: array, shape (m, 3): measured TCP positions in {B}.
        due: array, shape (n_wp,): the clock time at which each waypoint of
            the trajectory was due (gripper actions take time between the
            parts of a trajectory); NaN = never executed (an early stop).
        failure: why the execution stopped early (``"collision"``,
            ``"physics unstable"``, or one of :data:`FAULTS`: ``"rejected"``,
            ``"aborted"``, ``"timeout"``, ``"cancelled"``, ...), or None. A
            guarded stop is no failure.
        message: what the environment said about the failure (a
            controller's error string), or "".
        gripper: the :class:`GripperReading` of each gripper event fired, in
            order (empty when the environment does not measure its jaws).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tcp: np.ndarray
    due: np.ndarray
    failure: str | None = None
    message: str = ""
    gripper: tuple[GripperReading, ...] = ()

    @property
    def reached(self) -> np.ndarray:
        """Boolean mask (n_wp,) of the waypoints that were executed."""
        return np.isfinite(self.due)

    def at_waypoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (q (k, dof), tcp (k, 3)) at the due time of each reached waypoint.

        Each is the first logged step at or after the waypoint's due time.
        """
        if not len(self.t) or not self.reached.any():
            dof = self.q.shape[1] if self.q.ndim == 2 else 0
            return np.zeros((0, dof)), np.zeros((0, 3))
        when = self.due[self.reached]
        idx = np.clip(np.searchsorted(self.t, when - 1e-9), 0, len(self.t) - 1)
        return self.q[idx], self.tcp[idx]


@runtime_checkable
class Environment(Protocol):
    """All the GD-IL loop knows of the world it acts in.

    Implementations: :class:`gdil.sim.MujocoEnvironment` (the built-in
    scene); a robot driver or a recorded camera frame implements the same
    methods (a read-only environment may raise on the motion methods).
    """

    @property
    def time(self) -> float:
        """The environment's clock (s): simulated time, or wall time on a robot."""
        ...

    @property
    def table_height(self) -> float:
        """z (m, in {B}) of the surface the objects are picked from."""
        ...

    def arm_q(self) -> np.ndarray:
        """The arm's joint configuration, shape (dof,) (rad)."""
        ...

    def tcp_pose(self) -> np.ndarray:
        """The TCP pose ^B T_TCP, shape (4, 4)."""
        ...

    def look_configuration(self) -> np.ndarray:
        """The joint configuration (dof,) from which the camera sees the whole workspace.

        The loop moves there before every look. The MuJoCo scene solves it
        with the robot model's IK (:func:`gdil.sim.look_pose`); a robot may
        return a taught configuration, a recorded frame the one it was taken at.
        """
        ...

    def observe(self) -> Frame:
        """Look at the workspace from the current configuration."""
        ...

    def move_to(self, q: np.ndarray, duration: float) -> None:
        """Move the arm to ``q`` (dof,) in ``duration`` s and come to rest there."""
        ...

    def execute(
        self,
        trajectory: JointTrajectory,
        guard: PlaceGuard | None = None,
        *,
        timeout: float | None = None,
        cancel: Cancel | None = None,
    ) -> ExecutionLog:
        """Track ``trajectory`` from the current configuration, firing its gripper events.

        ``timeout``: the most time (s, the environment's clock) the whole
        execution may take, gripper actions included (None = no limit); past
        it the motion is stopped and the log's failure is ``"timeout"``.
        ``cancel``: when it is set, the motion is stopped (the active goal
        cancelled on a robot) and the failure is ``"cancelled"``. An
        environment that cannot stop mid-motion checks both between the parts
        of the trajectory (the gripper events).
        """
        ...

    def open_gripper(self, width: float | None = None) -> None:
        """Open the jaws to ``width`` (m; None = fully)."""
        ...

    def close_gripper(self, width: float | None = None) -> None:
        """Close the jaws onto an object ``width`` (m) wide (None = fully)."""
        ...

    def wait(self, duration: float) -> None:
        """Let ``duration`` s pass with the arm held still (a released object settles)."""
        ...

    def place_point(self, k: int, name: str | None = None, kind: str | None = None) -> np.ndarray:
        """Where the k-th placed object goes (k = 0, 1, …): (x, y, z of the place surface), (3,).

        ``name`` and ``kind`` are the :class:`Judge`'s object being placed
        (None when unknown), so that a sorting task can give every kind its
        own bin. The loop also calls an environment whose ``place_point``
        takes ``k`` only.
        """
        ...


@runtime_checkable
class Judge(Protocol):
    """The bookkeeping of a task: object identities and where objects are.

    The simulation judges from the true object state
    (:class:`gdil.sim.SceneJudge`); on a robot this is whatever tells a
    placed object from a dropped one: :class:`gdil.plan.BlindJudge` judges
    from what the robot observes (its looks and its gripper).

    A judge that does not know the task's objects beforehand (an open-world
    judge, ``discovers = True``) names them as it sees them: ``attribute`` may
    return names that were not among the candidates (a new object), and
    ``objects()`` grows; the loop then keeps looking until a look shows nothing
    it can pick. A judge with a ``record_pick(name, detection,
    trajectory, execution)`` method is told of every executed pick before ``locate``.
    """

    def objects(self) -> Mapping[str, str]:
        """``{name: kind}`` of every object of the task (known so far), in task order."""
        ...

    def attribute(
        self, points: Sequence[np.ndarray], candidates: Sequence[str]
    ) -> list[str | None]:
        """The name among ``candidates`` of each detected point set, or None (no such
        object); an open-world judge also names new objects."""
        ...

    def locate(self, name: str) -> Location:
        """Where object ``name`` is now (one of :data:`LOCATIONS`)."""
        ...
