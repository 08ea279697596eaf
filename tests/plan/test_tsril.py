"""gdil.tsril: Stage 1 chaining + Stage 2 joint trajectory (spec §4.1, §4.7, §4.8)."""

from __future__ import annotations

import gdil
import numpy as np
import pytest
from gdil.errors import InvalidInputError, NonFiniteError, NotFittedError, ShapeError
from gdil.geometry import top_down_rotation
from gdil.learn import demos
from gdil.plan.tsril import DEFAULT_SEGMENTS, TSRIL, GraspTarget, Segment, TSRILConfig

GRASP = GraspTarget(position=np.array([0.5, -0.1, 0.05]), yaw=0.3, opening=0.04)
PLACE = np.array([0.35, 0.35, 0.15])
SEARCH_BOX = 0.3  # PoseOptimizerConfig.search_halfwidth (spec §4.8)


@pytest.fixture(scope="module")
def robot():
    return gdil.robots.panda()


@pytest.fixture(scope="module")
def task(robot):
    T0 = robot.fk(robot.q_home)
    d = demos.pick_and_place_demos(T0[:3, 3], GRASP.position, PLACE, n_demos=4, seed=1)
    return T0, d


def _forcings():
    return ["lwr", "gmr"]


def _fit(robot, d, **cfg):
    cfg.setdefault("forcing", "lwr")
    try:
        return TSRIL(robot, config=TSRILConfig(**cfg)).fit(d)
    except InvalidInputError as exc:
        if "not available" in str(exc):
            pytest.skip("GMR forcing not built in")
        raise


@pytest.fixture(scope="module")
def ik_plan(robot, task):
    T0, d = task
    ts = TSRIL(robot, config=TSRILConfig(forcing="lwr", use_optimizer=False)).fit(d)
    return ts, ts.plan(T0, GRASP, PLACE, robot.q_home)


def _check_trajectory(robot, traj, max_step=SEARCH_BOX):
    n = len(traj)
    assert traj.q.shape == traj.qd.shape == (n, robot.dof)
    assert np.all(np.diff(traj.times) > 0)
    assert np.all(traj.q >= robot.lower - 1e-12) and np.all(traj.q <= robot.upper + 1e-12)
    assert np.all(np.abs(traj.qd) <= robot.velocity_limits + 1e-9)
    assert traj.max_joint_step <= max_step + 1e-9
    assert np.max(np.abs(np.diff(traj.q, axis=0))) <= max_step + 1e-9
    assert np.all(np.isfinite(traj.manipulability)) and np.all(traj.manipulability >= 0)
    assert traj.ee_path.shape == traj.ee_actual.shape == (n, 3)
    assert traj.position_error.shape == traj.orientation_error.shape == (n,)


def test_plan_with_ik_is_a_valid_trajectory(robot, task, ik_plan):
    T0, _ = task
    ts, traj = ik_plan
    cfg = ts.config
    _check_trajectory(robot, traj)
    names = [s.name for s in DEFAULT_SEGMENTS]
    assert list(traj.segments) == names
    assert len(traj) == cfg.n_wp + (len(names) - 1) * (cfg.n_wp - 1)
    assert traj.labels[0] == "approach" and traj.labels[-1] == "retreat"
    # Chaining: starts at the start pose, each segment ends at its goal (≤ 1 mm).
    np.testing.assert_allclose(traj.ee_path[0], T0[:3, 3], atol=1e-12)
    up = np.array([0, 0, 1.0])
    goals = {
        "approach": GRASP.position + 0.10 * up,
        "grasp_descent": GRASP.position,
        "lift": GRASP.position + 0.10 * up,
        "transport": PLACE + 0.15 * up,
        "place": PLACE,
        "retreat": PLACE + 0.10 * up,
    }
    for name, sl in traj.segments.items():
        assert np.linalg.norm(traj.ee_path[sl.stop - 1] - goals[name]) < 1e-3, name
    # DLS IK tracks the waypoints closely.
    assert traj.rmse < 1e-3
    assert np.all(traj.converged)
    # Gripper: close after the grasp descent, open after the place.
    ev = traj.gripper_events
    assert [(e.action, e.segment) for e in ev] == [
        ("close", "grasp_descent"),
        ("open", "place"),
    ]
    assert ev[0].width == pytest.approx(0.04)
    assert ev[0].time == pytest.approx(traj.times[traj.segments["grasp_descent"].stop - 1])
    assert ev[0].time < ev[1].time


def test_orientation_policy(robot, task, ik_plan):
    T0, _ = task
    _, traj = ik_plan
    R = traj.target_poses[:, :3, :3]
    Rg = top_down_rotation(GRASP.yaw)
    app = traj.segments["approach"]
    np.testing.assert_allclose(R[0], T0[:3, :3], atol=1e-9)
    np.testing.assert_allclose(R[app.stop - 1], Rg, atol=1e-9)
    # Held once the object is grasped: the grasp yaw never changes again.
    for Ri in R[app.stop :]:
        np.testing.assert_allclose(Ri, Rg, atol=1e-12)
    # The slerp is monotone: the angle to the grasp orientation decreases.
    ang = [np.arccos(np.clip((np.trace(Rg.T @ Ri) - 1) / 2, -1, 1)) for Ri in R[app]]
    assert np.all(np.diff(ang) <= 1e-9)
    # p_ee directions are unit vectors.
    np.testing.assert_allclose(np.linalg.norm(traj.directions, axis=1), 1.0)


def test_segments_reproduce_their_aligned_demonstrations(ik_plan):
    ts, _ = ik_plan
    for name, dmp in ts.dmps_.items():
        t, Y = ts.aligned_[name]
        mean = Y.mean(0)
        tt, yy, _, _ = dmp.rollout(mean[0], mean[-1])
        yr = np.stack([np.interp(t, tt, yy[:, j]) for j in range(3)], 1)
        err = np.sqrt(np.mean(np.sum((yr - mean) ** 2, axis=1)))
        length = np.linalg.norm(np.diff(mean, axis=0), axis=1).sum()
        assert err < 0.02 * length, (name, err, length)


def test_velocity_limits_slow_a_segment_down(robot, task):
    T0, d = task
    ts = _fit(robot, d, use_optimizer=False, tau_scale=0.05)
    traj = ts.plan(T0, GRASP, PLACE, robot.q_home)
    assert max(traj.time_scale.values()) > 1.0
    _check_trajectory(robot, traj)
    report = traj.check(robot.limits)
    assert report.ok, report
    margin = ts.config.timing.margin
    assert max(report.peak_velocity, report.peak_acceleration, report.peak_jerk) <= margin + 1e-6


@pytest.mark.parametrize("forcing", _forcings())
def test_ablations_linear_resampling_and_forcing(robot, task, forcing):
    T0, d = task
    ts = _fit(robot, d, use_optimizer=False, use_dtw=False, forcing=forcing)
    traj = ts.plan(T0, GRASP, PLACE, robot.q_home)
    _check_trajectory(robot, traj)
    assert traj.rmse < 1e-3


def test_grasp_inputs(robot, task, ik_plan):
    T0, _ = task
    ts, ref = ik_plan
    pose = np.eye(4)
    pose[:3, :3] = top_down_rotation(GRASP.yaw)
    pose[:3, 3] = GRASP.position

    class GraspLike:  # what gdil.grasp.Grasp provides
        def __init__(self):
            self.pose = pose
            self.opening = 0.04
            self.approach_opening = 0.08

    for g in (
        GraspLike(),
        {"position": GRASP.position, "yaw": GRASP.yaw, "opening": 0.04},
        {"x": 0.5, "y": -0.1, "z": 0.05, "yaw": 0.3, "opening": 0.04},
    ):
        traj = ts.plan(T0, g, PLACE, robot.q_home)
        np.testing.assert_allclose(traj.ee_path, ref.ee_path, atol=1e-9)
    place_pose = np.eye(4)
    place_pose[:3, 3] = PLACE
    traj = ts.plan(None, GRASP, place_pose)
    assert np.linalg.norm(traj.ee_path[-1] - (PLACE + [0, 0, 0.1])) < 1e-3


def test_custom_segments(robot, task):
    T0, d = task
    segs = [Segment("reach", "pregrasp", orientation="slerp"), "grasp_descent"]
    ts = TSRIL(robot, segs, TSRILConfig(forcing="lwr", use_optimizer=False, n_wp=10))
    ts.fit({"reach": d["approach"], "grasp_descent": d["grasp_descent"]})
    traj = ts.plan(T0, GRASP, PLACE)
    assert list(traj.segments) == ["reach", "grasp_descent"]
    assert len(traj) == 19
    assert [e.action for e in traj.gripper_events] == ["close"]


def test_pose_optimizer_path(robot, task):
    pso = pytest.importorskip("gdil.pso")
    if not hasattr(pso, "PoseOptimizer"):
        pytest.skip("PoseOptimizer not available")
    T0, d = task
    segs = ["approach", "grasp_descent"]
    opt = pso.PoseOptimizerConfig()
    cfg = TSRILConfig(forcing="gmr", n_wp=20, optimizer=opt)
    ts = TSRIL(robot, segs, cfg).fit({k: d[k] for k in segs})
    traj = ts.plan(T0, GRASP, PLACE, robot.q_home)
    # The dynamic box (default) bounds a step by v_max·Δt (at the planned
    # timing, which the time scaling only stretches), the paper's box by 0.3 rad.
    steps = np.abs(np.diff(traj.q, axis=0))
    bound = np.maximum(opt.search_halfwidth, np.diff(traj.times)[:, None] * robot.velocity_limits)
    assert np.all(steps <= bound + 1e-9)
    _check_trajectory(robot, traj, max_step=float(bound.max()))
    assert traj.rmse < 1e-3
    assert np.all(traj.converged)
    assert np.all(traj.manipulability > 0)
    # The optimiser trades nothing visible in accuracy for a higher D than plain IK.
    ik = TSRIL(robot, segs, TSRILConfig(forcing="gmr", n_wp=20, use_optimizer=False))
    ref = ik.fit({k: d[k] for k in segs}).plan(T0, GRASP, PLACE, robot.q_home)
    assert traj.mean_manipulability >= ref.mean_manipulability - 1e-9


def test_bad_input(robot, task):
    T0, d = task
    cfg = TSRILConfig(forcing="lwr", use_optimizer=False)
    ts = TSRIL(robot, config=cfg)
    with pytest.raises(NotFittedError):
        ts.plan(T0, GRASP, PLACE)
    one = dict(d, lift=d["lift"][:1])
    with pytest.raises(InvalidInputError, match="at least 2"):
        ts.fit(one)
    missing = {k: v for k, v in d.items() if k != "place"}
    with pytest.raises(InvalidInputError, match="'place': has no demonstrations"):
        ts.fit(missing)
    with pytest.raises(InvalidInputError, match="no demonstrations"):
        ts.fit(dict(d, place=[]))
    with pytest.raises(InvalidInputError, match="unknown segment"):
        ts.fit(dict(d, wave=d["lift"]))
    dm = d["lift"]
    bad_dim = dict(d, lift=[(dm[0].times, dm[0].positions), (dm[1].times, dm[1].positions[:, :2])])
    with pytest.raises(ShapeError, match="same 3 coordinates"):
        ts.fit(bad_dim)
    p = dm[1].positions.copy()
    p[3, 1] = np.nan
    with pytest.raises(NonFiniteError):
        ts.fit(dict(d, lift=[(dm[0].times, dm[0].positions), (dm[1].times, p)]))
    t = dm[1].times.copy()
    t[4] = t[3]
    with pytest.raises(InvalidInputError, match="strictly increasing"):
        ts.fit(dict(d, lift=[(dm[0].times, dm[0].positions), (t, dm[1].positions)]))
    with pytest.raises(InvalidInputError, match="segment name"):
        TSRIL(robot, ["approach", "dance"])
    with pytest.raises(InvalidInputError, match="n_wp"):
        TSRIL(robot, config=TSRILConfig(n_wp=1))
    ts.fit(d)
    with pytest.raises(InvalidInputError, match="grasp"):
        ts.plan(T0, {"yaw": 0.1}, PLACE)
    with pytest.raises(ShapeError):
        ts.plan(T0, GRASP, np.zeros(2))
    with pytest.raises(ShapeError):
        ts.plan(T0[:3], GRASP, PLACE)
    # The user's demonstrations are untouched.
    assert not d["lift"][0].positions.flags.writeable
