"""The blind judge (issue 24): the loop's books kept from the robot's own observations.

On test_loop.py's fake world, whose objects do not tell the loop their names:
the world picks whatever lies under the planned grasp and reports its jaws as
a gripper would (closed onto its goal: empty; held open: something between).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.plan import GDIL, BlindJudge, ExecutionLog, GDILConfig, GripperReading, Judge
from test_loop import ROBOT, FakeDetector, FakePlanner, FakeWorld, Item

CLOSE_TARGET = 0.02  # the gap the fake jaws are driven to when they close


class BlindWorld(FakeWorld):
    """The fake world without names: a pick takes the item under the grasp."""

    def __init__(self, items, planner) -> None:
        super().__init__(items)
        self.planner = planner
        self.named: list = []  # the guards the loop passed

    def execute(self, trajectory, guard=None) -> ExecutionLog:
        gx, gy = self.planner.grasps[-1]
        on_table = [n for n in self.items if self.where[n] == "table"]
        name = min(on_table, key=lambda n: np.hypot(self.items[n].x - gx, self.items[n].y - gy))
        it = self.items[name]
        fate = it.fates[0] if it.fates else "table"
        self.named.append(guard)
        log = super().execute(trajectory, SimpleNamespace(held=name))
        closed = CLOSE_TARGET + (0.03 if fate != "missed" else 0.0)
        held = fate in ("basket", "outside")
        if fate == "missed":
            self.where[name] = "table"
        readings = (
            GripperReading(3, "close", 0.07, closed, CLOSE_TARGET),
            GripperReading(7, "open", closed if held else CLOSE_TARGET, 0.08, 0.08),
        )
        return ExecutionLog(log.t, log.q, log.qd, log.tcp, log.due, log.failure, gripper=readings)


class GraspRecorder(FakePlanner):
    def __init__(self) -> None:
        super().__init__()
        self.grasps: list[tuple[float, float]] = []

    def plan(self, start_pose, grasp, place, q):
        self.grasps.append((grasp.x, grasp.y))
        return super().plan(start_pose, grasp, place, q)


def _run_blind(items, config=None):
    planner = GraspRecorder()
    world = BlindWorld(items, planner)
    judge = BlindJudge(world)
    log = GDIL(ROBOT, FakeDetector(world), planner, config).run(world, judge)
    return log, world, judge


def test_the_blind_judge_is_a_judge_that_discovers():
    judge = BlindJudge()
    assert isinstance(judge, Judge) and judge.discovers and judge.objects() == {}


def test_every_detection_is_an_object_and_the_task_ends_on_an_empty_table():
    items = {"a": Item(0.5, 0.1, d=0.3), "b": Item(0.6, -0.1, d=0.5), "c": Item(0.4, 0.0, d=0.4)}
    log, world, judge = _run_blind(items)
    assert world.where == {"a": "basket", "b": "basket", "c": "basket"}
    assert [o.name for o in log.outcomes] == ["object 1", "object 2", "object 3"]
    assert all(o.success for o in log.outcomes) and len(log.picks) == 3
    assert world.looks == 4  # one more look: the table is empty
    assert judge.placed == ["object 1", "object 2", "object 3"]
    ev = judge.tracks["object 2"].picks[0]
    assert ev.closed_on_object and ev.held_at_release and ev.verdict == "basket"
    assert ev.place_seen is None  # the fake world's looks have no depth
    # the guard cannot name the object the world has: the judge's name is passed
    assert [g.held for g in world.named] == ["object 2", "object 3", "object 1"]


def test_a_missed_grasp_is_retried_and_a_dropped_object_is_found_where_it_fell():
    items = {
        "a": Item(0.5, 0.1, d=0.5, fates=["missed", "basket"]),
        "b": Item(0.6, -0.1, d=0.3, fates=["table", "basket"], moves_to=(0.3, 0.2)),
    }
    log, world, judge = _run_blind(items)
    assert world.where == {"a": "basket", "b": "basket"}
    assert world.picked == ["a", "a", "b", "b"]
    # a missed: the jaws closed onto their goal; b: held, then lost on the way
    a = judge.tracks["object 1"].picks
    assert a[0].closed_on_object is False and a[0].verdict == "table"
    b = judge.tracks["object 2"].picks[0]
    assert b.closed_on_object and b.held_at_release is False and b.verdict == "table"
    # b fell 0.32 m away: a new object there, picked under its new name
    assert "object 3" in judge.tracks and log.outcomes[-1].success
    assert log.outcomes[1].reason == "slipped"  # its old name is no longer seen


def test_a_false_object_costs_its_picks_and_is_not_picked_again():
    items = {
        "fixture": Item(0.5, 0.1, d=0.9, fates=["table"] * 9),  # jaws close on it, it stays
        "real": Item(0.6, -0.1, d=0.3),
    }
    log, world, judge = _run_blind(items, GDILConfig(max_attempts=2))
    assert world.picked.count("fixture") == 2  # max_attempts, then given up
    assert world.where["real"] == "basket"
    fixture = log.outcomes[0]
    assert not fixture.success and fixture.reason == "slipped"
    # still seen at every later look, but matched to its given-up name, not a new one
    assert len(judge.tracks) == 2


def test_tracking_by_position():
    judge = BlindJudge(match_radius=0.04)
    pts = lambda x, y: np.tile([x, y, 0.02], (20, 1))  # noqa: E731
    assert judge.attribute([pts(0.5, 0.0), pts(0.6, 0.0)], []) == ["object 1", "object 2"]
    # nearest pairs first: a detection between the two goes to the nearer
    names = judge.attribute([pts(0.61, 0.01), pts(0.53, 0.0)], ["object 1", "object 2"])
    assert names == ["object 2", "object 1"]
    # not a candidate any more (given up, still on the table): matched, not renamed
    assert judge.attribute([pts(0.53, 0.0)], ["object 2"]) == [None]
    # judged placed: a detection where it stood is something new
    judge.tracks["object 1"].location = "basket"
    assert judge.attribute([pts(0.53, 0.0)], ["object 2"]) == ["object 3"]
    assert judge.attribute([np.zeros((0, 3))], []) == [None]
    with pytest.raises(InvalidInputError, match="match_radius"):
        BlindJudge(match_radius=0.0)
    with pytest.raises(InvalidInputError, match="no object"):
        judge.locate("object 9")


def test_the_place_look_tells_basket_from_outside():
    """A look at the place spot: a new object there rises above the floor."""
    from gdil.perception import Intrinsics

    K = Intrinsics(300.0, 300.0, 79.5, 59.5, 160, 120)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down from 0.5 m
    T[:3, 3] = (0.45, -0.46, 0.5)
    floor = np.full((120, 160), 0.5, np.float32)

    class Camera:
        depth = floor

        def observe(self):
            return SimpleNamespace(objects=[], depth=self.depth, intrinsics=K, T_base_cam=T)

    cam = Camera()
    judge = BlindJudge(cam)
    judge.attribute([np.tile([0.5, 0.1, 0.02], (10, 1))], [])
    release = np.array([0.45, -0.46, 0.1])
    traj = SimpleNamespace(
        gripper_events=[SimpleNamespace(action="open", index=1)], ee_path=np.stack([release] * 2)
    )
    readings = (
        GripperReading(0, "close", 0.07, 0.05, 0.02),
        GripperReading(1, "open", 0.05, 0.08, 0.08),
    )
    ex = ExecutionLog(
        np.zeros(1),
        np.zeros((1, 7)),
        np.zeros((1, 7)),
        np.zeros((1, 3)),
        np.zeros(2),
        None,
        gripper=readings,
    )
    judge.record_pick("object 1", None, traj, ex)
    assert judge.locate("object 1") == "outside"  # nothing there: it bounced off
    cube = floor.copy()
    cube[50:70, 70:90] = 0.46  # a 4 cm object under the camera
    cam.depth = cube
    judge.attribute([np.tile([0.6, 0.1, 0.02], (10, 1))], [])
    judge.record_pick("object 2", None, traj, ex)
    assert judge.locate("object 2") == "basket"
    judge.attribute([np.tile([0.7, 0.1, 0.02], (10, 1))], [])
    judge.record_pick("object 3", None, traj, ex)  # the same view again: nothing new arrived
    assert judge.locate("object 3") == "outside"


def test_an_object_a_failed_pick_pushed_keeps_its_name_and_attempts():
    items = {
        "pushed": Item(0.5, 0.1, d=0.9, fates=["table"] * 9, moves_to=(0.58, 0.12)),
        "real": Item(0.4, -0.1, d=0.3),
    }
    log, world, judge = _run_blind(items, GDILConfig(max_attempts=2))
    assert world.picked.count("pushed") == 2  # 8 cm away after the first: still itself
    assert len(judge.tracks) == 2 and world.where["real"] == "basket"


def test_a_stopped_execution_leaves_the_object_on_the_table():
    """A collision stops the arm before the release: the object is where it was (no
    place look, no new name for it at the next look)."""
    judge = BlindJudge()
    judge.attribute([np.tile([0.5, 0.1, 0.02], (10, 1))], [])
    close = GripperReading(3, "close", 0.07, 0.05, 0.02)  # closed on the thing (a wall)
    ex = ExecutionLog(
        np.zeros(1),
        np.zeros((1, 7)),
        np.zeros((1, 7)),
        np.zeros((1, 3)),
        np.zeros(2),
        "collision",
        gripper=(close,),
    )
    judge.record_pick("object 1", None, SimpleNamespace(), ex)
    assert judge.locate("object 1") == "table"
    assert judge.attribute([np.tile([0.5, 0.1, 0.02], (10, 1))], []) == [None]  # still it
