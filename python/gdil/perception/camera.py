"""Pinhole camera model, depth rendering and back-projection (spec §2.1, Eq. 27).

Works with any MuJoCo model, data and camera name (not only :mod:`gdil.scene`).

Frames and conventions
----------------------
* **Optical frame {C}** (the one every function here returns): x right, y down,
  z forward along the optical axis (OpenCV / ROS ``*_optical_frame``). MuJoCo's
  own camera frame looks along -z with y up; ``R_C = R_mujoco · diag(1, -1, -1)``.
* **Pixels**: ``u`` = column index (0 = left), ``v`` = row index (0 = image top).
  Pixel (u, v) covers [u, u+1) x [v, v+1); its centre in *integer-index*
  coordinates is (u, v), so the principal point of a W x H MuJoCo camera is
  ``cx = W/2 - 0.5``, ``cy = H/2 - 0.5`` (319.5, 239.5 at 640 x 480).
* **Depth** is planar (distance along the optical axis, not the ray length), in
  metres, as MuJoCo renders it; :func:`render_depth` returns row 0 = image top.
* **Base frame {B}**: the pose of a base body (``panda_link0`` by default, the
  world if the model has none). ``^B T_C = ^B T_E(q) · ^E T_C``: MuJoCo evaluates
  exactly this composition when the camera is attached to the hand, so
  :func:`camera_pose` reads it from ``data`` after forward kinematics, and
  :func:`hand_eye` gives the fixed ^E T_C from the model.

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
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from ._validation import as_float_array
from .errors import InvalidInputError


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


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (integer-index pixel centres, see module doc)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_mujoco(
        cls,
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
            return cls(float(fx), float(fy), float(cx), float(cy), w, h)
        fovy = math.radians(float(model.cam_fovy[cid]))
        f = (h / 2) / math.tan(fovy / 2)
        return cls(f, f, w / 2 - 0.5, h / 2 - 0.5, w, h)

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (u, v) of optical-frame points (n, 3) -> (n, 2)."""
        p = as_float_array("points", points, ndim=2, shape=(None, 3))
        z = p[:, 2]
        return np.c_[self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy]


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


@lru_cache(maxsize=8)
def _rays(K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel (u - cx) / fx and (v - cy) / fy, flattened row-major."""
    u = (np.arange(K.width) - K.cx) / K.fx
    v = (np.arange(K.height) - K.cy) / K.fy
    return np.tile(u, K.height), np.repeat(v, K.width)


def backproject(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    *,
    min_depth: float = 0.0,
    max_depth: float = np.inf,
    return_index: bool = False,
):
    """Back-project a depth image to optical-frame points by Eq. (27).

    ``x = d (u - cx) / fx``, ``y = d (v - cy) / fy``, ``z = d`` for every pixel
    (u = column, v = row) whose depth is finite and in (``min_depth``,
    ``max_depth``); 0 and NaN mark missing pixels.

    Args:
        depth: array, shape (H, W), metres (planar depth).
        intrinsics: the camera's :class:`Intrinsics` (size must match).
        min_depth, max_depth: valid range (m), exclusive.
        return_index: also return the flat pixel index (v * W + u) of each point.

    Returns:
        points : array, shape (N, 3), in the optical frame; and, with
        ``return_index``, index : array, shape (N,), int64.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise InvalidInputError(f"depth must be 2-D (H, W), got shape {d.shape}")
    if d.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"depth is {d.shape[1]} x {d.shape[0]} but the intrinsics are "
            f"{intrinsics.width} x {intrinsics.height}"
        )
    flat = d.astype(np.float64, copy=False).ravel()
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(flat) & (flat > max(min_depth, 0.0)) & (flat < max_depth)
    idx = np.flatnonzero(valid)
    z = flat[idx]
    rx, ry = _rays(intrinsics)
    pts = np.empty((idx.size, 3))
    pts[:, 0] = rx[idx] * z
    pts[:, 1] = ry[idx] * z
    pts[:, 2] = z
    return (pts, idx) if return_index else pts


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


def to_base(points: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """Transform optical-frame points (n, 3) to the base frame with ^B T_C (4, 4)."""
    p = as_float_array("points", points, ndim=2, shape=(None, 3), finite=False)
    T = as_float_array("T_base_cam", T_base_cam, shape=(4, 4))
    # Column arithmetic instead of ``p @ R.T``: a BLAS call with an inner size of
    # 3 is slow (and thread-hungry) for the ~300k points of a 640 x 480 image.
    out = np.empty_like(p)
    for i in range(3):
        out[:, i] = p[:, 0] * T[i, 0] + p[:, 1] * T[i, 1] + p[:, 2] * T[i, 2] + T[i, 3]
    return out


@dataclass
class DepthNoise:
    """D435i-like depth corruption for robustness tests.

    Each valid pixel gets Gaussian noise of standard deviation
    ``sigma * z`` (+ ``sigma_quadratic * z**2``), is quantised to ``quantum``
    (1 mm, the D435 depth unit) and dropped (set to ``missing``: 0 or NaN) with
    probability ``dropout``; pixels beside depth edges (jump > ``edge_jump``) are
    dropped with probability ``edge_dropout``, like the D435's invalid band at
    object borders.
    """

    sigma: float = 0.002
    dropout: float = 0.01
    seed: int | None = 0
    sigma_quadratic: float = 0.0
    quantum: float = 0.001
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    missing: float = 0.0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        d = np.array(depth, dtype=np.float32, copy=True)
        valid = np.isfinite(d) & (d > 0)
        z = d[valid].astype(np.float64)
        std = self.sigma * z + self.sigma_quadratic * z * z
        z = z + self._rng.standard_normal(z.size) * std
        if self.quantum > 0:
            z = np.round(z / self.quantum) * self.quantum
        d[valid] = z
        drop = self._rng.random(d.shape) < self.dropout
        if self.edge_dropout > 0:
            dd = np.where(np.isfinite(depth), depth, 0.0)
            edge = np.zeros(d.shape, dtype=bool)
            gx = np.abs(np.diff(dd, axis=1)) > self.edge_jump
            gy = np.abs(np.diff(dd, axis=0)) > self.edge_jump
            edge[:, 1:] |= gx
            edge[:, :-1] |= gx
            edge[1:, :] |= gy
            edge[:-1, :] |= gy
            drop |= edge & (self._rng.random(d.shape) < self.edge_dropout)
        d[drop | ~valid] = self.missing
        return d


__all__ = [
    "DepthNoise",
    "Intrinsics",
    "backproject",
    "body_pose",
    "camera_pose",
    "hand_eye",
    "make_renderer",
    "render_depth",
    "render_rgb",
    "render_segmentation",
    "to_base",
]
