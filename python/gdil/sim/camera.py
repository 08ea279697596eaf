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
if mujoco was imported first, :mod:`gdil.sim.gl` switches MuJoCo's renderer to
EGL itself (mujoco 3.x and 4.x). Set ``MUJOCO_GL`` (``egl``, ``osmesa``, ``glfw``)
to choose. Debian packages: ``libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri``.

A user's own scene
------------------
Every function takes a raw ``MjModel``/``MjData`` or a simulator wrapper holding
them (:func:`gdil.sim.arm.unwrap`). A camera without a ``resolution`` renders at
:data:`DEFAULT_SIZE`; the model's offscreen buffer is enlarged when an image is
larger than it. The robot base and arm joints are found in the model
(:func:`gdil.sim.arm.find_arm`). Depth and segmentation renders draw only what a
depth camera sees: no sites, no decorations, no geom whose alpha is below
:data:`MIN_ALPHA` (MuJoCo still draws the negative-alpha markers some suites use
to hide them), no geom of a disabled group. :func:`observe` removes the robot's
own pixels (segmentation render → geoms of the robot's bodies).
"""

from __future__ import annotations

import math
import time
from typing import Any

import mujoco
import numpy as np

from ..errors import InvalidInputError
from ..grasp import DetectionResult, GraspDetector
from ..perception.camera import DepthNoise, Intrinsics
from ..perception.segmentation import Observation, PerceptionConfig
from .arm import ArmNotFoundError, find_arm, unwrap
from .gl import ensure_headless_gl, new_renderer

ensure_headless_gl()  # mujoco imported before gdil: switch its GLFW context to EGL

#: Image size (width, height) for a camera without a ``resolution`` (MuJoCo's 1 x 1).
DEFAULT_SIZE = (640, 480)
#: Smallest image side accepted (pixels): smaller renders are a configuration slip.
MIN_SIDE = 16
#: Depth renders skip geoms whose alpha is below this (transparent or hidden markers).
MIN_ALPHA = 0.5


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

    The size defaults to the camera's ``resolution``, or :data:`DEFAULT_SIZE` for a
    camera without one (MuJoCo's 1 x 1). For a ``fovy`` camera
    ``fy = (H/2) / tan(fovy/2)`` and square pixels (``fx = fy``); for a camera
    with ``sensorsize`` set, ``focal``/``principal`` are converted to pixels.
    """
    model, _ = unwrap(model)
    cid = _camera_id(model, camera)
    w, h = image_size(model, cid, width, height)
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


def image_size(
    model: mujoco.MjModel, camera: str | int, width: int | None, height: int | None
) -> tuple[int, int]:
    """(width, height) to render ``camera`` at: the arguments, else its ``resolution``,
    else :data:`DEFAULT_SIZE`; sides below :data:`MIN_SIDE` are refused."""
    cid = _camera_id(model, camera)
    res = model.cam_resolution[cid]
    if width is None and height is None and tuple(res) == (1, 1):  # no resolution given
        w, h = DEFAULT_SIZE
    else:
        w = int(res[0] if width is None else width)
        h = int(res[1] if height is None else height)
    if w < MIN_SIDE or h < MIN_SIDE:
        raise InvalidInputError(
            f"image size {w} x {h} of camera {camera!r} is degenerate (each side must be "
            f">= {MIN_SIDE} px); pass width=, height= or set the camera's resolution"
        )
    return w, h


def make_renderer(model: mujoco.MjModel, intrinsics: Intrinsics) -> mujoco.Renderer:
    """A :class:`mujoco.Renderer` of the intrinsics' size (height first in MuJoCo).

    The model's offscreen buffer (``visual/global offwidth, offheight``) is
    enlarged to the image size when it is smaller.
    """
    model, _ = unwrap(model)
    g = model.vis.global_
    g.offwidth = max(int(g.offwidth), intrinsics.width)
    g.offheight = max(int(g.offheight), intrinsics.height)
    return new_renderer(model, intrinsics.height, intrinsics.width)


def _renderer_for(model, camera, renderer, width, height):
    cid = _camera_id(model, camera)
    if renderer is None:
        renderer = make_renderer(model, intrinsics(model, cid, width, height))
    return cid, renderer


def _sensor_scene(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    r: mujoco.Renderer,
    cid: int,
    min_alpha: float | None,
) -> None:
    """Update ``r``'s scene with only what a depth camera sees (see the module doc);
    ``min_alpha=None``: MuJoCo's whole scene."""
    if min_alpha is None:
        r.update_scene(data, camera=cid)
        return
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0
    r.update_scene(data, camera=cid, scene_option=opt)
    scn = r.scene
    geom = int(mujoco.mjtObj.mjOBJ_GEOM)
    for i in range(scn.ngeom):
        g = scn.geoms[i]
        if g.objtype != geom or g.rgba[3] < min_alpha:
            g.type = mujoco.mjtGeom.mjGEOM_NONE  # not drawn; the scene keeps its slot


def render_depth(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str | int,
    renderer: mujoco.Renderer | None = None,
    *,
    width: int | None = None,
    height: int | None = None,
    min_alpha: float | None = MIN_ALPHA,
) -> np.ndarray:
    """Render the planar depth image of ``camera`` (metres, float32, shape (H, W)).

    Row 0 is the image top (MuJoCo's bottom-up OpenGL buffer is flipped by
    :class:`mujoco.Renderer`). Pass a ``renderer`` to reuse its GL context
    (creating one costs far more than a frame); its size sets the image size.
    Pixels that see nothing hold the far-clip distance. Only what a depth camera
    sees is drawn (module doc; ``min_alpha``); ``min_alpha=None`` draws MuJoCo's
    whole scene (sites and markers included).
    """
    model, data = unwrap(model, data)
    cid, r = _renderer_for(model, camera, renderer, width, height)
    _sensor_scene(model, data, r, cid, min_alpha)
    r.enable_depth_rendering()
    try:
        depth = r.render()
    finally:
        r.disable_depth_rendering()
    return np.asarray(depth, dtype=np.float32)


def render_rgb(model, data, camera, renderer=None, *, width=None, height=None) -> np.ndarray:
    """Render the colour image of ``camera``, uint8 (H, W, 3), row 0 = image top."""
    model, data = unwrap(model, data)
    cid, r = _renderer_for(model, camera, renderer, width, height)
    r.update_scene(data, camera=cid)
    return np.asarray(r.render())


def render_geoms(
    model, data, camera, renderer=None, *, width=None, height=None, min_alpha=MIN_ALPHA
) -> np.ndarray:
    """Per-pixel geom id (H, W) int32, -1 where no geom is seen.

    Drawn like :func:`render_depth` (only what a depth camera sees, unless
    ``min_alpha=None``), so its pixels match the depth image's.
    """
    model, data = unwrap(model, data)
    cid, r = _renderer_for(model, camera, renderer, width, height)
    _sensor_scene(model, data, r, cid, min_alpha)
    r.enable_segmentation_rendering()
    try:
        seg = np.asarray(r.render())
    finally:
        r.disable_segmentation_rendering()
    objid, objtype = seg[..., 0], seg[..., 1]
    out = np.full(objid.shape, -1, dtype=np.int32)
    is_geom = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid >= 0)
    out[is_geom] = objid[is_geom]
    return out


def render_segmentation(
    model, data, camera, renderer=None, *, width=None, height=None, min_alpha=MIN_ALPHA
):
    """Per-pixel body id (H, W) int32, -1 where no geom is seen (see :func:`render_geoms`).

    Ground truth for tests and benchmarks; :func:`observe` uses the geom render
    only to remove the robot's own pixels.
    """
    model, data = unwrap(model, data)
    geoms = render_geoms(
        model, data, camera, renderer, width=width, height=height, min_alpha=min_alpha
    )
    body = np.full(geoms.shape, -1, dtype=np.int32)
    seen = geoms >= 0
    body[seen] = model.geom_bodyid[geoms[seen]]
    return body


def _find_arm(model: mujoco.MjModel, base: str | None, joint_names=None, robot_joints=None):
    """The arm in ``model``, or ``None`` when it has no arm at all (a robot-less scene)."""
    kw = {} if robot_joints is None else {"robot_joints": tuple(robot_joints)}
    try:
        return find_arm(model, joint_names, base=base, **kw)
    except ArmNotFoundError as exc:
        if joint_names is None and str(exc).startswith("no arm found"):
            return None
        raise


def _base_id(model: mujoco.MjModel, base: str | None) -> int:
    if base == "world":
        return 0
    if base is not None:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base)
        if bid < 0:
            raise InvalidInputError(f"base: no body named {base!r}")
        return bid
    arm = _find_arm(model, None)
    return 0 if arm is None else arm.base_id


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
    (needs :func:`mujoco.mj_forward`). ``base`` is a body name or ``"world"``;
    default: the arm's base found in the model (:func:`gdil.sim.arm.find_arm`, the
    parent body of the first arm joint), the world if the model has no arm.
    """
    model, data = unwrap(model, data)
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


def observe(
    model,
    data,
    camera: str | int,
    config: PerceptionConfig | None = None,
    *,
    renderer=None,
    base: str | None = None,
    noise=None,
    joint_names: list[str] | tuple[str, ...] | None = None,
    robot_joints: list[str] | tuple[str, ...] | None = None,
) -> Observation:
    """Render ``camera``'s depth in the current state and extract the objects.

    Works on any MuJoCo model (or a wrapper holding one). ``base`` names the robot
    base body (default: found from the arm, :func:`gdil.sim.arm.find_arm`, with
    ``joint_names``/``robot_joints``; the world for a scene without an arm).
    With ``config.self_filter`` (default) a geom render of the same view marks
    the pixels of the robot's bodies (the base's subtree), which are dropped.
    ``noise`` is an optional callable on the depth image (e.g.
    :class:`gdil.perception.camera.DepthNoise`). ``data`` must be forward-evaluated
    (``mj_forward``) for the current state. The observation's ``sensing_s`` is
    the time spent rendering (and corrupting) the images, the simulator's share
    of the look (:mod:`gdil.plan.phases`); the segmentation is not in it.
    """
    t0 = time.perf_counter()
    model, data = unwrap(model, data)
    cfg = PerceptionConfig() if config is None else config
    if renderer is not None:
        K = intrinsics(model, camera, renderer.width, renderer.height)
    else:
        K = intrinsics(model, camera)
        renderer = make_renderer(model, K)
    arm = _find_arm(model, None if base == "world" else base, joint_names, robot_joints)
    depth = render_depth(model, data, camera, renderer)
    robot = None
    if cfg.self_filter and arm is not None:
        geoms = render_geoms(model, data, camera, renderer)
        robot_geom = arm.geom_mask(model)
        robot = (geoms >= 0) & robot_geom[np.maximum(geoms, 0)]
    if isinstance(noise, DepthNoise):
        depth = noise(depth, K)  # the stereo shadow and the tilt need the intrinsics
    elif noise is not None:
        depth = noise(depth)
    if base is None and arm is not None:
        base = arm.base
    T = camera_pose(model, data, camera, base=base)
    sensing = time.perf_counter() - t0
    return Observation.from_depth(depth, K, T, cfg, exclude=robot, sensing_s=sensing)


def arm_qpos(model: Any, data: Any, joint_names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Read the arm configuration from ``data`` by joint names, shape (n,)."""
    model, data = unwrap(model, data)
    return find_arm(model, joint_names).qpos(data)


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
        model, data: MuJoCo model and (forward-evaluated) data, or a simulator
            wrapper holding them.
        camera: camera name or id (e.g. the wrist camera ``"wrist"``).
        q_current: arm configuration, shape (n,); ``None`` reads it from ``data``
            at the arm's joints: ``joint_names``, or found in the model by the
            suffixes of the robot's joint names or by kinematic structure
            (:func:`gdil.sim.arm.find_arm`; ambiguity is an error listing the
            candidates).
        perception: :class:`gdil.perception.PerceptionConfig` (table, workspace,
            clustering, self-filter).
        renderer: a reusable ``mujoco.Renderer`` (saves ~0.3 s of set-up per call).
        base: robot base body (default: the parent body of the arm's first joint).
        noise: optional depth-noise callable (e.g. :class:`gdil.perception.camera.DepthNoise`).

    The table height the segmentation used (given or estimated) is the one the
    grasp heights use, unless ``GraspConfig.table_z`` is set.

    Returns:
        :class:`DetectionResult`; ``extras["observation"]`` holds the depth image,
        intrinsics, camera pose and segmentation, ``extras["perception_s"]`` its time.
    """
    t0 = time.perf_counter()
    model, data = unwrap(model, data)
    names = getattr(detector.robot, "joint_names", None)
    names = names() if callable(names) else names
    obs = observe(
        model,
        data,
        camera,
        perception,
        renderer=renderer,
        base=base,
        noise=noise,
        joint_names=joint_names,
        robot_joints=names,
    )
    t1 = time.perf_counter()
    if q_current is None:
        arm = _find_arm(model, None if base == "world" else base, joint_names, names)
        if arm is None:
            raise ArmNotFoundError(
                "q_current=None: no arm found in the MuJoCo model to read the "
                "configuration from; pass q_current or joint_names"
            )
        q_current = arm.qpos(data)
    res = detector.detect(obs.objects, q_current, table_z=obs.table_height)
    res.extras["observation"] = obs
    res.extras["perception_s"] = t1 - t0
    res.extras["total_s"] = time.perf_counter() - t0
    return res


__all__ = [
    "DEFAULT_SIZE",
    "MIN_ALPHA",
    "Observation",
    "image_size",
    "render_geoms",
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
