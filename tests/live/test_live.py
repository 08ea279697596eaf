"""gdil.live without ROS: the goal checks, the simulated robot, and the live environment's
outcomes on a scripted link (issue 21)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.live.environment import LiveConfig, LiveEnvironment
from gdil.live.goals import check_goal, controller_reference, min_jerk_goal
from gdil.live.judge import LiveJudge
from gdil.live.link import DepthSample, GoalStatus, JointSample, RobotLink, TrajectoryGoal
from gdil.live.markers import detection_markers, path_markers
from gdil.live.view import ViewWorker
from gdil.perception.camera import Intrinsics
from gdil.plan import EnvironmentFault, JointCurve
from gdil.plan.trajectory import GripperEvent
from gdil.robot.franka import panda

ROBOT = panda()
NAMES = tuple(ROBOT.joint_names)
Q0 = ROBOT.q_home.copy()


def _move(dq=0.3, duration=2.0, q0=Q0) -> TrajectoryGoal:
    return min_jerk_goal(NAMES, q0, q0 + dq, duration, 0.0)


# ------------------------------------------------------------ goals
def test_a_planned_move_passes_libfrankas_checks_and_violations_are_named():
    lim = ROBOT.limits
    assert check_goal(_move(), lim, Q0) is None
    off = check_goal(_move(), lim, Q0 + 0.05)
    assert off.startswith("joint_position_motion_generator_start_pose_invalid")
    fast = check_goal(_move(dq=1.0, duration=0.5), lim, Q0)
    assert fast.startswith("joint_motion_generator_velocity_limits_violation: joint 1")
    # the same move on a robot with 1/20 of the acceleration: an acceleration above its limit
    slow = check_goal(_move(), lim.scaled(0.05), Q0)
    assert "velocity_limits_violation" in slow or "velocity_discontinuity" in slow
    q_far = Q0.copy()
    q_far[3] = lim.upper[3] - 0.01
    out = check_goal(min_jerk_goal(NAMES, q_far, q_far + 0.1, 3.0, 0.0), lim, q_far)
    assert out.startswith("joint_motion_generator_position_limits_violation: joint 4")
    # a jerk above its limit is libfranka's acceleration_discontinuity
    from gdil import RobotLimits

    jerky = RobotLimits(lim.lower, lim.upper, lim.velocity, np.full(7, np.inf), lim.jerk * 1e-4)
    assert check_goal(_move(), jerky, Q0).startswith(
        "joint_motion_generator_acceleration_discontinuity"
    )
    g = _move()
    assert check_goal(TrajectoryGoal(NAMES, g.t[::-1], g.q, g.qd, g.qdd, 0), lim, Q0).startswith(
        "invalid_goal"
    )


def test_the_quintic_pieces_are_scipys_hermite_quintics():
    from gdil.live.goals import quintic_pieces
    from scipy.interpolate import BPoly

    rng = np.random.default_rng(1)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.2, 29))])
    q, qd, qdd = rng.normal(size=(3, 30, 7))
    ts = np.linspace(0, t[-1], 3001)
    ref = BPoly.from_derivatives(t, np.stack([q, qd, qdd], axis=1))
    got = quintic_pieces(t, q, qd, qdd)(ts)
    for k, tol in enumerate((1e-12, 1e-10, 1e-8)):
        np.testing.assert_allclose(got[k], ref.derivative(k)(ts), atol=tol * 100)


def test_the_controller_interpolates_the_points_quintically_and_ends_on_the_grid():
    t = np.linspace(0.0, 1.2345, 14)
    q = Q0 + np.outer(np.sin(np.pi * t / t[-1]) ** 2, np.linspace(0.1, 0.3, 7))
    curve = JointCurve(t, q)
    _, qd, qdd = curve.evaluate(t, order=2)
    goal = TrajectoryGoal(NAMES, t, q, qd, qdd, 0.0)
    ts, qs, _, _ = controller_reference(goal, 1000.0)
    np.testing.assert_allclose(np.diff(ts), 1e-3, rtol=1e-9)
    assert t[-1] <= ts[-1] < t[-1] + 1e-3
    ref = curve.evaluate(np.minimum(ts, t[-1]), order=0)[0]
    assert np.abs(qs - ref).max() < 1e-4  # the per-interval quintic follows the spline


# ------------------------------------------------------------ the simulated robot
@pytest.fixture(scope="module")
def sim():
    from gdil.live.simrobot import SimRobot
    from gdil.sim import random_scene

    robot = SimRobot(random_scene(1, 3))
    yield robot
    robot.close()


def test_the_simulated_controller_tracks_an_accepted_goal(sim):
    q0 = sim.ex.arm_q()
    goal = min_jerk_goal(NAMES, q0, q0 + 0.2, 1.0, sim.time)
    assert sim.check(goal) is None
    sim.accept(goal)
    for _ in range(400):
        ended = sim.step()
        if ended:
            break
    assert ended == ("succeeded", "")
    assert np.abs(sim.ex.arm_q() - (q0 + 0.2)).max() < 0.01
    names, q, qd = sim.joint_state()
    assert names[:7] == NAMES and len(q) == 9
    # a goal from elsewhere, or with the wrong joints, is refused
    assert sim.check(min_jerk_goal(NAMES, q0, q0, 1.0, 0.0)).startswith(
        "joint_position_motion_generator_start_pose_invalid"
    )
    wrong = min_jerk_goal(("a",) * 7, q0, q0, 1.0, 0.0)
    assert sim.check(wrong).startswith("invalid_joints")
    # the camera and the links as tf sees them
    depth = sim.render_depth()
    assert depth.shape == (480, 640) and np.isfinite(depth).all()
    links = {c: p for p, c, _ in sim.link_transforms()}
    assert links["panda_link1"] == "panda_link0" and links["panda_hand_tcp"] == "panda_hand"
    ok, gap, _ = sim.gripper_grasp(0.04, 0.033, 0.01)
    assert not ok and gap < 0.007  # closed on nothing


def test_the_simulators_check_from_a_given_state_leaves_the_simulation_alone(sim):
    q0, t0 = sim.ex.arm_q(), sim.time
    goal = min_jerk_goal(NAMES, q0, q0 + 0.2, 1.0, sim.time)
    why, checked = sim.examine(goal, q0)
    assert why is None and sim.check(goal) is None and sim.time == t0
    assert checked.samples == sim._checked.samples == 1001  # the same 1 kHz grid
    assert np.array_equal(checked.q_start, q0)
    why, _ = sim.examine(goal, q0 + 0.05)  # from elsewhere: refused, as check() refuses it
    assert why.startswith("joint_position_motion_generator_start_pose_invalid")
    sim.accept(goal, checked)
    # tracked: the checked 1 kHz reference at the physics' steps, the same numbers
    full = controller_reference(goal, 1000.0, q0)
    stride = round(1000.0 * sim.ex.dt)
    idx = np.unique(np.append(np.arange(0, 1001, stride), 1000))
    for got, want in zip((sim.goal.t, sim.goal.q, sim.goal.qd, sim.goal.qdd), full, strict=True):
        assert np.array_equal(got, want[idx])
    sim.cancel()


def test_the_simulated_controller_stops_on_a_cancel(sim):
    q0 = sim.ex.arm_q()
    sim.accept(min_jerk_goal(NAMES, q0, q0 - 0.3, 2.0, sim.time))
    for _ in range(50):
        sim.step()
    sim.cancel()
    q_stop = sim.ex.arm_q()
    for _ in range(30):
        assert sim.step() is None
    assert np.abs(sim.ex.arm_q() - q_stop).max() < 0.01  # held where it stopped


# ------------------------------------------------------------ the live view
class _Sink:
    def __init__(self) -> None:
        self.got: list[tuple[str, object, str]] = []

    def publish(self, what, data):
        self.got.append((what, data, threading.current_thread().name))


def test_the_view_is_built_off_the_loops_thread_in_order_and_waits_out_a_hold():
    sink = _Sink()
    view = ViewWorker(sink, hold_limit=5.0)  # type: ignore[arg-type]
    built: list[str] = []
    view.hold()  # (the planning)
    for k in range(3):
        view.submit("paths", lambda k=k: built.append(threading.current_thread().name) or k)
    time.sleep(0.1)
    assert sink.got == [] and built == []  # nothing is built while the loop is busy
    view.submit("plan", lambda: 1 / 0)  # a view that fails is dropped, never raised
    assert view.flush(2.0)  # (releases)
    assert [d for _, d, _ in sink.got] == [0, 1, 2]
    assert set(built) == {"gdil-view"} and all(t == "gdil-view" for *_, t in sink.got)
    small = ViewWorker(sink, maxsize=1)  # type: ignore[arg-type]
    small.hold()
    kept = [small.submit("status", lambda: None) for _ in range(4)]
    time.sleep(0.05)
    assert not all(kept) and small.dropped >= 1  # a full queue drops, never blocks
    small.close()
    view.close()


# ------------------------------------------------------------ a scripted link
class Handle:
    def __init__(self, states: list[str], message: str = "", every: float = 0.02) -> None:
        self.states, self.message, self.every = states, message, every
        self.t0 = time.monotonic()
        self.cancelled = False
        self.accepted_at = time.monotonic()

    def status(self) -> GoalStatus:
        if self.cancelled:
            return GoalStatus("cancelled")
        k = min(int((time.monotonic() - self.t0) / self.every), len(self.states) - 1)
        return GoalStatus(self.states[k], self.message, success=True)

    def cancel(self) -> None:
        self.cancelled = True


class FakeLink:
    """A robot whose clock is wall time, with scripted goals and sensors."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.q = Q0.copy()
        self.joints_on, self.camera_on, self.tf_on = True, True, True
        self.goals: list[tuple[TrajectoryGoal, Handle]] = []
        self.script: list[tuple[list[str], str]] = []  # the next goals' state sequences
        self.published: list[str] = []

    def now(self) -> float:  # the robot's clock: its joint states' stamp, as Ros1Link's
        if self.joints_on:
            self._last = time.monotonic() - self.t0
        return getattr(self, "_last", 0.0)

    def joints(self):
        if not self.joints_on:
            return None
        return JointSample(self.now(), NAMES, self.q, np.zeros(7), time.monotonic())

    def depth(self):
        if not self.camera_on:
            return None
        K = Intrinsics(400.0, 400.0, 31.5, 23.5, 64, 48)
        return DepthSample(self.now(), "cam", np.full((48, 64), 0.7), K, time.monotonic())

    def transform(self, target, source, stamp):
        return np.eye(4) if self.tf_on else None

    def send_trajectory(self, goal):
        states, msg = self.script.pop(0) if self.script else (["active", "succeeded"], "")
        h = Handle(states, msg)
        self.goals.append((goal, h))
        self.q = goal.q[-1].copy()
        return h

    def gripper_move(self, width, speed):
        return Handle(["active", "succeeded"])

    def gripper_grasp(self, width, inner, outer, speed, force):
        return Handle(["active", "succeeded"])

    def contact(self):
        return None

    def publish(self, what, data):
        self.published.append(what)


FAST = LiveConfig(
    joint_timeout=0.3, camera_timeout=0.3, tf_timeout=0.3, stall_timeout=0.5, settle=0.0
)


def _traj(n=21, events=(), duration=1.0):
    t = np.linspace(0.0, duration, n)
    q = Q0 + np.outer(t, [0.1, 0, 0, 0.1, 0, 0, 0])
    from types import SimpleNamespace

    curve = JointCurve(t, q, [e.index for e in events])
    _, qd, qdd = curve.evaluate(t, order=2)
    return SimpleNamespace(
        times=t,
        q=q,
        qd=qd,
        gripper_events=list(events),
        segments={},
        curve="quintic",
        joint_curve=curve,
        points=lambda: (t, q, qd, qdd),
    )


def test_the_fake_link_is_a_robot_link():
    assert isinstance(FakeLink(), RobotLink)
    with pytest.raises(InvalidInputError, match="places"):
        LiveConfig(places=())


@pytest.mark.parametrize(
    "off, method, outcome",
    [
        ("joints_on", "arm_q", "joint states missing"),
        ("camera_on", "observe", "stale camera frame"),
        ("tf_on", "observe", "tf missing"),
    ],
)
def test_a_missing_input_is_a_named_fault_within_its_timeout(off, method, outcome):
    link = FakeLink()
    setattr(link, off, False)
    env = LiveEnvironment(link, ROBOT, FAST)
    t0 = time.monotonic()
    with pytest.raises(EnvironmentFault) as err:
        getattr(env, method)()
    assert err.value.outcome == outcome
    assert time.monotonic() - t0 < 1.0


@pytest.mark.parametrize(
    "states, failure",
    [
        (["rejected"], "rejected"),
        (["active", "active", "aborted"], "aborted"),
        (["active"], "timeout"),  # never ends: the deadline
    ],
)
def test_a_goal_that_fails_is_the_executions_failure(states, failure):
    link = FakeLink()
    link.script = [(states, "PATH_TOLERANCE_VIOLATED")]
    env = LiveEnvironment(link, ROBOT, FAST)
    t0 = time.monotonic()
    log = env.execute(_traj(), timeout=0.3)
    assert log.failure == failure and time.monotonic() - t0 < 2.0
    if failure == "timeout":
        assert link.goals[0][1].cancelled  # the active goal was cancelled first
    else:
        assert log.message == "PATH_TOLERANCE_VIOLATED"


def test_a_cancel_stops_the_active_goal_and_gripper_events_run_between_parts():
    link = FakeLink()
    link.script = [(["active", "succeeded"], ""), (["active"] * 1000, "")]
    env = LiveEnvironment(link, ROBOT, FAST)
    cancel = threading.Event()
    threading.Timer(0.8, cancel.set).start()  # (part 2 is under way by then)
    traj = _traj(events=[GripperEvent(5.0, "close", 0.03, "grasp", 10)], duration=10.0)
    link.script[0] = (["active", "succeeded"], "")  # the first part is quick here
    under_way: list[int] = []  # the hook the live view waits on: once per goal, when active
    env.on_goal_active = lambda: under_way.append(len(link.goals))
    log = env.execute(traj, cancel=cancel)
    assert under_way == [1, 2]
    assert log.failure == "cancelled" and link.goals[1][1].cancelled
    assert env.grasp is not None and not env.released
    (g1, _), (g2, _) = link.goals
    assert len(g1.t) == 11 and len(g2.t) == 11 and g2.start >= g1.start
    assert log.reached[:11].all() and not log.reached[11:].all()


def test_a_part_from_elsewhere_is_one_smooth_curve_within_the_limits():
    link = FakeLink()
    env = LiveEnvironment(link, ROBOT, FAST)
    traj = _traj()
    q_off = traj.q[0] + 0.03  # a guarded stop left the arm 0.03 rad away
    goal = env._part_goal(traj, 0, 20, q_off)
    np.testing.assert_array_equal(goal.q[0], q_off)
    assert check_goal(goal, ROBOT.limits, q_off) is None
    same = env._part_goal(traj, 0, 20, traj.q[0])
    np.testing.assert_allclose(same.t, traj.times)


def test_the_live_judge_follows_objects_by_their_last_position():
    link = FakeLink()
    env = LiveEnvironment(link, ROBOT, FAST)
    judge = LiveJudge(env)
    judge._seen = {"object1": np.array([0.5, 0.0]), "object2": np.array([0.6, 0.2])}
    pts = [
        np.array([[0.61, 0.19, 0.02]]),
        np.array([[0.52, 0.01, 0.02]]),
        np.array([[0.9, 0.3, 0]]),
    ]
    assert judge.attribute(pts, ["object1", "object2"]) == ["object2", "object1", None]
    assert judge.locate("object1") == "table"  # no grasp yet
    env.grasp, env.released = GoalStatus("succeeded", success=True), True
    assert judge.locate("object1") == "basket"
    env.grasp = GoalStatus("succeeded", success=False)  # closed on nothing
    assert judge.locate("object1") == "table"


def test_markers_show_the_clusters_the_k_loop_and_the_grasps():
    from gdil.grasp import GraspConfig, GraspDetector

    rng = np.random.default_rng(0)
    box = rng.uniform([0.5, -0.02, 0.0], [0.56, 0.02, 0.04], (800, 3))
    bar = rng.uniform([0.4, 0.1, 0.0], [0.6, 0.12, 0.03], (800, 3))
    det = GraspDetector(ROBOT, GraspConfig()).detect([box, bar], ROBOT.q_home)
    ms = detection_markers(det)
    kinds = [m.kind for m in ms]
    assert kinds[0] == "clear" and kinds.count("points") == 2
    assert kinds.count("cube") == len(det.order) >= 1
    lines = [m for m in ms if m.kind == "line_list"]
    assert lines and all(len(m.colors) == len(m.points) for m in lines)
    paths = path_markers(1, planned=np.zeros((5, 3)), executed=np.ones((7, 3)))
    assert [m.ns for m in paths] == ["planned", "executed"]


def test_ci_installs_the_packages_the_error_message_names():
    import re
    from pathlib import Path

    from gdil.live.ros_install import APT_INSTALL, APT_INSTALL_RVIZ

    ci = (Path(__file__).resolve().parents[2] / ".ci" / "run").read_text()
    listed = set(re.search(r'ROS_PACKAGES="([^"]+)"', ci).group(1).split())
    wanted = {w for w in (APT_INSTALL + " " + APT_INSTALL_RVIZ).split() if not w.startswith("-")}
    assert wanted - {"apt-get", "install"} <= listed


def test_the_ros_commands_refuse_bad_arguments_in_one_line(capsys):
    from gdil import cli
    from gdil.live.cli import RVIZ_CONFIG

    assert cli.main(["ros", "node", "camera_timeout=5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ROS arguments are NAME:=VALUE" in err[0]
    with pytest.raises(SystemExit) as exit_:
        cli.main(["ros", "sim", "--speed", "-1"])
    assert exit_.value.code == 2
    assert cli.main(["ros", "rviz", "--print-config"]) == 0
    assert capsys.readouterr().out.strip() == str(RVIZ_CONFIG) and RVIZ_CONFIG.is_file()


def test_a_missing_ros_package_is_named_with_the_install_line(monkeypatch):
    from gdil.live import ros_install

    monkeypatch.setitem(ros_install._MODULES, "no_such_ros_module", "python3-no-such")
    reason = ros_install.ros1_unavailable()
    assert "no_such_ros_module (python3-no-such" in reason
    assert ros_install.APT_INSTALL in reason


def test_a_robot_that_goes_silent_mid_goal_is_named_not_waited_for():
    link = FakeLink()
    link.script = [(["active"] * 10_000, "")]  # the controller never answers again
    env = LiveEnvironment(link, ROBOT, FAST)
    threading.Timer(0.2, lambda: setattr(link, "joints_on", False)).start()
    t0 = time.monotonic()
    log = env.execute(_traj(duration=30.0), timeout=60.0)
    took = time.monotonic() - t0
    assert log.failure == "joint states missing" and link.goals[0][1].cancelled
    assert took < 0.2 + FAST.stall_timeout + 1.0


def test_the_self_filter_is_the_capsule_model_and_its_region_only_skips_work(sim):
    from gdil.perception.camera import backproject, to_base
    from gdil.perception.segmentation import Observation
    from gdil.perception.self_filter import robot_pixels, robot_points, skeleton
    from gdil.sim.camera import camera_pose

    env = sim.env
    env.move_to(env.look_configuration(), 2.0)
    d, K = sim.render_depth(), sim.camera_intrinsics
    T = camera_pose(sim.scene.model, sim.scene.data, sim.scene.camera)
    s = skeleton(ROBOT, sim.ex.arm_q())
    pts, idx = backproject(d, K, return_index=True)
    every = np.zeros(d.size, bool)
    every[idx[robot_points(to_base(pts, T), s)]] = True
    mask = robot_pixels(d, K, T, s)
    assert mask.sum() > 100 and np.array_equal(mask.ravel(), every)  # the hand in view
    region = LiveEnvironment(FakeLink(), ROBOT)._workspace()
    inside = robot_pixels(d, K, T, s, region=region)
    assert not np.any(inside & ~mask)
    a = Observation.from_depth(d, K, T, exclude=mask).objects
    b = Observation.from_depth(d, K, T, exclude=inside).objects
    assert len(a) == len(b) == 1 and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_a_grasp_counts_as_held_anywhere_between_nothing_and_the_full_opening():
    """The box's width is the GMM's estimate: a sphere boxed at 34.6 mm closed at
    57.1 mm in the simulator, and a 2 cm outer epsilon called that a slip."""
    link = FakeLink()
    asked = []
    link.gripper_grasp = lambda w, inner, outer, speed, force: (
        asked.append((w, inner, outer)) or Handle(["active", "succeeded"])
    )
    env = LiveEnvironment(link, ROBOT, FAST)
    env.close_gripper(0.0346)
    ((w, inner, outer),) = asked
    assert w - inner == pytest.approx(FAST.min_held_width)
    assert w + outer >= ROBOT.gripper_max_opening
