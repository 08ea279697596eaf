"""Robot model: parity with pinocchio, finite differences, manipulability, IK."""

from __future__ import annotations

import gdil
import numpy as np
import pinocchio as pin
import pytest
from gdil import _core
from gdil.errors import InvalidInputError, NonFiniteError, ShapeError
from gdil.robot.franka import panda
from gdil.robot.model import RobotModelError

FRAME = "panda_hand_tcp"


@pytest.fixture(scope="module")
def robot():
    return panda()


@pytest.fixture(scope="module")
def ref(robot):
    """Pinocchio evaluation of FK, LWA Jacobian and CRBA on the reduced model."""
    model = robot.model
    data = model.createData()
    fid = model.getFrameId(FRAME)

    def evaluate(q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pose = data.oMf[fid].homogeneous.copy()
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED).copy()
        m = pin.crba(model, data, q).copy()
        m = np.triu(m) + np.triu(m, 1).T
        return pose, jac, m

    return evaluate


def eq26(jac, mass, p, rcond=1e-6):
    """numpy evaluation of Eq. 26 (no zero rule)."""
    p = np.asarray(p, float) / np.linalg.norm(p)
    return 1.0 / np.linalg.norm(mass @ np.linalg.pinv(jac[:3], rcond=rcond) @ p)


def stretched_singular(robot):
    """Shoulder, elbow, wrist and TCP on one line: J_v loses the radial direction."""
    from scipy.optimize import brentq

    model = robot.model
    data = model.createData()
    fid = model.getFrameId(FRAME)
    q4 = -(np.arctan2(0.0825, 0.316) + np.arctan2(0.0825, 0.384))

    def offline(q6):
        q = np.array([0.0, 0.0, 0.0, q4, 0.0, q6, 0.0])
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        o2, o6 = data.oMi[2].translation, data.oMi[6].translation
        return np.cross(o6 - o2, data.oMf[fid].translation - o2)[1]

    q6 = brentq(offline, 2.5, 3.5, xtol=1e-15)
    return np.array([0.0, 0.0, 0.0, q4, 0.0, q6, 0.0])


# ----------------------------------------------------------------- the model
def test_panda_model(robot):
    assert robot.dof == 7
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert robot.ee_frame == FRAME
    assert robot.gripper_max_opening == pytest.approx(0.08)
    assert robot.gripper_opening == pytest.approx(0.08)
    assert robot.model.nq == 7
    assert np.all(robot.lower < robot.q_home) and np.all(robot.q_home < robot.upper)
    np.testing.assert_allclose(robot.velocity_limits[:4], 2.175)
    np.testing.assert_allclose(robot.effort_limits, [87] * 4 + [12] * 3)
    assert isinstance(robot, gdil.Robot)
    q = robot.random_configurations(50, seed=3)
    assert q.shape == (50, 7)
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    np.testing.assert_array_equal(q, robot.random_configurations(50, seed=3))


def test_parity_with_pinocchio_1000_configs(robot, ref):
    qs = robot.random_configurations(1000, seed=7)
    poses, jacs, masses = robot.fk(qs), robot.jacobian(qs), robot.mass_matrix(qs)
    st = robot.evaluate(qs, kind=None)
    assert poses.shape == (1000, 4, 4) and jacs.shape == (1000, 6, 7)
    assert masses.shape == (1000, 7, 7)
    for i, q in enumerate(qs):
        pose, jac, m = ref(q)
        np.testing.assert_allclose(poses[i], pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(jacs[i], jac, rtol=0, atol=1e-9)
        np.testing.assert_allclose(masses[i], m, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(st.pose, poses)
    np.testing.assert_array_equal(st.jacobian, jacs)
    np.testing.assert_array_equal(st.mass, masses)
    # Single configurations give the unbatched shapes and the same numbers.
    np.testing.assert_array_equal(robot.fk(qs[5]), poses[5])
    np.testing.assert_array_equal(robot.jacobian(qs[5]), jacs[5])
    np.testing.assert_array_equal(robot.mass_matrix(qs[5]), masses[5])


def test_gripper_opening_moves_finger_mass(ref):
    closed = panda(gripper_opening=0.0)
    q = closed.q_home
    m = closed.model
    pin_m = pin.crba(m, m.createData(), q)
    pin_m = np.triu(pin_m) + np.triu(pin_m, 1).T
    np.testing.assert_allclose(closed.mass_matrix(q), pin_m, atol=1e-9)
    assert closed.gripper_opening == 0.0
    assert not np.allclose(closed.mass_matrix(q), panda().mass_matrix(q), atol=1e-9)


def test_jacobian_matches_central_differences(robot):
    h = 1e-6
    for q in robot.random_configurations(20, seed=11):
        jac = robot.jacobian(q)
        plus = q + h * np.eye(7)
        minus = q - h * np.eye(7)
        tp, tm = robot.fk(plus), robot.fk(minus)
        lin = (tp[:, :3, 3] - tm[:, :3, 3]).T / (2 * h)
        ang = np.stack([pin.log3(tp[k, :3, :3] @ tm[k, :3, :3].T) for k in range(7)]).T / (2 * h)
        np.testing.assert_allclose(jac[:3], lin, atol=1e-8)
        np.testing.assert_allclose(jac[3:], ang, atol=1e-8)


# ----------------------------------------------------------- manipulability
def test_dynamic_manipulability_matches_eq26(robot, ref):
    rng = np.random.default_rng(5)
    qs = robot.random_configurations(200, seed=9)
    dirs = rng.normal(size=(200, 3))
    d = robot.manipulability(qs, dirs)
    assert d.shape == (200,)
    for i, q in enumerate(qs):
        _, jac, m = ref(q)
        assert d[i] == pytest.approx(eq26(jac, m, dirs[i]), rel=1e-9, abs=1e-12)
    # A shared direction, a single configuration, and the one-pass evaluate.
    shared = robot.manipulability(qs, [0.0, 0.0, 2.0])
    _, jac, m = ref(qs[3])
    assert shared[3] == pytest.approx(eq26(jac, m, [0, 0, 1]), rel=1e-9)
    assert robot.manipulability(qs[3], [0, 0, 1]) == pytest.approx(shared[3], rel=1e-14)
    st = robot.evaluate(qs, dirs)
    np.testing.assert_array_equal(st.manipulability, d)


def test_yoshikawa_and_chiacchio_match_numpy(robot, ref):
    rng = np.random.default_rng(6)
    qs = robot.random_configurations(50, seed=10)
    dirs = rng.normal(size=(50, 3))
    yo = robot.manipulability(qs, kind="yoshikawa")
    ch = robot.manipulability(qs, dirs, kind="chiacchio")
    dy = robot.manipulability(qs, dirs)
    for i, q in enumerate(qs):
        _, jac, m = ref(q)
        jv = jac[:3]
        assert yo[i] == pytest.approx(np.sqrt(np.linalg.det(jv @ jv.T)), rel=1e-9)
        p = dirs[i] / np.linalg.norm(dirs[i])
        minv = np.linalg.inv(m)
        a = jv @ minv @ minv @ jv.T
        assert ch[i] == pytest.approx((p @ np.linalg.solve(a, p)) ** -0.5, rel=1e-8)
        assert ch[i] >= dy[i] * (1 - 1e-12)


def test_torque_scaled_manipulability(robot, ref):
    qs = robot.random_configurations(20, seed=13)
    dirs = np.random.default_rng(2).normal(size=(20, 3))
    d = robot.manipulability(qs, dirs, torque_scaled=True)
    w = np.diag(1.0 / robot.effort_limits)
    for i, q in enumerate(qs):
        _, jac, m = ref(q)
        assert d[i] == pytest.approx(eq26(jac, w @ m, dirs[i]), rel=1e-9)


def test_manipulability_is_zero_at_exact_singularity(robot, ref):
    q = stretched_singular(robot)
    jv = robot.jacobian(q)[:3]
    u, s, _ = np.linalg.svd(jv)
    assert s[2] < 1e-12 * s[0]
    lost = u[:, 2]  # radial direction along the stretched arm
    for sign in (1.0, -1.0):
        d = robot.manipulability(q, sign * lost)
        assert d == 0.0 and np.isfinite(d)
    assert robot.manipulability(q, lost, kind="chiacchio") == 0.0
    assert robot.manipulability(q, kind="yoshikawa") == 0.0
    # A direction the arm can still accelerate in: finite, equals Eq. 26 with pinv cutoff.
    _, jac, m = ref(q)
    for p in (u[:, 0], u[:, 1], u[:, 0] + u[:, 1]):
        d = robot.manipulability(q, p)
        assert d > 0 and d == pytest.approx(eq26(jac, m, p), rel=1e-9)
    # Batch with mixed directions never yields NaN/inf.
    dirs = np.vstack([lost, u[:, 0], u[:, 1] + 1e-3 * lost, [0, 0, 1]])
    d = robot.manipulability(np.tile(q, (4, 1)), dirs)
    assert np.all(np.isfinite(d)) and d[0] == 0.0 and d[1] > 0


def test_q_zero_is_not_singular_for_the_panda(robot):
    """The Panda's link offsets keep J_v full rank at q = 0 (documented)."""
    s = np.linalg.svd(robot.jacobian(np.zeros(7))[:3], compute_uv=False)
    assert s[2] > 0.05
    assert robot.manipulability(np.zeros(7), [0, 0, 1]) > 0


# ------------------------------------------------------------------------ IK
def test_ik_converges_on_reachable_targets(robot):
    rng = np.random.default_rng(8)
    q_true = robot.random_configurations(30, seed=12)
    targets = robot.fk(q_true)
    q0 = np.clip(q_true + rng.uniform(-0.3, 0.3, size=q_true.shape), robot.lower, robot.upper)
    sol = robot.ik(targets, q0)
    assert sol.q.shape == (30, 7)
    assert np.mean(sol.converged) >= 0.9
    ok = sol.converged
    assert np.all(sol.position_error[ok] < 1e-4) and np.all(sol.orientation_error[ok] < 1e-3)
    reached = robot.fk(sol.q[ok])
    np.testing.assert_allclose(reached[:, :3, 3], targets[ok, :3, 3], atol=1e-4)
    assert np.all(sol.q >= robot.lower) and np.all(sol.q <= robot.upper)
    one = robot.ik(targets[0], q0[0])
    assert isinstance(one.converged, bool) and one.q.shape == (7,)
    np.testing.assert_array_equal(one.q, sol.q[0])


def test_ik_from_home_and_unreachable(robot):
    target = robot.fk(robot.q_home)
    target[:3, 3] += [0.05, -0.04, -0.1]
    sol = robot.ik(target)
    assert sol.converged and sol.iterations > 0
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.5]
    sol = robot.ik(far)
    assert not sol.converged and np.isfinite(sol.position_error)
    assert np.all(sol.q >= robot.lower) and np.all(sol.q <= robot.upper)
    # Position-only IK and a null-space pull both run.
    pos_only = robot.ik(target, rotation_weight=0.0)
    assert pos_only.converged
    pulled = robot.ik(target, rest=robot.q_home, null_gain=0.1)
    assert pulled.position_error < 1e-3


# ------------------------------------------------------------- bad inputs
def test_bad_inputs(robot):
    with pytest.raises(ShapeError):
        robot.fk(np.zeros(6))
    with pytest.raises(ShapeError):
        robot.jacobian(np.zeros((3, 8)))
    with pytest.raises(NonFiniteError):
        robot.mass_matrix([0, 0, np.nan, 0, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="direction"):
        robot.manipulability(robot.q_home, [0, 0, 0])
    with pytest.raises(InvalidInputError, match="direction"):
        robot.manipulability(robot.q_home)
    with pytest.raises(ShapeError):
        robot.manipulability(np.zeros((2, 7)), np.ones((3, 3)))
    with pytest.raises(InvalidInputError, match="kind"):
        robot.manipulability(robot.q_home, [0, 0, 1], kind="foo")
    with pytest.raises(InvalidInputError):
        robot.ik(np.ones((4, 4)))
    with pytest.raises(ShapeError):
        robot.ik(np.eye(4), np.zeros(5))
    for err in (ShapeError, NonFiniteError, InvalidInputError, RobotModelError):
        assert issubclass(err, ValueError)


def test_bad_urdf_frame_lists_frames(tmp_path):
    with pytest.raises(RobotModelError, match="panda_hand_tcp"):
        gdil.Robot.from_urdf(gdil.robot.assets.panda_urdf_path(), "no_such_frame")
    with pytest.raises(RobotModelError, match="no joint"):
        gdil.Robot.from_urdf(gdil.robot.assets.panda_urdf_path(), FRAME, joints=["bogus"])
    with pytest.raises(FileNotFoundError):
        gdil.Robot.from_urdf(tmp_path / "missing.urdf", FRAME)


def test_from_urdf_default_joints_locks_fingers():
    r = gdil.Robot.from_urdf(gdil.robot.assets.panda_urdf_path(), FRAME)
    assert r.dof == 7 and r.gripper_max_opening == pytest.approx(0.08)
    q = r.random_configurations(3, seed=1)
    np.testing.assert_allclose(r.mass_matrix(q), panda().mass_matrix(q), atol=1e-12)


# ------------------------------------------------------ synthetic Rust chain
def planar_chain(l1=0.7, l2=0.4, m1=2.0, m2=1.5, izz=0.03):
    inertia = np.zeros((2, 3, 3))
    inertia[:, 2, 2] = izz
    return _core.Chain(
        np.stack([np.eye(3)] * 2),
        np.array([[0.0, 0, 0], [l1, 0, 0]]),
        np.array([[0.0, 0, 1], [0, 0, 1]]),
        np.full(2, -3.0),
        np.full(2, 3.0),
        np.ones(2),
        np.ones(2),
        np.array([m1, m2]),
        np.array([[l1, 0, 0], [l2, 0, 0]]),
        inertia,
        np.eye(3),
        np.array([l2, 0.0, 0.0]),
    )


def test_planar_two_link_analytic():
    l1, l2, m1, m2, izz = 0.7, 0.4, 2.0, 1.5, 0.03
    ch = planar_chain(l1, l2, m1, m2, izz)
    qs = np.array([[0.3, -0.8], [1.2, 0.5], [-2.0, 2.5]])
    a, b = qs[:, 0], qs[:, 1]
    pose = ch.fk(qs)
    np.testing.assert_allclose(pose[:, 0, 3], l1 * np.cos(a) + l2 * np.cos(a + b), atol=1e-14)
    np.testing.assert_allclose(pose[:, 1, 3], l1 * np.sin(a) + l2 * np.sin(a + b), atol=1e-14)
    m = ch.mass_matrix(qs)
    m11 = m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * np.cos(b)) + 2 * izz
    m12 = m2 * (l2**2 + l1 * l2 * np.cos(b)) + izz
    np.testing.assert_allclose(m[:, 0, 0], m11, atol=1e-14)
    np.testing.assert_allclose(m[:, 0, 1], m12, atol=1e-14)
    np.testing.assert_allclose(m[:, 1, 1], m2 * l2**2 + izz, atol=1e-14)
    # Fully stretched (q2 = 0): radial acceleration impossible → D = 0.
    assert ch.manipulability(np.array([0.4, 0.0]), np.array([np.cos(0.4), np.sin(0.4), 0])) == 0.0
    assert ch.manipulability(np.array([0.4, 0.0]), np.array([-np.sin(0.4), np.cos(0.4), 0])) > 0


def test_chain_validates_its_data():
    good = dict(
        rotations=np.stack([np.eye(3)]),
        translations=np.zeros((1, 3)),
        axes=np.array([[0.0, 0, 1]]),
        lower=np.array([-1.0]),
        upper=np.array([1.0]),
        velocity_limits=np.ones(1),
        effort_limits=np.ones(1),
        masses=np.ones(1),
        coms=np.zeros((1, 3)),
        inertias=np.stack([np.eye(3)]) * 0.01,
        ee_rotation=np.eye(3),
        ee_translation=np.zeros(3),
    )
    _core.Chain(**good)
    for key, bad in [
        ("axes", np.array([[0.0, 0, 2]])),
        ("masses", np.array([-1.0])),
        ("lower", np.array([2.0])),
        ("rotations", np.stack([np.ones((3, 3))])),
        ("inertias", np.stack([np.diag([1.0, -1.0, 1.0])])),
        ("coms", np.array([[np.nan, 0, 0]])),
    ]:
        with pytest.raises(InvalidInputError):
            _core.Chain(**{**good, key: bad})
    with pytest.raises(ShapeError):
        _core.Chain(**{**good, "translations": np.zeros((2, 3))})
