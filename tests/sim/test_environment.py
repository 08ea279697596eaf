"""The MuJoCo scene behind the seam: MujocoEnvironment and SceneJudge (issue 12)."""

from __future__ import annotations

import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.plan import Environment, JointCurve, JointTrajectory, Judge, PlaceGuard
from gdil.sim import MujocoEnvironment, SceneJudge, build_scene, coverage
from gdil.sim.objects import bar, box


@pytest.fixture(scope="module")
def world():
    scene = build_scene([box("b0").at(0.5, 0.12, 0.3), bar("bar0").at(0.62, -0.1, -0.4)])
    env = MujocoEnvironment(scene)
    yield scene, env, SceneJudge(env)
    env.close()


def test_the_scene_implements_both_protocols(world):
    _, env, judge = world
    assert isinstance(env, Environment) and isinstance(judge, Judge)
    assert dict(judge.objects()) == {"b0": "box", "bar0": "bar"}


def test_looking_and_attributing_the_detections(world):
    scene, env, judge = world
    q = env.look_configuration()
    assert coverage(scene, q) == pytest.approx(1.0)
    t0 = env.time
    env.move_to(q, 1.0)
    assert env.time == pytest.approx(t0 + 1.3)  # the move, then the arm held still
    assert np.abs(env.arm_q() - q).max() < 2e-3
    frame = env.observe()
    assert len(frame.objects) == 2 and frame.depth.shape == (480, 640)
    names = judge.attribute(frame.objects, ["b0", "bar0"])
    assert sorted(names) == ["b0", "bar0"]
    # far from every candidate: no object
    assert judge.attribute([np.array([[0.2, 0.25, 0.02]])], ["b0", "bar0"]) == [None]
    assert judge.attribute(frame.objects, []) == [None, None]
    assert judge.locate("b0") == "table"


def test_drop_points_are_the_baskets(world):
    scene, env, _ = world
    pts = scene.basket.drop_points(3)
    for k in range(3):
        p = env.place_point(k)
        assert p[:2] == pytest.approx(pts[k]) and p[2] == scene.basket.floor_z
    assert env.table_height == scene.table.height


def test_execute_a_trajectory_with_its_gripper_events(world):
    _, env, _ = world
    from gdil.plan.trajectory import GripperEvent

    q0 = env.arm_q()
    n = 21
    t = np.linspace(0.0, 1.0, n)
    Q = q0 + np.outer(np.sin(np.pi * t / 2), [0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    traj = _Traj(t, Q, [GripperEvent(0.5, "close", 0.02, "grasp", 10)])
    log = env.execute(traj)
    assert log.failure is None and log.reached.all()
    # the close (and its 0.2 s settle) delays the second part, which starts at
    # the event's waypoint 10
    assert log.due[10] - log.due[9] > 0.2 and log.due[11] - log.due[10] == pytest.approx(0.05)
    q_wp, tcp_wp = log.at_waypoints()
    assert q_wp.shape == (n, 7) and tcp_wp.shape == (n, 3)
    assert np.abs(q_wp[-1] - Q[-1]).max() < 5e-3
    env.open_gripper()


def test_execute_stops_on_a_timeout_or_a_cancel_between_parts(world):
    import threading

    from gdil.plan.trajectory import GripperEvent

    _, env, _ = world
    q0 = env.arm_q()
    t = np.linspace(0.0, 1.0, 21)
    Q = q0 + np.outer(np.sin(np.pi * t / 2), [0.05, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    traj = _Traj(t, Q, [GripperEvent(0.5, "close", 0.02, "grasp", 10)])
    cancel = threading.Event()
    cancel.set()
    log = env.execute(traj, cancel=cancel)
    assert log.failure == "cancelled" and not log.reached.any() and len(log.t) == 0
    # a timeout shorter than the first part: that part runs, the second does not
    log = env.execute(traj, timeout=0.3)
    assert log.failure == "timeout"
    assert log.reached[:11].all() and not log.reached[11:].any()
    env.open_gripper()
    env.move_to(q0, 1.0)


def test_the_judge_needs_the_scene(world):
    with pytest.raises(InvalidInputError, match="env"):
        SceneJudge(object())
    with pytest.raises(InvalidInputError, match="match_radius"):
        SceneJudge(world[1], match_radius=0.0)
    assert PlaceGuard("b0").segment == "place"


class _Traj:
    """The few fields of a JointTrajectory that executing it reads."""

    def __init__(self, times, q, events):
        self.times, self.q = times, q
        self.qd = np.gradient(q, times, axis=0)
        self.gripper_events = events
        self.segments = {}
        # The joint curve the environment tracks (JointTrajectory.reference).
        self.curve = "quintic"
        self.joint_curve = JointCurve(times, q, [e.index for e in events], self.curve)

    reference = JointTrajectory.reference
