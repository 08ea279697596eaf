"""The main job end to end on a small MuJoCo scene (issue 6), and its ablation switches."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from gdil.experiments.factory import make_gdil
from gdil.experiments.plots import write_trial_plots
from gdil.experiments.trial import run_on_scene
from gdil.grasp import GraspConfig, GraspDetector
from gdil.plan.phases import PHASES, planning_time
from gdil.robot.franka import panda
from gdil.sim import build_scene
from gdil.sim.objects import bar, box


@pytest.fixture(scope="module")
def gdil_loop():
    return make_gdil("gdil")


def _scene():
    return build_scene([box("b0").at(0.5, 0.12, 0.3), bar("bar0").at(0.62, -0.1, -0.4)])


def test_small_trial_places_everything_and_reports_metrics(gdil_loop, tmp_path):
    result, log = run_on_scene(gdil_loop, _scene())
    assert result.n_objects == 2
    assert [o.reason for o in result.objects if not o.success] == []
    assert result.success
    assert result.ct_s > 0 and result.et_s > 0
    # CT is the planning phases' sum; the render is timed apart (gdil.plan.phases)
    assert set(result.phases_s) == set(PHASES) and result.phases_s["sensing"] > 0
    assert result.ct_s == pytest.approx(planning_time(result.phases_s))
    assert all(result.phases_s[p] > 0 for p in ("detection", "look_posture", "tsril"))
    assert result.phases_s["time_scaling"] > 0
    assert math.isfinite(result.manipulability) and result.manipulability > 0
    assert math.isfinite(result.rmse_m)
    assert len(log.picks) == 2 and log.detections
    # Picks follow descending D_max of the first look.
    first = log.detections[0]
    ds = [first.objects[i].d_max for i in first.order]
    assert ds == sorted(ds, reverse=True)
    # The metrics use the reached waypoints (a guarded place stops early) ...
    for p in log.picks:
        assert len(p.executed_d) == len(p.planned_tcp) == p.execution.reached.sum()
    # ... and so do the plots: a pick whose last five waypoints were never reached
    p0 = log.picks[0]
    due = p0.execution.due.copy()
    due[-5:] = np.nan
    stopped = dataclasses.replace(p0.execution, due=due)
    log.picks[0] = dataclasses.replace(p0, execution=stopped, executed_d=p0.executed_d[:-5])
    paths = write_trial_plots(log, tmp_path, gdil_loop.robot)
    assert {p.name for p in paths} >= {"joints.png", "end_effector.png", "manipulability.png"}


def test_same_seed_same_trial(gdil_loop):
    a, _ = run_on_scene(gdil_loop, _scene())
    b, _ = run_on_scene(gdil_loop, _scene())
    assert [o.success for o in a.objects] == [o.success for o in b.objects]
    assert a.et_s == b.et_s and a.rmse_m == b.rmse_m and a.manipulability == b.manipulability


def test_no_criteria_ablation_takes_the_whole_object_box():
    robot = panda()
    rng = np.random.default_rng(0)
    # A 16 cm bar: the paper's loop splits it (K >= 2); the ablation keeps one box.
    pts = np.column_stack(
        [
            rng.uniform(-0.08, 0.08, 3000) + 0.55,
            rng.uniform(-0.015, 0.015, 3000),
            np.full(3000, 0.03),
        ]
    )
    full = GraspDetector(robot, GraspConfig()).detect([pts], robot.q_home)
    abl = GraspDetector(robot, dataclasses.replace(GraspConfig(), use_criteria=False))
    one = abl.detect([pts], robot.q_home)
    assert full.objects[0].K >= 2
    assert one.objects[0].K == 1 and one.objects[0].grasp.W > robot.gripper_max_opening


def test_video_recorder_writes_an_mp4(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    from gdil.sim.execution import Executor
    from gdil.sim.video import Recorder

    scene = _scene()
    ex = Executor(scene)
    rec = Recorder(scene.model, scene.view_camera, fps=10, width=160, height=120)
    ex.frame_hook = rec
    ex.settle(0.5)
    ex.close()
    assert 5 <= len(rec.frames) <= 6
    path = rec.write(tmp_path / "t.mp4")
    assert path.stat().st_size > 0


def test_demo_start_option():
    from gdil.errors import InvalidInputError
    from gdil.plan.loop import GDIL, GDILConfig
    from gdil.plan.tsril import TSRIL, default_segments

    robot = panda()
    det = GraspDetector(robot, GraspConfig())
    lazy = GDIL(robot, det, TSRIL(robot, default_segments()))
    assert getattr(lazy.tsril, "dmps_", None) is None  # fitted on the first run
    home = GDIL(robot, det, TSRIL(robot, default_segments()), GDILConfig(demo_start="home"))
    assert home.tsril.dmps_ is not None
    with pytest.raises(InvalidInputError, match="demo_start"):
        GDIL(robot, det, TSRIL(robot, default_segments()), GDILConfig(demo_start="anywhere"))


def test_the_blind_judge_drives_the_loop_and_the_truth_scores_it(gdil_loop):
    """No names known beforehand: every detection is an object; the jaws, the looks and
    the place look tell where each went; the scene's truth only scores the end."""
    result, log = run_on_scene(gdil_loop, _scene(), judge="blind")
    assert result.judge == "blind" and result.n_objects == 2 and result.success
    assert [o.name for o in result.objects] == ["b0", "bar0"]  # the scene's real objects
    assert [o.name for o in log.outcomes] == ["object 1", "object 2"]  # what the robot saw
    assert result.picks == 2 and result.false_picks == 0 and result.blind_placed == 2
    for p in log.picks:  # the jaws held the object from the close to the release
        close, opened = p.execution.gripper
        assert close.action == "close" and close.after > close.target + 0.003
        assert opened.action == "open" and opened.before > close.target + 0.003
