"""The GD-IL task loop on a small fake world: no MuJoCo anywhere (issue 12).

The fake world is an :class:`~gdil.plan.Environment` and a
:class:`~gdil.plan.Judge` in one: objects are points on a table, a pick
sends the held object where the test's script says, and time is a counter.
The detector and the planner are fakes too (the loop's logic is under test,
not theirs), except in the last test, which runs the real detector and TS-RIL
on the fake world.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest
from gdil.errors import InvalidInputError, NumericalError
from gdil.plan import (
    GDIL,
    Environment,
    EnvironmentFault,
    ExecutionLog,
    GDILConfig,
    Judge,
    PlaceGuard,
)
from gdil.plan.phases import PHASES, PhaseTimer, planning_time
from gdil.plan.tsril import TSRIL, GraspTarget
from gdil.robot.franka import panda

ROBOT = panda()
LOOK_Q = ROBOT.q_home + np.array([0.0, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0])


@dataclass
class Item:
    """One object of the fake world: where it is, what the detector makes of it,
    and the script of what each pick does to it."""

    x: float
    y: float
    d: float = 0.3  # D_max the fake detector gives it
    graspable: bool = True
    visible: bool = True
    fates: list[str] = field(default_factory=lambda: ["basket"])  # per pick: a location
    failures: list[str | None] = field(default_factory=list)  # per pick: execution failure
    kind: str = "box"
    moves_to: tuple[float, float] | None = None  # where it lies after a failed pick


class FakeWorld:
    """Environment + Judge of a table with a few objects (no physics)."""

    def __init__(self, items: dict[str, Item]) -> None:
        self.items = items
        self.where = {n: "table" for n in items}
        self.clock = 0.0
        self.q = ROBOT.q_home.copy()
        self.looks = 0
        self.moves: list[np.ndarray] = []
        self.guards: list[PlaceGuard | None] = []
        self.picked: list[str] = []
        self.timeouts: list[float | None] = []
        self.placing: list[tuple[int, str | None, str | None]] = []
        self.fault_at_look: int | None = None  # the look that raises an EnvironmentFault
        self.cancel_on_pick = None  # an Event the next execute sets (a Ctrl-C meanwhile)

    # Environment
    @property
    def time(self) -> float:
        return self.clock

    @property
    def table_height(self) -> float:
        return 0.0

    def arm_q(self) -> np.ndarray:
        return self.q.copy()

    def tcp_pose(self) -> np.ndarray:
        return np.asarray(ROBOT.fk(self.q))

    def look_configuration(self) -> np.ndarray:
        return LOOK_Q.copy()

    def observe(self):
        self.looks += 1
        if self.fault_at_look == self.looks:
            raise EnvironmentFault("stale camera frame", "no depth frame for 2.0 s")
        rng = np.random.default_rng(self.looks)
        objects = []
        for n, it in self.items.items():
            if self.where[n] == "table" and it.visible:
                pts = rng.normal([it.x, it.y, 0.02], [0.01, 0.01, 0.005], size=(200, 3))
                objects.append(pts)
        return SimpleNamespace(objects=objects, depth=None, intrinsics=None, T_base_cam=None)

    def move_to(self, q, duration: float) -> None:
        self.moves.append(np.asarray(q, float))
        self.q = np.asarray(q, float).copy()
        self.clock += duration

    def execute(self, trajectory, guard=None, *, timeout=None, cancel=None) -> ExecutionLog:
        self.guards.append(guard)
        self.timeouts.append(timeout)
        if self.cancel_on_pick is not None:
            self.cancel_on_pick.set()
        name = guard.held
        self.picked.append(name)
        it = self.items[name]
        failure = it.failures.pop(0) if it.failures else None
        fate = it.fates.pop(0) if it.fates else "table"
        self.where[name] = fate
        if fate == "table" and it.moves_to is not None:
            it.x, it.y = it.moves_to
        t = self.clock + trajectory.times
        self.clock = float(t[-1])
        self.q = trajectory.q[-1].copy()
        due = t.copy()
        if failure is not None:
            due[len(due) // 2 :] = np.nan
        return ExecutionLog(t, trajectory.q, trajectory.qd, trajectory.ee_path, due, failure)

    def open_gripper(self, width=None) -> None:
        self.clock += 0.1

    def close_gripper(self, width=None) -> None:
        self.clock += 0.1

    def wait(self, duration: float) -> None:
        self.clock += duration

    def place_point(self, k: int, name=None, kind=None) -> np.ndarray:
        self.placing.append((k, name, kind))
        return np.array([0.45 + 0.05 * k, -0.46, 0.0])

    # Judge
    def objects(self):
        return {n: it.kind for n, it in self.items.items()}

    def attribute(self, points, candidates):
        out = []
        for p in points:
            c = p[:, :2].mean(0)
            dist = {n: np.hypot(*(c - (self.items[n].x, self.items[n].y))) for n in candidates}
            best = min(dist, key=dist.get) if dist else None
            out.append(best if best is not None and dist[best] < 0.05 else None)
        return out

    def locate(self, name: str) -> str:
        return self.where[name]


class FakeDetector:
    """Ranks point sets by the D of the world item they sit on."""

    def __init__(self, world: FakeWorld) -> None:
        self.world = world

    def detect(self, objects, q):
        dets = []
        for pts in objects:
            c = pts[:, :2].mean(0)
            it = min(self.world.items.values(), key=lambda i: np.hypot(i.x - c[0], i.y - c[1]))
            grasp = SimpleNamespace(x=c[0], y=c[1], z=0.02, d=it.d, approach_opening=0.07)
            dets.append(
                SimpleNamespace(
                    points=pts,
                    graspable=it.graspable,
                    grasp=grasp if it.graspable else None,
                    d_max=it.d if it.graspable else 0.0,
                )
            )
        order = sorted((i for i, o in enumerate(dets) if o.graspable), key=lambda i: -dets[i].d_max)
        return SimpleNamespace(objects=tuple(dets), order=tuple(order))


class FakePlanner:
    """A straight joint-space 'plan' of 10 waypoints; raises for grasps at ``fail_x``."""

    config = SimpleNamespace()
    dmps_ = {"fitted": True}

    def __init__(self, fail_x: float | None = None) -> None:
        self.fail_x = fail_x
        self.places: list[np.ndarray] = []

    def plan(self, start_pose, grasp, place, q):
        if self.fail_x is not None and abs(grasp.x - self.fail_x) < 0.03:
            raise NumericalError("no IK solution for the fake grasp")
        self.places.append(np.asarray(place))
        n = 10
        Q = np.linspace(q, ROBOT.q_home, n)
        return SimpleNamespace(
            times=np.linspace(0.0, 2.0, n),
            q=Q,
            qd=np.zeros_like(Q),
            ee_path=np.asarray(ROBOT.fk(Q))[:, :3, 3],
            directions=np.tile([0.0, 0.0, 1.0], (n, 1)),
            gripper_events=[],
            segments={},
        )


def _run(items, config=None, planner=None):
    world = FakeWorld(items)
    loop = GDIL(ROBOT, FakeDetector(world), planner or FakePlanner(), config)
    return loop.run(world, world), world


def test_the_fake_world_is_an_environment_and_a_judge():
    world = FakeWorld({"a": Item(0.5, 0.0)})
    assert isinstance(world, Environment) and isinstance(world, Judge)


def test_objects_are_picked_in_descending_d_and_every_look_is_from_the_look_pose():
    log, world = _run(
        {"a": Item(0.5, 0.1, d=0.3), "b": Item(0.6, -0.1, d=0.5), "c": Item(0.4, 0.0, d=0.4)}
    )
    assert [o.success for o in log.outcomes] == [True, True, True]
    assert world.picked == ["b", "c", "a"]
    assert [p.object for p in log.picks] == ["b", "c", "a"]
    # one look before each pick; a move to the look-out pose before the first and after every pick
    assert world.looks == 3 and len(log.detections) == 3
    assert len(world.moves) == 4 and all(np.array_equal(m, LOOK_Q) for m in world.moves)
    assert log.et_s == pytest.approx(world.clock)
    assert all(isinstance(g, PlaceGuard) for g in world.guards)


def test_release_points_follow_the_drop_points_and_the_pile():
    planner = FakePlanner()
    _run({"a": Item(0.5, 0.1, d=0.5), "b": Item(0.6, -0.1, d=0.3)}, planner=planner)
    first, second = planner.places
    assert first[:2] == pytest.approx([0.45, -0.46]) and second[:2] == pytest.approx([0.50, -0.46])
    # z: grasp height above the table + max(place_clearance, pile + margin)
    assert first[2] == pytest.approx(0.02 + 0.08)
    assert second[2] > first[2] - 1e-12


def test_a_slipped_object_is_looked_at_again_and_retried_where_it_now_lies():
    items = {"a": Item(0.5, 0.1, fates=["table", "basket"], moves_to=(0.55, 0.15))}
    log, world = _run(items)
    assert world.picked == ["a", "a"] and log.outcomes[0].success
    assert world.looks == 2
    # without a re-look the stale detection is used: the loop still looks before each pick
    items = {"a": Item(0.5, 0.1, fates=["table", "table"])}
    log, world = _run(items, GDILConfig(relook=False))
    assert world.picked == ["a", "a"]
    assert [o.reason for o in log.outcomes] == ["slipped"]
    assert len(world.moves) == 1  # only the first move to the look-out pose


def test_failure_outcomes():
    items = {
        "ok": Item(0.5, 0.1, d=0.9),
        "hit": Item(
            0.6, -0.1, d=0.8, fates=["table", "table"], failures=["collision", "collision"]
        ),
        "lost": Item(0.4, 0.0, d=0.7, fates=["outside"]),
        "wide": Item(0.45, -0.2, graspable=False),
        "hidden": Item(0.7, 0.2, visible=False),
        "twice": Item(0.35, 0.2, d=0.1, fates=["table", "table"]),
    }
    log, world = _run(items)
    reasons = {o.name: (o.reason or "basket") for o in log.outcomes}
    assert reasons == {
        "ok": "basket",
        "hit": "collision",
        "lost": "dropped outside",  # no second attempt: it is gone
        "wide": "ungraspable",
        "hidden": "not detected",
        "twice": "slipped",
    }
    assert world.picked.count("hit") == 2 and world.picked.count("lost") == 1
    assert world.picked.count("twice") == 2 and "wide" not in world.picked
    assert [o.name for o in log.outcomes] == list(items)  # the judge's order
    # a collision stops the execution: the unreached waypoints are not in the metrics
    hit = next(p for p in log.picks if p.object == "hit")
    assert len(hit.executed_tcp) == 5 and len(hit.planned_tcp) == 5


def test_physics_instability_ends_the_task():
    items = {
        "a": Item(0.5, 0.1, d=0.9, fates=["table"], failures=["physics unstable"]),
        "b": Item(0.6, -0.1, d=0.5),
    }
    log, world = _run(items)
    assert [o.reason for o in log.outcomes] == ["physics unstable", "physics unstable"]
    assert world.picked == ["a"]


def test_a_planning_exception_is_an_outcome_and_the_task_goes_on():
    items = {"bad": Item(0.5, 0.1, d=0.9), "good": Item(0.62, -0.1, d=0.5)}
    log, world = _run(items, planner=FakePlanner(fail_x=0.5))
    bad, good = log.outcomes
    assert not bad.success and bad.reason == "planning failed (NumericalError)"
    assert bad.d_max == pytest.approx(0.9)
    assert good.success and world.picked == ["good"]


class RenderingWorld(FakeWorld):
    """A world whose frames report a capture time, like a simulator's render."""

    render_s = 0.02

    def observe(self):
        time.sleep(self.render_s)
        frame = super().observe()
        frame.sensing_s = self.render_s
        return frame


class ScaledPlanner(FakePlanner):
    """A plan that reports its time-scaling share, as TSRIL.plan does."""

    def plan(self, start_pose, grasp, place, q):
        traj = super().plan(start_pose, grasp, place, q)
        traj.planning_s = {"tsril": 0.0, "time_scaling": 1e9}  # clamped to the plan's wall time
        return traj


def test_ct_is_the_planning_phases_and_leaves_the_render_out():
    items = {"a": Item(0.5, 0.1, d=0.3), "b": Item(0.6, -0.1, d=0.5)}
    world = RenderingWorld(items)
    log = GDIL(ROBOT, FakeDetector(world), ScaledPlanner()).run(world, world)
    ph = log.phases_s
    assert set(ph) == set(PHASES)
    assert ph["sensing"] == pytest.approx(world.looks * world.render_s)
    assert log.ct_s == pytest.approx(planning_time(ph))
    assert ph["tsril"] == 0.0 and ph["time_scaling"] > 0.0
    assert ph["detection"] > 0.0 and ph["look_posture"] >= 0.0
    # a frame without sensing_s: all of observe() is perception (a camera's frame)
    log, world = _run(items)
    assert log.phases_s["sensing"] == 0.0 and log.phases_s["time_scaling"] == 0.0
    assert log.ct_s == pytest.approx(planning_time(log.phases_s))


def test_phase_timer():
    timer = PhaseTimer()
    timer.add("sensing", 1.0)
    timer.add("detection", 0.25)
    with pytest.raises(RuntimeError), timer.phase("tsril"):
        raise RuntimeError("timed anyway")
    assert timer.seconds["tsril"] > 0.0
    assert timer.planning == pytest.approx(0.25 + timer.seconds["tsril"])
    with pytest.raises(KeyError, match="the phases are"):
        timer.add("render", 1.0)


def test_the_plan_package_does_not_import_mujoco():
    code = "import sys, gdil.plan, gdil.plan.loop; sys.exit('mujoco' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_one_step_at_a_time_detect_and_plan_a_pick():
    world = FakeWorld({"a": Item(0.5, 0.1, d=0.4), "b": Item(0.6, -0.1, d=0.6)})
    planner = FakePlanner()
    loop = GDIL(ROBOT, FakeDetector(world), planner)
    det, ct = loop.detect(world)
    assert ct >= 0 and world.looks == 1 and len(det.order) == 2
    best = det.objects[det.order[0]]
    traj = loop.plan_pick(world, best, placed=1)
    assert len(traj.times) == 10 and planner.places[0][:2] == pytest.approx([0.50, -0.46])
    wide = SimpleNamespace(grasp=None, key=3, reason="ungraspable: too wide")
    with pytest.raises(InvalidInputError, match="not graspable"):
        loop.plan_pick(world, wide)


def test_run_names_what_it_needs():
    loop = GDIL(ROBOT, FakeDetector(FakeWorld({})), FakePlanner())
    with pytest.raises(InvalidInputError, match="run_on_scene"):
        loop.run(object(), object())  # e.g. a Scene, as before the seam


def test_the_look_posture_keeps_the_view_and_raises_the_nominal_d():
    """look_posture="manipulability" moves along the look pose's self-motion
    manifold (same TCP pose, so the same view) to where the nominal task has
    a larger D under DLS IK; "ik" keeps the environment's configuration."""
    loop = GDIL(ROBOT, FakeDetector(FakeWorld({})), TSRIL(ROBOT))
    loop._ensure_fitted(LOOK_Q)
    q = loop.look_posture(LOOK_Q)
    np.testing.assert_allclose(ROBOT.fk(q), ROBOT.fk(LOOK_Q), atol=1e-5)
    cfg, T = loop.config, ROBOT.fk(LOOK_Q)
    yaw = float(np.arctan2(T[1, 0], T[0, 0]))
    wp = loop.tsril.waypoints(T, GraspTarget(np.asarray(cfg.nominal_grasp), yaw), cfg.nominal_place)
    assert loop.tsril.nominal_manipulability(wp, q) > loop.tsril.nominal_manipulability(wp, LOOK_Q)
    ik = GDIL(ROBOT, FakeDetector(FakeWorld({})), loop.tsril, GDILConfig(look_posture="ik"))
    np.testing.assert_array_equal(ik.look_posture(LOOK_Q), LOOK_Q)
    # A planner that is not TS-RIL keeps the environment's posture too.
    np.testing.assert_array_equal(
        GDIL(ROBOT, FakeDetector(FakeWorld({})), FakePlanner()).look_posture(LOOK_Q), LOOK_Q
    )


def test_moves_respect_the_robot_limits():
    loop = GDIL(ROBOT, FakeDetector(FakeWorld({})), FakePlanner())
    assert loop.move_duration(LOOK_Q, LOOK_Q) == loop.config.look_duration
    far = LOOK_Q.copy()
    far[0] += 2.5  # 2.5 rad in 2 s would exceed joint 1's 2.175 rad/s
    T = loop.move_duration(LOOK_Q, far)
    assert T == pytest.approx(1.875 * 2.5 / (0.9 * 2.175))


def test_place_points_know_the_object_and_older_environments_still_work():
    def items():
        return {"a": Item(0.5, 0.1, d=0.5, kind="cylinder"), "b": Item(0.6, -0.1, d=0.3)}

    log, world = _run(items())
    assert world.placing == [(0, "a", "cylinder"), (1, "b", "box")]

    class OldWorld(FakeWorld):
        """An environment written before the seam grew place_point(name, kind),
        execute(timeout, cancel)."""

        def place_point(self, k):  # type: ignore[override]
            return super().place_point(k)

        def execute(self, trajectory, guard=None):  # type: ignore[override]
            return super().execute(trajectory, guard)

    old = OldWorld(items())
    log = GDIL(ROBOT, FakeDetector(old), FakePlanner()).run(old, old)
    assert all(o.success for o in log.outcomes)
    assert old.placing == [(0, None, None), (1, None, None)] and old.timeouts == [None, None]


def test_executions_get_the_trajectory_duration_plus_the_timeout():
    log, world = _run({"a": Item(0.5, 0.1)}, GDILConfig(execute_timeout=4.0))
    assert world.timeouts == [pytest.approx(2.0 + 4.0)]  # FakePlanner plans 2 s


def test_an_environment_fault_ends_the_task_with_its_outcome():
    world = FakeWorld({"a": Item(0.5, 0.1, d=0.9), "b": Item(0.6, -0.1, d=0.5)})
    world.fault_at_look = 2  # the camera stops after the first pick
    log = GDIL(ROBOT, FakeDetector(world), FakePlanner()).run(world, world)
    assert [o.reason or "basket" for o in log.outcomes] == ["basket", "stale camera frame"]
    assert log.stopped.startswith("stale camera frame: no depth frame")


@pytest.mark.parametrize("failure", ["aborted", "timeout", "cancelled"])
def test_an_aborted_timed_out_or_cancelled_goal_ends_the_task(failure):
    items = {
        "a": Item(0.5, 0.1, d=0.9, fates=["table"], failures=[failure]),
        "b": Item(0.6, -0.1, d=0.5),
    }
    log, world = _run(items)
    assert [o.reason for o in log.outcomes] == [failure, failure]
    assert world.picked == ["a"] and log.stopped == failure


def test_a_rejected_goal_is_retried_then_given_up_and_the_task_goes_on():
    items = {
        "a": Item(0.5, 0.1, d=0.9, fates=["table", "table"], failures=["rejected", "rejected"]),
        "b": Item(0.6, -0.1, d=0.5),
    }
    log, world = _run(items)
    assert [o.reason or "basket" for o in log.outcomes] == ["rejected", "basket"]
    assert world.picked == ["a", "a", "b"] and log.stopped == ""


def test_a_cancel_during_an_execution_ends_the_task_before_the_next_pick():
    import threading

    world = FakeWorld({"a": Item(0.5, 0.1, d=0.9), "b": Item(0.6, -0.1, d=0.5)})
    cancel = threading.Event()
    world.cancel_on_pick = cancel
    log = GDIL(ROBOT, FakeDetector(world), FakePlanner()).run(world, world, cancel=cancel)
    # the fake finishes its execution: the first object is placed, the second never tried
    assert [o.reason or "basket" for o in log.outcomes] == ["basket", "cancelled"]
    assert world.picked == ["a"] and log.stopped == "cancelled"


class FixtureWorld(FakeWorld):
    """A world whose frames name what the segmentation removed as fixtures."""

    fixtures = np.array([[0.5, 0.3, 0.1]])

    def observe(self):
        frame = super().observe()
        frame.fixture_points = lambda: self.fixtures
        return frame


class FixtureDetector(FakeDetector):
    """Records the fixtures it was handed."""

    seen: list = []

    def detect(self, objects, q, *, fixtures=None):
        self.seen.append(fixtures)
        return super().detect(objects, q)


def test_detect_hands_the_frame_fixtures_to_a_detector_that_takes_them():
    world = FixtureWorld({"a": Item(0.5, 0.1, d=0.4)})
    det = FixtureDetector(world)
    GDIL(ROBOT, det, FakePlanner()).detect(world)
    assert det.seen[-1] is world.fixtures
    world.fixtures = np.zeros((0, 3))  # none seen: not passed
    GDIL(ROBOT, det, FakePlanner()).detect(world)
    assert det.seen[-1] is None
    # a detector without the keyword still works (FakeDetector.detect(objects, q))
    res, _ = GDIL(ROBOT, FakeDetector(world), FakePlanner()).detect(world)
    assert len(res.order) == 1
