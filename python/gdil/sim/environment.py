"""The MuJoCo tabletop as a :class:`gdil.plan.Environment` (issue 12).

:class:`MujocoEnvironment` is the simulated world behind the GD-IL loop: it
drives the scene's Panda with an :class:`~gdil.sim.execution.Executor`,
renders the wrist camera for :meth:`~MujocoEnvironment.observe`, executes
planned trajectories with their gripper events and the guarded place, and
knows the basket's drop points. Its clock is simulated time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import InvalidInputError
from ..perception.camera import DepthNoise
from ..perception.segmentation import Observation, PerceptionConfig
from ..plan.environment import Cancel, ExecutionLog, GripperReading, PlaceGuard
from ..plan.trajectory import JointTrajectory
from ..robot.franka import panda
from ..robot.model import Robot
from .builder import Scene
from .execution import Executor, TrackLog
from .look import look_pose
from .video import Recorder

__all__ = ["MujocoEnvironment"]

#: Time after each gripper action of a trajectory for the fingers to come to rest (s).
GRIPPER_SETTLE = 0.2
#: Time the arm is held at a joint-space move's goal (so it is still for a look) (s).
MOVE_HOLD = 0.3


def _concat(logs: list[TrackLog], dof: int) -> tuple[np.ndarray, ...]:
    """(t, q, qd, tcp) of several track logs, end to end."""
    logs = [lg for lg in logs if len(lg.t)]
    if not logs:
        return np.zeros(0), np.zeros((0, dof)), np.zeros((0, dof)), np.zeros((0, 3))
    return tuple(
        np.concatenate([getattr(lg, f) for lg in logs]) for f in ("t", "q", "qd", "tcp_pos")
    )


class MujocoEnvironment:
    """A :class:`~gdil.sim.builder.Scene` seen and driven the way the loop needs it.

    Args:
        scene: the scene (its ``data`` is stepped in place).
        robot: the arm model used to solve the look-out configuration
            (default :func:`gdil.robot.franka.panda`, the loop's model).
        noise: optional depth corruption applied to every look
            (:class:`~gdil.perception.camera.DepthNoise`).
        perception: segmentation settings of :meth:`observe` (None = defaults).
        video: write an MP4 of everything the environment does from the
            scene's ``view`` camera there when it is closed (needs ``gdil[video]``).
        reference: what the arm tracks between gripper actions: ``"curve"``
            (the plan's time-parameterised joint curve,
            :meth:`~gdil.plan.trajectory.JointTrajectory.reference`, the same
            stream ``to_csv`` exports; default) or ``"hermite"`` (the former
            cubic Hermite through the waypoints and their velocities, with
            the executor's ``interpolation``).
        **executor: options of :class:`~gdil.sim.execution.Executor`
            (``interpolation``, ``feedforward``, ``collision_check_every``).

    Use as a context manager, or call :meth:`close` (it releases the
    renderers and writes the video).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        robot: Robot | None = None,
        noise: DepthNoise | None = None,
        perception: PerceptionConfig | None = None,
        video: str | Path | None = None,
        reference: Literal["curve", "hermite"] = "curve",
        **executor,
    ) -> None:
        if reference not in ("curve", "hermite"):
            raise InvalidInputError(f"reference: must be 'curve' or 'hermite', got {reference!r}")
        self.reference = reference
        self.scene = scene
        self.robot = panda() if robot is None else robot
        self.noise = noise
        self.perception = perception
        self.executor = Executor(scene, **executor)
        self._look_q: np.ndarray | None = None
        self._video = None if video is None else Path(video)
        self._recorder: Recorder | None = None
        if self._video is not None:
            self._recorder = Recorder(scene.model, scene.view_camera)
            self.executor.frame_hook = self._recorder

    # ------------------------------------------------------------ the seam
    @property
    def time(self) -> float:
        return self.executor.time

    @property
    def table_height(self) -> float:
        return float(self.scene.table.height)

    def arm_q(self) -> np.ndarray:
        return self.executor.arm_q()

    def tcp_pose(self) -> np.ndarray:
        return self.executor.tcp_pose()

    def look_configuration(self) -> np.ndarray:
        """:func:`~gdil.sim.look.look_pose` from the configuration at the first call, cached."""
        if self._look_q is None:
            self._look_q = look_pose(self.scene, q0=self.arm_q(), robot=self.robot)
        return self._look_q.copy()

    def observe(self) -> Observation:
        return self.executor.observe(self.perception, noise=self.noise)

    def move_to(self, q: np.ndarray, duration: float) -> None:
        self.executor.move_joints(q, duration, hold=MOVE_HOLD)

    def open_gripper(self, width: float | None = None) -> None:
        self.executor.open_gripper(width)

    def close_gripper(self, width: float | None = None) -> None:
        self.executor.close_gripper(width)

    def wait(self, duration: float) -> None:
        self.executor.settle(duration)

    def place_point(self, k: int, name: str | None = None, kind: str | None = None) -> np.ndarray:
        """The k-th of the basket's drop points (on its floor), whatever the object."""
        b = self.scene.basket
        x, y = b.drop_points(k + 1)[k]
        return np.array([x, y, b.floor_z])

    def execute(
        self,
        trajectory: JointTrajectory,
        guard: PlaceGuard | None = None,
        *,
        timeout: float | None = None,
        cancel: Cancel | None = None,
    ) -> ExecutionLog:
        """Track ``trajectory`` part by part between its gripper events.

        Each gripper event closes or opens the jaws and waits
        :data:`GRIPPER_SETTLE`; the log's ``gripper`` holds the jaw gap
        before and after each event and the gap they were driven to. With
        ``guard``, the part that holds the first waypoint of ``guard.segment``
        stops as soon as ``guard.held`` touches anything but the fingers (from
        that waypoint's time on); the release then fires there and the next
        part starts where the arm stopped. A ``guard.held`` that names no
        object of the scene (a blind judge's name) guards whatever object both
        fingers hold when that part starts, as a wrist force sensor would.
        ``timeout`` (simulated s) and ``cancel`` are checked before each part.
        """
        ex, traj = self.executor, trajectory
        t_start = ex.time
        logs: list[TrackLog] = []
        start = 0
        due = np.full(len(traj.times), np.nan)
        events = sorted(traj.gripper_events, key=lambda e: e.index)
        guarded = None if guard is None else traj.segments.get(guard.segment)
        resume = None  # after a guarded stop, the next part starts where the arm is
        failure = None
        grips: list[GripperReading] = []
        for ev in [*events, None]:
            stop = len(traj.times) - 1 if ev is None else ev.index
            if cancel is not None and cancel.is_set():
                failure = "cancelled"
                break
            if timeout is not None and ex.time - t_start > timeout:
                failure = "timeout"
                break
            if stop > start:
                sl = slice(start, stop + 1)
                t_sl = traj.times[sl] - traj.times[start]
                place_guard = None
                held = None if guard is None else self._held(guard.held)
                if held is not None and guarded is not None and start < guarded.start <= stop:
                    place_guard = (held, float(traj.times[guarded.start] - traj.times[start]))
                t0 = ex.time
                if self.reference == "curve":
                    # The plan's joint curve (what to_csv exports), at the physics rate.
                    ref = traj.reference(start, stop, 1.0 / ex.dt, q_start=resume)
                    resume = None
                    lg = ex.track(ref[0], ref[1], ref[2], qdd=ref[3], place_guard=place_guard)
                else:
                    q_sl, qd_sl = traj.q[sl].copy(), traj.qd[sl].copy()
                    if resume is not None:
                        q_sl[0], qd_sl[0], resume = resume, 0.0, None
                    lg = ex.track(t_sl, q_sl, qd_sl, place_guard=place_guard)
                logs.append(lg)
                due[sl] = t0 + t_sl
                if lg.touched:
                    due[sl][t_sl > lg.t[-1] - t0 + 1e-9] = np.nan
                    resume = ex.arm_q()
                elif not lg.completed:
                    failure = "physics unstable" if lg.unstable else "collision"
                    break
            if ev is not None:
                before = ex.gripper_width()
                if ev.action == "close":
                    ex.close_gripper(ev.width)
                else:
                    ex.open_gripper()
                ex.settle(GRIPPER_SETTLE)
                target = float(ex.data.ctrl[ex.grip])
                grips.append(
                    GripperReading(ev.index, ev.action, before, ex.gripper_width(), target)
                )
            start = stop
        t, q, qd, tcp = _concat(logs, traj.q.shape[1])
        return ExecutionLog(t, q, qd, tcp, due, failure, gripper=tuple(grips))

    def _held(self, name: str) -> str | None:
        """``name`` when it is an object of the scene, else the object both fingers hold."""
        names = self.scene.object_names
        if name in names:
            return name
        return next((n for n in names if self.executor.holding(n)), None)

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Release the renderers and write the video (if one was asked for)."""
        self.executor.close()
        if self._recorder is not None and self._video is not None:
            self._recorder.write(self._video)
            self._recorder = None

    def __enter__(self) -> MujocoEnvironment:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
