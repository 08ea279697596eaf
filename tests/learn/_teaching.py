"""A stand-in for a person teaching the Panda pick-and-place by hand (issues 17, 22).

:func:`perform` drives gdil's MuJoCo Panda through one pick-and-place motion the way a
person guiding the arm would: straight min-jerk strokes (Flash & Hogan's model of human
reaching) of different speeds, with the quirks of :class:`Script`: pauses, hesitations
inside a segment, an approach blended into the descent, overshoots past the grasp, the
place or the drop point corrected by a short stroke back, a descent that drifts
sideways, slow gripper ramps (an opening while the hand already moves), a jerk of the
operator's hand at the start, and sensor noise on the recorded joints and gripper
width. The joint states are sampled at ``rate_hz`` (100 Hz by default) with the finger
joints, as ``franka_ros`` would publish them, and the scripted segment boundaries and
via points are kept as ground truth (:attr:`Take.truth`, :attr:`Take.via`).

The whole take is one time line of strokes (:class:`_Timeline`): the TCP path is the
sum of each stroke's min-jerk displacement, so that overlapping strokes blend as
human movements do; the arm follows it by IK and the simulator's position servos.
The finger width is scripted (a min-jerk ramp per gripper action), independent of the
simulated gripper.

:func:`write_ros1`, :func:`write_ros2` and :func:`write_csv` store a :class:`Take` as a
ROS 1 bag, a ROS 2 bag (sqlite3 or MCAP) or a CSV of time, joint angles and gripper width.
:func:`five_scripts` are the five varied takes of one task that the tests and
``benches/teach_eval.py`` learn from; :func:`variant_scripts` the takes of issue 22, one
human quirk each.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from gdil.geometry import min_jerk, slerp_rotations
from gdil.learn.demos import SEGMENTS
from gdil.learn.recording import Recording
from gdil.sim import Executor, SiteIK, box, build_scene, look_pose, top_down

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
#: ROS time of the first sample (any epoch works; the readers use relative time).
EPOCH_NS = 1_700_000_000_000_000_000
RATE_HZ = 100.0
#: the gripper's widest opening (m)
OPEN = 0.08


@dataclass(frozen=True)
class Script:
    """What the person does in one take (positions are TCP positions, base frame).

    Attributes:
        grasp: TCP position when the fingers close on the cube.
        place: TCP position when the fingers open over the basket.
        start: ``"look"`` (the loop's look-out pose) or ``"home"``.
        durations: seconds per stroke of each segment.
        pauses: still time after a segment (s), e.g. ``{"approach": 0.6}``; ``"close"``
            and ``"open"``: after the gripper action.
        hesitations: ``{segment: (s, ...)}``: the segment's main stroke stops this long,
            once per entry, at evenly spaced points (approach and transport).
        overshoot: the transport ends this far (m) past the above-place point, and a
            0.4 s stroke comes back.
        grasp_overshoot, place_overshoot: the descent (place) goes this far (m) below
            the grasp (release) height, and a 0.4 s stroke comes back up.
        blend: the descent starts this long (s) before the approach ends (no pause);
            the boundary is where the path passes closest to the pre-grasp point.
        drift: the descent starts this far (m) sideways of the grasp point.
        descent: False: the approach goes straight to the grasp point (no descent).
        close_time, open_time: duration of the gripper's ramps (s).
        retreat_lead: the retreat starts this long (s) before the opening ends.
        jerk: at the start the operator's hand jerks the arm this far (m) in 0.15 s,
            then holds it 0.4 s before the approach.
        pregrasp, lift, above_place, retreat: heights of the vertical strokes (m).
        idle: still time at the start and the end (s).
        rate_hz: sampling rate of the joint states.
        joint_noise: std of the encoder noise (rad); width_noise: of the width (m).
        object_width: the width the fingers close to (m).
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
    hesitations: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    overshoot: float = 0.0
    grasp_overshoot: float = 0.0
    place_overshoot: float = 0.0
    blend: float = 0.0
    drift: float = 0.0
    descent: bool = True
    close_time: float = 0.3
    open_time: float = 0.3
    retreat_lead: float = 0.0
    jerk: float = 0.0
    pregrasp: float = 0.10
    lift: float = 0.10
    above_place: float = 0.15
    retreat: float = 0.10
    idle: float = 0.5
    rate_hz: float = RATE_HZ
    joint_noise: float = 5e-5
    width_noise: float = 2e-4
    object_width: float = 0.04
    seed: int = 0


@dataclass
class Take:
    """One recorded take: the samples and the scripted ground truth.

    Attributes:
        t: (n,) seconds from the first sample.
        q: (n, 7) measured arm joints (with noise).
        fingers: (n, 2) finger joints (m); ``width`` (n,) their sum.
        tcp: (n, 4, 4) true TCP poses (no noise), base frame.
        truth: ``{segment: (start, end)}`` scripted stroke times (s).
        via: ``{segment: (start point, end point)}`` scripted TCP positions (m).
        events: ``{"close": t, "open": t}`` when the gripper actions began (s).
        script: the :class:`Script` performed.
    """

    t: np.ndarray
    q: np.ndarray
    fingers: np.ndarray
    tcp: np.ndarray
    truth: dict[str, tuple[float, float]]
    events: dict[str, float]
    via: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    script: Script | None = None

    @property
    def width(self) -> np.ndarray:
        return self.fingers.sum(axis=1)

    @property
    def stamps_ns(self) -> np.ndarray:
        return EPOCH_NS + np.round(self.t * 1e9).astype(np.int64)


class _Timeline:
    """Strokes (start, duration, displacement) on one clock; the TCP path is their sum."""

    def __init__(self, p0: np.ndarray, t0: float) -> None:
        self.p0, self.p, self.t = np.asarray(p0, float), np.asarray(p0, float), t0
        self.strokes: list[tuple[float, float, np.ndarray]] = []

    def to(
        self, target: np.ndarray, duration: float, start: float | None = None
    ) -> tuple[float, float]:
        """A stroke to ``target`` (from where the last one ends) over ``duration``."""
        t0 = self.t if start is None else start
        d = np.asarray(target, float) - self.p
        self.strokes.append((t0, duration, d))
        self.p, self.t = self.p + d, t0 + duration
        return t0, t0 + duration

    def wait(self, duration: float) -> None:
        self.t += max(0.0, duration)

    def path(self, ts: np.ndarray) -> np.ndarray:
        P = np.repeat(self.p0[None], len(ts), axis=0)
        for t0, d, dp in self.strokes:
            P += min_jerk(np.clip((ts - t0) / d, 0.0, 1.0))[:, None] * dp[None]
        return P


def _stops(t0: float, t1: float, n: int) -> list[float]:
    return [t0 + (t1 - t0) * (k + 1) / (n + 1) for k in range(n)]


def perform(script: Script) -> Take:
    """Drive the MuJoCo Panda through ``script`` and record it at ``script.rate_hz``."""
    gx, gy, _ = script.grasp
    scene = build_scene([box("cube", (0.04, 0.04, 0.04), x=gx, y=gy)])
    if script.rate_hz > 1.0 / scene.model.opt.timestep:
        scene.model.opt.timestep = 1.0 / script.rate_hz  # 1 kHz: one sample a step
    ex = Executor(scene)
    if script.start == "look":
        ex.set_arm(look_pose(scene, q0=ex.arm_q()))
    ik = SiteIK(scene.model, scene.tcp_site, scene.arm_joints, q_rest=scene.home)
    T_start = ex.tcp_pose()
    up, side = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    g, pl = np.asarray(script.grasp), np.asarray(script.place)
    dur, pauses, hes = script.durations, script.pauses, script.hesitations
    line = _Timeline(T_start[:3, 3], script.idle)
    truth: dict[str, tuple[float, float]] = {}
    via: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    events: dict[str, float] = {}

    def back(name: str, target: np.ndarray) -> None:
        """A 0.4 s correction back to ``target`` ends the segment ``name``."""
        _, b = line.to(target, 0.4)
        truth[name] = (truth[name][0], b)
        via[name] = (via[name][0], np.asarray(target, float).copy())

    def segment(name: str, target: np.ndarray, duration: float, start: float | None = None):
        """The segment's main stroke to ``target``, stopping at its hesitations."""
        p0, stops = line.p.copy(), hes.get(name, ())
        parts = len(stops) + 1
        a = None
        for k in range(parts):
            t0, t1 = line.to(p0 + (target - p0) * (k + 1) / parts, duration / parts, start)
            start = None
            a = t0 if a is None else a
            if k < len(stops):
                line.wait(stops[k])
        truth[name] = (a, t1)
        via[name] = (p0, np.asarray(target, float).copy())

    if script.jerk > 0:
        line.to(line.p + script.jerk * np.array([-0.6, 0.8, 0.0]), 0.15)
        line.wait(0.4)
    pre = g + script.pregrasp * up + script.drift * side
    segment("approach", pre if script.descent else g, dur["approach"])
    if script.descent:
        if script.blend > 0:
            a_end = truth["approach"][1]
            segment(
                "grasp_descent",
                g - script.grasp_overshoot * up,
                dur["grasp_descent"],
                start=a_end - script.blend,
            )
            # the change of direction: where the path cuts closest past the via point
            tt = np.linspace(a_end - script.blend, a_end, 401)
            turn = float(tt[np.argmin(np.linalg.norm(line.path(tt) - pre, axis=1))])
            truth["approach"] = (truth["approach"][0], turn)
            truth["grasp_descent"] = (turn, truth["grasp_descent"][1])
        else:
            line.wait(pauses.get("approach", 0.0))
            segment("grasp_descent", g - script.grasp_overshoot * up, dur["grasp_descent"])
        via["grasp_descent"] = (pre, g)
        if script.grasp_overshoot > 0:
            back("grasp_descent", g)
    line.wait(pauses.get("grasp_descent", 0.0))
    events["close"] = line.t
    line.wait(script.close_time + pauses.get("close", 0.0))
    segment("lift", g + script.lift * up, dur["lift"])
    line.wait(pauses.get("lift", 0.0))
    above = pl + script.above_place * up
    if script.overshoot > 0:
        d = above - line.p
        d[2] = 0.0
        segment("transport", above + script.overshoot * d / np.linalg.norm(d), dur["transport"])
        back("transport", above)
    else:
        segment("transport", above, dur["transport"])
    line.wait(pauses.get("transport", 0.0))
    segment("place", pl - script.place_overshoot * up, dur["place"])
    if script.place_overshoot > 0:
        back("place", pl)
    line.wait(pauses.get("place", 0.0))
    events["open"] = line.t
    line.wait(script.open_time - script.retreat_lead + pauses.get("open", 0.0))
    segment("retreat", pl + script.retreat * up, dur["retreat"])
    line.wait(script.idle)
    t_end = line.t

    # the arm follows the path by IK (the hand turns top-down over the first stroke)
    ts = np.arange(0.0, t_end + 1e-9, 0.02)
    P = line.path(ts)
    s0, d0, _ = line.strokes[0]
    R = slerp_rotations(
        T_start[:3, :3], top_down(0, 0, 0)[:3, :3], min_jerk(np.clip((ts - s0) / d0, 0.0, 1.0))
    )
    qs = np.empty((len(ts), 7))
    q = ex.arm_q()
    for i in range(len(ts)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[i], P[i]
        q = ik.solve(T, q, iterations=50).q
        qs[i] = q
    every = max(1, round(1.0 / (script.rate_hz * ex.dt)))
    rows: list[tuple[float, np.ndarray]] = []
    steps = [0]

    def hook(d) -> None:
        steps[0] += 1
        if steps[0] % every == 0:
            rows.append((float(d.time), d.qpos.copy()))

    t_rec = ex.time
    ex.frame_hook = hook
    ex.track(ts, qs)
    ex.close()

    t = np.array([r[0] for r in rows]) - t_rec
    keep = t >= -1e-9
    rng = np.random.default_rng(script.seed)
    qpos = np.stack([r[1] for r in rows])[keep]
    # The tool frame of the (noise-free) state, as tf would publish it.
    tcp = np.stack([ik.fk(qp[ex.qadr], qp) for qp in qpos])
    q = qpos[:, ex.qadr] + rng.normal(0.0, script.joint_noise, (len(qpos), 7))
    t = np.round(t[keep] - t[keep][0], 9)
    width = _width(t, events, script)
    fingers = np.repeat(0.5 * width[:, None], 2, axis=1)
    fingers = fingers + rng.normal(0.0, script.width_noise / np.sqrt(2), fingers.shape)
    assert list(truth) == list(SEGMENTS) or not script.descent
    return Take(t, q, fingers, tcp, truth, events, via, script)


def recording_of(take: Take, **changes) -> Recording:
    """The take as a :class:`~gdil.learn.recording.Recording` named "r", with ``changes``."""
    base = {"t": take.t, "q": take.q, "gripper_width": take.width, "name": "r"}
    return Recording(**{**base, **changes})


def _width(t: np.ndarray, events: Mapping[str, float], script: Script) -> np.ndarray:
    """The scripted finger width: open, a min-jerk close onto the object, an opening."""
    w = np.full(len(t), OPEN)
    c, o = events["close"], events["open"]
    w -= (OPEN - script.object_width) * min_jerk(np.clip((t - c) / script.close_time, 0, 1))
    w += (OPEN - script.object_width) * min_jerk(np.clip((t - o) / script.open_time, 0, 1))
    return w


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
            hesitations={"approach": (0.4,)},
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


def variant_scripts() -> dict[str, Script]:
    """The takes of issue 22, one human quirk each (plus the real takes' combination, and
    an approach from straight above)."""
    base = Script()
    d = dict(base.durations)
    return {
        "overshoots": dataclasses.replace(
            base, grasp_overshoot=0.006, place_overshoot=0.008, seed=11
        ),
        "blended": dataclasses.replace(base, blend=0.35, seed=12),
        "slow_gripper": dataclasses.replace(
            base, close_time=0.8, open_time=0.6, retreat_lead=0.35, width_noise=5e-4, seed=13
        ),
        "drift": dataclasses.replace(base, drift=0.01, seed=14),
        "two_hesitations": dataclasses.replace(
            base, hesitations={"approach": (0.3,), "transport": (0.5,)}, seed=15
        ),
        "rate_30hz": dataclasses.replace(base, rate_hz=30.0, pauses={"approach": 0.3}, seed=16),
        "rate_1khz": dataclasses.replace(base, rate_hz=1000.0, overshoot=0.015, seed=17),
        "jerk": dataclasses.replace(base, jerk=0.015, seed=18),
        # from straight above the cube: the approach ends in a long vertical leg, stopped
        # at the pre-grasp point, then the (short) descent in the same direction
        "from_above": dataclasses.replace(
            base, grasp=(0.53, -0.02, 0.02), hesitations={"approach": (0.45,)}, seed=20
        ),
        # what the real takes of issue 22 did: a short hesitation before the descent, a
        # 6 mm overshoot of the grasp height corrected upwards, a slow close
        "real_like": dataclasses.replace(
            base,
            grasp=(0.60, 0.14, 0.02),
            durations={**d, "grasp_descent": 1.3},
            pauses={"approach": 0.15},
            grasp_overshoot=0.006,
            close_time=0.5,
            seed=19,
        ),
    }


def random_script(seed: int) -> Script:
    """A take with a random mix of every quirk, speed and place (the robustness sweep of
    ``benches/teach_eval.py --random N``)."""
    r = np.random.default_rng(seed)
    base = Script()
    segs = ("approach", "grasp_descent", "lift", "transport", "place", "open", "close")
    pauses = {k: float(r.uniform(0.1, 0.6)) for k in segs if r.random() < 0.4}
    blend = float(r.uniform(0.15, 0.4)) if r.random() < 0.3 else 0.0
    if blend:
        pauses.pop("approach", None)
    open_time = float(r.uniform(0.2, 0.8))

    def maybe(lo: float, hi: float, p: float = 0.5) -> float:
        return float(r.uniform(lo, hi)) if r.random() < p else 0.0

    return Script(
        grasp=(float(r.uniform(0.5, 0.68)), float(r.uniform(-0.05, 0.2)), 0.02),
        place=(
            float(r.uniform(0.42, 0.5)),
            float(r.uniform(-0.5, -0.42)),
            float(r.uniform(0.08, 0.12)),
        ),
        durations={k: v * float(r.uniform(0.7, 1.4)) for k, v in base.durations.items()},
        pauses=pauses,
        hesitations={
            k: (float(r.uniform(0.2, 0.6)),) for k in ("approach", "transport") if r.random() < 0.3
        },
        grasp_overshoot=maybe(0.003, 0.01),
        place_overshoot=maybe(0.003, 0.01),
        overshoot=maybe(0.01, 0.03),
        drift=maybe(-0.01, 0.01),
        blend=blend,
        close_time=float(r.uniform(0.2, 1.0)),
        open_time=open_time,
        retreat_lead=maybe(0.0, 0.8 * open_time, 0.3),
        jerk=maybe(0.005, 0.02, 0.33),
        rate_hz=float(r.choice([30.0, 100.0, 100.0, 250.0, 1000.0])),
        width_noise=float(r.uniform(1e-4, 8e-4)),
        pregrasp=float(r.uniform(0.06, 0.14)),
        lift=float(r.uniform(0.06, 0.14)),
        seed=seed,
    )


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
