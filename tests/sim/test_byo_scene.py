"""Bring your own MuJoCo scene (issue 14): right by default, or a clear error.

Every test runs on :mod:`_foreign_scene`, a scene unlike gdil's own: a prefixed
Panda on a pedestal with the table 0.112 m below its base, a camera without a
resolution, negative-alpha marker sites, near-square boxes, a pair 5 mm apart
and a thin-walled open carton.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import warnings

import _foreign_scene as fs
import gdil
import mujoco
import numpy as np
import pytest
from gdil.errors import InvalidInputError, NumericalError, UnreachedTargetWarning
from gdil.perception import PerceptionConfig, score_segmentation, segment_depth
from gdil.perception.self_filter import robot_pixels, skeleton
from gdil.sim import camera as cam
from gdil.sim.arm import ArmNotFoundError, find_arm
from gdil.sim.gl import RenderingUnavailableError, new_renderer


def box_cloud(rng, center, size, yaw, noise=0.0, spacing=0.002):
    """Top face and the +x wall of a box (base frame, table z = 0), rotated by ``yaw``."""
    lx, ly, lz = size
    u, v = np.meshgrid(np.arange(-lx / 2, lx / 2, spacing), np.arange(-ly / 2, ly / 2, spacing))
    top = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, lz)])
    a, h = np.meshgrid(np.arange(-ly / 2, ly / 2, spacing), np.arange(0, lz, spacing))
    wall = np.column_stack([np.full(a.size, lx / 2), a.ravel(), h.ravel()])
    p = np.vstack([top, wall])
    c, s = math.cos(yaw), math.sin(yaw)
    p[:, :2] = p[:, :2] @ np.array([[c, s], [-s, c]]) + np.asarray(center)
    return p + rng.normal(0, noise, p.shape) if noise else p


@pytest.fixture(scope="module")
def scene():
    return fs.build_foreign_scene()


@pytest.fixture(scope="module")
def robot():
    return gdil.robots.panda()


@pytest.fixture(scope="module")
def detection(scene, robot):
    return gdil.detect_from_camera(gdil.GraspDetector(robot), scene.model, scene.data, scene.camera)


def _truth_ids(scene) -> dict[int, str]:
    return {scene.model.body(o.name).id: o.name for o in scene.objects}


def _score(scene, obs):
    K = obs.intrinsics
    gt = cam.render_segmentation(
        scene.model, scene.data, scene.camera, width=K.width, height=K.height
    )
    return score_segmentation(obs.segmentation, gt, _truth_ids(scene))


# ---------------------------------------------------------------- 1 import order
_RENDER = """
import os, sys
os.environ.pop("MUJOCO_GL", None); os.environ.pop("PYOPENGL_PLATFORM", None)
os.environ.pop("DISPLAY", None); os.environ.pop("WAYLAND_DISPLAY", None)
if sys.argv[1] == "mujoco-first":
    import mujoco, gdil
else:
    import gdil, mujoco
from gdil.sim.camera import render_depth
spec = mujoco.MjSpec()
spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(1, 1, 0.1))
spec.worldbody.add_camera(name="c", pos=(0, 0, 1), resolution=(64, 48))
m = spec.compile(); d = mujoco.MjData(m); mujoco.mj_forward(m, d)
depth = render_depth(m, d, "c")
assert depth.shape == (48, 64) and abs(float(depth.mean()) - 1.0) < 1e-4, depth.mean()
print("rendered", mujoco.__version__)
"""


def _pythons() -> list[str]:
    """This interpreter, plus any in GDIL_MUJOCO_PYTHONS (os.pathsep-separated), e.g.
    venvs with --system-site-packages and another mujoco (3.2.x, 3.3.x)."""
    extra = [p for p in os.environ.get("GDIL_MUJOCO_PYTHONS", "").split(os.pathsep) if p]
    return [sys.executable, *extra]


@pytest.mark.parametrize("order", ["mujoco-first", "gdil-first"])
@pytest.mark.parametrize("python", _pythons())
def test_render_whichever_is_imported_first(python, order):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run(
        [python, "-c", _RENDER, order], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "rendered" in out.stdout


def test_gl_failure_names_the_fix(monkeypatch):
    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=(0.1, 0, 0))
    with pytest.raises(RenderingUnavailableError, match="MUJOCO_GL=egl"):
        new_renderer(spec.compile(), 48, 64)


# ---------------------------------------------------------------- 2 camera size
def test_camera_without_resolution_gets_a_sensible_size(scene):
    m, d = scene.model, scene.data
    assert tuple(m.cam_resolution[m.camera(scene.camera).id]) == (1, 1)  # MuJoCo's default
    K = cam.intrinsics(m, scene.camera)
    assert (K.width, K.height) == cam.DEFAULT_SIZE
    assert cam.render_depth(m, d, scene.camera).shape == (480, 640)
    # larger than the model's 640 x 480 offscreen buffer: the buffer grows
    depth = cam.render_depth(m, d, scene.camera, width=1280, height=960)
    assert depth.shape == (960, 1280) and m.vis.global_.offwidth >= 1280
    for w, h in ((1, 1), (0, 480), (640, 8)):
        with pytest.raises(InvalidInputError, match="degenerate"):
            cam.intrinsics(m, scene.camera, w, h)


# ---------------------------------------------------------------- 3 base and joints
def test_arm_found_by_suffix_and_by_structure(scene, detection):
    arm = find_arm(scene.model)
    assert arm.joints == fs.ARM_JOINTS and arm.base == "robot0_link0"
    np.testing.assert_allclose(arm.qpos(scene.data), scene.q)
    # q_current=None read the prefixed joints; the camera pose is in the base frame
    np.testing.assert_allclose(detection.q_current, scene.q)
    T = detection.extras["observation"].T_base_cam
    T_world = cam.camera_pose(scene.model, scene.data, scene.camera, base="world")
    np.testing.assert_allclose(fs._T_world_base() @ T, T_world, atol=1e-9)
    # joints named unlike the Panda's: found as the one 7-hinge serial chain
    xml = re.sub(r'"robot0_joint(\d)"', r'"axis_\1"', fs._renamed_panda_xml())
    other = mujoco.MjSpec.from_string(xml).compile()
    assert find_arm(other).joints == tuple(f"axis_{i}" for i in range(1, 8))


def test_two_arms_are_ambiguous_and_listed():
    xml = fs._renamed_panda_xml()
    spec = mujoco.MjSpec.from_string(xml)
    second = mujoco.MjSpec.from_string(xml)
    frame = spec.worldbody.add_frame(pos=(0, 1, 0))
    frame.attach_body(second.body("robot0_link0"), "left/", "")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # attach-conflict notes of mujoco
        m = spec.compile()
    with pytest.raises(ArmNotFoundError, match="2 candidate arms") as err:
        find_arm(m)
    assert "'robot0_joint1'" in str(err.value) and "'left/robot0_joint1'" in str(err.value)
    assert find_arm(m, [f"left/robot0_joint{i}" for i in range(1, 8)]).base == "left/robot0_link0"
    with pytest.raises(ArmNotFoundError, match="no joint"):
        find_arm(m, ["nope"])


# ---------------------------------------------------------------- 4 table height
def test_table_height_estimated_and_used_for_the_grasps(scene, detection):
    obs = detection.extras["observation"]
    assert obs.table_height == pytest.approx(scene.table_z_base, abs=1e-3)
    tops = {o.name: scene.table_z_base + o.size[2] for o in scene.objects if o.kind == "box"}
    for g in detection.grasps:
        near = min(scene.objects, key=lambda o: math.hypot(g.x - o.center[0], g.y - o.center[1]))
        if near.name in tops:  # the grasp is 1 cm below the real top, not above the cube
            assert g.z == pytest.approx(tops[near.name] - 0.01, abs=2e-3)


def test_explicit_table_height_wins(scene, robot):
    m, d = scene.model, scene.data
    obs = cam.observe(m, d, scene.camera, PerceptionConfig(table_height=-0.1))
    assert obs.table_height == -0.1
    det = gdil.GraspDetector(robot, gdil.GraspConfig(table_z=-0.2))
    assert det.table_height(obs.table_height) == -0.2
    # a camera facing a wall sees no table: refused loudly, naming the fix
    T_wall = np.eye(4)
    T_wall[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # optical z along base x
    K = cam.intrinsics(m, scene.camera, 64, 48)
    with pytest.raises(NumericalError, match="table_height"):
        segment_depth(np.full((48, 64), 0.5), K, T_wall)


# ---------------------------------------------------------------- 5 self-filter
def test_robot_pixels_removed_by_segmentation_render_and_by_model(robot):
    s = fs.build_foreign_scene(look_height=0.25)  # the hand low over the table
    m, d = s.model, s.data
    robot_bodies = set(find_arm(m).bodies.tolist())
    r = cam.make_renderer(m, cam.intrinsics(m, fs.AGENTVIEW))
    gt = cam.render_segmentation(m, d, fs.AGENTVIEW, r).ravel()
    raw = cam.observe(m, d, fs.AGENTVIEW, PerceptionConfig(self_filter=False), renderer=r)
    assert any(set(gt[p].tolist()) & robot_bodies for p in raw.segmentation.pixels)
    obs = cam.observe(m, d, fs.AGENTVIEW, renderer=r)
    assert obs.robot_pixels.sum() > 1000
    for p in obs.segmentation.pixels:
        assert not set(gt[p].tolist()) & robot_bodies
    ids = {m.body(o.name).id: o.name for o in s.objects}
    score = score_segmentation(obs.segmentation, gt.reshape(obs.depth.shape), ids)
    assert score.ok and not score.extra
    # a real camera: the same from the robot model (capsules along its skeleton)
    mask = robot_pixels(raw.depth, raw.intrinsics, raw.T_base_cam, skeleton(robot, s.q))
    seg = segment_depth(raw.depth, raw.intrinsics, raw.T_base_cam, exclude=mask)
    for p in seg.pixels:
        assert not set(gt[p].tolist()) & robot_bodies
    assert len(seg) == len(s.objects)


# ---------------------------------------------------------------- 6 invisible things
def test_depth_draws_only_what_a_depth_camera_sees(scene):
    m, d = scene.model, scene.data
    everything = cam.render_depth(m, d, scene.camera, min_alpha=None)
    sensor = cam.render_depth(m, d, scene.camera)
    assert np.count_nonzero(everything < sensor - 0.01) > 500  # the 10 m site cylinder
    obs = cam.observe(m, d, scene.camera)
    assert not _score(scene, obs).extra  # no "object" made of marker sites
    # a transparent geom is not seen either
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(1, 1, 0.1))
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.2, 0.2, 0.2), pos=(0, 0, 0.2), rgba=(1, 1, 1, 0.2)
    )
    spec.worldbody.add_camera(name="c", pos=(0, 0, 1), resolution=(64, 48))
    m2 = spec.compile()
    d2 = mujoco.MjData(m2)
    mujoco.mj_forward(m2, d2)
    assert cam.render_depth(m2, d2, "c").min() == pytest.approx(1.0, abs=1e-4)


# ---------------------------------------------------------------- 7 near-square yaw
def test_near_square_boxes_yaw_within_5_degrees(robot, rng):
    det = gdil.GraspDetector(robot)
    errs = []
    for _ in range(40):
        a = 0.04
        b = a * rng.uniform(1.0, 1.1)
        yaw = rng.uniform(-math.pi, math.pi)
        pts = box_cloud(rng, (0.5, 0.0), (b, a, 0.04), yaw, noise=0.0005)
        g = det.detect([pts], robot.q_home, table_z=0.0).grasps[0]
        errs.append(math.degrees(fs.yaw_error_mod90(g.theta, yaw)))
    assert max(errs) < 5.0, sorted(errs)[-5:]


def test_scene_accuracy(scene, detection):
    """Found / present, centre and yaw errors on the foreign scene (the issue's report)."""
    assert _score(scene, detection.extras["observation"]).ok
    assert len(detection.grasps) == len(scene.objects)
    for o in scene.objects:
        g = min(detection.grasps, key=lambda g: math.hypot(g.x - o.center[0], g.y - o.center[1]))
        assert math.hypot(g.x - o.center[0], g.y - o.center[1]) < 0.003, o.name
        assert math.degrees(fs.yaw_error_mod90(g.theta, o.yaw)) < 5.0, o.name


# ---------------------------------------------------------------- 8 close objects
def test_objects_5mm_apart_found_separately():
    found = present = 0
    for k, yaw in enumerate((0.0, 0.5, 1.0, -0.7)):
        objs = []
        for j, (x, y) in enumerate(((0.46, -0.09), (0.6, -0.07), (0.5, 0.1))):
            c, s = math.cos(yaw), math.sin(yaw)
            off = 0.5 * (0.042 + 0.005)
            for sign, tag in ((-1, "a"), (1, "b")):
                cx, cy = x + sign * off * c, y + sign * off * s
                objs.append(
                    fs.ForeignObject(f"p{j}{tag}", "box", (cx, cy), (0.042, 0.04, 0.04), yaw)
                )
        s_ = fs.build_foreign_scene(objs, look_at=(0.53, 0.0))
        obs = cam.observe(s_.model, s_.data, s_.camera, noise=gdil.perception.DepthNoise(seed=k))
        score = _score(s_, obs)
        present += len(objs)
        found += len(score.found) - len({i for i in score.mixed})
    assert found / present >= 0.95, (found, present)


# ---------------------------------------------------------------- 9 pre-shape
def test_approach_opening_clears_the_carton(scene, robot, detection):
    carton = next(o for o in scene.objects if o.kind == "carton")
    g = min(
        detection.grasps, key=lambda g: math.hypot(g.x - carton.center[0], g.y - carton.center[1])
    )
    # the carton's extent along the jaw closing axis v_min
    v = np.array([-math.sin(g.theta), math.cos(g.theta)])
    ax = np.array([math.cos(carton.yaw), math.sin(carton.yaw)])
    ay = np.array([-math.sin(carton.yaw), math.cos(carton.yaw)])
    extent = abs(float(v @ ax)) * carton.size[0] + abs(float(v @ ay)) * carton.size[1]
    assert g.approach_opening >= extent + 0.01  # ≥ 5 mm per finger
    obj = next(o for o in detection.objects if o.grasp is g)
    det = gdil.GraspDetector(robot)
    assert det.fingers_clear(g.box, obj.points[:, :2], obj.xy)


# ---------------------------------------------------------------- 10 local solves
def test_pose_optimizer_warns_and_offers_a_global_start(robot):
    opt = gdil.PoseOptimizer(robot)
    T = robot.fk(robot.q_home).copy()
    T[:3, 3] = (0.55, 0.25, 0.05)
    with pytest.warns(UnreachedTargetWarning, match="start='ik'"):
        local = opt.solve(T, (0, 0, -1), robot.q_home)
    assert not local.converged
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnreachedTargetWarning)
        sol = opt.solve(T, (0, 0, -1), robot.q_home, start="ik")
    assert sol.converged and sol.position_error < 1e-3
    with pytest.raises(InvalidInputError, match="start"):
        opt.solve(T, (0, 0, -1), robot.q_home, start="global")


# ---------------------------------------------------------------- 11 small things
def test_public_submodules_after_import_gdil():
    code = "import gdil; gdil.perception.segment_depth; gdil.sim.camera.observe; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_simulator_wrappers_are_accepted(scene):
    class Physics:  # like a suite's sim wrapper
        def __init__(self, m, d):
            self.model, self.data = m, d

    class Private:
        def __init__(self, m, d):
            self._model, self._data = m, d

    m, d = scene.model, scene.data
    ref = cam.render_depth(m, d, scene.camera)
    for w in (Physics(m, d), Private(m, d)):
        np.testing.assert_array_equal(cam.render_depth(w, w, scene.camera), ref)
        assert len(cam.observe(w, w, scene.camera).objects) == len(scene.objects)
    with pytest.raises(InvalidInputError, match=r"\.model"):
        cam.render_depth(object(), d, scene.camera)


def test_jaws_of_a_close_pair_close_along_the_gap(scene, detection):
    """The pads must not come down in the 5 mm gap, on the neighbour."""
    for name in ("pair_l", "pair_r"):
        o = next(o for o in scene.objects if o.name == name)
        g = min(detection.grasps, key=lambda g: math.hypot(g.x - o.center[0], g.y - o.center[1]))
        jaw = np.array([-math.sin(g.theta), math.cos(g.theta)])  # closing axis v_min
        assert abs(jaw[0]) < math.sin(math.radians(10)), (name, math.degrees(g.theta))


@pytest.mark.parametrize("seed", [0, 3, 5])
def test_own_scene_same_segmentation_with_the_new_defaults(seed):
    """On gdil's own scene the estimated table, self-filter and split change nothing."""
    from gdil.sim import look_pose, random_scene

    s = random_scene(1 + seed % 6, seed)
    s.data.qpos[s.arm_qpos_adr] = look_pose(s)
    mujoco.mj_forward(s.model, s.data)
    r = cam.make_renderer(s.model, cam.intrinsics(s.model, s.camera))
    new = cam.observe(s.model, s.data, s.camera, renderer=r)
    old_cfg = PerceptionConfig(table_height=0.0, self_filter=False, split_tolerance=None)
    old = cam.observe(s.model, s.data, s.camera, old_cfg, renderer=r)
    r.close()
    assert abs(new.table_height) < 1e-4
    assert len(new.objects) == len(old.objects) == len(s.objects)
    for a, b in zip(new.segmentation.pixels, old.segmentation.pixels, strict=True):
        np.testing.assert_array_equal(np.sort(a), np.sort(b))


def test_footprint_rectangle_and_holes(rng):
    from gdil.grasp.footprint import fill_holes, min_area_rectangle

    for yaw in (0.0, 0.3, 0.785, -1.2):
        pts = rng.uniform(-1, 1, (3000, 2)) * (0.021, 0.02)
        c, s = math.cos(yaw), math.sin(yaw)
        theta, length, width, centre = min_area_rectangle(pts @ [[c, s], [-s, c]] + (0.5, 0.1))
        assert fs.yaw_error_mod90(theta, yaw) < math.radians(1)
        assert length == pytest.approx(0.042, abs=1e-3) and width == pytest.approx(0.04, abs=1e-3)
        np.testing.assert_allclose(centre, (0.5, 0.1), atol=1e-3)
    g = np.mgrid[0:0.06:0.002, 0:0.04:0.002].reshape(2, -1).T
    rim = (g[:, 0] < 0.004) | (g[:, 0] > 0.054) | (g[:, 1] < 0.004) | (g[:, 1] > 0.034)
    broken = rim & ~((g[:, 0] > 0.02) & (g[:, 0] < 0.026))  # 6 mm of the rim missing
    for ring in (g[rim], g[broken]):
        filled = fill_holes(ring, 0.004, 0.002, close=1)
        assert len(filled) >= 0.95 * len(g)  # the whole outline
    u = g[(g[:, 0] < 0.004) | (g[:, 0] > 0.054) | (g[:, 1] < 0.004)]
    assert len(fill_holes(u, 0.004, 0.002, close=1)) == len(u)  # an open U stays open


def test_the_loop_runs_through_the_seam_on_the_foreign_scene():
    """The whole GD-IL loop on the foreign scene (the camera real, the motions
    kinematic): every object is placed, and the next task's loop reuses the look
    posture searched for the first (issue 23)."""
    from gdil.experiments.factory import build_gdil
    from gdil.plan.look_posture import clear_look_posture_cache

    clear_look_posture_cache()
    s = fs.build_foreign_scene(fs.default_objects()[:2])
    loop = build_gdil("gdil")
    env = fs.ForeignEnvironment(s, loop.robot)
    try:
        log = loop.run(env, fs.ForeignJudge(env))
    finally:
        env.close()
    assert [o.success for o in log.outcomes] == [True, True]
    assert sorted(env.placed) == ["cube_a", "cube_b"]
    first = loop.look_posture_
    assert first is not None and first.feasible.any()
    np.testing.assert_allclose(loop.robot.fk(first.q), loop.robot.fk(s.q), atol=1e-5)
    again = build_gdil("gdil")
    again._ensure_fitted(s.q)
    again.look_posture(s.q)
    assert again.look_posture_ is first
