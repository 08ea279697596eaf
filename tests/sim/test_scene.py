"""The MuJoCo scene: model building, names, random scenes, execution primitives."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.sim import (
    GRASPABLE_WIDTH,
    GRIP_MAX,
    HOME,
    KINDS,
    PLACEMENT_REGION,
    bar,
    box,
    build_scene,
    cylinder,
    footprint_distance,
    l_shape,
    random_objects,
    random_scene,
    sphere,
    t_shape,
    u_shape,
)
from gdil.sim.execution import Executor
from gdil.sim.ik import SiteIK, cartesian_segment, top_down


@pytest.fixture(scope="module")
def scene():
    return build_scene([box("cube", (0.04, 0.04, 0.04), x=0.5, y=0.1)], overhead=True)


def test_model_names_and_settings(scene):
    m = scene.model
    assert m.nu == 8
    for j in scene.arm_joints:
        assert m.joint(j).type == mujoco.mjtJoint.mjJNT_HINGE
    kp = [m.actuator(a).gainprm[0] for a in scene.arm_actuators]
    np.testing.assert_allclose(kp, [4500, 4500, 3500, 3500, 2000, 2000, 2000])
    kv = [-m.actuator(a).biasprm[2] for a in scene.arm_actuators]
    np.testing.assert_allclose(np.divide(kv, kp), 0.03)
    grip = m.actuator(scene.gripper_actuator)
    np.testing.assert_allclose(grip.forcerange, [-20, 20])
    np.testing.assert_allclose(grip.ctrlrange, [0, GRIP_MAX])
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.impratio == 10 and m.opt.timestep == 0.002
    for j in scene.finger_joints:
        assert m.dof_armature[m.joint(j).dofadr[0]] == pytest.approx(0.1)
    np.testing.assert_allclose(m.eq_solref[0], [0.005, 1.0])
    assert m.site(scene.tcp_site).bodyid == m.body("panda_hand_tcp").id
    assert scene.camera == "wrist" and scene.overhead_camera == "overhead"
    assert m.camera("wrist").bodyid == m.body(scene.hand_body).id
    assert m.cam_fovy[m.camera("wrist").id] == pytest.approx(58)
    np.testing.assert_array_equal(m.cam_resolution[m.camera("wrist").id], [640, 480])
    assert all(m.body_gravcomp[m.body(b).id] == 1 for b in ("panda_link3", "panda_hand"))
    # every robot geom is named, finger geoms carry the FINAL contact settings
    for i in range(m.ngeom):
        assert m.geom(i).name
    g = m.geom("panda_leftfinger_col0")
    np.testing.assert_allclose(g.solref, [0.004, 1.0])
    np.testing.assert_allclose(g.solimp, [0.95, 0.99, 0.001, 0.5, 2.0])


def test_initial_state(scene):
    m, d = scene.model, scene.data
    np.testing.assert_allclose(d.qpos[scene.arm_qpos_adr], HOME)
    robot = {i for i in range(m.nbody) if m.body(i).name.startswith("panda_")}
    for c in d.contact[: d.ncon]:
        assert m.geom_bodyid[c.geom1] not in robot and m.geom_bodyid[c.geom2] not in robot
    T = scene.true_poses["cube"]
    np.testing.assert_allclose(T[:3, 3], [0.5, 0.1, 0.02])
    np.testing.assert_allclose(scene.object_pose("cube"), T, atol=1e-12)


def test_objects_rest_and_reset():
    s = random_scene(6, 11)
    ex = Executor(s)
    ex.settle(0.5)
    for name in s.object_names:
        moved = np.linalg.norm(s.object_pose(name)[:3, 3] - s.true_poses[name][:3, 3])
        assert moved < 1e-3, name
        assert ex.at_rest(name) and ex.object_on_table(name)
    assert np.abs(ex.arm_q() - HOME).max() < 1e-3
    s.reset()
    assert s.data.time == 0.0


def test_random_scene_deterministic():
    a, b = random_scene(5, 7), random_scene(5, 7)
    assert a.objects == b.objects
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    assert random_scene(5, 8).objects != a.objects


@pytest.mark.parametrize("seed", range(40))
def test_random_objects_valid(seed):
    n = 1 + seed % 6
    objs = random_objects(n, seed)
    assert len(objs) == n
    (x0, x1), (y0, y1) = PLACEMENT_REGION
    for i, o in enumerate(objs):
        assert o.kind in KINDS
        assert 0.05 <= o.mass <= 0.2
        assert o.graspable_width() <= GRASPABLE_WIDTH
        pts = np.vstack(o.footprint())
        assert pts[:, 0].min() >= x0 and pts[:, 0].max() <= x1
        assert pts[:, 1].min() >= y0 and pts[:, 1].max() <= y1
        for other in objs[i + 1 :]:
            assert footprint_distance(o, other) >= 0.03


def test_object_kinds():
    rng_kinds = {o.kind for s in range(12) for o in random_objects(6, s)}
    assert rng_kinds == set(KINDS)
    assert bar("b").geoms[0].size[0] > GRIP_MAX
    for make, n in ((l_shape, 2), (t_shape, 2), (u_shape, 3)):
        o = make("c")
        assert len(o.geoms) == n
    s = build_scene([u_shape("u"), sphere("s", x=0.4), cylinder("c", x=0.6)])
    m = s.model
    u = m.body("u").id
    assert sum(m.geom_bodyid == u) == 3
    assert m.body_mass[u] == pytest.approx(0.1)
    only = random_objects(4, 3, kinds=["bar"])
    assert {o.kind for o in only} == {"bar"}


def test_bad_input():
    with pytest.raises(InvalidInputError):
        build_scene([box("a"), box("a", x=0.7)])
    with pytest.raises(InvalidInputError):
        build_scene([], home=np.zeros(6))
    with pytest.raises(InvalidInputError):
        random_objects(0, 1)
    with pytest.raises(InvalidInputError):
        random_objects(7, 1)
    with pytest.raises(InvalidInputError):
        random_objects(2, 1, kinds=["torus"])


def test_set_arm_track_and_gripper():
    s = build_scene([])
    ex = Executor(s)
    q1 = HOME + np.array([0.2, 0.1, -0.1, 0.2, 0.1, -0.2, 0.3])
    t = np.linspace(0.0, 1.0, 51)
    s_ = 3 * (t / t[-1]) ** 2 - 2 * (t / t[-1]) ** 3
    Q = HOME + s_[:, None] * (q1 - HOME)
    log = ex.track(t, Q, hold=0.3)
    assert log.completed and not log.unstable and log.collision is None
    assert len(log.t) == 650
    assert log.max_error < 0.01
    assert np.abs(ex.arm_q() - q1).max() < 2e-3
    assert log.tcp_pos.shape == (650, 3) and log.tcp_rot.shape == (650, 3, 3)
    assert ex.time == pytest.approx(1.3)
    assert ex.close_gripper() < 0.002
    assert ex.open_gripper() == pytest.approx(GRIP_MAX, abs=1e-3)
    ex.set_arm(HOME)
    assert np.abs(ex.arm_q() - HOME).max() < 1e-3
    log = ex.move_joints(q1, 0.8)
    assert log.completed and np.abs(ex.arm_q() - q1).max() < 2e-3
    with pytest.raises(InvalidInputError):
        ex.track([0.0, 0.0], np.zeros((2, 7)))


def test_object_in_basket():
    s = build_scene([box("cube", (0.04, 0.04, 0.04), x=0.5, y=0.1)])
    ex = Executor(s)
    assert not ex.object_in_basket("cube")
    assert ex.object_location("cube") == "table"
    m, d = s.model, s.data
    adr = m.jnt_qposadr[m.body("cube").jntadr[0]]
    d.qpos[adr : adr + 3] = (*s.basket.center, s.basket.floor_z + 0.05)
    mujoco.mj_forward(m, d)
    ex.settle(0.8)
    assert ex.object_in_basket("cube") and ex.at_rest("cube")
    assert ex.object_location("cube") == "basket"
    d.qpos[adr : adr + 3] = (0.5, 0.5, -0.7)  # on the floor
    mujoco.mj_forward(m, d)
    assert ex.object_location("cube") == "outside"


def _pick(obj, width):
    s = build_scene([obj])
    ex = Executor(s)
    ik = SiteIK(s.model, s.tcp_site, s.arm_joints, q_rest=s.home)
    c = s.object_pose(obj.name)[:3, 3]
    zg = max(c[2] + obj.height / 2 - 0.015, 0.012)
    Tpre, Tg = top_down(c[0], c[1], zg + 0.1, obj.yaw), top_down(c[0], c[1], zg, obj.yaw)
    Tl = top_down(c[0], c[1], zg + 0.2, obj.yaw)
    t1, q1 = cartesian_segment(ik, ik.fk(s.home), Tpre, 1.5, s.home, dt=0.02)
    t2, q2 = cartesian_segment(ik, Tpre, Tg, 1.0, q1[-1], dt=0.02)
    t3, q3 = cartesian_segment(ik, Tg, Tl, 1.0, q2[-1], dt=0.02)
    ex.track(t1, q1)
    ex.track(t2, q2, hold=0.2)
    assert not ex.holding(obj.name)
    ex.close_gripper(width)
    assert ex.holding(obj.name) and ex.object_location(obj.name) == "gripper"
    rel0 = ex.object_in_tcp(obj.name)
    log = ex.track(t3, q3, hold=1.0)
    rel1 = ex.object_in_tcp(obj.name)
    return ex, log, np.linalg.norm(rel1[:3, 3] - rel0[:3, 3]), c


@pytest.mark.parametrize(
    "obj,width",
    [
        (box("b", (0.04, 0.05, 0.04), x=0.5, y=0.1, yaw=0.3, mass=0.2), 0.05),
        (cylinder("b", 0.02, 0.07, x=0.45, y=-0.1), 0.04),
    ],
)
def test_scripted_grasp_and_lift_holds(obj, width):
    ex, log, slip, c0 = _pick(obj, width)
    assert log.completed and log.collision is None
    assert slip < 0.002
    lifted = ex.object_pose("b")[2, 3] - c0[2]
    assert lifted == pytest.approx(0.2, abs=0.005)
    assert 0.03 < ex.gripper_width() < width


def test_pressing_the_fingers_into_the_table_is_a_collision():
    """The TCP sent 3 cm below the table top: the fingers hit the table (a robot
    collision), and the run stops there with stop_on_collision."""
    s = build_scene([])
    ex = Executor(s)
    ik = SiteIK(s.model, s.tcp_site, s.arm_joints, q_rest=s.home)
    t1, q1 = cartesian_segment(ik, ik.fk(s.home), top_down(0.5, 0.0, 0.1), 1.0, s.home, dt=0.02)
    assert ex.track(t1, q1).collision is None
    t2, q2 = cartesian_segment(ik, top_down(0.5, 0.0, 0.1), top_down(0.5, 0.0, -0.03), 1.0, q1[-1])
    log = ex.track(t2, q2, stop_on_collision=True)
    assert log.collision is not None and not log.completed
    when, g1, g2 = log.collision
    assert {g1, g2} & {"table"} and any("finger" in g for g in (g1, g2))
    assert when == log.t[-1]
    assert ex.robot_collision() is not None


def test_executor_look_and_observe():
    s = random_scene(3, 5)
    ex = Executor(s)
    log = ex.look(duration=1.5)
    assert log.completed and log.collision is None
    obs = ex.observe()
    ex.close()
    assert len(obs.objects) == 3
    for name in s.object_names:
        c = s.true_poses[name][:2, 3]
        assert min(np.linalg.norm(p[:, :2].mean(0) - c) for p in obs.objects) < 0.05


def test_object_parts_ground_truth():
    o = bar("b", 0.16, 0.03, 0.03, x=0.5, y=0.1, yaw=0.4)
    (p,) = o.parts()
    np.testing.assert_allclose(p.center, [0.5, 0.1, 0.015])
    assert p.major_yaw == pytest.approx(0.4) and p.minor_yaw == pytest.approx(0.4 - np.pi / 2)
    assert p.aspect_ratio == pytest.approx(16 / 3)
    u = u_shape("u", span=0.12, depth=0.08, width=0.03, x=0.5, y=0.0, yaw=np.pi / 2)
    parts = u.parts()
    assert len(parts) == 3
    # the base runs along the object's x axis, i.e. world y after a quarter turn
    assert abs(parts[0].major_yaw) == pytest.approx(np.pi / 2)
    for q in parts:
        assert q.width == pytest.approx(0.03)


def test_basket_drop_points_and_contains():
    from gdil.sim import Basket

    b = Basket()
    pts = b.drop_points(8)
    assert pts.shape == (8, 2)
    assert len({tuple(p) for p in pts[:6]}) == 6
    for p in pts:
        assert b.contains(np.r_[p, b.floor_z + 0.02], margin=0.05)
    assert b.contains(np.r_[b.center, 0.2])  # on top of a pile
    assert not b.contains(np.r_[b.center, 0.4])
    assert not b.contains(np.r_[b.center[0] + 0.2, b.center[1], 0.02])


def test_track_flags_instability_only_when_new(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to ./MUJOCO_LOG.TXT
    s = build_scene([box("cube", x=0.5)])
    ex = Executor(s)
    t = np.linspace(0.0, 0.2, 5)
    Q = np.tile(s.home, (5, 1))
    s.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 3  # an old warning
    log = ex.track(t, Q)
    assert log.completed and not log.unstable
    m, d = s.model, s.data
    d.qvel[m.jnt_dofadr[m.body("cube").jntadr[0]]] = np.nan  # diverged state
    log = ex.track(t, Q)
    assert log.unstable and not log.completed


def test_hermite_reference_passes_through_the_waypoints():
    from gdil.sim.execution import _hermite

    t = np.array([0.0, 0.3, 0.5, 1.0])
    Q = np.random.default_rng(0).normal(size=(4, 7))
    QD = np.random.default_rng(1).normal(size=(4, 7))
    q, qd, qdd, knot = _hermite(t, Q, QD, t)
    np.testing.assert_allclose(q, Q, atol=1e-12)
    np.testing.assert_allclose(qd, QD, atol=1e-12)
    # Velocities are the derivative of the positions (central differences).
    ts = np.linspace(0.01, 0.99, 50)
    h = 1e-6
    qp, *_ = _hermite(t, Q, QD, ts + h)
    qm, *_ = _hermite(t, Q, QD, ts - h)
    _, qd_mid, _, _ = _hermite(t, Q, QD, ts)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd_mid, atol=1e-5)
    assert list(knot) == [0, 1, 2, 3]


def test_feedforward_cuts_the_tracking_lag():
    errs = {}
    q1 = HOME + np.array([0.4, 0.3, -0.3, 0.4, 0.3, -0.4, 0.5])
    t = np.linspace(0.0, 1.0, 11)
    s_ = 3 * t**2 - 2 * t**3
    Q = HOME + s_[:, None] * (q1 - HOME)
    for mode in ("linear", "hermite"):
        s = build_scene([])
        ff = "velocity" if mode == "linear" else "inertia"
        ex = Executor(s, interpolation=mode, feedforward=ff)
        t0 = ex.time
        log = ex.track(t, Q)
        at = np.clip(np.searchsorted(log.t - t0, t - 1e-9), 0, len(log.t) - 1)
        errs[mode] = float(np.abs(log.q[at] - Q).max())  # at the waypoints
    assert errs["hermite"] < 0.6 * errs["linear"], errs
    with pytest.raises(InvalidInputError, match="interpolation"):
        Executor(build_scene([]), interpolation="spline")
    with pytest.raises(InvalidInputError, match="feedforward"):
        Executor(build_scene([]), feedforward="torque")


def test_place_guard_stops_when_the_held_object_touches_down():
    obj = box("b", (0.04, 0.05, 0.04), x=0.5, y=0.1, yaw=0.3, mass=0.2)
    ex, _, _, c = _pick(obj, 0.05)
    s = ex.scene
    ik = SiteIK(s.model, s.tcp_site, s.arm_joints, q_rest=s.home)
    T_up = ex.tcp_pose()
    T_down = T_up.copy()
    T_down[2, 3] -= 0.2 + 0.03  # 3 cm below the pick height: into the table
    t, q = cartesian_segment(ik, T_up, T_down, 1.5, ex.arm_q(), dt=0.02)
    log = ex.track(t, q, place_guard=("b", 0.0))
    assert log.touched and not log.completed
    assert log.t[-1] - log.t[0] < 1.5
    # It stopped with the box back on the table, not pressed into it.
    assert ex.object_pose("b")[2, 3] == pytest.approx(c[2], abs=0.005)
