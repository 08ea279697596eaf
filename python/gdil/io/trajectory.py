"""Planned joint trajectories out: ROS 2 / ROS 1 bags, JSON, a 1 kHz CSV for libfranka.

:func:`write_trajectory` writes a :class:`gdil.tsril.JointTrajectory` (the
TS-RIL plan: waypoint times, positions, velocities, gripper events) as

* ``"ros2"``: a ROS 2 bag (MCAP by default, or sqlite3) with one
  ``trajectory_msgs/msg/JointTrajectory`` on ``topic``, the message a
  ``joint_trajectory_controller`` (ros2_control) executes;
* ``"ros1"``: the same in a ROS 1 ``.bag`` (franka_ros'
  ``position_joint_trajectory_controller``);
* ``"json"``: every waypoint (``t``, ``q``, ``qd``), the joint names, the
  segments and the gripper events (time, open/close, width);
* ``"csv"``: joint positions sampled at 1 kHz (libfranka's control rate) on the
  planned joint curve the simulator tracks (:meth:`JointTrajectory.sample`): columns
  ``t`` then one per joint, one header line of names. The samples respect the
  Panda's joint velocity, acceleration and jerk limits that libfranka enforces:
  where the plan's own timing exceeds them the CSV plays it uniformly slower
  (:func:`limit_time_scale`; the bags and the JSON keep the plan's timing).

The JointTrajectory message's ``joint_names`` are the robot model's; each
point carries the planned joint curve's positions, velocities and
accelerations at the waypoint (:meth:`gdil.plan.JointTrajectory.points`) and
``time_from_start`` (ns), as a controller takes them. The header stamp and the
bag time are real: the write time, or the ``stamp`` given (the planned start).
Every file is written to a temporary path and renamed, so a failure leaves
nothing half-written. :func:`read_trajectory` reads all four back.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import InvalidInputError
from ..plan.trajectory import rate_grid_steps
from ..robot.franka import PANDA_ACCELERATION, PANDA_JERK, PANDA_VELOCITY, panda
from ..robot.limits import RobotLimits
from ..sim.execution import _hermite
from .bag import BagError, BagWriter, open_bag

__all__ = [
    "FORMATS",
    "TrajectoryFile",
    "read_trajectory",
    "limit_time_scale",
    "sample_trajectory",
    "write_trajectory",
]

FORMATS = ("ros2", "ros1", "json", "csv")
Format = Literal["ros2", "ros1", "json", "csv"]
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
#: Default topic of the written JointTrajectory.
DEFAULT_TOPIC = "/joint_trajectory"
#: libfranka's control rate (Hz).
FRANKA_RATE = 1000.0


@dataclass
class TrajectoryFile:
    """A trajectory read back by :func:`read_trajectory`.

    Attributes:
        times: array, shape (n,): seconds from the start.
        q, qd: arrays, shape (n, dof): positions and velocities (qd is None for CSV).
        joint_names: list of dof names.
        gripper_events: list of dicts (JSON only).
        qdd: array, shape (n, dof): accelerations, or None (CSV, or written without).
        stamp: the header stamp / start time (s since the epoch), or None (CSV).
    """

    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    joint_names: list[str]
    gripper_events: list[dict[str, Any]] = field(default_factory=list)
    qdd: np.ndarray | None = None
    stamp: float | None = None


def _format_of(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in FORMATS:
            raise InvalidInputError(f"format: must be one of {FORMATS}, got {format!r}")
        return format
    ext = path.suffix.lower()
    inferred = {".bag": "ros1", ".json": "json", ".csv": "csv", ".mcap": "ros2", "": "ros2"}
    if ext not in inferred:
        raise InvalidInputError(
            f"format: cannot tell the format of {path.name!r}; pass format= one of {FORMATS}"
        )
    return inferred[ext]


def _arrays(
    traj: Any, joint_names: Sequence[str] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """(t, q, qd, qdd or None) of every waypoint: a planned trajectory's joint curve
    (:meth:`~gdil.plan.JointTrajectory.points`), else what ``traj`` carries."""
    points = getattr(traj, "points", None)
    if callable(points) and getattr(traj, "joint_curve", None) is not None:
        t, q, qd, qdd = (np.asarray(x, dtype=float) for x in points())
        t = t + float(traj.times[0])
    else:
        t = np.asarray(traj.times, dtype=float)
        q = np.asarray(traj.q, dtype=float)
        qd = getattr(traj, "qd", None)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
        qdd = getattr(traj, "qdd", None)
        qdd = None if qdd is None else np.asarray(qdd, dtype=float)
    if t.ndim != 1 or q.shape[0] != t.shape[0] or qd.shape != q.shape or len(t) < 1:
        raise InvalidInputError(
            f"traj: times {t.shape}, q {q.shape} and qd {qd.shape} do not describe one trajectory"
        )
    if qdd is not None and qdd.shape != q.shape:
        raise InvalidInputError(f"traj: qdd {qdd.shape} does not match q {q.shape}")
    arrays = (t, q, qd) if qdd is None else (t, q, qd, qdd)
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise InvalidInputError("traj: times, q, qd and qdd must be finite")
    if np.any(np.diff(t) <= 0):
        raise InvalidInputError("traj: times must be strictly increasing")
    if joint_names is None or len(joint_names) != q.shape[1]:
        raise InvalidInputError(
            f"joint_names: need {q.shape[1]} names (the robot model's), got "
            f"{None if joint_names is None else list(joint_names)}"
        )
    return t, q, qd, qdd


#: The Panda's joint-space limits that libfranka enforces on commanded positions:
#: velocity (rad/s), acceleration (rad/s²), jerk (rad/s³), the robot model's data
#: (:data:`gdil.robot.franka.PANDA_LIMIT_PROFILES`, Franka's published limits).
PANDA_LIMITS = (PANDA_VELOCITY, PANDA_ACCELERATION, PANDA_JERK)


def sample_trajectory(
    traj: Any, rate: float = FRANKA_RATE, time_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Positions at ``rate`` Hz from 0 to the end: times (m,) and q (m, dof).

    A planned :class:`gdil.plan.JointTrajectory` is sampled on its joint curve
    (the time-parameterised spline the MuJoCo executor tracks, issue 13), so a
    controller that streams these positions follows the trajectory that was
    simulated; waypoints without a curve (read back from a file) are joined by
    a cubic Hermite.
    ``time_scale`` ≥ 1 plays it that many times slower (times × s, qd / s).
    Every step is 1/``rate``: the last sample is the first at or after the end,
    at rest at the last waypoint.
    """
    if not (np.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"rate: must be positive Hz, got {rate!r}")
    if not (np.isfinite(time_scale) and time_scale > 0):
        raise InvalidInputError(f"time_scale: must be positive, got {time_scale!r}")
    t = (np.asarray(traj.times, dtype=float) - float(traj.times[0])) * time_scale
    n = rate_grid_steps(t[-1], rate) + 1
    ts = np.arange(n) / rate
    Q = np.asarray(traj.q, float)
    if len(t) < 2:
        return ts, np.repeat(Q[:1], n, axis=0)
    curve = getattr(traj, "joint_curve", None)
    if curve is not None:  # the planned curve the executor tracks (JointTrajectory.sample)
        return ts, curve.evaluate(float(traj.times[0]) + ts / time_scale, order=0)[0]
    # A trajectory read back from a file has waypoints only: the cubic Hermite
    # through them (the executor's former reference).
    q, _, _, _ = _hermite(t, Q, np.asarray(traj.qd, float) / time_scale, ts)
    return ts, q


def _derivative_ratios(q: np.ndarray, rate: float, limits) -> np.ndarray:
    """max |v|, |a|, |j| of 1/rate finite differences (from and to rest) over the limits."""
    dt = 1.0 / rate
    qq = np.concatenate([q[:1], q[:1], q, q[-1:], q[-1:]])  # at rest before and after
    v = np.diff(qq, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    return np.array(
        [float(np.max(np.abs(x) / lim)) for x, lim in zip((v, a, j), limits, strict=True)]
    )


def limit_time_scale(
    traj: Any, rate: float = FRANKA_RATE, limits: Any = PANDA_LIMITS, margin: float = 0.9
) -> float:
    """The smallest uniform slow-down s ≥ 1 whose ``rate`` Hz samples respect ``limits``.

    The positions streamed to libfranka are differentiated at 1 kHz by the
    robot; velocity, acceleration and jerk above the published limits stop it
    with a reflex. Slowing down by s divides velocities by s, accelerations by
    s² and jerks by s³ (by s² at the Hermite knots, where the acceleration
    jumps), so s is grown until every ratio is within ``margin``.
    """
    if isinstance(limits, RobotLimits):
        limits = (limits.velocity, limits.acceleration, limits.jerk)
    lims = [np.asarray(x, float) for x in limits]
    s = 1.0
    for _ in range(60):
        _, q = sample_trajectory(traj, rate, s)
        r = _derivative_ratios(q, rate, lims) / margin
        if np.all(r <= 1.0):
            return s
        # v ~ 1/s, a ~ 1/s^2, jumps in a give j ~ 1/s^2: grow by the worst need
        s *= max(1.01, r[0], np.sqrt(r[1]), np.sqrt(r[2]))
    raise InvalidInputError("traj: no uniform slow-down brings it within the joint limits")


def _atomic_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_trajectory(
    path: str | Path,
    traj: Any,
    format: Format | None = None,
    *,
    joint_names: Sequence[str] | None = None,
    topic: str = DEFAULT_TOPIC,
    storage: str = "mcap",
    rate: float = FRANKA_RATE,
    limits: Any = PANDA_LIMITS,
    time_scale: float | None = None,
    frame_id: str = "panda_link0",
    stamp: float | None = None,
    overwrite: bool = True,
) -> Path:
    """Write ``traj`` to ``path`` as a ROS 2 / ROS 1 JointTrajectory bag, JSON or 1 kHz CSV.

    Args:
        path: output path; ``format`` defaults from it (``.bag`` ROS 1, a
            directory or ``.mcap`` ROS 2, ``.json``, ``.csv``).
        traj: a :class:`gdil.tsril.JointTrajectory` (``times`` (n,), ``q`` and ``qd`` (n, dof)).
        format: ``"ros2"``, ``"ros1"``, ``"json"`` or ``"csv"``.
        joint_names: the joints' names (default ``traj.joint_names``, else the Panda's).
        topic: the bag topic of the JointTrajectory message.
        storage: ROS 2 storage, ``"mcap"`` or ``"sqlite3"``.
        rate: CSV sample rate (Hz), 1000 for libfranka.
        limits: CSV only: a :class:`gdil.RobotLimits` (``robot.limits``) or
            (velocity, acceleration, jerk) limits per joint the samples must
            respect (default the Panda's, as libfranka enforces them): the
            trajectory is slowed down uniformly by :func:`limit_time_scale`
            when needed. None: write the plan's timing.
        time_scale: CSV only: this slow-down instead of the one ``limits`` need.
        frame_id: header frame of the message (the base frame of the plan).
        stamp: the header stamp and bag time (s since the epoch): when the
            trajectory is to start; default now. JSON records it too.
        overwrite: replace an existing file.

    Returns:
        the written path.
    """
    p = Path(path)
    fmt = _format_of(p, format)
    if joint_names is None:
        joint_names = getattr(traj, "joint_names", None)
    if joint_names is None:
        joint_names = panda().joint_names
    names = [str(n) for n in joint_names]
    t, q, qd, qdd = _arrays(traj, names)
    stamp_ns = time.time_ns() if stamp is None else round(float(stamp) * 1e9)
    if stamp_ns < 0:
        raise InvalidInputError(f"stamp: must be a time since the epoch (s, ≥ 0), got {stamp!r}")
    if p.exists() and not overwrite:
        raise InvalidInputError(f"path: {p} exists; pass overwrite=True to replace it")
    if fmt in ("ros1", "ros2"):
        if fmt == "ros2" and p.suffix == ".mcap":
            p = p.with_suffix("")
        ros = 1 if fmt == "ros1" else 2
        _write_bag(p, ros, storage, topic, names, (t, q, qd, qdd), frame_id, stamp_ns)
    elif fmt == "json":
        events = [
            {
                "time": float(e.time),
                "action": e.action,
                "width": e.width,
                "segment": e.segment,
                "index": int(e.index),
            }
            for e in getattr(traj, "gripper_events", [])
        ]
        segments = {k: [s.start, s.stop] for k, s in getattr(traj, "segments", {}).items()}
        doc = {
            "joint_names": names,
            "frame_id": frame_id,
            "times": t.tolist(),
            "positions": q.tolist(),
            "velocities": qd.tolist(),
            **({} if qdd is None else {"accelerations": qdd.tolist()}),
            "stamp": stamp_ns * 1e-9,
            "segments": segments,
            "gripper_events": events,
        }
        _atomic_text(p, json.dumps(doc, indent=1) + "\n")
    else:
        scale = time_scale
        if scale is None:
            scale = 1.0 if limits is None else limit_time_scale(traj, rate, limits)
        ts, qs = sample_trajectory(traj, rate, scale)
        lines = ["t," + ",".join(names)]
        rows = np.column_stack([ts, qs])
        lines += [",".join(repr(float(x)) for x in row) for row in rows]
        _atomic_text(p, "\n".join(lines) + "\n")
    return p


def _write_bag(p, ros, storage, topic, names, arrays, frame_id, stamp_ns: int) -> None:
    t, q, qd, qdd = arrays
    with BagWriter(p, ros=ros, storage=storage, overwrite=True) as w:
        ty = w.types
        Point = ty["trajectory_msgs/msg/JointTrajectoryPoint"]
        empty = np.zeros(0)
        points = [
            Point(
                positions=q[i].copy(),
                velocities=qd[i].copy(),
                accelerations=empty if qdd is None else qdd[i].copy(),
                effort=empty,
                time_from_start=w.duration(round((t[i] - t[0]) * 1e9)),
            )
            for i in range(len(t))
        ]
        header = w.header(stamp_ns, frame_id)
        w.write(
            topic, stamp_ns, ty[JOINT_TRAJECTORY](header=header, joint_names=names, points=points)
        )


def read_trajectory(path: str | Path, format: Format | None = None, *, topic: str | None = None):
    """Read a trajectory written by :func:`write_trajectory` (any format) as a TrajectoryFile.

    For bags, ``topic`` defaults to the only JointTrajectory topic.
    """
    p = Path(path)
    fmt = _format_of(p, format)
    if fmt == "json":
        doc = json.loads(p.read_text())
        acc = doc.get("accelerations")
        return TrajectoryFile(
            np.asarray(doc["times"], float),
            np.asarray(doc["positions"], float),
            np.asarray(doc["velocities"], float),
            list(doc["joint_names"]),
            list(doc.get("gripper_events", [])),
            None if acc is None else np.asarray(acc, float),
            doc.get("stamp"),
        )
    if fmt == "csv":
        with p.open() as f:
            names = f.readline().strip().split(",")[1:]
        data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        return TrajectoryFile(data[:, 0], data[:, 1:], None, names)
    with open_bag(p) as bag:
        if topic is None:
            cands = bag.topics_of_type(JOINT_TRAJECTORY)
            if len(cands) != 1:
                raise BagError(f"topic: {p} has {len(cands)} JointTrajectory topics; name one")
            topic = cands[0].name
        bag.require(topic, JOINT_TRAJECTORY, option="topic")
        msg = next(iter(bag.messages(topic))).msg
    pts = msg.points
    times = np.array([x.time_from_start.sec + x.time_from_start.nanosec * 1e-9 for x in pts])
    acc = [x.accelerations for x in pts]
    st = msg.header.stamp
    return TrajectoryFile(
        times,
        np.array([x.positions for x in pts], float),
        np.array([x.velocities for x in pts], float),
        list(msg.joint_names),
        qdd=np.array(acc, float) if all(len(a) for a in acc) else None,
        stamp=st.sec + st.nanosec * 1e-9,
    )
