"""Joint-trajectory goals as a controller sees them: the interpolation, and libfranka's checks.

A ``FollowJointTrajectory`` goal is a list of points (positions, velocities,
accelerations at ``time_from_start``). ros_control's
``joint_trajectory_controller`` joins consecutive points by the quintic
polynomial that matches all three at both ends; :func:`controller_reference`
samples the same at a control rate (the closed-form quintic Hermite pieces,
vectorised: equal to scipy's ``BPoly.from_derivatives`` to rounding, 100×
faster, the tests check both).

libfranka differentiates the commanded joint positions at 1 kHz and stops
the arm with a named error when the stream leaves the robot's limits.
:func:`check_goal` applies those checks before a goal is accepted, with the
robot model's limits (:class:`gdil.RobotLimits`, ``robot.limits``): the start
must be the current configuration, positions inside the position limits,
and velocity, acceleration and jerk of the 1 kHz stream within their limits
(libfranka's ``joint_motion_generator_velocity_discontinuity`` is an
acceleration above its limit, ``..._acceleration_discontinuity`` a jerk).
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..geometry import min_jerk
from ..plan.trajectory import rate_grid_steps
from ..robot.limits import RobotLimits
from .link import TrajectoryGoal

__all__ = [
    "FRANKA_RATE",
    "check_goal",
    "controller_reference",
    "min_jerk_goal",
    "quintic_pieces",
    "reference_positions",
]

#: libfranka's control rate (Hz).
FRANKA_RATE = 1000.0


def _points(goal: TrajectoryGoal) -> tuple[np.ndarray, ...]:
    t = np.asarray(goal.t, dtype=float)
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (goal.q, goal.qd, goal.qdd))
    n = len(t)
    if n == 0 or q.ndim != 2 or q.shape[0] != n or qd.shape != q.shape or qdd.shape != q.shape:
        raise InvalidInputError(
            f"goal: t {t.shape}, q {q.shape}, qd {qd.shape}, qdd {qdd.shape} do not describe "
            "one trajectory (positions, velocities and accelerations at every point)"
        )
    if not all(np.all(np.isfinite(a)) for a in (t, q, qd, qdd)):
        raise InvalidInputError("goal: non-finite times, positions, velocities or accelerations")
    if t[0] < 0 or np.any(np.diff(t) <= 0):
        raise InvalidInputError("goal: time_from_start must start at >= 0 and increase")
    return t, q, qd, qdd


def quintic_pieces(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray):
    """The quintic between each two points matching q, q̇, q̈ at both ends.

    Returns a callable ``(ts, order=2) -> (q, qd, qdd)`` at times ``ts`` inside
    [t[0], t[-1]]; with ``order=0`` the positions only (a 1-tuple).
    """
    h = np.diff(t)[:, None]
    p0, p1, v0, v1, a0, a1 = q[:-1], q[1:], qd[:-1] * h, qd[1:] * h, qdd[:-1] * h**2, qdd[1:] * h**2
    d = p1 - p0
    c = np.stack(
        [
            p0,
            v0,
            a0 / 2,
            10 * d - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1,
            -15 * d + 8 * v0 + 7 * v1 + 1.5 * a0 - a1,
            6 * d - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1,
        ],
        axis=0,
    )  # (6, n - 1, dof): each piece's coefficients in its phase u in [0, 1]

    def evaluate(ts: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        ts = np.asarray(ts, dtype=float)
        i = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 2)
        hi = h[i]
        u = (ts - t[i])[:, None] / hi
        if len(t) > 2 and len(ts) > 1 and np.all(i[1:] >= i[:-1]):
            # sorted times (a control grid): each piece's coefficients for its run of
            # samples by repeat, cheaper than a gather per sample
            runs = np.bincount(i - i[0], minlength=int(i[-1] - i[0]) + 1)
            k0, k1, k2, k3, k4, k5 = (np.repeat(cj[i[0] : i[-1] + 1], runs, axis=0) for cj in c)
        else:
            k0, k1, k2, k3, k4, k5 = (cj[i] for cj in c)
        pos = k0 + u * (k1 + u * (k2 + u * (k3 + u * (k4 + u * k5))))
        if order == 0:
            return (pos,)
        vel = k1 + u * (2 * k2 + u * (3 * k3 + u * (4 * k4 + u * 5 * k5)))
        acc = 2 * k2 + u * (6 * k3 + u * (12 * k4 + u * 20 * k5))
        return pos, vel / hi, acc / hi**2

    return evaluate


def _knots(
    goal: TrajectoryGoal, q_start: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The goal's points as the controller joins them: from ``q_start`` at t = 0."""
    t, q, qd, qdd = _points(goal)
    if t[0] > 0 or q_start is not None:
        q0 = q[0] if q_start is None else np.asarray(q_start, dtype=float)
        if t[0] > 0:
            t = np.concatenate([[0.0], t])
            q, qd, qdd = (np.vstack([b, a]) for a, b in ((q, q0), (qd, 0 * q0), (qdd, 0 * q0)))
        else:
            q = np.vstack([q0, q[1:]])
    return t, q, qd, qdd


def controller_reference(
    goal: TrajectoryGoal,
    rate_hz: float,
    q_start: np.ndarray | None = None,
    *,
    at: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t (m,), q, qd, qdd (m, dof)) a trajectory controller tracks, every 1/``rate_hz`` s.

    From t = 0 (the goal's start) at ``q_start`` (default: the first point)
    to the last point, quintic between points; a first point later than 0 is
    reached from ``q_start`` at rest. The grid ends at the first sample at or
    after the last point, held there. ``at``: only these indices of the grid
    (the same numbers as the whole grid's there).
    """
    t, q, qd, qdd = _knots(goal, q_start)
    ts = np.arange(rate_grid_steps(t[-1], rate_hz) + 1) / float(rate_hz)
    if at is not None:
        ts = ts[np.asarray(at, dtype=int)]
    if len(t) == 1:
        z = np.zeros((len(ts), q.shape[1]))
        return ts, np.repeat(q, len(ts), axis=0), z, z.copy()
    out_q, out_qd, out_qdd = quintic_pieces(t, q, qd, qdd)(np.minimum(ts, t[-1]))
    past = ts > t[-1]
    out_qd[past] = qd[-1]
    out_qdd[past] = qdd[-1]
    return ts, out_q, out_qd, out_qdd


def reference_positions(
    goal: TrajectoryGoal, rate_hz: float, q_start: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of :func:`controller_reference` alone (what :func:`check_goal` differentiates)."""
    t, q, qd, qdd = _knots(goal, q_start)
    ts = np.arange(rate_grid_steps(t[-1], rate_hz) + 1) / float(rate_hz)
    if len(t) == 1:
        return ts, np.repeat(q, len(ts), axis=0)
    return ts, quintic_pieces(t, q, qd, qdd)(np.minimum(ts, t[-1]), order=0)[0]


def check_goal(
    goal: TrajectoryGoal,
    limits: RobotLimits,
    q_now: np.ndarray,
    *,
    start_tolerance: float = 0.02,
    rate_hz: float = FRANKA_RATE,
    reference: tuple[np.ndarray, ...] | None = None,
) -> str | None:
    """Why libfranka would stop the arm on ``goal`` from ``q_now``, or None.

    Returns ``"<libfranka error>: <details>"`` naming the first check that
    fails (see the module docstring): the first point more than
    ``start_tolerance`` (rad) from ``q_now``, a position outside the limits,
    a velocity, acceleration or jerk of the ``rate_hz`` stream above its
    limit (rest before and after, as libfranka sees a motion start and end).
    ``reference``: the goal's :func:`controller_reference` (or
    :func:`reference_positions`) from ``q_now`` at ``rate_hz``, when the
    caller has it already.
    """
    try:
        t, q, qd, _ = _points(goal)
    except InvalidInputError as exc:
        return f"invalid_goal: {exc}"
    if q.shape[1] != limits.dof:
        return f"invalid_joints: the goal has {q.shape[1]} joints, the arm {limits.dof}"
    q_now = np.asarray(q_now, dtype=float)
    off = np.abs(q[0] - q_now)
    if t[0] == 0.0 and off.max() > start_tolerance:
        j = int(np.argmax(off))
        return (
            f"joint_position_motion_generator_start_pose_invalid: the first point is "
            f"{off[j]:.3f} rad from joint {j + 1}'s position (tolerance {start_tolerance} rad)"
        )
    ref = reference if reference is not None else reference_positions(goal, rate_hz, q_now)
    qs = np.asarray(ref[1], dtype=float)
    # joint-major (dof, m + 4): each joint's stream contiguous, at rest before and after
    stream = np.empty((qs.shape[1], len(qs) + 4))
    stream[:, 2:-2] = qs.T
    stream[:, :2], stream[:, -2:] = qs[0][:, None], qs[-1][:, None]
    inner = stream[:, 2:-2]
    lo, hi = inner.min(axis=1) - limits.lower, limits.upper - inner.max(axis=1)
    margin = np.minimum(lo, hi)
    if margin.min() < 0:
        j = int(np.argmin(margin))
        return (
            f"joint_motion_generator_position_limits_violation: joint {j + 1} leaves "
            f"[{limits.lower[j]:.4f}, {limits.upper[j]:.4f}] rad by {-margin[j]:.4f} rad"
        )
    dt = 1.0 / rate_hz
    v = np.diff(stream, axis=1) / dt
    a = np.diff(v, axis=1) / dt
    jerk = np.diff(a, axis=1) / dt
    for name, x, lim, unit in (
        ("velocity_limits_violation", v, limits.velocity, "rad/s"),
        ("velocity_discontinuity", a, limits.acceleration, "rad/s^2"),
        ("acceleration_discontinuity", jerk, limits.jerk, "rad/s^3"),
    ):
        peak = np.abs(x).max(axis=1)
        ratio = peak / lim
        if ratio.max() > 1.0:
            j = int(np.argmax(ratio))
            what = {"rad/s": "velocity", "rad/s^2": "acceleration", "rad/s^3": "jerk"}[unit]
            return (
                f"joint_motion_generator_{name}: joint {j + 1}'s {what} reaches "
                f"{peak[j]:.4g} {unit}, its limit is {lim[j]:.4g} {unit} "
                f"({limits.name!r} limits)"
            )
    return None


def min_jerk_goal(
    joint_names: tuple[str, ...],
    q_from: np.ndarray,
    q_to: np.ndarray,
    duration: float,
    start: float,
    n: int = 51,
) -> TrajectoryGoal:
    """A rest-to-rest joint move along the min-jerk profile (the look-out moves), ``n`` points."""
    q0, q1 = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    if not duration > 0:
        raise InvalidInputError(f"duration: must be > 0, got {duration!r}")
    t = np.linspace(0.0, duration, n)
    s = t / duration
    dq = q1 - q0
    p = min_jerk(s)
    dp = 30 * s**2 * (1 - s) ** 2 / duration
    ddp = 60 * s * (1 - s) * (1 - 2 * s) / duration**2
    return TrajectoryGoal(
        tuple(joint_names),
        t,
        q0 + p[:, None] * dq,
        dp[:, None] * dq,
        ddp[:, None] * dq,
        float(start),
    )
