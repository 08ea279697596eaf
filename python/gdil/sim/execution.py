"""Execution primitives on a :class:`gdil.scene.Scene`: tracking, gripper, object state.

The physics runs at the model's fixed step (2 ms). :meth:`Executor.track` drives
the seven position servos along a cubic Hermite reference through the waypoints
(positions and velocities; C¹, so the commanded velocity is the derivative of the
commanded position) with feed-forward,
``ctrl = q_d + (kv qd_d + b qd_d + M(q_i) qdd_d) / kp``: the velocity term cancels
the servo's damping lag (notes: tracking lag 0.029 -> <= 0.004 rad), the joint
damping b and the inertia term (MuJoCo's joint-space inertia with armature at the
nearest waypoint; gravity is compensated by the model) cancel most of the rest.
Every control step (= physics step) logs the joint state and the TCP pose.
Time is simulated time (``data.time``), never wall-clock.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError
from . import panda as _panda
from .builder import Scene
from .camera import intrinsics, make_renderer, observe
from .look import look_pose

_BAD = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def _n_bad(d: mujoco.MjData) -> int:
    """Divergence warnings so far (MuJoCo resets the state when it raises them)."""
    return sum(int(d.warning[w].number) for w in _BAD)


@dataclass
class TrackLog:
    """What :meth:`Executor.track` recorded, one row per control step.

    Attributes:
        t: simulated time (m,) (s), after each step.
        q, qd: measured joint positions / velocities (m, 7).
        q_ref: commanded reference positions (m, 7).
        tcp_pos: TCP position (m, 3), base frame.
        tcp_rot: TCP orientation (m, 3, 3).
        completed: False when the run stopped early (instability,
            ``stop_on_collision`` or ``place_guard``).
        unstable: the simulation diverged (non-finite state, or a MuJoCo
            bad-qpos/qvel/qacc warning, after which MuJoCo has reset the state).
        collision: first robot-environment contact as (time, geom1, geom2), or None.
        touched: the ``place_guard`` object touched something (the run stopped there).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    tcp_pos: np.ndarray
    tcp_rot: np.ndarray
    completed: bool = True
    unstable: bool = False
    collision: tuple[float, str, str] | None = None
    touched: bool = False

    @property
    def max_error(self) -> float:
        """Largest joint tracking error (rad)."""
        return float(np.abs(self.q - self.q_ref).max()) if len(self.t) else 0.0


def _hermite(t: np.ndarray, Q: np.ndarray, QD: np.ndarray, ts: np.ndarray):
    """Cubic Hermite interpolation of knots (t, Q, QD) at times ``ts``.

    Returns q, qd, qdd at ``ts`` (m, 7) and, per sample, the index of the
    nearest knot (for the inertia feed-forward). After ``t[-1]`` the last knot
    is held.
    """
    tc = np.clip(ts, t[0], t[-1])
    i = np.clip(np.searchsorted(t, tc, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    u = ((tc - t[i])[:, None]) / h
    p0, p1, m0, m1 = Q[i], Q[i + 1], QD[i] * h, QD[i + 1] * h
    u2, u3 = u * u, u * u * u
    q = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1
    q += (u3 - u2) * m1
    qd = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * p1) / h
    qd += (3 * u2 - 2 * u) * m1 / h
    qdd = ((12 * u - 6) * p0 + (6 * u - 4) * m0 + (-12 * u + 6) * p1 + (6 * u - 2) * m1) / (h * h)
    knot = np.where(u[:, 0] < 0.5, i, i + 1)
    return q, qd, qdd, knot


@dataclass
class _Masks:
    robot: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    finger: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    obj: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))


class Executor:
    """Drive a scene's Panda: teleport, track joint trajectories, open/close the gripper.

    Args:
        scene: the :class:`Scene` (its ``data`` is stepped in place).
        collision_check_every: check robot-environment contacts every this many
            steps during :meth:`track` (0 disables it).
        interpolation: reference between waypoints, ``"hermite"`` (cubic
            through positions and velocities) or ``"linear"`` (positions and
            velocities interpolated separately, as before).
        feedforward: ``"inertia"`` (velocity, joint damping and M·qdd terms)
            or ``"velocity"`` (only ``(kv/kp) qd``).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        collision_check_every: int = 5,
        interpolation: str = "hermite",
        feedforward: str = "inertia",
    ):
        self.scene = scene
        self.model, self.data = scene.model, scene.data
        m = self.model
        self.dt = float(m.opt.timestep)
        self.qadr = scene.arm_qpos_adr
        self.vadr = scene.arm_dof_adr
        self.act = scene.arm_actuator_ids
        self.grip = m.actuator(scene.gripper_actuator).id
        self.finger_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in scene.finger_joints])
        self.finger_vadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in scene.finger_joints])
        self.tcp = m.site(scene.tcp_site).id
        # kv/kp of each arm servo: gainprm[0] = kp, biasprm[2] = -kv.
        self.kv_over_kp = -m.actuator_biasprm[self.act, 2] / m.actuator_gainprm[self.act, 0]
        self.collision_check_every = int(collision_check_every)
        if interpolation not in ("hermite", "linear"):
            raise InvalidInputError(
                f"interpolation: must be 'hermite' or 'linear', got {interpolation!r}"
            )
        if feedforward not in ("inertia", "velocity"):
            raise InvalidInputError(
                f"feedforward: must be 'inertia' or 'velocity', got {feedforward!r}"
            )
        self.interpolation, self.feedforward = interpolation, feedforward
        self.kp = m.actuator_gainprm[self.act, 0].copy()
        self.joint_damping = m.dof_damping[self.vadr].copy()
        self._scratch = mujoco.MjData(m)
        self._renderer = None
        #: called with the MjData after every physics step (e.g. a video recorder)
        self.frame_hook = None
        body_names = [m.body(i).name for i in range(m.nbody)]
        robot_body = np.array([n.startswith("panda_") for n in body_names])
        finger_body = np.array([n in _panda.FINGER_BODIES for n in body_names])
        obj_body = np.zeros(m.nbody, bool)
        for n in scene.object_names:
            obj_body[m.body(n).id] = True
        gb = m.geom_bodyid
        self._masks = _Masks(robot_body[gb], finger_body[gb], obj_body[gb])

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    def arm_q(self) -> np.ndarray:
        """Current arm joint positions (7,)."""
        return self.data.qpos[self.qadr].copy()

    def arm_qd(self) -> np.ndarray:
        """Current arm joint velocities (7,)."""
        return self.data.qvel[self.vadr].copy()

    def tcp_pose(self) -> np.ndarray:
        """TCP pose (4, 4) in the base frame."""
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[self.tcp].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[self.tcp]
        return T

    def gripper_width(self) -> float:
        """Current finger gap (m)."""
        return float(self.data.qpos[self.finger_qadr].sum())

    def object_pose(self, name: str) -> np.ndarray:
        """Current pose (4, 4) of object ``name``."""
        return self.scene.object_pose(name)

    def object_velocity(self, name: str) -> tuple[float, float]:
        """(linear speed m/s, angular speed rad/s) of a free object."""
        m = self.model
        bid = m.body(name).id
        if m.body_jntnum[bid] < 1:
            return 0.0, 0.0
        adr = m.jnt_dofadr[m.body_jntadr[bid]]
        v = self.data.qvel[adr : adr + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    def at_rest(self, name: str, lin_tol: float = 0.01, ang_tol: float = 0.2) -> bool:
        """The object moves slower than ``lin_tol`` m/s and ``ang_tol`` rad/s."""
        v, w = self.object_velocity(name)
        return v < lin_tol and w < ang_tol

    def object_in_basket(self, name: str, margin: float = 0.0) -> bool:
        """The object's centre of mass is inside the basket volume."""
        bid = self.model.body(name).id
        return self.scene.basket.contains(self.data.xipos[bid], margin)

    def object_on_table(self, name: str) -> bool:
        """The object's COM is above the table footprint, within 0.2 m of its top."""
        p = self.data.xipos[self.model.body(name).id]
        lo, hi = self.scene.table.lower, self.scene.table.upper
        h = self.scene.table.height
        return bool(lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and h < p[2] < h + 0.2)

    def object_location(self, name: str) -> str:
        """Where object ``name`` is: ``"basket"``, ``"gripper"`` (held by both fingers),
        ``"table"``, or ``"outside"`` (fell off: floor, elsewhere)."""
        if self.object_in_basket(name):
            return "basket"
        if self.holding(name):
            return "gripper"
        if self.object_on_table(name):
            return "table"
        return "outside"

    def contacts_between(self, a: str, b: str) -> int:
        """Number of active contacts between bodies ``a`` and ``b``."""
        ia, ib = self.model.body(a).id, self.model.body(b).id
        g = self.data.contact.geom[: self.data.ncon]
        if len(g) == 0:
            return 0
        bodies = self.model.geom_bodyid[g]
        return int(
            (
                ((bodies[:, 0] == ia) & (bodies[:, 1] == ib))
                | ((bodies[:, 0] == ib) & (bodies[:, 1] == ia))
            ).sum()
        )

    def object_in_tcp(self, name: str) -> np.ndarray:
        """Pose (4, 4) of object ``name`` in the TCP frame (slip = its change while held)."""
        return np.linalg.inv(self.tcp_pose()) @ self.object_pose(name)

    def holding(self, name: str) -> bool:
        """Both fingers touch object ``name``."""
        return all(self.contacts_between(f, name) > 0 for f in _panda.FINGER_BODIES)

    def _touches(self, body: int) -> bool:
        """Body ``body`` has a contact with something other than the fingers."""
        ncon = self.data.ncon
        if ncon == 0:
            return False
        g = self.data.contact.geom[:ncon]
        b = self.model.geom_bodyid[g]
        mine = (b[:, 0] == body) | (b[:, 1] == body)
        other = np.where(b[:, 0] == body, g[:, 1], g[:, 0])
        return bool(np.any(mine & ~self._masks.finger[other]))

    def robot_collision(self) -> tuple[str, str] | None:
        """A current contact of the robot with its environment, as geom names, or None.

        Counted: any arm/hand geom touching something that is not the robot,
        and a finger touching anything but an object (the table, the basket).
        """
        ncon = self.data.ncon
        if ncon == 0:
            return None
        g = self.data.contact.geom[:ncon]
        mk = self._masks
        r1, r2 = mk.robot[g[:, 0]], mk.robot[g[:, 1]]
        f1, f2 = mk.finger[g[:, 0]], mk.finger[g[:, 1]]
        o1, o2 = mk.obj[g[:, 0]], mk.obj[g[:, 1]]
        arm_hit = (r1 & ~f1 & ~r2) | (r2 & ~f2 & ~r1)
        finger_hit = (f1 & ~r2 & ~o2) | (f2 & ~r1 & ~o1)
        bad = np.flatnonzero(arm_hit | finger_hit)
        if bad.size == 0:
            return None
        i = bad[0]
        return self.model.geom(g[i, 0]).name, self.model.geom(g[i, 1]).name

    # --------------------------------------------------------------- actions
    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps with the current controls."""
        if int(n) <= 0:
            return
        if self.frame_hook is None:
            mujoco.mj_step(self.model, self.data, nstep=int(n))
            return
        for _ in range(int(n)):
            mujoco.mj_step(self.model, self.data)
            self.frame_hook(self.data)

    def settle(self, duration: float = 0.3) -> None:
        """Run ``duration`` seconds with the current controls."""
        self.step(round(duration / self.dt))

    def set_arm(self, q, *, settle: float = 0.2) -> None:
        """Teleport the arm to ``q`` (7,), zero its velocity, hold it there and settle."""
        q = as_float_array("q", q, shape=(7,))
        d = self.data
        d.qpos[self.qadr] = q
        d.qvel[self.vadr] = 0.0
        d.ctrl[self.act] = q
        mujoco.mj_forward(self.model, d)
        if settle > 0:
            self.settle(settle)

    def track(
        self,
        times,
        q,
        qd=None,
        *,
        qdd=None,
        hold: float = 0.0,
        stop_on_collision: bool = False,
        place_guard: tuple[str, float] | None = None,
    ) -> TrackLog:
        """Track the joint trajectory ``q(times)`` with the arm's position servos.

        The reference is linearly interpolated at every physics step (relative
        to the current simulated time, ``times[0]`` = now) and sent as
        ``ctrl = q_d + (kv/kp) qd_d``; after ``times[-1]`` the last point is held
        for ``hold`` seconds.

        Args:
            times: array, shape (n,), increasing (s).
            q: array, shape (n, 7), joint positions (rad).
            qd: array, shape (n, 7), joint velocities; default ``np.gradient``.
            qdd: array, shape (n, 7), joint accelerations of a dense reference
                (e.g. :meth:`gdil.JointTrajectory.reference` at the physics
                rate): then (t, q, qd) are interpolated by the Hermite cubic
                between the samples and ``qdd`` linearly, and the inertia of
                the feed-forward is taken every 50 ms of reference.
            hold: extra time at the final point (s).
            stop_on_collision: stop at the first robot-environment contact.
            place_guard: ``(object, t_from)``: from ``t_from`` seconds into the
                run, stop as soon as the held ``object`` touches anything but
                the fingers (a guarded place move: release on contact instead
                of pressing the object into the basket or the pile).

        Returns:
            :class:`TrackLog` of every step.
        """
        t = as_float_array("times", times, ndim=1, min_rows=1)
        Q = as_float_array("q", q, shape=(len(t), 7))
        if len(t) > 1 and np.any(np.diff(t) <= 0):
            raise InvalidInputError("times must be strictly increasing")
        if qd is None:
            QD = np.gradient(Q, t, axis=0) if len(t) > 1 else np.zeros_like(Q)
        else:
            QD = as_float_array("qd", qd, shape=(len(t), 7))
        t = t - t[0]
        n_steps = max(1, round((t[-1] + hold) / self.dt))
        ts = (np.arange(n_steps) + 1) * self.dt  # reference at the end of each step
        M_at = Q
        if qdd is not None and len(t) > 1:
            QDD = as_float_array("qdd", qdd, shape=(len(t), 7))
            qref, qdref, _, knot = _hermite(t, Q, QD, ts)
            qddref = np.column_stack([np.interp(ts, t, QDD[:, j]) for j in range(7)])
            stride = max(1, round(0.05 / float(np.median(np.diff(t)))))
            M_at, knot = (
                Q[::stride],
                np.minimum((knot + stride // 2) // stride, (len(t) - 1) // stride),
            )
        elif self.interpolation == "hermite" and len(t) > 1:
            qref, qdref, qddref, knot = _hermite(t, Q, QD, ts)
        else:
            qref = np.column_stack([np.interp(ts, t, Q[:, j]) for j in range(7)])
            qdref = np.column_stack([np.interp(ts, t, QD[:, j]) for j in range(7)])
            qddref, knot = None, None
        qdref[ts > t[-1]] = 0.0
        ctrl = qref + qdref * self.kv_over_kp
        if self.feedforward == "inertia":
            tau = qdref * self.joint_damping
            if qddref is not None:
                qddref[ts > t[-1]] = 0.0
                M = self._arm_inertia(M_at)
                tau += np.einsum("kij,kj->ki", M[knot], qddref)
            ctrl += tau / self.kp
        lo = self.model.actuator_ctrlrange[self.act, 0]
        hi = self.model.actuator_ctrlrange[self.act, 1]
        np.clip(ctrl, lo, hi, out=ctrl)

        m, d = self.model, self.data
        out_t = np.empty(n_steps)
        out_q = np.empty((n_steps, 7))
        out_qd = np.empty((n_steps, 7))
        out_p = np.empty((n_steps, 3))
        out_R = np.empty((n_steps, 3, 3))
        completed, unstable, collision = True, False, None
        check = self.collision_check_every
        n_bad = _n_bad(d)  # warnings accumulate: compare to the count at the start
        guard_body, guard_step, touched = -1, n_steps, False
        if place_guard is not None:
            guard_body = m.body(place_guard[0]).id
            guard_step = int(place_guard[1] / self.dt)
        t_prev = d.time
        k = 0
        for k in range(n_steps):
            d.ctrl[self.act] = ctrl[k]
            mujoco.mj_step(m, d)
            if self.frame_hook is not None:
                self.frame_hook(d)
            out_t[k] = d.time
            out_q[k] = d.qpos[self.qadr]
            out_qd[k] = d.qvel[self.vadr]
            out_p[k] = d.site_xpos[self.tcp]
            out_R[k] = d.site_xmat[self.tcp].reshape(3, 3)
            # MuJoCo resets the state (time back to 0, warnings cleared) on divergence
            diverged = d.time < t_prev + 0.5 * self.dt or _n_bad(d) != n_bad
            t_prev = d.time
            if diverged or not np.isfinite(out_q[k]).all():
                unstable, completed = True, False
                break
            if k >= guard_step and k % max(check, 1) == 0 and self._touches(guard_body):
                touched, completed = True, False
                break
            if check and collision is None and k % check == 0:
                hit = self.robot_collision()
                if hit is not None:
                    collision = (float(d.time), hit[0], hit[1])
                    if stop_on_collision:
                        completed = False
                        break
        n = k + 1
        return TrackLog(
            out_t[:n],
            out_q[:n],
            out_qd[:n],
            qref[:n],
            out_p[:n],
            out_R[:n],
            completed=completed,
            unstable=unstable,
            collision=collision,
            touched=touched,
        )

    def _arm_inertia(self, Q: np.ndarray) -> np.ndarray:
        """Joint-space inertia (with armature) of the arm at each row of ``Q`` (n, 7, 7)."""
        m, d = self.model, self._scratch
        d.qpos[:] = self.data.qpos
        full = np.zeros((m.nv, m.nv))
        out = np.empty((len(Q), 7, 7))
        ix = np.ix_(self.vadr, self.vadr)
        for i, q in enumerate(Q):
            d.qpos[self.qadr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_crb(m, d)
            mujoco.mj_fullM(m, d, full)
            out[i] = full[ix]
        return out

    def move_joints(self, q, duration: float = 2.0, *, hold: float = 0.2, dt: float = 0.01):
        """Move the arm from its current configuration to ``q`` (7,) along a min-jerk
        joint-space path of ``duration`` seconds, then hold; returns the :class:`TrackLog`."""
        q1 = as_float_array("q", q, shape=(7,))
        if duration <= 0:
            raise InvalidInputError("duration must be positive")
        q0 = self.arm_q()
        t = np.linspace(0.0, duration, max(2, round(duration / dt) + 1))
        s = t / duration
        s = s**3 * (10 - 15 * s + 6 * s * s)
        return self.track(t, q0 + s[:, None] * (q1 - q0), hold=hold)

    def look(self, *, duration: float = 2.0, teleport: bool = False, q=None):
        """Bring the arm to the look-out pose (:func:`gdil.scene.look_pose`, or ``q``).

        Moves with :meth:`move_joints` (``duration`` s, then 0.3 s hold so the arm is
        still when the image is taken), or teleports with :meth:`set_arm`.
        """
        target = look_pose(self.scene, q0=self.arm_q()) if q is None else q
        if teleport:
            self.set_arm(target)
            return None
        return self.move_joints(target, duration, hold=0.3)

    def observe(self, config=None, *, noise=None):
        """Render the wrist camera in the current state and extract the objects.

        Returns a :class:`gdil.perception.Observation` (base-frame point sets;
        its ``sensing_s`` counts the renderer's creation too).
        The renderer is created once per executor and reused.
        """
        if self.scene.camera is None:
            raise InvalidInputError("the scene has no wrist camera")
        t0 = time.perf_counter()
        if self._renderer is None:
            K = intrinsics(self.model, self.scene.camera)
            self._renderer = make_renderer(self.model, K)
        mujoco.mj_forward(self.model, self.data)
        setup = time.perf_counter() - t0
        obs = observe(
            self.model, self.data, self.scene.camera, config, renderer=self._renderer, noise=noise
        )
        obs.sensing_s += setup
        return obs

    def close(self) -> None:
        """Release the renderer (GL context), if one was made."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _run_gripper(self, target: float, timeout: float, min_time: float = 0.1) -> float:
        d = self.data
        d.ctrl[self.grip] = float(np.clip(target, 0.0, _panda.GRIP_MAX))
        n_max = max(1, round(timeout / self.dt))
        n_min = round(min_time / self.dt)
        for k in range(n_max):
            mujoco.mj_step(self.model, d)
            if self.frame_hook is not None:
                self.frame_hook(d)
            if k >= n_min and np.abs(d.qvel[self.finger_vadr]).max() < 1e-3:
                break
        return self.gripper_width()

    def close_gripper(
        self, width: float | None = None, timeout: float = 1.0, *, squeeze: float = 0.02
    ) -> float:
        """Close the fingers and return the final gap (m).

        ``width`` is the expected object width (``None`` = close fully); the
        servo target is ``width - squeeze`` so that the fingers stop on the object
        while pushing with the 20 N force limit (kp 1000 N/m x 2 cm). Returns
        when the fingers stop moving (after at least 0.1 s) or after ``timeout``.
        """
        target = 0.0 if width is None else max(0.0, float(width) - squeeze)
        return self._run_gripper(target, timeout)

    def open_gripper(self, width: float | None = None, timeout: float = 1.0) -> float:
        """Open the fingers to ``width`` (default fully, 0.08 m); return the gap (m)."""
        return self._run_gripper(_panda.GRIP_MAX if width is None else float(width), timeout)
