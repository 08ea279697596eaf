"""Executable motion (issue 13): joint limits as data, the time parameterisation,
JointTrajectory.sample/check/to_csv, the smooth A-PSO options and the executor."""

from __future__ import annotations

import gdil
import numpy as np
import pytest
from gdil.errors import InvalidInputError, NumericalError, ShapeError
from gdil.learn import demos
from gdil.plan.timing import (
    JointCurve,
    TimingConfig,
    keep_inside,
    rest_to_rest_duration,
    time_scale,
)
from gdil.plan.trajectory import JointTrajectory, path_length, reversals_per_100
from gdil.plan.tsril import TSRIL, GraspTarget, TSRILConfig, _half_turn
from gdil.robot import PoseOptimizer, PoseOptimizerConfig, RobotLimits, panda_limits

GRASP = GraspTarget(position=np.array([0.5, -0.1, 0.05]), yaw=0.3, opening=0.04)
PLACE = np.array([0.35, 0.35, 0.15])


@pytest.fixture(scope="module")
def robot():
    return gdil.robots.panda()


@pytest.fixture(scope="module")
def plans(robot):
    """A pick-and-place plan with the A-PSO over segments (default, key True),
    one with the paper's per-waypoint A-PSO ("waypoint") and one with DLS IK (False)."""
    T0 = robot.fk(robot.q_home)
    d = demos.pick_and_place_demos(T0[:3, 3], GRASP.position, PLACE, n_demos=4, seed=1)
    out = {}
    for key, kw in (
        (True, {}),
        ("waypoint", {"pose_search": "waypoint"}),
        (False, {"use_optimizer": False}),
    ):
        ts = TSRIL(robot, config=TSRILConfig(forcing="lwr", **kw)).fit(d)
        out[key] = ts.plan(T0, GRASP, PLACE, robot.q_home)
    return out


def _traj(times, q, rests=(), curve="quintic") -> JointTrajectory:
    n, dof = q.shape
    z3 = np.zeros((n, 3))
    return JointTrajectory(
        times=np.asarray(times, float),
        q=q,
        qd=np.zeros_like(q),
        labels=["s"] * n,
        segments={"s": slice(0, n)},
        target_poses=np.tile(np.eye(4), (n, 1, 1)),
        ee_path=z3,
        ee_actual=z3,
        directions=z3,
        manipulability=np.zeros(n),
        position_error=np.zeros(n),
        orientation_error=np.zeros(n),
        pose_error=np.zeros(n),
        converged=np.ones(n, bool),
        gripper_events=[],
        time_scale={"s": 1.0},
        rollouts={},
        max_joint_step=0.0,
        rests=tuple(rests),
        curve=curve,
    )


def _zigzag(robot, n=30, dt=0.1, amp=0.2):
    q = np.tile(robot.q_home, (n, 1))
    q[:, 0] += amp * (np.arange(n) % 2)
    return np.arange(n) * dt, q


# ------------------------------------------------------------------ limits


def test_panda_limits_are_franka_published_values(robot):
    lim = robot.limits
    assert lim.name == "franka"
    np.testing.assert_array_equal(lim.velocity, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(lim.acceleration, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(lim.jerk, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    np.testing.assert_allclose(lim.lower, robot.lower)
    np.testing.assert_allclose(lim.upper, robot.upper)
    np.testing.assert_array_equal(robot.velocity_limits, lim.velocity)
    cons = gdil.robots.panda(limits="conservative").limits
    np.testing.assert_array_equal(cons.acceleration, [3.75, 1.875, 2.5, 3.125, 3.75, 5, 5])
    assert panda_limits("conservative") is cons
    with pytest.raises(InvalidInputError, match="conservative"):
        gdil.robots.panda(limits="fast")
    with pytest.raises(ValueError):
        lim.velocity[0] = 1.0  # read-only


def test_robot_limits_validation(robot):
    lim = robot.limits
    args = [lim.lower, lim.upper, lim.velocity, lim.acceleration, lim.jerk]
    RobotLimits(*args)
    with pytest.raises(ShapeError, match="velocity"):
        RobotLimits(lim.lower, lim.upper, lim.velocity[:6], lim.acceleration, lim.jerk)
    with pytest.raises(InvalidInputError, match="joint 2"):
        RobotLimits(lim.lower, np.where(np.arange(7) == 1, -5.0, lim.upper), *args[2:])
    with pytest.raises(InvalidInputError, match="jerk"):
        RobotLimits(*args[:4], np.zeros(7))
    with pytest.raises(InvalidInputError):
        RobotLimits(*args[:3], np.full(7, np.nan), lim.jerk)
    assert np.isinf(RobotLimits(*args[:3], np.full(7, np.inf), lim.jerk).acceleration).all()
    half = lim.scaled(0.5)
    np.testing.assert_allclose(half.acceleration, 0.5 * lim.acceleration)


# ------------------------------------------------------- curve and check


@pytest.mark.parametrize("curve", ["quintic", "cubic"])
def test_sample_passes_through_waypoints_and_rests(robot, curve):
    t, q = _zigzag(robot, n=12, dt=0.5, amp=0.05)
    tr = _traj(t, q, rests=(5,), curve=curve)
    ts, qs, qds, _ = tr.sample(1000)
    assert ts[0] == t[0] and ts[-1] == t[-1]
    k = np.searchsorted(ts, t)
    np.testing.assert_allclose(qs[k], q, atol=1e-3)
    # At rest at the start, the rest waypoint and the end.
    for i in (0, 5, 11):
        assert np.abs(tr.joint_curve.evaluate(t[i : i + 1], 1)[1]).max() < 1e-9


@pytest.mark.parametrize("curve", ["quintic", "cubic"])
def test_check_agrees_with_finite_differences(robot, curve):
    t, q = _zigzag(robot, n=10, dt=0.4, amp=0.1)
    tr = _traj(t, q, curve=curve)
    rate = 1000.0
    ts, qs, qd, qdd = tr.sample(rate)
    fd_v = np.diff(qs, axis=0) * rate
    fd_a = np.diff(qd, axis=0) * rate
    np.testing.assert_allclose(fd_v, 0.5 * (qd[1:] + qd[:-1]), atol=1e-3 * np.abs(qd).max())
    np.testing.assert_allclose(fd_a, 0.5 * (qdd[1:] + qdd[:-1]), atol=2e-3 * np.abs(qdd).max())
    rep = tr.check(robot.limits, rate)
    lim = robot.limits
    np.testing.assert_allclose(rep.velocity, np.abs(qd).max(0) / lim.velocity, rtol=1e-12)
    # Jerk: third differences of the stream, with the rests held before and after.
    stream = np.vstack([qs[:1]] * 3 + [qs] + [qs[-1:]] * 3)
    fd_j = np.abs(np.diff(stream, 3, axis=0)).max(0) * rate**3 / lim.jerk
    np.testing.assert_allclose(rep.jerk, fd_j, rtol=0.05, atol=1e-3)
    np.testing.assert_allclose(
        rep.position_margin, np.minimum(qs.min(0) - lim.lower, lim.upper - qs.max(0))
    )


def test_zigzag_fails_check_until_time_scaled(robot):
    t, q = _zigzag(robot)
    tr = _traj(t, q)
    rep = tr.check(robot.limits)
    assert not rep.ok and rep.peak_acceleration > 1.0
    assert "ok=False" in str(rep)
    cfg = TimingConfig(margin=0.9)
    t2, scale = time_scale(t, q, {"s": slice(0, len(t))}, robot.limits, (), cfg)
    assert scale["s"] > 1.0
    rep2 = _traj(t2, q).check(robot.limits)
    assert rep2.ok
    assert max(rep2.peak_velocity, rep2.peak_acceleration, rep2.peak_jerk) <= 0.9 + 1e-6
    # The conservative profile (MoveIt's accelerations) needs a longer stretch.
    cons = gdil.robots.panda(limits="conservative").limits
    t3, _ = time_scale(t, q, {"s": slice(0, len(t))}, cons, (), cfg)
    assert t3[-1] > t2[-1]


def test_waypoints_held_at_a_limit_are_pulled_in_until_the_curve_stays_inside(robot):
    # joint 3 rises to its upper limit, is held there (as stage 2 holds a joint a
    # pose needs more range of) and leaves: the quintic curve overshoots the limit
    hi = robot.limits.upper
    n = 115
    t = np.linspace(0.0, 6.0, n)
    q = np.tile(robot.q_home, (n, 1))
    q[:, 2] = np.minimum(1.4 * hi[2] * np.sin(np.linspace(0, np.pi, n)), hi[2])
    before = _traj(t, q, (40,)).check(robot.limits)
    assert before.position_margin[2] < 0
    Q, moved = keep_inside(t, q, robot.limits, (40,))
    assert moved
    after = _traj(t, Q, (40,)).check(robot.limits)
    assert after.position_margin.min() >= 0.0
    changed = np.abs(Q - q) > 0
    assert not changed[:, [0, 1, 3, 4, 5, 6]].any()  # only the joint that left its limit
    assert (q[changed.any(axis=1), 2] > hi[2] - 0.05).all()  # only its waypoints near it
    assert np.abs(Q - q).max() < 0.05
    # a path clear of its limits comes back as it is
    q_in = q.copy()
    q_in[:, 2] = np.minimum(q_in[:, 2], hi[2] - 0.3)
    same, moved = keep_inside(t, q_in, robot.limits, (40,))
    assert same is q_in and not moved
    # a curve still outside after the rounds is an error, not a silent plan
    with pytest.raises(NumericalError, match="joint 3: .* leaves its position limits"):
        keep_inside(t, q, robot.limits, (40,), max_rounds=0)


@pytest.mark.parametrize("rests", [(), (4, 9)])
def test_the_rust_limit_check_is_scipys_evaluation_bit_for_bit(robot, rests):
    """JointCurve.limit_ratios (Rust, issue 23) against the numpy path from scipy's
    BSpline evaluation: the same floats, inside, on the knots and outside the curve."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.6, 14))
    q = robot.q_home + rng.normal(0, 0.3, (14, 7))
    curve = JointCurve(t, q, rests)
    ts = np.concatenate([[t[0] - 0.1], np.linspace(t[0], t[-1], 3001), t, [t[-1] + 0.1]])
    rust = curve.limit_ratios(ts, robot.limits)
    ref = curve._limit_ratios_numpy(ts, robot.limits)
    for a, b in zip(rust, ref, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rust[0][0] == 0.0 and rust[2][-1] == 0.0  # at rest outside
    # A cubic curve takes the numpy path.
    cubic = JointCurve(t, q, rests, "cubic")
    np.testing.assert_array_equal(
        cubic.limit_ratios(ts, robot.limits)[1], cubic._limit_ratios_numpy(ts, robot.limits)[1]
    )


def test_path_measures():
    q = np.zeros((5, 2))
    q[:, 0] = [0, 1, 0, 1, 0]
    assert path_length(q) == 4.0
    assert reversals_per_100(q) == 75.0
    q[:, 0] = np.arange(5)
    assert reversals_per_100(q) == 0.0


def test_to_csv_stream(robot, tmp_path):
    t, q = _zigzag(robot, n=5, dt=0.5, amp=0.05)
    tr = _traj(t, q)
    out = tr.to_csv(tmp_path / "q.csv", rate_hz=1000)
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    header = out.read_text().splitlines()[0]
    assert header == "t,q1,q2,q3,q4,q5,q6,q7"
    assert data.shape == (2001, 8)
    np.testing.assert_allclose(np.diff(data[:, 0]), 1e-3, atol=1e-9)
    np.testing.assert_allclose(data[-1, 1:], q[-1], atol=1e-8)
    with pytest.raises(InvalidInputError, match="does not exist"):
        tr.to_csv(tmp_path / "missing" / "q.csv")
    with pytest.raises(InvalidInputError, match="directory"):
        tr.to_csv(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q.csv"]  # no temporary left
    with pytest.raises(InvalidInputError, match="limits"):
        tr.check("franka")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="rate_hz"):
        tr.sample(0)


def test_joint_curve_bad_input():
    with pytest.raises(InvalidInputError):
        JointCurve(np.array([0.0, 0.0]), np.zeros((2, 7)))
    with pytest.raises(InvalidInputError):
        TimingConfig(curve="linear")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError):
        TimingConfig(margin=1.5)


# -------------------------------------------------------------- planning


def test_planned_trajectories_pass_the_check(robot, plans):
    for use, tr in plans.items():
        rep = tr.check(robot.limits)
        assert rep.within_dynamics, (use, rep)
        assert rep.position_margin.min() > -1e-3, (use, rep)
        m = tr.measures(robot.limits)
        assert set(m) >= {"peak_velocity", "path_length", "reversals", "within_limits"}
        # Gripper actions are rests of the curve.
        assert {e.index for e in tr.gripper_events} <= set(tr.joint_curve.rests)


def test_streams_end_on_the_rate_grid_at_rest(robot, plans):
    """Issue 21: a 1 kHz stream has no short last step (the plans' durations are
    not whole milliseconds); it ends at rest on the last waypoint."""
    off_grid = 0
    for tr in plans.values():
        for rate in (1000.0, 500.0, 30.0):
            off_grid += abs(tr.duration * rate - round(tr.duration * rate)) > 1e-6
            ts, qs, qd, qdd = tr.sample(rate)
            np.testing.assert_allclose(np.diff(ts), 1.0 / rate, rtol=1e-9)
            assert tr.times[-1] <= ts[-1] < tr.times[-1] + 1.0 / rate
            np.testing.assert_allclose(qs[-1], tr.q[-1], rtol=0, atol=1e-12)
            assert np.abs(qd[-1]).max() < 1e-9 and np.abs(qdd[-1]).max() < 1e-9
    assert off_grid >= 3  # durations that are not whole steps of the rate were tested


def test_points_carry_the_curve_state_at_every_waypoint(robot, plans):
    tr = plans[True]
    t, q, qd, qdd = tr.points()
    np.testing.assert_array_equal(t, tr.times - tr.times[0])
    np.testing.assert_array_equal(q, tr.q)
    np.testing.assert_array_equal(qd, tr.qd)
    # the accelerations are the quintic curve's: central differences of its velocity
    h, rests = 1e-5, list(tr.joint_curve.rests)
    inner = np.setdiff1d(np.arange(len(tr)), rests)  # (a rest joins two pieces)
    _, v_hi = tr.joint_curve.evaluate(tr.times[inner] + h, order=1)
    _, v_lo = tr.joint_curve.evaluate(tr.times[inner] - h, order=1)
    np.testing.assert_allclose(qdd[inner], (v_hi - v_lo) / (2 * h), atol=1e-4)
    assert np.abs(qd[rests]).max() < 1e-9 and np.abs(qdd[rests]).max() < 1e-9
    assert np.abs(qdd).max() > 0.1


def test_segment_stage2_is_about_as_smooth_as_dls_and_more_manipulable(robot, plans):
    """Issue 13's targets on one plan: joint path ≤ 1.3× and reversals ≤ 2× the
    DLS IK continuation's, mean D above it, every waypoint on its target."""
    seg, dls, wp = plans[True], plans[False], plans["waypoint"]
    assert seg.converged.all()
    assert path_length(seg.q) <= 1.3 * path_length(dls.q)
    assert reversals_per_100(seg.q) <= 2 * reversals_per_100(dls.q)
    assert np.mean(seg.manipulability) > np.mean(dls.manipulability)
    assert path_length(seg.q) < path_length(wp.q)


def test_a_grasp_is_turned_by_half_a_turn_when_the_wrist_runs_out():
    T = np.eye(4)
    T[:3, :3] = gdil.geometry.top_down_rotation(0.4)
    T[:3, 3] = [0.5, 0.1, 0.05]
    turned = _half_turn({"pose": T, "opening": 0.03})
    np.testing.assert_allclose(turned["pose"][:3, 3], T[:3, 3])
    np.testing.assert_allclose(
        turned["pose"][:3, :3], gdil.geometry.top_down_rotation(0.4 + np.pi), atol=1e-12
    )
    assert turned["opening"] == 0.03


def test_rest_to_rest_duration_meets_the_binding_limit(robot):
    q0 = robot.q_home
    q1 = q0 + np.array([2.0, 0.1, 0.0, 0.3, 0.0, 0.0, 1.0])
    T = rest_to_rest_duration(q0, q1, robot.limits)
    t = np.linspace(0.0, T, 20001)
    s = t / T
    q = q0 + (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * (q1 - q0)
    h = t[1] - t[0]
    qd = np.gradient(q, h, axis=0)
    qdd = np.gradient(qd, h, axis=0)
    ratio = max(
        (np.abs(qd).max(0) / robot.limits.velocity).max(),
        (np.abs(qdd).max(0) / robot.limits.acceleration).max(),
    )
    assert ratio == pytest.approx(0.9, rel=1e-3)
    assert rest_to_rest_duration(q0, q0, robot.limits) == 0.0


def test_smooth_stage2_against_the_paper_box(robot, plans):
    """The dynamic box + continuity term gives a smoother path than the paper's
    per-waypoint box on the same targets, and keeps D above DLS IK."""
    tr = plans["waypoint"]
    q0 = robot.q_home
    t = tr.times
    paper = PoseOptimizerConfig(search_box="fixed", continuity_weight=0.0)
    fixed = PoseOptimizer(robot, paper).solve_path(tr.target_poses, tr.directions, q0, times=t)
    smooth = PoseOptimizer(robot).solve_path(tr.target_poses, tr.directions, q0, times=t)
    assert smooth.all_converged
    rms2 = [np.sqrt(np.mean(np.diff(s.q, 2, axis=0) ** 2)) for s in (fixed, smooth)]
    assert rms2[1] < rms2[0]
    assert np.mean(smooth.manipulability) > np.mean(plans[False].manipulability)
    # Without times the dynamic box falls back to the fixed one.
    a = PoseOptimizer(robot, paper).solve_path(tr.target_poses[:5], tr.directions[:5], q0)
    b = PoseOptimizer(robot, PoseOptimizerConfig(continuity_weight=0.0)).solve_path(
        tr.target_poses[:5], tr.directions[:5], q0
    )
    np.testing.assert_array_equal(a.q, b.q)


def test_pose_optimizer_option_errors(robot):
    T = robot.fk(robot.q_home)[None]
    d = np.array([[0.0, 0.0, -1.0]])
    opt = PoseOptimizer(robot)
    with pytest.raises(ShapeError):
        opt.solve_path(T, d, robot.q_home, times=[0.0, 1.0])
    for bad in (
        {"search_box": "wide"},
        {"search_box_centre": "x"},
        {"continuity_weight": -1.0},
        {"extrapolation_damping": 1.5},
        {"search_box_margin": 0.0},
    ):
        with pytest.raises(InvalidInputError, match=next(iter(bad))):
            PoseOptimizerConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="increasing"):
        opt.solve_path(np.repeat(T, 2, 0), np.repeat(d, 2, 0), robot.q_home, times=[1.0, 1.0])
    for centre in ("extrapolation", "projection"):
        cfg = PoseOptimizerConfig(search_box_centre=centre)
        s = PoseOptimizer(robot, cfg).solve_path(T, d, robot.q_home, times=[0.0])
        assert s.all_converged


# -------------------------------------------------------------- execution


def test_executor_tracks_the_curve(robot, plans):
    """The MuJoCo servos follow JointTrajectory.reference within 0.02 rad."""
    from gdil.sim import Executor, build_scene

    tr = plans[True]
    scene = build_scene([])
    ex = Executor(scene)
    ex.set_arm(tr.q[0])
    stop = tr.gripper_events[0].index
    t, q, qd, qdd = tr.reference(0, stop, 1.0 / ex.dt)
    _, qs, _, _ = tr.sample(1.0 / ex.dt)
    np.testing.assert_allclose(q, qs[: len(q)], atol=1e-9)
    log = ex.track(t, q, qd, qdd=qdd)
    assert log.completed
    assert log.max_error < 0.02, log.max_error


def test_environment_reference_option():
    from gdil.sim import MujocoEnvironment, build_scene

    with pytest.raises(InvalidInputError, match="reference"):
        MujocoEnvironment(build_scene([]), reference="linear")  # type: ignore[arg-type]
    env = MujocoEnvironment(build_scene([]), reference="hermite")
    assert env.reference == "hermite"
    env.close()
