"""Kinesthetic-teaching recordings: joint states and gripper width over time (issue 17).

A :class:`Recording` is what a person leaves behind after guiding the arm through a
task: time stamps (n,), arm joint angles (n, dof), the gripper width (n,) and, where the
recording has the tool frame, TCP poses (n, 4, 4). Where it has not, the TCP comes from
the robot model's forward kinematics (Eq. 51, :meth:`gdil.Robot.fk`).

Readers
-------
:func:`read_recording` dispatches on the file: a ROS 1 ``.bag``, a ROS 2 bag (a
directory with ``metadata.yaml``, or its ``.db3`` / ``.mcap`` file) or a ``.csv``.

* Bags (read with :mod:`gdil.bags`, on ``rosbags``: no ROS install):
  ``sensor_msgs/JointState`` for the arm (default topic ``/joint_states``, else the one
  JointState topic carrying the arm's joints), and the gripper from the finger joints,
  found in the arm's messages or on another JointState topic (``franka_ros``:
  ``/franka_gripper/joint_states``); the width is the sum of the two finger joints. A
  width topic (``std_msgs/Float64`` or ``Float32``, ``data`` in metres) is used when named
  with ``gripper_topic`` or when its name contains ``width``. Times are the messages'
  header stamps (the bag's receive time where a stamp is zero). When ``/tf`` holds the
  tool frame (``tool_frame``, default ``panda_hand_tcp``) and it reaches ``base_frame``
  (``panda_link0``) through ``/tf`` and ``/tf_static``, the TCP poses come from tf,
  interpolated at the joint-state stamps (:class:`gdil.bags.TfTree`).
* CSV: a header line and one row per sample: a time column (``t``, ``time`` or
  ``stamp``, seconds), the arm's joint angles (rad; ``dof`` columns, in chain order) and
  a width column (``gripper_width``, ``width`` or ``gripper``, metres)::

      t,panda_joint1,panda_joint2,...,panda_joint7,gripper_width
      0.00,0.0,-0.12,0.0,-1.48,0.0,1.36,0.79,0.08

Readers only read; the checks a teaching recording needs (monotonic time, no gaps,
gripper events) are made when it is segmented (:mod:`gdil.learn.segmentation`), so that
a bad recording is refused with its reason and the others are still used.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bags import Bag, BagError, TfTree, open_bag
from ..bags.tf import TF_MESSAGE
from ..errors import InvalidInputError, ShapeError

__all__ = [
    "PANDA_ARM_JOINTS",
    "PANDA_FINGER_JOINTS",
    "Recording",
    "RecordingReadError",
    "read_bag",
    "read_csv",
    "read_recording",
]

PANDA_ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")

_TIME_COLS = ("t", "time", "stamp")
_WIDTH_COLS = ("gripper_width", "width", "gripper")


class RecordingReadError(InvalidInputError):
    """A recording file cannot be read (missing topic, unknown columns, bad cells)."""


@dataclass(frozen=True, eq=False)
class Recording:
    """One teaching recording.

    Attributes:
        t: array, shape (n,): seconds from the first sample (not checked here: the
            segmentation refuses non-monotonic or gappy time with the reason).
        q: array, shape (n, dof): arm joint angles (rad).
        gripper_width: array, shape (n,): jaw opening (m).
        tcp: array, shape (n, 4, 4), optional: TCP poses in the base frame (from tf).
        name: label, by default the file's stem (it names the written demonstrations).
        source: where it was read from ("" for recordings made in Python).
        tcp_source: ``"tf"`` when ``tcp`` came from the recording, else ``"fk"``.
    """

    t: np.ndarray
    q: np.ndarray
    gripper_width: np.ndarray
    tcp: np.ndarray | None = None
    name: str = ""
    source: str = ""
    tcp_source: str = field(default="fk")

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        q = np.asarray(self.q, dtype=np.float64)
        w = np.asarray(self.gripper_width, dtype=np.float64)
        if t.ndim != 1:
            raise ShapeError(f"t must be 1-D (n,), got shape {t.shape}")
        if q.ndim != 2 or len(q) != len(t):
            raise ShapeError(f"q must have shape ({len(t)}, dof), got {q.shape}")
        if w.shape != t.shape:
            raise ShapeError(f"gripper_width must have shape ({len(t)},), got {w.shape}")
        for nm, a in (("t", t), ("q", q), ("gripper_width", w)):
            if a.size and not np.isfinite(a).all():
                raise InvalidInputError(f"{nm}: contains NaN or inf; drop those samples")
        if self.tcp is not None:
            T = np.asarray(self.tcp, dtype=np.float64)
            if T.shape != (len(t), 4, 4):
                raise ShapeError(f"tcp must have shape ({len(t)}, 4, 4), got {T.shape}")
            object.__setattr__(self, "tcp", T)
            object.__setattr__(self, "tcp_source", "tf")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "gripper_width", w)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def tcp_poses(self, robot: Any) -> np.ndarray:
        """TCP poses (n, 4, 4): from the recording's tf, else ``robot.fk(q)`` (Eq. 51)."""
        if self.tcp is not None:
            return self.tcp
        if self.q.shape[1] != int(robot.dof):
            raise ShapeError(
                f"recording {self.name!r}: q has {self.q.shape[1]} joints but the robot "
                f"model has {robot.dof}"
            )
        return np.asarray(robot.fk(self.q)).reshape(len(self.t), 4, 4)

    def __repr__(self) -> str:
        return (
            f"<Recording {self.name!r}: {len(self)} samples over {self.duration:.2f} s, "
            f"TCP from {self.tcp_source}>"
        )


# ---------------------------------------------------------------------- CSV


def read_csv(path: str | Path, *, dof: int = 7, name: str | None = None) -> Recording:
    """Read a CSV recording (see the module docs): time, ``dof`` joint angles, width."""
    p = Path(path)
    with p.open("r", newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if not rows:
        raise RecordingReadError(f"{p}: empty file; a recording needs a header line")
    header = [c.strip().lower() for c in rows[0]]
    t_col = next((header.index(c) for c in _TIME_COLS if c in header), None)
    w_col = next((header.index(c) for c in _WIDTH_COLS if c in header), None)
    if t_col is None or w_col is None:
        raise RecordingReadError(
            f"{p}: the header must name a time column ({'/'.join(_TIME_COLS)}) and a "
            f"gripper width column ({'/'.join(_WIDTH_COLS)}); got {rows[0]}"
        )
    joint_cols = [i for i in range(len(header)) if i not in (t_col, w_col)]
    if len(joint_cols) != dof:
        raise RecordingReadError(
            f"{p}: expected {dof} joint-angle columns besides time and width, got "
            f"{len(joint_cols)} ({[rows[0][i] for i in joint_cols]})"
        )
    data = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise RecordingReadError(
                f"{p}: line {r + 2} has {len(row)} field(s), the header has {len(header)}"
            )
        try:
            data[r] = [float(c) for c in row]
        except ValueError as exc:
            raise RecordingReadError(f"{p}: line {r + 2}: non-numeric value ({exc})") from None
    t = data[:, t_col]
    return Recording(
        t - t[0] if len(t) else t,
        data[:, joint_cols],
        data[:, w_col],
        name=p.stem if name is None else name,
        source=str(p),
    )


# --------------------------------------------------------------------- bags

JOINT_STATE = "sensor_msgs/msg/JointState"
WIDTH_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float32")


def read_bag(
    path: str | Path,
    *,
    joint_topic: str | None = None,
    gripper_topic: str | None = None,
    arm_joints: Sequence[str] = PANDA_ARM_JOINTS,
    finger_joints: Sequence[str] = PANDA_FINGER_JOINTS,
    tool_frame: str | None = "panda_hand_tcp",
    base_frame: str = "panda_link0",
    name: str | None = None,
) -> Recording:
    """Read a teaching recording from a ROS 1 or ROS 2 bag (see the module docs).

    Args:
        path: a ROS 1 ``.bag`` file, or a ROS 2 bag directory (or its ``.db3`` / ``.mcap``).
        joint_topic: the arm's ``sensor_msgs/JointState`` topic (default:
            ``/joint_states`` or the one JointState topic with the arm's joints).
        gripper_topic: where the gripper is: a JointState topic with the finger joints
            or a ``std_msgs/Float64``/``Float32`` width topic (default: the finger
            joints wherever they are published).
        arm_joints, finger_joints: joint names of the arm (chain order) and the fingers.
        tool_frame: the TCP frame to take from ``/tf`` when present (None: always FK).
        base_frame: the robot's base frame in tf.
        name: the recording's label (default the file's stem).

    Raises:
        RecordingReadError: not a bag (or a damaged one), no arm joint states, no
            gripper data; the message lists the bag's topics.
    """
    p = Path(path)
    try:
        with open_bag(p) as bag:
            return _read_bag(
                bag,
                p,
                joint_topic,
                gripper_topic,
                list(arm_joints),
                list(finger_joints),
                tool_frame,
                base_frame,
                name,
            )
    except RecordingReadError:
        raise
    except BagError as exc:  # the shared reader's one-line reason
        raise RecordingReadError(str(exc)) from None


def _listing(bag: Bag) -> str:
    return ", ".join(f"{t.name} ({t.msgtype})" for t in bag.topics.values()) or "none"


def _read_bag(
    bag: Bag,
    p: Path,
    joint_topic: str | None,
    gripper_topic: str | None,
    arm: list[str],
    fingers: list[str],
    tool_frame: str | None,
    base_frame: str,
    name: str | None,
) -> Recording:
    js_topics = [t.name for t in bag.topics_of_type(JOINT_STATE)]
    if joint_topic is None:
        cand = [t for t in js_topics if t == "/joint_states"] or js_topics
    else:
        cand = [t for t in js_topics if t == joint_topic]
    if not cand:
        raise RecordingReadError(
            f"{p}: no sensor_msgs/JointState topic "
            f"{'' if joint_topic is None else repr(joint_topic) + ' '}for the arm; "
            f"the bag has: {_listing(bag)} (pass joint_topic=)"
        )
    arm_topic = cand[0]
    width_topics: list[str] = []
    if gripper_topic is None:  # a width topic is found by its name
        width_topics = [t.name for t in bag.topics_of_type(WIDTH_TYPES) if "width" in t.name][:1]
    elif gripper_topic not in bag.topics:
        raise RecordingReadError(
            f"{p}: no gripper topic {gripper_topic!r}; the bag has: {_listing(bag)}"
        )
    elif gripper_topic not in js_topics:
        width_topics = [gripper_topic]
    tf_topics = [t.name for t in bag.topics_of_type(TF_MESSAGE) if t.name in ("/tf", "/tf_static")]
    wanted = set(js_topics) | set(width_topics) | (set(tf_topics) if tool_frame else set())
    arm_t, arm_q, fj_t, fj_w, wd_t, wd_w = [], [], [], [], [], []
    tf = TfTree()
    for m in bag.messages(wanted):
        if m.topic in tf_topics:
            tf.add(m, m.topic == "/tf_static")
        elif m.topic in width_topics:
            if not hasattr(m.msg, "data") or m.msgtype not in WIDTH_TYPES:
                raise RecordingReadError(
                    f"{p}: gripper topic {m.topic!r} is {m.msgtype}; use a JointState "
                    "with the finger joints or a std_msgs/Float64 width"
                )
            wd_t.append(m.stamp)
            wd_w.append(float(m.msg.data))
        else:
            names = [str(n) for n in m.msg.name]
            pos = np.asarray(m.msg.position, dtype=np.float64)
            if m.topic == arm_topic and all(j in names for j in arm):
                arm_t.append(m.stamp)
                arm_q.append([pos[names.index(j)] for j in arm])
            if (gripper_topic is None or m.topic == gripper_topic) and all(
                j in names for j in fingers
            ):
                fj_t.append(m.stamp)
                fj_w.append(sum(pos[names.index(j)] for j in fingers))
    if not arm_t:
        raise RecordingReadError(
            f"{p}: topic {arm_topic!r} has no message with all the arm joints {arm} "
            "(pass arm_joints= with your robot's joint names)"
        )
    if wd_t:
        g_t, g_w = wd_t, wd_w
    elif fj_t:
        g_t, g_w = fj_t, fj_w
    else:
        raise RecordingReadError(
            f"{p}: no gripper data: no JointState with the finger joints {fingers} and no "
            f"width topic; the bag has: {', '.join(sorted(js_topics))} "
            "JointState topics (pass gripper_topic= or finger_joints=)"
        )
    # Stamps are kept in recording order: a bag whose stamps run backwards is refused
    # by the segmentation with the reason, not silently sorted here.
    t_ns = np.asarray(arm_t, dtype=np.int64)
    t = (t_ns - t_ns[0]) * 1e-9
    go = np.argsort(np.asarray(g_t, dtype=np.int64), kind="stable")
    g_x = (np.asarray(g_t, dtype=np.int64)[go] - t_ns[0]) * 1e-9
    width = np.interp(t, g_x, np.asarray(g_w)[go])
    tcp = None
    if tool_frame is not None and tool_frame.lstrip("/") in tf.frames:
        tcp = tf.poses(base_frame.lstrip("/"), tool_frame.lstrip("/"), t_ns)
    return Recording(
        t, np.asarray(arm_q), width, tcp, name=p.stem if name is None else name, source=str(p)
    )


def read_recording(path: str | Path, **kwargs: Any) -> Recording:
    """Read a recording: ``.csv`` with :func:`read_csv`, a bag with :func:`read_bag`."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"recording: no such file or directory: {p}")
    if p.suffix.lower() == ".csv":
        return read_csv(p, **{k: v for k, v in kwargs.items() if k in ("dof", "name")})
    if p.is_dir() or p.suffix.lower() in (".bag", ".db3", ".mcap"):
        return read_bag(p, **kwargs)
    raise RecordingReadError(
        f"recording: {p} is neither a .csv nor a ROS bag (.bag, a ROS 2 bag directory, .db3, .mcap)"
    )
