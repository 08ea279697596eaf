"""Camera model: intrinsics, depth rendering, back-projection (Eq. 27), poses, noise."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.perception.camera import DepthNoise, Intrinsics, backproject, to_base
from gdil.sim import box, build_scene
from gdil.sim.camera import (
    camera_pose,
    hand_eye,
    intrinsics,
    make_renderer,
    render_depth,
    render_segmentation,
)
from gdil.sim.look import coverage, look_pose


def _user_model(cam_pos=(0.1, -0.05, 0.5), box_pos=(0.15, 0.05, 0.02), half=0.02):
    """A user-made world (not gdil.scene): a box on the floor under a fixed camera."""
    spec = mujoco.MjSpec()
    w = spec.worldbody
    w.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(2, 2, 0.1))
    w.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=(half, half, half), pos=box_pos)
    w.add_camera(name="top", pos=cam_pos, fovy=45.0, resolution=(320, 240))
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def test_intrinsics_from_fovy():
    s = build_scene([])
    K = intrinsics(s.model, "wrist")
    f = 240 / math.tan(math.radians(29))
    assert K.fx == pytest.approx(432.97, abs=0.01) and K.fx == pytest.approx(f)
    assert (K.cx, K.cy, K.width, K.height) == (319.5, 239.5, 640, 480)
    K2 = intrinsics(s.model, "wrist", 320, 240)
    assert K2.fy == pytest.approx(f / 2) and K2.cx == 159.5
    np.testing.assert_allclose(K.matrix[0], [K.fx, 0, 319.5])
    with pytest.raises(InvalidInputError):
        intrinsics(s.model, "nope")


def test_user_scene_backprojection_and_row_order():
    m, d = _user_model()
    K = intrinsics(m, "top")
    r = make_renderer(m, K)
    depth = render_depth(m, d, "top", r)
    assert depth.shape == (240, 320) and depth.dtype == np.float32
    seg = render_segmentation(m, d, "top", r)
    r.close()
    assert (seg == 0).all()  # every geom here belongs to the world body
    near = depth < 0.4601  # the box top is 0.46 m below the camera; its sides are deeper
    # world +y is image up for this camera, the box is at +y: its pixels are in the top half
    assert np.flatnonzero(near.any(axis=1)).max() < 120
    pts, idx = backproject(depth, K, return_index=True)
    T = camera_pose(m, d, "top")
    pb = to_base(pts, T)
    top = pb[near.ravel()[idx]]
    np.testing.assert_allclose(top[:, 2], 0.04, atol=1e-3)
    # footprint of the top face: [0.13, 0.17] x [0.03, 0.07] within one pixel (~1.5 mm)
    np.testing.assert_allclose(top[:, :2].min(0), [0.13, 0.03], atol=1.6e-3)
    np.testing.assert_allclose(top[:, :2].max(0), [0.17, 0.07], atol=1.6e-3)


def test_optical_frame_convention():
    m, d = _user_model()
    T = camera_pose(m, d, "top")
    # MuJoCo camera with identity orientation looks down -z with y up:
    # optical z = world -z, optical y (image down) = world -y.
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.1, -0.05, 0.5])
    K = intrinsics(m, "top")
    p = np.array([[0.01, -0.02, 0.4], [0.0, 0.0, 1.0]])
    uv = K.project(p)
    np.testing.assert_allclose(uv[1], [K.cx, K.cy])
    depth = np.zeros((K.height, K.width), np.float32)
    u, v = np.round(uv[0]).astype(int)
    depth[v, u] = 0.4
    back = backproject(depth, K)
    np.testing.assert_allclose(back[0, :2], p[0, :2], atol=0.4 / K.fx)


def test_wrist_camera_box_top_accuracy():
    cube = box("cube", (0.04, 0.04, 0.04), x=0.5, y=0.08, yaw=0.0)
    s = build_scene([cube])
    m, d = s.model, s.data
    q = look_pose(s)
    assert coverage(s, q) == pytest.approx(1.0)
    d.qpos[s.arm_qpos_adr] = q
    mujoco.mj_forward(m, d)
    K = intrinsics(m, s.camera)
    r = make_renderer(m, K)
    depth = render_depth(m, d, s.camera, r)
    seg = render_segmentation(m, d, s.camera, r).ravel()
    r.close()
    T = camera_pose(m, d, s.camera)
    # ^B T_C = ^B T_hand(q) . ^hand T_C
    hand = np.eye(4)
    hand[:3, :3] = d.xmat[m.body(s.hand_body).id].reshape(3, 3)
    hand[:3, 3] = d.xpos[m.body(s.hand_body).id]
    np.testing.assert_allclose(T, hand @ hand_eye(m, s.camera), atol=1e-12)
    pts, idx = backproject(depth, K, min_depth=0.1, return_index=True)
    pb = to_base(pts, T)
    mine = pb[seg[idx] == m.body("cube").id]
    # the top face dominates the cube's pixels: its height is exact
    assert abs(np.median(mine[:, 2]) - 0.04) < 1e-4 and mine[:, 2].max() < 0.0401
    top = mine[mine[:, 2] > 0.039]
    assert len(top) > 300
    assert np.abs(top[:, 2] - 0.04).max() < 1e-3
    np.testing.assert_allclose(top[:, :2].mean(0), [0.5, 0.08], atol=1e-3)


def test_backproject_bad_input_and_missing():
    K = Intrinsics(100.0, 100.0, 1.5, 1.5, 4, 4)
    d = np.full((4, 4), 0.5)
    d[0, 0] = 0.0
    d[1, 1] = np.nan
    pts, idx = backproject(d, K, return_index=True)
    assert len(pts) == 14 and 0 not in idx and 5 not in idx
    np.testing.assert_allclose(pts[idx == 15][0], [1.5 * 0.5 / 100, 1.5 * 0.5 / 100, 0.5])
    with pytest.raises(InvalidInputError):
        backproject(np.zeros((3, 4)), K)
    with pytest.raises(InvalidInputError):
        backproject(np.zeros(16), K)


def test_to_base_roundtrip(rng):
    p = rng.normal(size=(50, 3))
    a = 0.7
    T = np.eye(4)
    T[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = (0.1, 0.2, 0.3)
    q = to_base(p, T)
    np.testing.assert_allclose(to_base(q, np.linalg.inv(T)), p, atol=1e-12)
    np.testing.assert_allclose(q, p @ T[:3, :3].T + T[:3, 3], atol=1e-12)


def test_depth_noise():
    depth = np.full((120, 160), 0.6, np.float32)
    depth[40:80, 60:100] = 0.55
    a = DepthNoise(sigma=0.002, dropout=0.05, seed=3)(depth)
    b = DepthNoise(sigma=0.002, dropout=0.05, seed=3)(depth)
    np.testing.assert_array_equal(a, b)
    missing = a == 0
    assert 0.03 < missing.mean() < 0.1
    err = (a - depth)[~missing]
    assert 0.0005 < err.std() < 0.003
    n = DepthNoise(sigma=0.0, dropout=0.0, edge_dropout=0.0, missing=np.nan)(depth)
    np.testing.assert_allclose(n, depth, atol=5e-4)
    e = DepthNoise(sigma=0.0, dropout=0.0, edge_dropout=1.0, missing=np.nan)(depth)
    assert np.isnan(e[40, 70]) and not np.isnan(e[60, 70])


def test_intrinsics_sensorsize_camera_matches_render():
    spec = mujoco.MjSpec()
    w = spec.worldbody
    w.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(2, 2, 0.1))
    w.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.01, 0.01, 0.01), pos=(0.05, 0.03, 0.01))
    c = w.add_camera(name="c", pos=(0, 0, 0.5), resolution=(320, 240))
    c.sensor_size = (0.0048, 0.0036)
    c.focal_length = (0.004, 0.0042)
    c.principal_length = (0.0003, -0.0002)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    K = intrinsics(m, "c")
    r = make_renderer(m, K)
    depth = render_depth(m, d, "c", r)
    r.close()
    v, u = np.nonzero(depth < 0.4801)
    T = camera_pose(m, d, "c")
    p = (np.array([0.05, 0.03, 0.02]) - T[:3, 3]) @ T[:3, :3]
    np.testing.assert_allclose(K.project(p[None])[0], [u.mean(), v.mean()], atol=0.6)


def test_headless_rendering_when_mujoco_is_imported_first():
    import os
    import subprocess
    import sys

    code = (
        "import mujoco\n"
        "from gdil.sim import build_scene\n"
        "from gdil.sim.camera import intrinsics, make_renderer, render_depth\n"
        "s = build_scene([])\n"
        "r = make_renderer(s.model, intrinsics(s.model, 'wrist', 64, 48))\n"
        "print(render_depth(s.model, s.data, 'wrist', r).shape)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    env.pop("PYOPENGL_PLATFORM", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "(48, 64)" in out.stdout
