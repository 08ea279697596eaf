"""MuJoCo cameras: intrinsics, depth/colour/segmentation renders, poses, observe.

Works with any MuJoCo model, data and camera name (not only :mod:`gdil.sim`'s
scene). The pinhole maths (back-projection, frames) is :mod:`gdil.perception.camera`;
this module reads those quantities off a MuJoCo model.

MuJoCo's own camera frame looks along -z with y up; the optical frame {C} used
by gdil (x right, y down, z forward) is ``R_C = R_mujoco · diag(1, -1, -1)``.
:func:`render_depth` returns planar depth in metres, row 0 = image top.
The pose of a camera fixed to the hand is ``^B T_C = ^B T_E(q) · ^E T_C``:
MuJoCo evaluates exactly this composition, so :func:`camera_pose` reads it from
``data`` after forward kinematics and :func:`hand_eye` gives the fixed ^E T_C.

Headless rendering
------------------
``import gdil`` sets ``MUJOCO_GL=egl`` when neither ``DISPLAY`` nor
``WAYLAND_DISPLAY`` is set (Mesa's llvmpipe renders through EGL without a GPU);
if mujoco was imported first, importing this module switches MuJoCo's renderer
to EGL itself. Set ``MUJOCO_GL`` (``egl``, ``osmesa``, ``glfw``) to choose.
Debian packages: ``libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..errors import InvalidInputError
from ..grasp import DetectionResult, GraspDetector
from ..perception.camera import Intrinsics
from ..perception.segmentation import PerceptionConfig, Segmentation, segment_depth


def _ensure_headless_gl() -> None:
    """Switch MuJoCo's renderer to EGL when mujoco was imported before gdil, headless.

    ``gdil/__init__`` sets ``MUJOCO_GL=egl`` when there is no display, but that only
    works if mujoco is imported afterwards. If a user script imported mujoco first
    (so MuJoCo picked GLFW, which cannot open a context without a display), the
    renderer's context class is replaced by the EGL one, provided PyOpenGL has not
    been initialised for another platform yet.
    """
    import os
    import sys

    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # pragma: no cover - other mujoco layouts
        return
    if getattr(gl_context, "_MUJOCO_GL", None) != "":  # the user chose a backend
        return
    if "OpenGL" in sys.modules and os.environ.get("PYOPENGL_PLATFORM", "egl") != "egl":
        return
    try:
        from mujoco.egl import GLContext
    except Exception:  # noqa: BLE001 - no EGL: leave MuJoCo's choice alone
        return
    gl_context.GLContext = GLContext


_ensure_headless_gl()


#: Rotation from MuJoCo's camera frame (x right, y up, looking along -z) to the
#: optical frame (x right, y down, z forward), as columns: R_opt = R_mj @ _FLIP.
_FLIP = np.diag([1.0, -1.0, -1.0])


def _camera_id(model: mujoco.MjModel, camera: str | int) -> int:
    if isinstance(camera, (int, np.integer)):
        cid = int(camera)
        if not 0 <= cid < model.ncam:
            raise InvalidInputError(f"camera: index {cid} out of range (model has {model.ncam})")
        return cid
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, str(camera))
    if cid < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise InvalidInputError(f"camera: no camera named {camera!r}; the model has {names}")
    return cid


def intrinsics(
    model: mujoco.MjModel,
    camera: str | int,
    width: int | None = None,
    height: int | None = None,
) -> Intrinsics:
    """Intrinsics of a MuJoCo camera rendered at ``width`` x ``height``.

    The size defaults to the camera's ``resolution``. For a ``fovy`` camera
    ``fy = (H/2) / tan(fovy/2)`` and square pixels (``fx = fy``); for a camera
    with ``sensorsize`` set, ``focal``/``principal`` are converted to pixels.
    """
    cid = _camera_id(model, camera)
    res = model.cam_resolution[cid]
    w = int(res[0] if width is None else width)
    h = int(res[1] if height is None else height)
    if w <= 0 or h <= 0:
        raise InvalidInputError(f"image size must be positive, got {w} x {h}")
    sensor = model.cam_sensorsize[cid]
    if sensor[0] > 0 and sensor[1] > 0:
        # MuJoCo: intrinsic = [fx, fy, px, py] in length units on a sensor of
        # sensorsize; the principal offset moves the principal point left/up
        # (measured against renders in the tests).
        fl = model.cam_intrinsic[cid]
        fx = fl[0] / sensor[0] * w
        fy = fl[1] / sensor[1] * h
        cx = w / 2 - 0.5 - fl[2] / sensor[0] * w
        cy = h / 2 - 0.5 - fl[3] / sensor[1] * h
        return Intrinsics(float(fx), float(fy), float(cx), float(cy), w, h)
    fovy = math.radians(float(model.cam_fovy[cid]))
    f = (h / 2) / math.tan(fovy / 2)
    return Intrinsics(f, f, w / 2 - 0.5, h / 2 - 0.5, w, h)


def make_renderer(model: mujoco.MjModel, intrinsics: Intrinsics) -> mujoco.Renderer:
    """A :class:`mujoco.Renderer` of the intrinsics' size (height first in MuJoCo)."""
    return mujoco.Renderer(model, intrinsics.height, intrinsics.width)


def _renderer_for(model, camera, renderer, width, height):
    cid = _camera_id(model, camera)
    if renderer is None:
        res = model.cam_resolution[cid]
        w = int(res[0] if width is None else width)
        h = int(res[1] if height is None else height)
        renderer = mujoco.Renderer(model, h, w)
    return cid, renderer


def render_depth(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str | int,
    renderer: mujoco.Renderer | None = None,
    *,
    width: int | None = None,
    height: int | None = None,
) -> np.ndarray:
    """Render the planar depth image of ``camera`` (metres, float32, shape (H, W)).

    Row 0 is the image top (MuJoCo's bottom-up OpenGL buffer is flipped by
    :class:`mujoco.Renderer`). Pass a ``renderer`` to reuse its GL context
    (creating one costs far more than a frame); its size sets the image size.
    Pixels that see nothing hold the far-clip distance.
    """
    cid, r = _renderer_for(model, camera, renderer, width, height)
    r.update_scene(data, camera=cid)
    r.enable_depth_rendering()
    try:
        depth = r.render()
    finally:
        r.disable_depth_rendering()
    return np.asarray(depth, dtype=np.float32)


def render_rgb(model, data, camera, renderer=None, *, width=None, height=None) -> np.ndarray:
    """Render the colour image of ``camera``, uint8 (H, W, 3), row 0 = image top."""
    cid, r = _renderer_for(model, camera, renderer, width, height)
    r.update_scene(data, camera=cid)
    return np.asarray(r.render())


def render_segmentation(model, data, camera, renderer=None, *, width=None, height=None):
    """Per-pixel body id (H, W) int32, -1 where no geom is seen.

    Ground truth for tests and benchmarks only; gdil's perception never uses it.
    """
    cid, r = _renderer_for(model, camera, renderer, width, height)
    r.update_scene(data, camera=cid)
    r.enable_segmentation_rendering()
    try:
        seg = np.asarray(r.render())
    finally:
        r.disable_segmentation_rendering()
    objid, objtype = seg[..., 0], seg[..., 1]
    body = np.full(objid.shape, -1, dtype=np.int32)
    is_geom = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid >= 0)
    body[is_geom] = model.geom_bodyid[objid[is_geom]]
    return body


def _base_id(model: mujoco.MjModel, base: str | None) -> int:
    if base is None:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "panda_link0")
        return max(bid, 0)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base)
    if bid < 0:
        raise InvalidInputError(f"base: no body named {base!r}")
    return bid


def body_pose(model: mujoco.MjModel, data: mujoco.MjData, body: str | int) -> np.ndarray:
    """World pose (4, 4) of a body from ``data`` (after forward kinematics)."""
    bid = body if isinstance(body, (int, np.integer)) else model.body(body).id
    T = np.eye(4)
    T[:3, :3] = data.xmat[bid].reshape(3, 3)
    T[:3, 3] = data.xpos[bid]
    return T


def camera_pose(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str | int,
    *,
    base: str | None = None,
) -> np.ndarray:
    """^B T_C: pose (4, 4) of the camera's optical frame in the robot base frame.

    For a camera fixed to a body (the eye-in-hand case) this is the body's pose
    in ``data`` (forward kinematics of the current ``qpos``) composed with the
    model's hand-eye transform :func:`hand_eye`, so :func:`mujoco.mj_kinematics`
    suffices after changing ``qpos``; tracking cameras use ``cam_xpos``/``cam_xmat``
    (needs :func:`mujoco.mj_forward`). ``base`` is a body name (default
    ``panda_link0`` if present, else the world).
    """
    cid = _camera_id(model, camera)
    if model.cam_mode[cid] == mujoco.mjtCamLight.mjCAMLIGHT_FIXED:
        # Fixed mount: ^W T_C = ^W T_body(q) . ^body T_C; needs only mj_kinematics.
        T_w_c = body_pose(model, data, int(model.cam_bodyid[cid])) @ hand_eye(model, cid)
    else:  # tracking cameras: MuJoCo's own pose (needs mj_camlight / mj_forward)
        T_w_c = np.eye(4)
        T_w_c[:3, :3] = data.cam_xmat[cid].reshape(3, 3) @ _FLIP
        T_w_c[:3, 3] = data.cam_xpos[cid]
    bid = _base_id(model, base)
    if bid == 0:
        return T_w_c
    return np.linalg.inv(body_pose(model, data, bid)) @ T_w_c


def hand_eye(model: mujoco.MjModel, camera: str | int) -> np.ndarray:
    """^E T_C: fixed pose (4, 4) of the optical frame in the frame of the camera's body."""
    cid = _camera_id(model, camera)
    T = np.eye(4)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, model.cam_quat[cid])
    T[:3, :3] = R.reshape(3, 3) @ _FLIP
    T[:3, 3] = model.cam_pos[cid]
    return T


@dataclass
class Observation:
    """One look: the depth image, the camera model and pose, and the segmentation."""

    depth: np.ndarray
    intrinsics: Intrinsics
    T_base_cam: np.ndarray
    segmentation: Segmentation

    @property
    def objects(self) -> list[np.ndarray]:
        return self.segmentation.objects


def observe(
    model,
    data,
    camera: str | int,
    config: PerceptionConfig | None = None,
    *,
    renderer=None,
    base: str | None = None,
    noise=None,
) -> Observation:
    """Render ``camera``'s depth in the current state and extract the objects.

    Works on any MuJoCo model; ``base`` names the robot base body (default
    ``panda_link0`` when present, else the world). ``noise`` is an optional
    callable on the depth image (e.g. :class:`gdil.perception.camera.DepthNoise`).
    ``data`` must be forward-evaluated (``mj_forward``) for the current state.
    """
    if renderer is not None:
        K = intrinsics(model, camera, renderer.width, renderer.height)
    else:
        K = intrinsics(model, camera)
        renderer = make_renderer(model, K)
    depth = render_depth(model, data, camera, renderer)
    if noise is not None:
        depth = noise(depth)
    T = camera_pose(model, data, camera, base=base)
    return Observation(depth, K, T, segment_depth(depth, K, T, config))


def arm_qpos(model: Any, data: Any, joint_names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Read the arm configuration from ``data`` by joint names, shape (n,)."""
    q = []
    for name in joint_names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise InvalidInputError(f"joint {name!r} not found in the MuJoCo model")
        q.append(float(data.qpos[model.jnt_qposadr[jid]]))
    return np.array(q)


def detect_from_camera(
    detector: GraspDetector,
    model: Any,
    data: Any,
    camera: str | int,
    q_current: Any = None,
    *,
    perception: Any = None,
    renderer: Any = None,
    base: str | None = None,
    noise: Any = None,
    joint_names: list[str] | tuple[str, ...] | None = None,
) -> DetectionResult:
    """Render ``camera``'s depth, segment the objects and detect their grasps.

    Args:
        detector: the :class:`GraspDetector`.
        model, data: MuJoCo model and (forward-evaluated) data.
        camera: camera name or id (e.g. the wrist camera ``"wrist"``).
        q_current: arm configuration, shape (n,); ``None`` reads it from ``data``
            through ``joint_names`` (default: the robot's joint names).
        perception: :class:`gdil.perception.PerceptionConfig` (table, workspace,
            clustering).
        renderer: a reusable ``mujoco.Renderer`` (saves ~0.3 s of set-up per call).
        base: robot base body (default ``panda_link0`` when present).
        noise: optional depth-noise callable (e.g. :class:`gdil.perception.camera.DepthNoise`).

    Returns:
        :class:`DetectionResult`; ``extras["observation"]`` holds the depth image,
        intrinsics, camera pose and segmentation, ``extras["perception_s"]`` its time.
    """
    t0 = time.perf_counter()
    obs = observe(model, data, camera, perception, renderer=renderer, base=base, noise=noise)
    t1 = time.perf_counter()
    if q_current is None:
        names = joint_names
        if names is None:
            names = getattr(detector.robot, "joint_names", None)
            names = names() if callable(names) else names
        q_current = arm_qpos(model, data, list(names))
    res = detector.detect(obs.objects, q_current)
    res.extras["observation"] = obs
    res.extras["perception_s"] = t1 - t0
    res.extras["total_s"] = time.perf_counter() - t0
    return res


__all__ = [
    "Observation",
    "arm_qpos",
    "body_pose",
    "camera_pose",
    "detect_from_camera",
    "hand_eye",
    "intrinsics",
    "make_renderer",
    "observe",
    "render_depth",
    "render_rgb",
    "render_segmentation",
]
