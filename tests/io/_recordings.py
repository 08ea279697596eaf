"""Bags recorded from gdil's MuJoCo scene, for the gdil.io tests (nothing downloaded).

:func:`render_look` renders the wrist camera at the look-out pose of a seeded
random scene; :func:`write_recording` writes what a ROS driver stack would
record of it (depth image, CameraInfo, JointState, tf) into a ROS 1 or ROS 2 bag.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from gdil.geometry import _quat_from_matrix
from gdil.io import BagWriter
from gdil.perception.camera import Intrinsics
from gdil.sim import random_scene
from gdil.sim.camera import camera_pose, intrinsics, make_renderer, render_depth
from gdil.sim.look import look_pose

T0 = 1_700_000_000 * 1_000_000_000  # a wall-clock epoch, as real bags have
CAMERA_FRAME = "camera_depth_optical_frame"


@dataclass
class Look:
    scene: object
    q: np.ndarray
    depth: np.ndarray  # float32 metres
    intrinsics: Intrinsics
    T_base_cam: np.ndarray
    joint_names: list[str]


def render_look(n_objects: int = 3, seed: int = 3) -> Look:
    scene = random_scene(n_objects, seed)
    q = look_pose(scene)
    scene.data.qpos[scene.arm_qpos_adr] = q
    mujoco.mj_forward(scene.model, scene.data)
    K = intrinsics(scene.model, scene.camera)
    r = make_renderer(scene.model, K)
    depth = render_depth(scene.model, scene.data, scene.camera, r)
    r.close()
    T = camera_pose(scene.model, scene.data, scene.camera)
    return Look(scene, q, depth, K, T, [f"panda_joint{i}" for i in range(1, 8)])


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    w, x, y, z = _quat_from_matrix(R)
    return np.array([x, y, z, w])


def millimetres(depth: np.ndarray) -> np.ndarray:
    """Depth (m) as a driver's 16UC1 image: whole millimetres, 0 = missing."""
    return np.round(np.nan_to_num(depth, nan=0.0).astype(np.float64) * 1000.0).astype("<u2")


def quantise_mm(depth: np.ndarray) -> np.ndarray:
    """What reading a 16UC1 image of ``depth`` gives back (float32 metres)."""
    return millimetres(depth).astype(np.float32) * np.float32(0.001)


def image_msg(w: BagWriter, t: int, depth: np.ndarray, encoding: str, frame: str = CAMERA_FRAME):
    if encoding in ("16UC1", "mono16"):
        arr = millimetres(depth)
    elif encoding == "32FC1":
        arr = depth.astype("<f4")
    else:  # a colour image, for the wrong-encoding tests
        arr = np.zeros((*depth.shape, 3), dtype=np.uint8)
    h, wd = depth.shape
    return w.types["sensor_msgs/msg/Image"](
        header=w.header(t, frame),
        height=h,
        width=wd,
        encoding=encoding,
        is_bigendian=0,
        step=arr.nbytes // h,
        data=np.frombuffer(arr.tobytes(), dtype=np.uint8),
    )


def camera_info_msg(w: BagWriter, t: int, K: Intrinsics, model="plumb_bob", D=(0.0,) * 5):
    CI = w.types["sensor_msgs/msg/CameraInfo"]
    roi = w.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    Kf = K.matrix.ravel()
    P = np.c_[K.matrix, np.zeros(3)].ravel()
    fields = dict(
        header=w.header(t, CAMERA_FRAME),
        height=K.height,
        width=K.width,
        distortion_model=model,
        binning_x=0,
        binning_y=0,
        roi=roi,
    )
    mats = dict(D=np.array(D, float), K=Kf, R=np.eye(3).ravel(), P=P)
    if w.ros == 2:
        mats = {k.lower(): v for k, v in mats.items()}
    return CI(**fields, **mats)


def joint_state_msg(w: BagWriter, t: int, names, q):
    return w.types["sensor_msgs/msg/JointState"](
        header=w.header(t),
        name=list(names),
        position=np.asarray(q, float),
        velocity=np.zeros(len(q)),
        effort=np.zeros(len(q)),
    )


def tf_msg(w: BagWriter, t: int, parent: str, child: str, T: np.ndarray):
    ty = w.types
    q = _quat_xyzw(T[:3, :3])
    tr = ty["geometry_msgs/msg/Transform"](
        translation=ty["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        rotation=ty["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    ts = ty["geometry_msgs/msg/TransformStamped"](
        header=w.header(t, parent), child_frame_id=child, transform=tr
    )
    return ty["tf2_msgs/msg/TFMessage"](transforms=[ts])


def write_recording(
    path: Path,
    look: Look,
    *,
    ros: int = 1,
    storage: str = "mcap",
    encoding: str = "16UC1",
    n_frames: int = 3,
    period: float = 1 / 30,
    tf: str = "chain",
    depth: np.ndarray | None = None,
    stamps: list[int] | None = None,
    joints: bool = True,
) -> Path:
    """Write ``n_frames`` copies of the look (depth, CameraInfo, JointState at 2 x the rate, tf).

    ``tf``: ``"chain"`` (dynamic panda_link0 -> panda_hand_tcp plus a static hand ->
    optical frame), ``"direct"`` (one dynamic edge base -> optical frame) or ``"none"``.
    """
    from gdil.robot import panda

    robot = panda()
    T_tcp = np.asarray(robot.fk(look.q))
    T_tcp_cam = np.linalg.inv(T_tcp) @ look.T_base_cam
    d = look.depth if depth is None else depth
    logs = [T0 + int(i * period * 1e9) for i in range(len(stamps) if stamps else n_frames)]
    heads = stamps or logs  # header stamps; the recorder's log times always increase
    with BagWriter(path, ros=ros, storage=storage) as w:
        if tf == "chain":
            w.write("/tf_static", T0, tf_msg(w, T0, "panda_hand_tcp", CAMERA_FRAME, T_tcp_cam))
        for lt, t in zip(logs, heads, strict=True):
            w.write("/camera/depth/camera_info", lt, camera_info_msg(w, t, look.intrinsics))
            w.write("/camera/depth/image_rect_raw", lt, image_msg(w, t, d, encoding))
            if joints:
                for dt in (-int(period * 5e8), int(period * 1e8)):
                    msg = joint_state_msg(w, lt + dt, look.joint_names, look.q)
                    w.write("/joint_states", lt + dt, msg)
            if tf == "chain":
                w.write("/tf", lt, tf_msg(w, lt, "panda_link0", "panda_hand_tcp", T_tcp))
            elif tf == "direct":
                w.write("/tf", lt, tf_msg(w, lt, "panda_link0", CAMERA_FRAME, look.T_base_cam))
    return path
