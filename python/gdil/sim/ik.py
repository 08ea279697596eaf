"""A small damped-least-squares IK on MuJoCo's site Jacobian (test/utility use).

Independent of gdil's Rust robot model: it uses :func:`mujoco.mj_jacSite` on a
scratch :class:`mujoco.MjData`, so it works on any MuJoCo arm. Orientation error
``mju_mat2Quat(R_des R^T) -> mju_quat2Vel``; update
``dq = J^T (J J^T + lambda^2 I)^-1 e`` with a null-space pull toward ``q_rest``
and joint-limit clamping.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..geometry import min_jerk


@dataclass
class IkResult:
    """Outcome of :func:`solve_ik`: joint vector, position/rotation errors, success."""

    q: np.ndarray
    pos_err: float
    rot_err: float
    success: bool
    iterations: int


def site_pose(model: mujoco.MjModel, data: mujoco.MjData, site: str) -> np.ndarray:
    """World pose (4, 4) of a site from ``data``."""
    sid = model.site(site).id
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    T[:3, 3] = data.site_xpos[sid]
    return T


class SiteIK:
    """DLS IK of a site over a subset of joints.

    Args:
        model: the MuJoCo model.
        site: name of the controlled site (e.g. the TCP).
        joints: names of the joints solved for (other joints keep their values).
        q_rest: null-space target (same length as ``joints``), or ``None``.
    """

    def __init__(self, model, site, joints, q_rest=None, *, damping=0.01, null_gain=0.05):
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = model.site(site).id
        ids = [model.joint(j).id for j in joints]
        self.qadr = np.array([model.jnt_qposadr[i] for i in ids])
        self.vadr = np.array([model.jnt_dofadr[i] for i in ids])
        self.lower = np.array([model.jnt_range[i][0] for i in ids])
        self.upper = np.array([model.jnt_range[i][1] for i in ids])
        self.q_rest = None if q_rest is None else np.asarray(q_rest, dtype=float)
        self.damping = damping
        self.null_gain = null_gain
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))

    def fk(self, q: np.ndarray, qpos: np.ndarray | None = None) -> np.ndarray:
        """Site pose (4, 4) at joint vector ``q`` (other joints from ``qpos``)."""
        if qpos is not None:
            self.data.qpos[:] = qpos
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return site_pose(self.model, self.data, self.model.site(self.site).name)

    def solve(
        self,
        target: np.ndarray,
        q0: np.ndarray,
        *,
        iterations: int = 200,
        pos_tol: float = 1e-4,
        rot_tol: float = 1e-3,
        position_only: bool = False,
        qpos: np.ndarray | None = None,
    ) -> IkResult:
        """Solve for the site pose ``target`` (4, 4) starting from ``q0``."""
        m, d = self.model, self.data
        if qpos is not None:
            d.qpos[:] = qpos
        q = np.clip(np.asarray(q0, dtype=float).copy(), self.lower, self.upper)
        quat_err = np.zeros(4)
        rot_vel = np.zeros(3)
        target = np.asarray(target, dtype=float)
        rdes = np.ascontiguousarray(target[:3, :3])
        pe = re = np.inf
        n = len(q)
        it = 0
        for it in range(1, iterations + 1):  # noqa: B007
            d.qpos[self.qadr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            pos = d.site_xpos[self.site]
            R = d.site_xmat[self.site].reshape(3, 3)
            e_p = target[:3, 3] - pos
            mujoco.mju_mat2Quat(quat_err, (rdes @ R.T).ravel())
            mujoco.mju_quat2Vel(rot_vel, quat_err, 1.0)
            pe, re = float(np.linalg.norm(e_p)), float(np.linalg.norm(rot_vel))
            if pe < pos_tol and (position_only or re < rot_tol):
                break
            mujoco.mj_jacSite(m, d, self._jp, self._jr, self.site)
            if position_only:
                J, e = self._jp[:, self.vadr], e_p
            else:
                J = np.vstack([self._jp[:, self.vadr], self._jr[:, self.vadr]])
                e = np.r_[e_p, rot_vel]
            JJt = J @ J.T + self.damping**2 * np.eye(J.shape[0])
            dq = J.T @ np.linalg.solve(JJt, e)
            if self.q_rest is not None and self.null_gain > 0:
                Jpinv = J.T @ np.linalg.inv(JJt)
                dq += (np.eye(n) - Jpinv @ J) @ (self.null_gain * (self.q_rest - q))
            step = np.linalg.norm(dq)
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.lower, self.upper)
        ok = pe < pos_tol and (position_only or re < rot_tol)
        return IkResult(q, pe, re, bool(ok), it)


def top_down(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """A TCP pose (4, 4) pointing straight down (tool z = world -z) with yaw ``yaw``.

    At ``yaw = 0`` the tool x axis is world +x (the fingers then close along world y).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = (x, y, z)
    return T


def cartesian_segment(
    ik: SiteIK,
    T0: np.ndarray,
    T1: np.ndarray,
    duration: float,
    q0: np.ndarray,
    *,
    dt: float = 0.01,
    t0: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint waypoints of a min-jerk straight-line TCP motion from ``T0`` to ``T1``.

    Position is interpolated on the line, orientation by slerp (MuJoCo quaternion
    helpers); each waypoint is solved by :meth:`SiteIK.solve`, warm-started from the
    previous one.

    Returns:
        times (n,) starting at ``t0`` and q (n, 7).
    """
    n = max(2, round(duration / dt) + 1)
    ts = np.linspace(0.0, duration, n)
    s = min_jerk(ts / duration) if duration > 0 else np.ones(n)
    q0_ = np.zeros(4)
    q1_ = np.zeros(4)
    mujoco.mju_mat2Quat(q0_, np.ascontiguousarray(T0[:3, :3]).ravel())
    mujoco.mju_mat2Quat(q1_, np.ascontiguousarray(T1[:3, :3]).ravel())
    if q0_ @ q1_ < 0:
        q1_ = -q1_
    dq = np.zeros(4)
    neg = np.zeros(4)
    mujoco.mju_negQuat(neg, q0_)
    mujoco.mju_mulQuat(dq, neg, q1_)
    axis_angle = np.zeros(3)
    mujoco.mju_quat2Vel(axis_angle, dq, 1.0)
    qs = np.empty((n, len(q0)))
    q = np.asarray(q0, dtype=float)
    quat = np.zeros(4)
    R = np.zeros(9)
    for i, si in enumerate(s):
        T = np.eye(4)
        T[:3, 3] = (1 - si) * T0[:3, 3] + si * T1[:3, 3]
        step = np.zeros(4)
        mujoco.mju_axisAngle2Quat(
            step, axis_angle / (np.linalg.norm(axis_angle) or 1.0), si * np.linalg.norm(axis_angle)
        )
        mujoco.mju_mulQuat(quat, q0_, step)
        mujoco.mju_quat2Mat(R, quat)
        T[:3, :3] = R.reshape(3, 3)
        q = ik.solve(T, q, iterations=50).q
        qs[i] = q
    return ts + t0, qs
