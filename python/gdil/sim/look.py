"""Look-out poses: arm configurations from which the wrist camera sees the table.

The wrist camera (fovy 58 deg at 640 x 480, so 72.9 deg horizontally) looking
straight down from height h sees a 1.48 h x 1.11 h patch. Covering the whole
0.9 m x 0.6 m table needs h >= 0.61 m with the image width along the table's
length; :func:`look_pose` puts the camera 0.68 m above the table centre by default.
:func:`coverage` measures the visible fraction of the table for any configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import NumericalError
from ..perception.camera import Intrinsics, looking_down
from ..robot.franka import panda
from ..robot.model import Robot
from .arm import find_arm
from .camera import camera_pose, intrinsics, make_renderer, render_depth, render_geoms, render_rgb
from .ik import site_pose

#: Default camera height above the table for :func:`look_pose` (m).
LOOK_HEIGHT = 0.68


def look_target(
    scene,
    *,
    center: tuple[float, float] | None = None,
    height: float = LOOK_HEIGHT,
) -> np.ndarray:
    """The TCP pose (4, 4) at which the wrist camera looks straight down at ``center``.

    The camera's optical axis is vertical, ``height`` above the table top, over
    ``center`` (default: the table centre), with the image x axis along world +x
    (the table's 0.9 m side). The camera-to-TCP transform (both are rigid on
    the hand) is read from the scene's model.
    """
    if scene.camera is None:
        raise NumericalError("the scene has no wrist camera")
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = scene.data.qpos
    d.qpos[scene.arm_qpos_adr] = scene.home
    mujoco.mj_kinematics(m, d)
    T_w_cam = camera_pose(m, d, scene.camera, base=None)
    T_cam_tcp = np.linalg.inv(T_w_cam) @ site_pose(m, d, scene.tcp_site)
    cx, cy = scene.table.center if center is None else center
    return looking_down(cx, cy, scene.table.height + height) @ T_cam_tcp


def look_pose(
    scene,
    *,
    center: tuple[float, float] | None = None,
    height: float = LOOK_HEIGHT,
    q0: np.ndarray | None = None,
    robot: Robot | None = None,
) -> np.ndarray:
    """A configuration (7,) at :func:`look_target`, solved by the robot model's IK.

    ``robot``: the arm model whose damped-least-squares IK (:meth:`gdil.Robot.ik`)
    solves it (default: the Panda, the model the planners use); ``q0``: its
    start (default: the scene's home configuration).
    """
    robot = panda() if robot is None else robot
    target = look_target(scene, center=center, height=height)
    start = scene.home if q0 is None else np.asarray(q0, dtype=float)
    sol = robot.ik(target, start)
    if not sol.converged:
        raise NumericalError(
            f"look_pose: no IK solution (error {float(sol.position_error) * 1000:.1f} mm, "
            f"{float(sol.orientation_error):.3f} rad)"
        )
    return np.asarray(sol.q, dtype=float)


def coverage(scene, q: np.ndarray, *, step: float = 0.01, margin_px: int = 0) -> float:
    """Fraction of the table top inside the wrist camera's image at configuration ``q``.

    Samples the table on a ``step`` grid, projects it with the camera pose of
    ``q`` (frustum test only, no occlusion).
    """
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = scene.data.qpos
    d.qpos[scene.arm_qpos_adr] = q
    mujoco.mj_kinematics(m, d)
    T = camera_pose(m, d, scene.camera)
    K = intrinsics(m, scene.camera)
    lo, hi = scene.table.lower, scene.table.upper
    xs = np.arange(lo[0] + step / 2, hi[0], step)
    ys = np.arange(lo[1] + step / 2, hi[1], step)
    X, Y = np.meshgrid(xs, ys)
    P = np.c_[X.ravel(), Y.ravel(), np.full(X.size, scene.table.height)]
    Pc = (P - T[:3, 3]) @ T[:3, :3]
    front = Pc[:, 2] > 0
    uv = K.project(Pc[front])
    inside = (
        (uv[:, 0] >= -0.5 + margin_px)
        & (uv[:, 0] <= K.width - 0.5 - margin_px)
        & (uv[:, 1] >= -0.5 + margin_px)
        & (uv[:, 1] <= K.height - 0.5 - margin_px)
    )
    return float(inside.sum() / len(P))


@dataclass(frozen=True)
class LookFrame:
    """What the wrist camera sees from the look-out pose, with the simulator's truth.

    Attributes:
        depth: (H, W) planar depth (m, 0 = none), clean; rgb: (H, W, 3) uint8.
        body: (H, W) int32 body id per pixel, -1 none (ground truth: tests, benchmarks).
        robot: (H, W) bool, the arm's own pixels.
        intrinsics: the camera's K at this size; T_base_cam: its pose (4, 4).
    """

    depth: np.ndarray
    rgb: np.ndarray
    body: np.ndarray
    robot: np.ndarray
    intrinsics: Intrinsics
    T_base_cam: np.ndarray


def look_frame(scene, size: tuple[int, int] = (640, 480)) -> LookFrame:
    """Put the arm of ``scene`` at :func:`look_pose` and render its wrist camera at
    ``size`` (width, height): depth, colour and the body and robot masks of one
    renderer, so their pixels agree."""
    m, d = scene.model, scene.data
    d.qpos[scene.arm_qpos_adr] = look_pose(scene)
    mujoco.mj_forward(m, d)
    K = intrinsics(m, scene.camera, *size)
    r = make_renderer(m, K)
    try:
        depth = render_depth(m, d, scene.camera, r)
        rgb = render_rgb(m, d, scene.camera, r)
        geoms = render_geoms(m, d, scene.camera, r)
    finally:
        r.close()
    seen = np.maximum(geoms, 0)
    body = np.where(geoms >= 0, m.geom_bodyid[seen], -1).astype(np.int32)
    robot = (geoms >= 0) & find_arm(m).geom_mask(m)[seen]
    return LookFrame(depth, rgb, body, robot, K, camera_pose(m, d, scene.camera))
