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
* ``"csv"``: joint positions sampled at 1 kHz (libfranka's control rate) by the
  cubic Hermite interpolation of the waypoints the simulator tracks: columns
  ``t`` then one per joint, one header line of names. The samples respect the
  Panda's joint velocity, acceleration and jerk limits that libfranka enforces:
  where the plan's own timing exceeds them the CSV plays it uniformly slower
  (:func:`limit_time_scale`; the bags and the JSON keep the plan's timing).

The JointTrajectory message's ``joint_names`` are the robot model's; each
point carries positions, velocities and ``time_from_start`` (ns). Header
stamp 0 means "start on receipt". Every file is written to a temporary path and
renamed, so a failure leaves nothing half-written. :func:`read_trajectory`
reads all four back.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import InvalidInputError
from ..robot.franka import panda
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
    """

    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    joint_names: list[str]
    gripper_events: list[dict[str, Any]] = field(default_factory=list)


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


def _arrays(traj: Any, joint_names: Sequence[str] | None) -> tuple[np.ndarray, ...]:
    t = np.asarray(traj.times, dtype=float)
    q = np.asarray(traj.q, dtype=float)
    qd = np.asarray(getattr(traj, "qd", np.zeros_like(q)), dtype=float)
    if t.ndim != 1 or q.shape[0] != t.shape[0] or qd.shape != q.shape or len(t) < 1:
        raise InvalidInputError(
            f"traj: times {t.shape}, q {q.shape} and qd {qd.shape} do not describe one trajectory"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise InvalidInputError("traj: times, q and qd must be finite")
    if np.any(np.diff(t) <= 0):
        raise InvalidInputError("traj: times must be strictly increasing")
    if joint_names is None or len(joint_names) != q.shape[1]:
        raise InvalidInputError(
            f"joint_names: need {q.shape[1]} names (the robot model's), got "
            f"{None if joint_names is None else list(joint_names)}"
        )
    return t, q, qd


#: The Panda's joint-space limits that libfranka enforces on commanded positions
#: (Franka's robot and interface specifications; libfranka ``rate_limiting.h``):
#: velocity (rad/s), acceleration (rad/s²), jerk (rad/s³).
PANDA_LIMITS = (
    np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
    np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]),
    np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]),
)


def sample_trajectory(
    traj: Any, rate: float = FRANKA_RATE, time_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Positions at ``rate`` Hz from 0 to the end: times (m,) and q (m, dof).

    The cubic Hermite interpolation of the waypoints (q, qd) that the MuJoCo
    executor tracks (:mod:`gdil.scene.execution`), so a controller that
    streams these positions follows the trajectory that was simulated.
    ``time_scale`` ≥ 1 plays it that many times slower (times × s, qd / s).
    """
    if not (np.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"rate: must be positive Hz, got {rate!r}")
    if not (np.isfinite(time_scale) and time_scale > 0):
        raise InvalidInputError(f"time_scale: must be positive, got {time_scale!r}")
    t = (np.asarray(traj.times, dtype=float) - float(traj.times[0])) * time_scale
    n = int(np.floor(t[-1] * rate + 1e-9)) + 1
    ts = np.arange(n) / rate
    Q = np.asarray(traj.q, float)
    if len(t) < 2:
        return ts, np.repeat(Q[:1], n, axis=0)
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
        limits: CSV only: (velocity, acceleration, jerk) limits per joint the
            samples must respect (default the Panda's, as libfranka enforces
            them): the trajectory is slowed down uniformly by
            :func:`limit_time_scale` when needed. None: write the plan's timing.
        time_scale: CSV only: this slow-down instead of the one ``limits`` need.
        frame_id: header frame of the message (the base frame of the plan).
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
    t, q, qd = _arrays(traj, names)
    if p.exists() and not overwrite:
        raise InvalidInputError(f"path: {p} exists; pass overwrite=True to replace it")
    if fmt in ("ros1", "ros2"):
        if fmt == "ros2" and p.suffix == ".mcap":
            p = p.with_suffix("")
        _write_bag(p, 1 if fmt == "ros1" else 2, storage, topic, names, t, q, qd, frame_id)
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


def _write_bag(p, ros, storage, topic, names, t, q, qd, frame_id) -> None:
    with BagWriter(p, ros=ros, storage=storage, overwrite=True) as w:
        ty = w.types
        Point = ty["trajectory_msgs/msg/JointTrajectoryPoint"]
        empty = np.zeros(0)
        points = [
            Point(
                positions=q[i].copy(),
                velocities=qd[i].copy(),
                accelerations=empty,
                effort=empty,
                time_from_start=w.duration(round((t[i] - t[0]) * 1e9)),
            )
            for i in range(len(t))
        ]
        msg = ty[JOINT_TRAJECTORY](header=w.header(0, frame_id), joint_names=names, points=points)
        w.write(topic, 0, msg)


def read_trajectory(path: str | Path, format: Format | None = None, *, topic: str | None = None):
    """Read a trajectory written by :func:`write_trajectory` (any format) as a TrajectoryFile.

    For bags, ``topic`` defaults to the only JointTrajectory topic.
    """
    p = Path(path)
    fmt = _format_of(p, format)
    if fmt == "json":
        doc = json.loads(p.read_text())
        return TrajectoryFile(
            np.asarray(doc["times"], float),
            np.asarray(doc["positions"], float),
            np.asarray(doc["velocities"], float),
            list(doc["joint_names"]),
            list(doc.get("gripper_events", [])),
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
    return TrajectoryFile(
        times,
        np.array([x.positions for x in pts], float),
        np.array([x.velocities for x in pts], float),
        list(msg.joint_names),
    )
