"""Timed joint trajectories: what TS-RIL plans and what an executor runs (spec §4.7–4.8).

A :class:`JointTrajectory` holds the planned waypoints and their times; its
joint curve (:class:`gdil.plan.timing.JointCurve`, quintic rest to rest by
default) is the reference the MuJoCo executor tracks and the stream
:meth:`JointTrajectory.to_csv` exports, so simulation and export agree.
:meth:`JointTrajectory.check` measures it against a :class:`gdil.RobotLimits`
at 1 kHz; :func:`path_length` and :func:`reversals_per_100` measure how
smooth the waypoint path is.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import InvalidInputError
from ..robot.limits import RobotLimits
from .timing import JointCurve, peak_ratios

#: Joint steps below this (rad) are "standing still" for :func:`reversals_per_100`.
REVERSAL_DEADBAND = 1e-3


def rate_grid_steps(duration: float, rate_hz: float) -> int:
    """Steps of 1/``rate_hz`` that cover ``duration`` (s): the last sample of a
    stream at that rate is at or after the end (a step shorter than 1/rate by
    less than a nanosecond's rounding counts as a whole one)."""
    return int(np.ceil(float(duration) * float(rate_hz) - 1e-6))


def path_length(q: np.ndarray) -> float:
    """Σ‖Δq‖ over consecutive waypoints (rad) of ``q`` (n, dof)."""
    q = np.asarray(q, dtype=float)
    return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()) if len(q) > 1 else 0.0


def reversals_per_100(q: np.ndarray, deadband: float = REVERSAL_DEADBAND) -> float:
    """Joint direction reversals per 100 waypoint steps of ``q`` (n, dof).

    A reversal is a sign change of one joint's step Δq between two steps
    larger than ``deadband`` (rad), summed over the joints.
    """
    dq = np.diff(np.asarray(q, dtype=float), axis=0)
    if len(dq) == 0:
        return 0.0
    n = 0
    for j in range(dq.shape[1]):
        s = np.sign(dq[np.abs(dq[:, j]) > deadband, j])
        n += int(np.count_nonzero(s[1:] != s[:-1]))
    return 100.0 * n / len(dq)


@dataclass(frozen=True)
class LimitReport:
    """How a trajectory's 1 kHz samples compare with a :class:`gdil.RobotLimits`.

    Attributes:
        velocity, acceleration, jerk: arrays, shape (dof,): peak |q̇|, |q̈|,
            |q⃛| over the samples divided by the limit (≤ 1 = within).
        position_margin: array, shape (dof,): smallest distance of q to its
            position limits (rad; negative = outside).
        limits: the name of the limit profile.
        rate_hz: sampling rate of the check.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    position_margin: np.ndarray
    limits: str
    rate_hz: float

    @property
    def peak_velocity(self) -> float:
        return float(self.velocity.max())

    @property
    def peak_acceleration(self) -> float:
        return float(self.acceleration.max())

    @property
    def peak_jerk(self) -> float:
        return float(self.jerk.max())

    @property
    def within_dynamics(self) -> bool:
        """Within every velocity, acceleration and jerk limit."""
        return bool(max(self.peak_velocity, self.peak_acceleration, self.peak_jerk) <= 1.0)

    @property
    def ok(self) -> bool:
        """Within every velocity, acceleration, jerk and position limit."""
        return self.within_dynamics and bool(self.position_margin.min() >= 0.0)

    def __str__(self) -> str:
        return (
            f"LimitReport({self.limits!r} at {self.rate_hz:g} Hz: peak v {self.peak_velocity:.2f}, "
            f"a {self.peak_acceleration:.2f}, j {self.peak_jerk:.2f} of the limits, "
            f"position margin {self.position_margin.min():.3f} rad, ok={self.ok})"
        )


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
        qd: array, shape (n, dof): joint velocities at the waypoints (the
            joint curve's, zero at the rests; :meth:`points` adds the
            accelerations).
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
        rests: waypoint indices where the arm stops (start, gripper actions,
            end); the joint curve is at rest there.
        curve: the joint curve through the waypoints, ``"quintic"`` or
            ``"cubic"`` (:mod:`gdil.plan.timing`).
        planning_s: wall time (s) spent making it, by phase of
            :data:`gdil.plan.phases.PHASES` (TS-RIL's ``"tsril"`` and
            ``"time_scaling"``); empty for a trajectory not planned here.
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
    rests: tuple[int, ...] = ()
    curve: Literal["quintic", "cubic"] = "quintic"
    planning_s: dict[str, float] = field(default_factory=dict, compare=False, repr=False)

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

    @property
    def path_length(self) -> float:
        """Joint path length Σ‖Δq‖ over the waypoints (rad)."""
        return path_length(self.q)

    @property
    def reversals_per_100(self) -> float:
        """Joint direction reversals per 100 waypoints (:func:`reversals_per_100`)."""
        return reversals_per_100(self.q)

    def measures(self, limits: RobotLimits, rate_hz: float = 1000.0) -> dict[str, float]:
        """The per-pick motion measures of the bench report: peak velocity,
        acceleration and jerk ratios (:meth:`check`), ``within_limits``
        (1.0 when within the velocity, acceleration and jerk limits, else
        0.0), the ``position_margin`` (rad, negative = the curve leaves the
        position limits), joint ``path_length`` (rad) and ``reversals`` per
        100 waypoints."""
        r = self.check(limits, rate_hz)
        return {
            "peak_velocity": r.peak_velocity,
            "peak_acceleration": r.peak_acceleration,
            "peak_jerk": r.peak_jerk,
            "within_limits": float(r.within_dynamics),
            "position_margin": float(r.position_margin.min()),
            "path_length": self.path_length,
            "reversals": self.reversals_per_100,
        }

    @cached_property
    def joint_curve(self) -> JointCurve:
        """The joint curve through every waypoint, at rest at :attr:`rests`
        (built once; make a new trajectory rather than editing ``q``)."""
        return JointCurve(self.times, self.q, self.rests, self.curve)

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The joint curve's state at every waypoint: what a controller's trajectory
        message carries (``trajectory_msgs/JointTrajectoryPoint``: positions,
        velocities, accelerations at ``time_from_start``).

        Returns:
            (t (n,), q (n, dof), qd (n, dof), qdd (n, dof)): the waypoint
            times (s, from ``times[0]``), the waypoints, and the curve's
            velocities and accelerations there (zero at the rests of the
            quintic curve).
        """
        _, qd, qdd = self.joint_curve.evaluate(self.times, order=2)
        return self.times - self.times[0], self.q.copy(), qd, qdd

    def sample(
        self, rate_hz: float = 1000.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The reference the executor tracks, sampled every 1/``rate_hz`` s.

        Returns:
            (t (m,), q (m, dof), qd (m, dof), qdd (m, dof)): ``t`` is the
            rate's grid from ``times[0]`` on, every step exactly 1/``rate_hz``
            (a 1 kHz stream has no shorter last step): it ends at the first
            grid time at or after ``times[-1]``, where the arm is at rest at
            the last waypoint. q passes through every waypoint (the spline
            interpolates them).
        """
        t = self._grid(rate_hz)
        q, qd, qdd = self.joint_curve.evaluate(t, order=2)
        return t, q, qd, qdd

    def _grid(self, rate_hz: float) -> np.ndarray:
        r = float(rate_hz)
        if not (np.isfinite(r) and r > 0):
            raise InvalidInputError(f"rate_hz: must be finite and > 0, got {rate_hz!r}")
        t0, t1 = float(self.times[0]), float(self.times[-1])
        t = t0 + np.arange(rate_grid_steps(t1 - t0, r) + 1) / r
        t[-1] = max(t[-1], t1)  # (a duration a rounding error off the grid)
        return t

    def check(self, limits: RobotLimits, rate_hz: float = 1000.0) -> LimitReport:
        """Compare the joint curve with ``limits`` at ``rate_hz``.

        Velocity, acceleration and jerk are the curve's derivatives at the
        samples (the jerk includes any acceleration step at a rest, which the
        third difference of a ``rate_hz`` position stream sees as
        ``½|Δq̈|·rate_hz``; the quintic curve has none); the position margin is the
        smallest distance to the position limits.
        """
        if not isinstance(limits, RobotLimits):
            raise InvalidInputError(
                "limits: must be a gdil.RobotLimits (e.g. robot.limits), "
                f"got {type(limits).__name__}"
            )
        if limits.dof != self.q.shape[1]:
            raise InvalidInputError(
                f"limits: has {limits.dof} joints, the trajectory {self.q.shape[1]}"
            )
        t = self._grid(rate_hz)
        q, qd, qdd, qddd = self.joint_curve.evaluate(t, order=3)
        # Steps of q̈ at the rests (0 on either side of a quintic piece); the
        # stream's last sample may lie past the end, at rest.
        ends = self.joint_curve.evaluate(self.times[[0, -1]], order=2)[2]
        jumps = [np.abs(ends[0]), np.abs(ends[1])]
        for i in self.joint_curve.rests[1:-1]:
            k = int(np.searchsorted(t, self.times[i]))
            lo, hi = max(k - 1, 0), min(k + 1, len(t) - 1)
            jumps.append(np.abs(qdd[hi] - qdd[lo]))
        # A step Δq̈ shows in the stream's third difference as ½|Δq̈|·rate.
        qddd = np.vstack([qddd, 0.5 * np.stack(jumps) * float(rate_hz)])
        rv, ra, rj = peak_ratios(qd, qdd, qddd, limits)
        margin = np.minimum(q.min(axis=0) - limits.lower, limits.upper - q.max(axis=0))
        return LimitReport(rv, ra, rj, margin, limits.name, float(rate_hz))

    def to_csv(self, path: str | os.PathLike, rate_hz: float = 1000.0) -> Path:
        """Write the joint curve as a joint-position stream (libfranka's
        ``JointPositions`` at ``rate_hz``): a header ``t,q1..qN``, one row per
        sample, t from 0. Written to a temporary file and renamed, so a
        failure never leaves a partial file. Returns the path.

        Raises:
            InvalidInputError: the directory does not exist or ``path`` is a directory.
        """
        path = Path(path)
        if path.is_dir():
            raise InvalidInputError(f"path: {path} is a directory; give a file name")
        if not path.parent.is_dir():
            raise InvalidInputError(f"path: directory {path.parent} does not exist")
        t, q, _, _ = self.sample(rate_hz)
        data = np.column_stack([t - t[0], q])
        header = ",".join(["t", *(f"q{j + 1}" for j in range(q.shape[1]))])
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                np.savetxt(f, data, delimiter=",", header=header, comments="", fmt="%.9g")
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def reference(
        self, start: int, stop: int, rate_hz: float, q_start: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The joint curve from waypoint ``start`` to ``stop`` (both rests),
        sampled at ``rate_hz`` with t from 0: what an executor tracks between
        two gripper actions. ``q_start`` replaces waypoint ``start`` (the arm
        stopped elsewhere, e.g. by a guarded place); the piece is then rebuilt
        through the moved waypoint with the same times.
        """
        t_w = self.times[start : stop + 1] - self.times[start]
        curve = self.joint_curve
        if q_start is not None:
            q = self.q[start : stop + 1].copy()
            q[0] = q_start
            rests = [i - start for i in curve.rests if start < i < stop]
            curve = JointCurve(t_w, q, rests, self.curve)
            offset = 0.0
        else:
            offset = float(self.times[start])
        n = int(np.floor(t_w[-1] * rate_hz + 1e-9))
        t = np.arange(n + 1) / float(rate_hz)
        if t[-1] < t_w[-1] - 1e-12:
            t = np.append(t, t_w[-1])
        q, qd, qdd = curve.evaluate(t + offset, order=2)
        return t, q, qd, qdd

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


__all__ = [
    "REVERSAL_DEADBAND",
    "GripperEvent",
    "JointTrajectory",
    "LimitReport",
    "path_length",
    "rate_grid_steps",
    "reversals_per_100",
]
