"""gdil's MuJoCo scene as a robot: what ``gdil ros sim`` puts behind the topics.

:class:`SimRobot` drives :class:`gdil.sim.MujocoEnvironment` (the same scene,
executor and camera as ``gdil bench``) the way the live loop sees a real
Panda: a joint-trajectory controller (:meth:`SimRobot.accept`,
:meth:`SimRobot.step`) that interpolates the goal's points as ros_control's
does (:func:`gdil.live.goals.controller_reference`), refuses a goal that
breaks the arm's limits the way libfranka would (:func:`gdil.live.goals.check_goal`,
with the robot model's :class:`gdil.RobotLimits`) and tracks it with the
executor's servos; the Franka Hand's move and grasp; joint states; every
link's pose and the wrist camera's mount; depth renders of the wrist camera.
Transport-neutral: the ROS 1 server (:mod:`gdil.live.ros1.sim`) only moves
its data. One thread owns it (MuJoCo and its GL context are not thread-safe).

:meth:`SimRobot.objects` is the simulator's truth (where every object is),
for evaluations only: the live loop never sees it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from ..perception.camera import Intrinsics
from ..robot.franka import panda
from ..robot.limits import RobotLimits
from ..robot.model import Robot
from ..sim import panda as sim_panda
from ..sim.builder import Scene
from ..sim.camera import hand_eye, intrinsics, make_renderer, render_depth
from ..sim.environment import MujocoEnvironment
from .goals import FRANKA_RATE, check_goal, controller_reference, reference_positions
from .link import TrajectoryGoal
from .markers import Marker

__all__ = ["ActiveGoal", "Checked", "SimRobot"]

#: The depth image's optical frame (realsense2_camera's name).
CAMERA_FRAME = "camera_depth_optical_frame"
#: Default goal tolerance at the end (rad) when a goal gives none.
GOAL_TOLERANCE = 0.05


@dataclass
class ActiveGoal:
    """A goal being tracked: its reference at the physics rate and where it is."""

    goal: TrajectoryGoal
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    start: float  # robot clock at reference t = 0
    index: int = 0
    settle_until: float | None = None
    abort_at: float | None = None  # an injected fault (tests): abort at this time


@dataclass(frozen=True)
class Checked:
    """A goal the controller checked: in the arm's joint order, from ``q_start``, with
    ``samples`` points on libfranka's 1 kHz grid (what :meth:`SimRobot.accept` tracks)."""

    goal: TrajectoryGoal
    q_start: np.ndarray
    samples: int


class SimRobot:
    """A :class:`~gdil.sim.builder.Scene` as a Panda with a hand camera (module docstring).

    Args:
        scene: the scene (its state is stepped in place).
        robot: the arm model (default the Panda): its limits check the goals.
        limits: the limits goals must respect (default ``robot.limits``).
        chunk: physics time (s) tracked per :meth:`step`.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        robot: Robot | None = None,
        limits: RobotLimits | None = None,
        chunk: float = 0.01,
    ) -> None:
        self.robot = panda() if robot is None else robot
        self.limits = self.robot.limits if limits is None else limits
        self.env = MujocoEnvironment(scene, robot=self.robot)
        self.scene, self.ex = scene, self.env.executor
        self.chunk_steps = max(1, round(chunk / self.ex.dt))
        self.joint_names = tuple(self.robot.joint_names)
        self.finger_names = tuple(scene.finger_joints)
        self.goal: ActiveGoal | None = None
        self._checked: Checked | None = None
        #: fault injection for tests: abort every goal after this fraction of its duration
        self.abort_fraction: float | None = None
        self._renderer = None
        self.camera_intrinsics: Intrinsics = intrinsics(scene.model, scene.camera)
        m = scene.model
        self._bodies = [
            (m.body(i).name, m.body(int(m.body_parentid[i])).name)
            for i in range(m.nbody)
            if m.body(i).name.startswith("panda_") and m.body(i).name != "panda_link0"
        ]

    # ------------------------------------------------------------ state
    @property
    def time(self) -> float:
        return self.ex.time

    def joint_state(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """(names, positions, velocities) of the arm's and the fingers' joints."""
        d = self.scene.data
        q = np.concatenate([self.ex.arm_q(), d.qpos[self.ex.finger_qadr]])
        qd = np.concatenate([self.ex.arm_qd(), d.qvel[self.ex.finger_vadr]])
        return self.joint_names + self.finger_names, q, qd

    def link_transforms(self) -> list[tuple[str, str, np.ndarray]]:
        """(parent, child, ^parent T_child) of every robot link (panda_link0 is the root)."""
        d = self.scene.data

        def pose(name: str) -> np.ndarray:
            T = np.eye(4)
            b = self.scene.model.body(name).id
            T[:3, :3] = d.xmat[b].reshape(3, 3)
            T[:3, 3] = d.xpos[b]
            return T

        return [
            (parent, child, np.linalg.inv(pose(parent)) @ pose(child))
            for child, parent in self._bodies
        ]

    def camera_mount(self) -> tuple[str, str, np.ndarray]:
        """(parent link, optical frame, ^link T_C): the wrist camera's fixed mount."""
        m, cam = self.scene.model, self.scene.camera
        body = m.body(int(m.cam_bodyid[m.camera(cam).id])).name
        return body, CAMERA_FRAME, hand_eye(m, cam)

    def render_depth(self) -> np.ndarray:
        """The wrist camera's planar depth (H, W) in metres, 0 where it sees nothing."""
        m = self.scene.model
        if self._renderer is None:
            self._renderer = make_renderer(m, self.camera_intrinsics)
        mujoco.mj_forward(m, self.scene.data)
        depth = render_depth(m, self.scene.data, self.scene.camera, self._renderer)
        far = 0.99 * float(m.vis.map.zfar * m.stat.extent)
        depth[~np.isfinite(depth) | (depth >= far)] = 0.0
        return depth

    def held_contact(self) -> bool:
        """An object held by both fingers touches something else (a guarded place's signal)."""
        ex = self.ex
        for name in self.scene.object_names:  # (the executor's guarded-place test)
            if ex.holding(name) and ex._touches(self.scene.model.body(name).id):
                return True
        return False

    def furniture(self) -> list[Marker]:
        """The table and the basket as markers (what RViz cannot know from the URDF)."""
        tb, b = self.scene.table, self.scene.basket
        wood, wall = (0.55, 0.45, 0.35, 1.0), (0.35, 0.55, 0.75, 0.9)
        out = [
            Marker(
                "table",
                0,
                "cube",
                wood,
                position=(*tb.center, tb.height - 0.02),
                scale=(*tb.size, 0.04),
            )
        ]
        (cx, cy), (ix, iy) = b.center, b.inner_size
        t, h = b.wall_thickness, b.wall_height
        z = b.floor_z + h / 2
        for i, (x, y, sx, sy) in enumerate(
            [
                (cx, cy, ix + 2 * t, iy + 2 * t),
                (cx + (ix + t) / 2, cy, t, iy + 2 * t),
                (cx - (ix + t) / 2, cy, t, iy + 2 * t),
                (cx, cy + (iy + t) / 2, ix, t),
                (cx, cy - (iy + t) / 2, ix, t),
            ]
        ):
            pz, sz = (b.floor_z - t / 2, t) if i == 0 else (z, h)
            out.append(Marker("basket", i, "cube", wall, position=(x, y, pz), scale=(sx, sy, sz)))
        return out

    def objects(self) -> list[dict[str, str]]:
        """The truth (evaluation only): every object's name, kind and location."""
        return [
            {"name": o.name, "kind": o.kind, "location": self.ex.object_location(o.name)}
            for o in self.scene.objects
        ]

    # ------------------------------------------------------------ control
    def check(self, goal: TrajectoryGoal) -> str | None:
        """Why the controller refuses ``goal`` now (libfranka's error), or None."""
        why, checked = self.examine(goal, self.ex.arm_q())
        self._checked = checked  # accept() tracks the same reference
        return why

    def examine(self, goal: TrajectoryGoal, q_now: np.ndarray) -> tuple[str | None, Checked | None]:
        """:meth:`check` from ``q_now`` without touching the simulation (any thread).

        Returns (why it is refused or None, what :meth:`accept` tracks it from).
        """
        if sorted(goal.joint_names) != sorted(self.joint_names):
            why = (
                f"invalid_joints: the goal names {list(goal.joint_names)}, the arm's "
                f"joints are {list(self.joint_names)}"
            )
            return why, None
        goal, q_now = self._in_arm_order(goal), np.array(q_now, dtype=float)
        t, q = reference_positions(goal, FRANKA_RATE, q_start=q_now)
        return check_goal(goal, self.limits, q_now, reference=(t, q)), Checked(goal, q_now, len(t))

    def _in_arm_order(self, goal: TrajectoryGoal) -> TrajectoryGoal:
        """``goal`` with its columns in the arm's joint order."""
        if tuple(goal.joint_names) == self.joint_names:
            return goal
        order = [list(goal.joint_names).index(n) for n in self.joint_names]
        cols = {k: np.asarray(getattr(goal, k))[:, order] for k in ("q", "qd", "qdd")}
        return dataclasses.replace(goal, joint_names=self.joint_names, **cols)

    def accept(self, goal: TrajectoryGoal, checked: Checked | None = None) -> None:
        """Start tracking ``goal`` (checked by :meth:`check`) at its start time.

        ``checked``: what :meth:`examine` returned for it (default: :meth:`check`'s).
        """
        if checked is not None:
            goal = checked.goal
        else:
            checked = self._checked
        goal = self._in_arm_order(goal)
        stride = FRANKA_RATE * self.ex.dt
        if checked is not None and checked.goal is goal and abs(stride - round(stride)) < 1e-9:
            n = checked.samples  # the checked 1 kHz grid, coarser (and its end)
            idx = np.arange(0, n, round(stride))
            idx = idx if idx[-1] == n - 1 else np.append(idx, n - 1)
            t, q, qd, qdd = controller_reference(goal, FRANKA_RATE, checked.q_start, at=idx)
        else:
            t, q, qd, qdd = controller_reference(goal, 1.0 / self.ex.dt, self.ex.arm_q())
        self._checked = None
        start = max(float(goal.start), self.time)
        abort_at = None
        if self.abort_fraction is not None:
            abort_at = start + self.abort_fraction * float(t[-1])
        self.goal = ActiveGoal(goal, t, q, qd, qdd, start, abort_at=abort_at)

    def feedback(self) -> tuple[float, float, np.ndarray, np.ndarray] | None:
        """(start, time from start, desired q, actual q) of the active goal, or None.

        ``start`` is when tracking began on the robot's clock: the goal's own
        start, or later when it arrived late (the controller starts it then).
        """
        g = self.goal
        if g is None:
            return None
        i = min(g.index, len(g.t) - 1)
        return g.start, float(g.t[i]), g.q[i], self.ex.arm_q()

    def cancel(self) -> None:
        """Stop the active goal where the arm is (it is held there)."""
        self.goal = None
        self._hold()

    def _hold(self) -> None:
        d = self.scene.data
        d.ctrl[self.ex.act] = self.ex.arm_q()

    def step(self) -> tuple[str, str] | None:
        """Advance one chunk: track the active goal or hold still.

        Returns ``(state, message)`` when the active goal ends: ``"succeeded"``,
        or ``"aborted"`` (physics unstable, the goal tolerance missed, an
        injected fault), else None.
        """
        g, ex = self.goal, self.ex
        if g is None or self.time < g.start - 0.5 * ex.dt:
            ex.step(self.chunk_steps)
            return None
        if g.abort_at is not None and self.time >= g.abort_at:
            self.cancel()
            return "aborted", "PATH_TOLERANCE_VIOLATED: injected fault (abort)"
        n = len(g.t)
        if g.index < n - 1:
            i0 = g.index
            i1 = min(n - 1, i0 + self.chunk_steps)
            sl = slice(i0, i1 + 1)
            lg = ex.track(g.t[sl] - g.t[i0], g.q[sl], g.qd[sl], qdd=g.qdd[sl])
            g.index = i1
            if lg.unstable:
                self.goal = None
                return "aborted", "physics unstable"
            return None
        # past the end: reach the goal tolerance within goal_time_tolerance
        tol = g.goal.goal_tolerance or GOAL_TOLERANCE
        err = float(np.abs(ex.arm_q() - g.q[-1]).max())
        if err <= tol:
            self.goal = None
            return "succeeded", ""
        if g.settle_until is None:
            g.settle_until = self.time + g.goal.goal_time_tolerance
        if self.time >= g.settle_until:
            self.goal = None
            return (
                "aborted",
                f"GOAL_TOLERANCE_VIOLATED: {err:.4f} rad from the goal (tolerance {tol})",
            )
        ex.step(self.chunk_steps)
        return None

    def gripper_move(self, width: float) -> tuple[bool, float, str]:
        """franka_gripper's move: (success, the gap reached, message)."""
        w = float(width)
        if not 0.0 <= w <= sim_panda.GRIP_MAX + 1e-9:
            return False, self.ex.gripper_width(), f"width {w} outside [0, {sim_panda.GRIP_MAX}] m"
        gap = self.ex.open_gripper(w)
        return True, gap, ""

    def gripper_grasp(self, width: float, inner: float, outer: float) -> tuple[bool, float, str]:
        """franka_gripper's grasp: closes on an object ``width`` wide; success when
        the gap ends within [width − inner, width + outer].

        The jaws close as the executor closes them on an object (its 20 N
        squeeze, as in ``gdil bench``); with nothing between them they go on
        closing, as a force-controlled hand does.
        """
        gap = self.ex.close_gripper(float(width))
        if not any(self.ex.holding(n) for n in self.scene.object_names):
            gap = self.ex.close_gripper(None)
        ok = float(width) - inner - 1e-9 <= gap <= float(width) + outer + 1e-9
        return ok, gap, "" if ok else f"the gap is {gap:.4f} m, outside the grasp's epsilon"

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.env.close()
