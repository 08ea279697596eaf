"""Recorded frames: a depth image with its camera model, camera pose and arm configuration.

:func:`read_frames` turns a bag (ROS 1 ``.bag``, RealSense Viewer recordings
included, or a ROS 2 sqlite3 / MCAP bag) into :class:`RecordedFrame` objects, the
input of gdil's perception (``segment_depth``, spec §2.1–2.2) and grasp
detection on a real robot:

* the depth image (``sensor_msgs/Image`` 16UC1 / mono16 / 32FC1 or a lossless
  ``CompressedImage``, see :mod:`gdil.io.messages`) in metres;
* its ``CameraInfo`` (K, size, distortion);
* the arm's ``JointState`` (positions in the robot model's joint order);
* the camera pose ^B T_C in the robot base frame, from ``tf`` / ``tf_static``
  when they connect the base frame to the image's ``frame_id``, else from the
  joint states and a hand–eye transform ^E T_C the user gives
  (``T_base_cam = robot.fk(q) @ hand_eye``, E = the robot model's end-effector frame).

Frames are picked by the depth image's time stamp (``header.stamp``); every
other input is the message nearest in time (static tf excepted), and
:attr:`RecordedFrame.offsets` reports each offset in seconds. An offset beyond
``max_offset`` is an error: the inputs would not describe one instant.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..bags import Bag, BagError, Message, TfTree, open_bag
from ..bags.messages import joint_positions, quaternion_matrix
from ..bags.tf import TF_MESSAGE, nearest
from ..perception.camera import Intrinsics
from ..robot.franka import panda
from .messages import CameraModel, camera_model, depth_image

__all__ = [
    "DEFAULT_BASE_FRAME",
    "RecordedFrame",
    "read_frame",
    "read_frames",
    "load_hand_eye",
    "load_transform",
]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
#: The Panda's base link in franka_ros / franka_ros2.
DEFAULT_BASE_FRAME = "panda_link0"
#: RealSense Viewer's depth-unit option (metres per unit), recorded per depth sensor.
_RS_DEPTH_UNITS = "option/Depth Units/value"
#: Depth-topic names tried when none is given, most specific first.
_DEPTH_HINTS = ("aligned_depth", "depth/image_rect_raw", "depth/image_raw", "depth_0/image/data")

NS = 1_000_000_000


@dataclass(frozen=True)
class RecordedFrame:
    """One recorded look at the scene.

    Attributes:
        depth: array, shape (H, W), float32: planar depth in metres, 0 = missing.
        intrinsics: the (undistorted) pinhole :class:`~gdil.camera.Intrinsics`.
        T_base_cam: array, shape (4, 4): ^B T_C, the optical frame in the base frame.
        q: array, shape (dof,): the arm's joint positions (robot model order), or
            None when the bag has no joint states.
        joint_names: the names of ``q``'s joints.
        stamp: the depth image's time stamp (s since the epoch of the recording's clock).
        time: ``stamp`` relative to the bag's first message (s).
        offsets: seconds between the depth stamp and each input used
            (``camera_info``, ``joint_states``, ``tf``); static inputs are 0.
        pose_source: ``"tf"``, ``"hand_eye"`` or ``"given"``.
        camera_frame, base_frame: the tf frame names.
        topics: the topics read, by role (``depth``, ``camera_info``, ``joint_states``).
        distortion_model: the CameraInfo's model (coefficients applied when non-zero).
        source: ``"bag"``, or ``"image"`` for a frame read from image files
            (:func:`gdil.io.images.read_image_frame`: no stamps, topics name the files).
        color: array, shape (H, W, 3), uint8: a colour image registered to the
            depth (same size), for plots; or None.
        mask: boolean array, shape (H, W): the workspace; pixels outside it are
            not segmented (None: every pixel).
        frames: other frames to give the grasps in, ``{name: ^name T_B (4, 4)}``
            (e.g. ``"camera"``, ``"table"``; written by :func:`gdil.io.grasps_json`).
    """

    depth: np.ndarray
    intrinsics: Intrinsics
    T_base_cam: np.ndarray
    q: np.ndarray | None
    joint_names: tuple[str, ...]
    stamp: float
    time: float
    offsets: dict[str, float] = field(default_factory=dict)
    pose_source: Literal["tf", "hand_eye", "given", "table_frame"] = "tf"
    camera_frame: str = ""
    base_frame: str = DEFAULT_BASE_FRAME
    topics: dict[str, str] = field(default_factory=dict)
    distortion_model: str = ""
    source: Literal["bag", "image"] = "bag"
    color: np.ndarray | None = None
    mask: np.ndarray | None = None
    frames: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def valid_fraction(self) -> float:
        """Fraction of pixels with a depth reading."""
        return float(np.count_nonzero(self.depth > 0) / self.depth.size)


# ------------------------------------------------------------------ hand-eye
def load_hand_eye(path: str | Path) -> np.ndarray:
    """^E T_C (4, 4) from a file: JSON ``{"matrix": 4x4}`` or ``{"translation": [x, y, z],
    "rotation": [qx, qy, qz, qw]}`` (metres, ROS quaternion order), or a text file of
    16 (or 12: the top 3 rows) numbers.

    Raises:
        BagError: the file is missing, unreadable or not a rigid transform.
    """
    return load_transform(path, "hand_eye")


def load_transform(path: str | Path, what: str = "transform") -> np.ndarray:
    """A rigid transform (4, 4) from a file, in the formats of :func:`load_hand_eye`.

    ``what`` names the input in the errors (``hand_eye``, ``--camera-pose``).

    Raises:
        BagError: the file is missing, unreadable or not a rigid transform.
    """
    p = Path(path)
    if not p.is_file():
        raise BagError(f"{what}: {p} does not exist")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise BagError(f"{what}: {p} cannot be read as text ({exc})") from None
    try:
        if p.suffix.lower() == ".json" or text.lstrip().startswith("{"):
            data = json.loads(text)
            if "matrix" in data:
                T = np.asarray(data["matrix"], dtype=float)
            else:
                T = np.eye(4)
                T[:3, 3] = np.asarray(data["translation"], dtype=float).reshape(3)
                q = np.asarray(data.get("rotation", data.get("quaternion")), dtype=float)
                T[:3, :3] = quaternion_matrix(*q.reshape(4))
        else:
            vals = np.array(text.replace(",", " ").split(), dtype=float)
            T = np.eye(4)
            T[: vals.size // 4] = vals.reshape(-1, 4)
            if vals.size not in (12, 16):
                raise ValueError(f"{vals.size} numbers")
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise BagError(
            f'{what}: {p} is not a transform ({exc}); write JSON {{"matrix": [[...4x4]]}} '
            'or {"translation": [x, y, z], "rotation": [qx, qy, qz, qw]}'
        ) from None
    return _rigid(what, T, p)


def _rigid(name: str, T: Any, where: object = "") -> np.ndarray:
    T = np.asarray(T, dtype=float)
    ok = T.shape == (4, 4) and np.all(np.isfinite(T))
    if ok:
        R = T[:3, :3]
        ok = (
            np.allclose(R @ R.T, np.eye(3), atol=1e-4)
            and np.linalg.det(R) > 0
            and np.allclose(T[3], [0, 0, 0, 1])
        )
    if not ok:
        raise BagError(
            f"{name}: {where or 'the matrix'} is not a rigid transform (4 x 4, "
            "orthonormal rotation, last row 0 0 0 1)"
        )
    return T


def _default_depth_topic(bag: Bag) -> str:
    cands = [t.name for t in bag.topics_of_type(IMAGE_TYPES) if "depth" in t.name.lower()]
    # compressedDepth beside a raw topic: prefer the raw one.
    raw = [c for c in cands if "compressed" not in c.lower()]
    cands = raw or cands
    for hint in _DEPTH_HINTS:
        hit = [c for c in cands if hint in c.lower()]
        if len(hit) == 1:
            return hit[0]
    if len(cands) == 1:
        return cands[0]
    images = ", ".join(t.name for t in bag.topics_of_type(IMAGE_TYPES)) or "none"
    raise BagError(
        f"depth_topic: cannot tell which topic of {bag.path} is the depth image "
        f"(image topics: {images}); name it (--depth-topic)"
    )


def _default_info_topic(bag: Bag, depth_topic: str) -> str:
    infos = [t.name for t in bag.topics_of_type(CAMERA_INFO)]
    parent = depth_topic.rsplit("/", 1)[0]
    guesses = [
        f"{parent}/camera_info",
        f"{parent.rsplit('/', 1)[0]}/camera_info",
        f"{parent.rsplit('/', 1)[0]}/info/camera_info",  # RealSense: .../Depth_0/info/camera_info
    ]
    for g in guesses:
        if g in infos:
            return g
    if len(infos) == 1:
        return infos[0]
    raise BagError(
        f"camera_info_topic: no CameraInfo beside {depth_topic!r} in {bag.path} "
        f"(CameraInfo topics: {', '.join(infos) or 'none'}); name it (--camera-info-topic)"
    )


def _default_joint_topic(bag: Bag) -> str | None:
    js = [t.name for t in bag.topics_of_type(JOINT_STATE)]
    for name in ("/joint_states", "/franka/joint_states", "/franka_state_controller/joint_states"):
        if name in js:
            return name
    return js[0] if len(js) == 1 else None


def _depth_scale(bag: Bag, depth_topic: str, given: float | None) -> float:
    if given is not None:
        if not (np.isfinite(given) and given > 0):
            raise BagError(f"depth_scale: must be positive (metres per unit), got {given!r}")
        return float(given)
    # RealSense Viewer: /device_0/sensor_0/Depth_0/image/data -> /device_0/sensor_0/option/...
    parts = depth_topic.strip("/").split("/")
    if len(parts) >= 3 and parts[0].startswith("device_") and parts[1].startswith("sensor_"):
        topic = f"/{parts[0]}/{parts[1]}/{_RS_DEPTH_UNITS}"
        if topic in bag.topics:
            for m in bag.messages(topic):
                v = float(m.msg.data)
                if np.isfinite(v) and v > 0:
                    return v
    return 0.001


# -------------------------------------------------------------------- frames
def _check_monotonic(stamps: Sequence[int], topic: str) -> None:
    s = np.asarray(stamps, dtype=np.int64)
    back = np.flatnonzero(np.diff(s) < 0)
    if back.size:
        i = int(back[0])
        raise BagError(
            f"{topic}: header stamps go backwards at message {i + 1} ({s[i + 1] / NS:.6f} s "
            f"after {s[i] / NS:.6f} s); the recording's clock jumped: re-record, or cut the bag "
            "to one run"
        )


def read_frames(
    bag: str | Path | Bag,
    *,
    depth_topic: str | None = None,
    camera_info_topic: str | None = None,
    joint_states_topic: str | None = None,
    robot: Any = None,
    joint_names: Sequence[str] | None = None,
    base_frame: str = DEFAULT_BASE_FRAME,
    camera_frame: str | None = None,
    hand_eye: str | Path | np.ndarray | None = None,
    T_base_cam: np.ndarray | None = None,
    q: Sequence[float] | None = None,
    at: float | Sequence[float] | None = None,
    max_offset: float = 0.1,
    depth_scale: float | None = None,
    min_valid: float = 0.01,
) -> list[RecordedFrame]:
    """Read depth frames with their camera model, pose and arm configuration from a bag.

    Args:
        bag: a path (ROS 1 ``.bag``; ROS 2 directory, ``.db3`` or ``.mcap``) or an open Bag.
        depth_topic: the depth image topic; default: the one depth-looking image
            topic (``.../depth/image_rect_raw``, RealSense's ``.../Depth_0/image/data``, ...).
        camera_info_topic: default the ``camera_info`` beside the depth topic.
        joint_states_topic: default ``/joint_states`` (or the only JointState topic).
        robot: the arm model (:func:`gdil.robots.panda` by default): its joint
            names order ``q`` and its FK places a hand–eye camera.
        joint_names: override of the robot's joint names (as the bag names them).
        base_frame: tf frame of the robot base (the frame grasps are expressed in).
        camera_frame: tf frame of the camera; default the depth image's ``frame_id``.
        hand_eye: ^E T_C (4, 4) or a file (:func:`load_hand_eye`); used when tf
            does not connect ``base_frame`` to the camera.
        T_base_cam: a fixed camera pose (4, 4), e.g. a calibrated static camera;
            overrides tf and ``hand_eye``.
        q: the arm's joint positions (robot model order) for bags without joint
            states, e.g. a RealSense Viewer recording made with the arm at rest;
            used instead of ``joint_states_topic``.
        at: time(s) in seconds since the bag's first message: the frame nearest
            each; None: every depth frame.
        max_offset: largest allowed time offset (s) between the depth image and
            the CameraInfo, joint state and dynamic tf used.
        depth_scale: metres per unit of 16-bit depth; default 1 mm (RealSense
            bags: their recorded ``Depth Units``).
        min_valid: smallest fraction of pixels with depth for a usable frame.

    Returns:
        list of :class:`RecordedFrame`, in time order.

    Raises:
        BagError: a missing topic (the message lists the bag's topics of the
            wanted type), an unreadable bag, an unsupported encoding or
            distortion model, a depth image without valid pixels, stamps that
            go backwards, offsets beyond ``max_offset``, no camera pose.
    """
    opts = {k: v for k, v in locals().items() if k != "bag"}
    if isinstance(bag, Bag):
        return _read(bag, **opts)
    with open_bag(bag) as b:
        return _read(b, **opts)


def read_frame(bag: str | Path | Bag, *, at: float | None = None, **kwargs: Any) -> RecordedFrame:
    """The frame nearest ``at`` s into the bag (default: the first); see :func:`read_frames`."""
    return read_frames(bag, at=0.0 if at is None else float(at), **kwargs)[0]


def _read(
    bag: Bag,
    *,
    depth_topic,
    camera_info_topic,
    joint_states_topic,
    robot,
    joint_names,
    base_frame,
    camera_frame,
    hand_eye,
    T_base_cam,
    q,
    at,
    max_offset,
    depth_scale,
    min_valid,
) -> list[RecordedFrame]:
    if bag.message_count == 0:
        raise BagError(f"bag: {bag.path} holds no messages (an empty recording)")
    if not (np.isfinite(max_offset) and max_offset > 0):
        raise BagError(f"max_offset: must be positive seconds, got {max_offset!r}")
    depth_topic = depth_topic or _default_depth_topic(bag)
    bag.require(depth_topic, IMAGE_TYPES, option="depth_topic (--depth-topic)")
    camera_info_topic = camera_info_topic or _default_info_topic(bag, depth_topic)
    bag.require(camera_info_topic, CAMERA_INFO, option="camera_info_topic (--camera-info-topic)")
    if q is not None:
        joint_states_topic = ""
    elif joint_states_topic is None:
        joint_states_topic = _default_joint_topic(bag)
    elif joint_states_topic:
        bag.require(
            joint_states_topic, JOINT_STATE, option="joint_states_topic (--joint-states-topic)"
        )
    if robot is None and (joint_states_topic or hand_eye is not None or q is not None):
        robot = panda()
    names = (
        list(joint_names)
        if joint_names is not None
        else (list(robot.joint_names) if robot is not None else [])
    )
    q_given = None
    if q is not None:
        q_given = np.asarray(q, dtype=float).reshape(-1)
        if q_given.shape != (len(names),) or not np.all(np.isfinite(q_given)):
            raise BagError(
                f"q: need {len(names)} finite joint positions ({', '.join(names)}), got "
                f"{list(np.atleast_1d(q))}"
            )
    scale = _depth_scale(bag, depth_topic, depth_scale)
    t0 = bag.start_time

    # Depth messages: a first pass keeps only the stamps (a long recording holds
    # gigabytes of images); the chosen frames are decoded in a second pass.
    stamps, logs_ = [], []
    for m in bag.messages(depth_topic):
        stamps.append(m.stamp)
        logs_.append(m.log_time)
    logs = np.array(logs_)
    _check_monotonic(stamps, f"depth_topic {depth_topic!r}")
    if at is None:
        chosen = list(range(len(stamps)))
    else:
        wanted: list[Any] = [at] if np.isscalar(at) else list(at)
        chosen = []
        for a in wanted:
            a = float(a)
            if not np.isfinite(a) or a < 0:
                raise BagError(f"at: must be seconds >= 0 into the bag, got {a!r}")
            end = (logs[-1] - t0) / NS
            if a > end + max_offset:
                raise BagError(
                    f"at: {a:.3f} s is past the last depth frame ({end:.3f} s into the bag)"
                )
            # choose by log time (the bag's own clock) so that `at` means "seconds in"
            chosen.append(nearest(logs, t0 + int(round(a * NS))))
        chosen = sorted(set(chosen))

    infos = list(bag.messages(camera_info_topic))
    info_stamps = np.array([m.stamp for m in infos])
    cams: dict[int, CameraModel] = {}

    joints: list[Message] = []
    if joint_states_topic:
        every = list(bag.messages(joint_states_topic))
        joints = [m for m in every if set(names) <= set(m.msg.name)]
        if not joints:
            seen = sorted({str(n) for m in every for n in m.msg.name})
            raise BagError(
                f"joint_states_topic: no message on {joint_states_topic!r} names all of "
                f"{names} (it names {seen}); pass joint_names= as the bag names them, or "
                "choose the arm's topic"
            )
        _check_monotonic([m.stamp for m in joints], f"joint_states_topic {joint_states_topic!r}")
    joint_stamps = np.array([m.stamp for m in joints])

    tf = TfTree()
    if T_base_cam is None:
        for name in bag.topics_of_type(TF_MESSAGE):
            static = name.name.rstrip("/").endswith("tf_static")
            for m in bag.messages(name.name):
                tf.add(m, static)
    he = None
    if hand_eye is not None:
        he = (
            load_hand_eye(hand_eye)
            if isinstance(hand_eye, (str, Path))
            else _rigid("hand_eye", hand_eye)
        )
    fixed = None if T_base_cam is None else _rigid("T_base_cam", T_base_cam)

    frames = []
    wanted_set = set(chosen)
    picked = (m for i, m in enumerate(bag.messages(depth_topic)) if i in wanted_set)
    for dm in picked:
        t = dm.stamp
        offsets: dict[str, float] = {}
        ci = nearest(info_stamps, t)
        offsets["camera_info"] = _offset(
            infos[ci].stamp, t, "camera_info_topic", max_offset, static=len(infos) == 1
        )
        if ci not in cams:
            cams[ci] = camera_model(infos[ci].msg, f"camera_info_topic {camera_info_topic!r}")
        cam = cams[ci]
        depth = depth_image(dm.msg, f"depth_topic {depth_topic!r}", depth_scale=scale, camera=cam)
        valid = float(np.count_nonzero(depth > 0) / depth.size)
        if valid < min_valid:
            raise BagError(
                f"depth_topic {depth_topic!r}: the frame at {(dm.log_time - t0) / NS:.3f} s has "
                f"depth on {100 * valid:.2f} % of its pixels (all 0 / NaN); choose another "
                "frame (--at) or check the camera's range"
            )
        q = q_given
        if joints:
            j = nearest(joint_stamps, t)
            offsets["joint_states"] = _offset(joints[j].stamp, t, "joint_states_topic", max_offset)
            q = joint_positions(joints[j].msg, names, f"joint_states_topic {joint_states_topic!r}")
        frame_id = camera_frame or str(getattr(dm.msg.header, "frame_id", "")).lstrip("/")
        if fixed is not None:
            T, source = fixed, "given"
        else:
            found = tf.lookup(base_frame, frame_id, t) if frame_id else None
            if found is not None:
                T, worst = found
                offsets["tf"] = _offset(t + int(worst * NS), t, "tf", max_offset)
                source = "tf"
            elif he is not None:
                if q is None:
                    raise BagError(
                        "hand_eye: placing the camera by hand-eye needs the arm's joint states; "
                        "give joint_states_topic (--joint-states-topic) or the positions (--q)"
                    )
                T, source = np.asarray(robot.fk(q)) @ he, "hand_eye"
            else:
                frames_tf = ", ".join(tf.frames) or "none"
                raise BagError(
                    f"camera pose: tf in {bag.path} does not connect {base_frame!r} to the "
                    f"camera frame {frame_id!r} (tf frames: {frames_tf}); give the camera's "
                    "hand-eye transform (--hand-eye FILE) or the base frame (--base-frame)"
                )
        frames.append(
            RecordedFrame(
                depth=depth,
                intrinsics=cam.intrinsics,
                T_base_cam=T,
                q=q,
                joint_names=tuple(names),
                stamp=t / NS,
                time=(dm.log_time - t0) / NS,
                offsets=offsets,
                pose_source=source,  # type: ignore[arg-type]
                camera_frame=frame_id,
                base_frame=base_frame,
                topics={
                    "depth": depth_topic,
                    "camera_info": camera_info_topic,
                    **({"joint_states": joint_states_topic} if joints else {}),
                },
                distortion_model=cam.distortion_model,
            )
        )
    return frames


def _offset(stamp: int, t: int, what: str, max_offset: float, static: bool = False) -> float:
    dt = abs(int(stamp) - int(t)) / NS
    # A CameraInfo recorded once (RealSense Viewer, latched topics) holds for the whole bag.
    if dt > max_offset and not static:
        raise BagError(
            f"{what}: the nearest message is {dt:.3f} s from the depth image (max_offset "
            f"{max_offset} s); record it alongside the depth stream or raise max_offset"
        )
    return dt
