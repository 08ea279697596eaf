"""A stand-in for a person teaching the Panda pick-and-place by hand (issue 17).

:func:`perform` drives gdil's MuJoCo Panda through one pick-and-place motion the way a
person guiding the arm would: straight min-jerk strokes (Flash & Hogan's model of human
reaching) of different speeds, a pause here and there, a hesitation in the approach, a
small overshoot past the drop point corrected by a short stroke back, and sensor noise on
the recorded joints and gripper width. The joint states are sampled at 100 Hz with the
finger joints, exactly as ``franka_ros`` would publish them, and the scripted segment
boundaries are kept as ground truth (:attr:`Take.truth`).

:func:`write_ros1`, :func:`write_ros2` and :func:`write_csv` store a :class:`Take` as a
ROS 1 bag, a ROS 2 bag (sqlite3 or MCAP) or a CSV of time, joint angles and gripper width.
:func:`five_scripts` are the five varied takes of one task that the tests and
``benches/teach_eval.py`` learn from.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from gdil.learn.demos import SEGMENTS
from gdil.sim import Executor, SiteIK, box, build_scene, cartesian_segment, look_pose, top_down

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
#: ROS time of the first sample (any epoch works; the readers use relative time).
EPOCH_NS = 1_700_000_000_000_000_000
RATE_HZ = 100.0


@dataclass(frozen=True)
class Script:
    """What the person does in one take (positions are TCP positions, base frame).

    Attributes:
        grasp: TCP position when the fingers close on the cube.
        place: TCP position when the fingers open over the basket.
        start: ``"look"`` (the loop's look-out pose) or ``"home"``.
        durations: seconds per stroke of each segment.
        pauses: still time after a segment (s), e.g. ``{"approach": 0.6}``.
        hesitation: the approach stops half way for this long (s; 0 = no stop).
        overshoot: the transport ends this far (m) past the above-place point,
            and a 0.4 s stroke comes back.
        pregrasp, lift, above_place, retreat: heights of the vertical strokes (m).
        joint_noise: std of the encoder noise (rad); width_noise: of the width (m).
        seed: noise seed.
    """

    grasp: tuple[float, float, float] = (0.62, 0.12, 0.02)
    place: tuple[float, float, float] = (0.45, -0.46, 0.10)
    start: str = "look"
    durations: Mapping[str, float] = field(
        default_factory=lambda: {
            "approach": 2.0,
            "grasp_descent": 1.0,
            "lift": 1.0,
            "transport": 2.5,
            "place": 1.0,
            "retreat": 1.0,
        }
    )
    pauses: Mapping[str, float] = field(default_factory=dict)
    hesitation: float = 0.0
    overshoot: float = 0.0
    pregrasp: float = 0.10
    lift: float = 0.10
    above_place: float = 0.15
    retreat: float = 0.10
    idle: float = 0.5
    joint_noise: float = 5e-5
    width_noise: float = 2e-4
    seed: int = 0


@dataclass
class Take:
    """One recorded take: 100 Hz samples and the scripted ground truth.

    Attributes:
        t: (n,) seconds from the first sample.
        q: (n, 7) measured arm joints (with noise).
        fingers: (n, 2) finger joints (m); ``width`` (n,) their sum.
        tcp: (n, 4, 4) true TCP poses (no noise), base frame.
        truth: ``{segment: (start, end)}`` scripted stroke times (s).
        events: ``{"close": t, "open": t}`` when the gripper commands were given.
    """

    t: np.ndarray
    q: np.ndarray
    fingers: np.ndarray
    tcp: np.ndarray
    truth: dict[str, tuple[float, float]]
    events: dict[str, float]

    @property
    def width(self) -> np.ndarray:
        return self.fingers.sum(axis=1)

    @property
    def stamps_ns(self) -> np.ndarray:
        return EPOCH_NS + np.round(self.t * 1e9).astype(np.int64)


def perform(script: Script) -> Take:
    """Drive the MuJoCo Panda through ``script`` and record it at 100 Hz."""
    gx, gy, gz = script.grasp
    scene = build_scene([box("cube", (0.04, 0.04, 0.04), x=gx, y=gy)])
    ex = Executor(scene)
    if script.start == "look":
        ex.set_arm(look_pose(scene, q0=ex.arm_q()))
    ik = SiteIK(scene.model, scene.tcp_site, scene.arm_joints, q_rest=scene.home)
    every = round(1.0 / (RATE_HZ * ex.dt))
    rows: list[tuple[float, np.ndarray]] = []
    steps = [0]

    def hook(d) -> None:
        steps[0] += 1
        if steps[0] % every == 0:
            rows.append((float(d.time), d.qpos.copy()))

    ex.frame_hook = hook
    t_rec = ex.time
    state = {"q": ex.arm_q(), "T": ex.tcp_pose()}
    yaw = 0.0

    def stroke(p: np.ndarray, duration: float) -> tuple[float, float]:
        T1 = top_down(*p, yaw)
        ts, qs = cartesian_segment(ik, state["T"], T1, duration, state["q"], dt=0.02)
        t0 = ex.time
        ex.track(ts, qs)
        state["q"], state["T"] = qs[-1], T1
        return t0 - t_rec, t0 + duration - t_rec

    up = np.array([0.0, 0.0, 1.0])
    g, pl = np.asarray(script.grasp), np.asarray(script.place)
    # The first stroke already turns the hand top-down (from the look-out pose).
    dur, pauses = script.durations, script.pauses
    truth: dict[str, tuple[float, float]] = {}
    events: dict[str, float] = {}
    ex.settle(script.idle)

    def pause(seg: str) -> None:
        if pauses.get(seg, 0.0) > 0:
            ex.settle(pauses[seg])

    pre = g + script.pregrasp * up
    if script.hesitation > 0:
        p0 = state["T"][:3, 3]
        a, _ = stroke(0.5 * (p0 + pre), 0.5 * dur["approach"])
        ex.settle(script.hesitation)
        _, b = stroke(pre, 0.5 * dur["approach"])
        truth["approach"] = (a, b)
    else:
        truth["approach"] = stroke(pre, dur["approach"])
    pause("approach")
    truth["grasp_descent"] = stroke(g, dur["grasp_descent"])
    pause("grasp_descent")
    events["close"] = ex.time - t_rec
    ex.close_gripper(0.04)
    pause("close")
    truth["lift"] = stroke(g + script.lift * up, dur["lift"])
    pause("lift")
    above = pl + script.above_place * up
    if script.overshoot > 0:
        lifted = g + script.lift * up
        d = above - lifted
        d[2] = 0.0
        past = above + script.overshoot * d / np.linalg.norm(d)
        a, _ = stroke(past, dur["transport"])
        _, b = stroke(above, 0.4)
        truth["transport"] = (a, b)
    else:
        truth["transport"] = stroke(above, dur["transport"])
    pause("transport")
    truth["place"] = stroke(pl, dur["place"])
    pause("place")
    events["open"] = ex.time - t_rec
    ex.open_gripper()
    pause("open")
    truth["retreat"] = stroke(pl + script.retreat * up, dur["retreat"])
    ex.settle(script.idle)
    ex.close()

    t = np.array([r[0] for r in rows]) - t_rec
    keep = t >= -1e-9
    rng = np.random.default_rng(script.seed)
    qpos = np.stack([r[1] for r in rows])[keep]
    # The tool frame of the (noise-free) state, as tf would publish it.
    tcp = np.stack([ik.fk(qp[ex.qadr], qp) for qp in qpos])
    q = qpos[:, ex.qadr] + rng.normal(0.0, script.joint_noise, (len(qpos), 7))
    fingers = qpos[:, ex.finger_qadr]
    fingers = fingers + rng.normal(0.0, script.width_noise / np.sqrt(2), fingers.shape)
    t = np.round(t[keep] - t[keep][0], 9)
    assert list(truth) == list(SEGMENTS)
    return Take(t, q, fingers, tcp, truth, events)


def five_scripts() -> list[Script]:
    """Five takes of one task, each with its own human quirks."""
    base = Script()
    d = dict(base.durations)
    return [
        dataclasses.replace(base, seed=1),
        dataclasses.replace(
            base,
            grasp=(0.63, 0.11, 0.02),
            durations={**d, "approach": 2.6, "transport": 3.0},
            pauses={"approach": 0.6, "close": 0.4},
            seed=2,
        ),
        dataclasses.replace(
            base,
            durations={**d, "grasp_descent": 1.4, "lift": 0.8},
            overshoot=0.02,
            seed=3,
        ),
        dataclasses.replace(
            base,
            grasp=(0.61, 0.13, 0.02),
            place=(0.46, -0.45, 0.10),
            durations={k: 0.8 * v for k, v in d.items()},
            hesitation=0.4,
            seed=4,
        ),
        dataclasses.replace(
            base,
            durations={**d, "transport": 2.0, "place": 1.3, "retreat": 0.8},
            pauses={"lift": 0.5, "transport": 0.3, "open": 0.5},
            overshoot=0.015,
            seed=5,
        ),
    ]


# ---------------------------------------------------------------- writers


def _joint_state(typestore, names, positions, stamp_ns: int, ros1: bool):
    T = typestore.types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    hdr = {"stamp": stamp, "frame_id": ""}
    if ros1:
        hdr["seq"] = 0
    return T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](**hdr),
        name=list(names),
        position=np.asarray(positions, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )


def _tf(typestore, T4: np.ndarray, parent: str, child: str, stamp_ns: int, ros1: bool):
    from gdil.geometry import _quat_from_matrix

    T = typestore.types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    hdr = {"stamp": T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), "frame_id": parent}
    if ros1:
        hdr["seq"] = 0
    w, x, y, z = _quat_from_matrix(T4[:3, :3])
    ts = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](**hdr),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](*map(float, T4[:3, 3])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        ),
    )
    return T["tf2_msgs/msg/TFMessage"](transforms=[ts])


def _messages(take: Take, typestore, ros1: bool, gripper: str, tf: bool):
    """(topic, msgtype, stamp_ns, message) of a take, in time order.

    ``gripper``: ``"joints"`` (fingers in /joint_states), ``"topic"`` (a separate
    /franka_gripper/joint_states) or ``"width"`` (std_msgs/Float64 on /gripper/width).
    """
    js = "sensor_msgs/msg/JointState"
    for k, ns in enumerate(take.stamps_ns):
        if gripper == "joints":
            pos = np.r_[take.q[k], take.fingers[k]]
            yield (
                "/joint_states",
                js,
                ns,
                _joint_state(typestore, ARM_JOINTS + FINGER_JOINTS, pos, ns, ros1),
            )
        else:
            yield "/joint_states", js, ns, _joint_state(typestore, ARM_JOINTS, take.q[k], ns, ros1)
            if gripper == "topic":
                msg = _joint_state(typestore, FINGER_JOINTS, take.fingers[k], ns, ros1)
                yield "/franka_gripper/joint_states", js, ns, msg
            else:
                msg = typestore.types["std_msgs/msg/Float64"](data=float(take.width[k]))
                yield "/gripper/width", "std_msgs/msg/Float64", ns, msg
        if tf:
            msg = _tf(typestore, take.tcp[k], "panda_link0", "panda_hand_tcp", ns, ros1)
            yield "/tf", "tf2_msgs/msg/TFMessage", ns, msg


def write_ros1(path: Path, take: Take, *, gripper: str = "joints", tf: bool = False) -> Path:
    """Write ``take`` as a ROS 1 bag (``.bag``)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    if tf:  # Noetic's store has no tf2_msgs: register it from its definition
        from rosbags.typesys import get_types_from_msg

        msgdef = "geometry_msgs/TransformStamped[] transforms"
        ts.register(get_types_from_msg(msgdef, "tf2_msgs/msg/TFMessage"))
    path = Path(path)
    with Writer(path) as w:
        conns: dict[str, object] = {}
        for topic, mt, ns, msg in _messages(take, ts, True, gripper, tf):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, mt, typestore=ts)
            w.write(conns[topic], int(ns), ts.serialize_ros1(msg, mt))
    return path


def write_ros2(
    path: Path, take: Take, *, gripper: str = "topic", tf: bool = False, storage: str = "sqlite3"
) -> Path:
    """Write ``take`` as a ROS 2 bag directory (sqlite3 or MCAP storage)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    path = Path(path)
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns: dict[str, object] = {}
        for topic, mt, ns, msg in _messages(take, ts, False, gripper, tf):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, mt, typestore=ts)
            w.write(conns[topic], int(ns), ts.serialize_cdr(msg, mt))
    return path


def write_csv(path: Path, take: Take) -> Path:
    """Write ``take`` as CSV: ``t,panda_joint1..7,gripper_width`` with a header line."""
    path = Path(path)
    header = "t," + ",".join(ARM_JOINTS) + ",gripper_width"
    data = np.column_stack([take.t, take.q, take.width])
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.10g")
    return path
