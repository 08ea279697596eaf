"""Teaching as people really do it (issue 22): corrections, blends, slow hands.

Each take of :func:`_teaching.variant_scripts` has one human quirk: overshoot and
correct at the grasp and the place, an approach blended into the descent, slow gripper
ramps (the hand already retreating while the fingers open), lateral drift on the
descent, two hesitations, 30 Hz and 1 kHz recordings, a jerk of the operator's hand at
the start, the combination the real takes of the issue had, and an approach from
straight above that stops at the pre-grasp point. Every one is segmented
with every boundary within 0.1 s of the script and every segment end point within 1 cm
of the scripted via point; the refusals are only for takes that truly lack a segment,
and name it.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _teaching import OPEN, Script, perform, recording_of, variant_scripts, write_csv
from gdil.learn.demos import SEGMENTS
from gdil.learn.recording import Recording
from gdil.learn.segmentation import SegmentationError, segment
from gdil.learn.teaching import teach
from gdil.robot.franka import panda

VARIANTS = variant_scripts()
_TAKES: dict[str, object] = {}


def _take(name: str):
    """The variant's take, performed once per session."""
    if name not in _TAKES:
        _TAKES[name] = perform(VARIANTS[name])
    return _TAKES[name]


@pytest.fixture(scope="module")
def robot():
    return panda()


def _check(tk, seg, robot, *, tol_t: float = 0.1, tol_p: float = 0.01) -> None:
    """Every boundary within ``tol_t`` of the script, every end point within ``tol_p``."""
    assert list(seg.boundaries) == list(SEGMENTS) and seg.source == "detected"
    P = np.asarray(robot.fk(tk.q)).reshape(-1, 4, 4)[:, :3, 3]
    for name, (a, b) in tk.truth.items():
        ga, gb = seg.boundaries[name]
        assert abs(ga - a) < tol_t and abs(gb - b) < tol_t, (name, (ga, gb), (a, b))
        va, vb = tk.via[name]
        for t_, v in ((ga, va), (gb, vb)):
            k = min(int(np.searchsorted(tk.t, t_)), len(tk.t) - 1)
            assert np.linalg.norm(P[k] - v) < tol_p, (name, t_, P[k], v)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_variant_is_segmented_within_a_tenth_of_a_second_and_a_centimetre(name, robot):
    tk = _take(name)
    script = VARIANTS[name]
    seg = segment(recording_of(tk, name=name), robot=robot)
    _check(tk, seg, robot)
    # one close and one open, each from the start of its ramp to its end
    close, open_ = seg.events
    assert (close.action, open_.action) == ("close", "open")
    for e, start, ramp in (
        (close, tk.events["close"], script.close_time),
        (open_, tk.events["open"], script.open_time),
    ):
        assert abs(e.t0 - start) < 0.1 and abs(e.t1 - (start + ramp)) < 0.1, (e, start, ramp)
    if name == "jerk":  # the jerk is left out of the approach
        assert [s.segment for s in seg.strokes][0] == "ignored"
    if name == "slow_gripper":  # the hand leaves while the fingers still open
        assert seg.boundaries["retreat"][0] < open_.t1
    if name in ("overshoots", "real_like"):  # the way back up ends the descent
        last = [s for s in seg.strokes if s.segment == "grasp_descent"][-1]
        assert last.vertical(0.5) == +1 and last.length < 0.01
    if name == "from_above":  # the approach's vertical leg is not the descent
        assert [s.segment for s in seg.strokes][:3] == ["approach", "approach", "grasp_descent"]
    if name == "blended":  # no pause between approach and descent: split at the turn
        assert seg.boundaries["approach"][1] == seg.boundaries["grasp_descent"][0]


def test_irregular_stamps_are_resampled(robot):
    """Joint states published with jitter (±4 ms at 100 Hz) and 10 % of them lost."""
    tk = _take("rate_1khz")
    rng = np.random.default_rng(0)
    want = np.arange(0.0, tk.t[-1], 0.01)
    want = want + rng.uniform(-0.004, 0.004, len(want))
    want = want[(rng.random(len(want)) >= 0.1) & (want > 0)]
    idx = np.unique(np.clip(np.searchsorted(tk.t, np.sort(want)), 0, len(tk.t) - 1))
    assert np.ptp(np.diff(tk.t[idx])) > 0.01  # irregular indeed
    thin = dataclasses.replace(tk, t=tk.t[idx], q=tk.q[idx], fingers=tk.fingers[idx])
    seg = segment(recording_of(thin), robot=robot)
    _check(thin, seg, robot)
    assert all(0 <= s.i0 <= s.i1 < len(idx) for s in seg.strokes)


def test_gripper_actions_outside_the_task_are_set_aside(robot):
    """The operator opens the gripper before teaching and closes it again afterwards."""
    tk = _take("overshoots")
    w = tk.width.copy()
    w[tk.t < 0.2] = 0.0  # closed at the start, opened over 0.2 s
    w[(tk.t >= 0.2) & (tk.t < 0.4)] = np.linspace(0.0, OPEN, np.sum((tk.t >= 0.2) & (tk.t < 0.4)))
    end = tk.t > tk.t[-1] - 0.2
    w[end] = np.linspace(OPEN, 0.0, end.sum())
    seg = segment(recording_of(tk, gripper_width=w), robot=robot)
    _check(tk, seg, robot)
    assert [e.action for e in seg.ignored_events] == ["open", "close"]


# ------------------------------------------------------------ right refusals


def _refusal(rec: Recording) -> SegmentationError:
    with pytest.raises(SegmentationError) as info:
        segment(rec, robot=panda())
    assert info.value.recording == rec.name
    return info.value


def test_a_take_without_a_close_names_what_it_lacks():
    tk = _take("overshoots")
    held = np.where(tk.t < tk.events["open"], 0.04, OPEN)  # already holding the object
    err = _refusal(recording_of(tk, gripper_width=held))
    assert err.reason.startswith("no close: the gripper only opens (open at")
    assert "no grasp descent, lift or transport" in err.reason
    assert err.partial is not None and err.partial.strokes  # what was found, for the plot


def test_a_take_with_two_closes_is_refused():
    tk = _take("overshoots")
    c, o = tk.events["close"], tk.events["open"]
    regrasp = np.where((tk.t > c) & (tk.t < c + 0.8) | (tk.t > c + 1.2) & (tk.t < o), 0.04, OPEN)
    err = _refusal(recording_of(tk, gripper_width=regrasp))
    assert err.reason.startswith("2 closes and 2 opens")
    assert "which lift and transport belong to the grasp is ambiguous" in err.reason


def test_a_take_without_a_descent_names_it_and_shows_where_it_looked(tmp_path, robot):
    tk = perform(Script(descent=False, seed=21))  # the hand goes straight onto the cube
    err = _refusal(recording_of(tk, name="straight"))
    assert err.reason.startswith("no grasp descent before the gripper closed at")
    assert "sideways" in err.reason  # the stroke it found instead, described
    a, b = err.partial.looked["grasp_descent"]
    assert a < tk.events["close"] + 1e-9 and b == pytest.approx(err.partial.events[0].t0)
    # gdil teach still plots it, with the strokes and where the descent was searched
    path = write_csv(tmp_path / "straight.csv", tk)
    res = teach([path], tmp_path / "out", robot=robot)
    assert list(res.refused) == ["straight"] and "straight" in res.partial
    assert [p.name for p in res.plots] == ["straight.png"]
    summary = json.loads((tmp_path / "out" / "teach.json").read_text())["straight"]
    assert summary["refused"].startswith("no grasp descent")
    assert "grasp_descent" in summary["searched"] and summary["strokes"]


def test_an_edited_teach_json_is_taken_back_as_marks(tmp_path, robot):
    paths = [write_csv(tmp_path / f"{n}.csv", _take(n)) for n in ("overshoots", "blended")]
    out = tmp_path / "out"
    teach(paths, out, robot=robot, plots=False)
    doc = json.loads((out / "teach.json").read_text())
    doc["overshoots"]["boundaries"]["approach"][0] += 0.2  # the user's correction
    doc["elsewhere"] = {"refused": "an earlier run's recording"}  # not given now: ignored
    marks = tmp_path / "marks.json"
    marks.write_text(json.dumps(doc))
    res = teach(paths, out, robot=robot, plots=False, marks=json.loads(marks.read_text()))
    assert res.segmentations["overshoots"].source == "marks"
    assert res.segmentations["blended"].source == "marks"
    want = doc["overshoots"]["boundaries"]["approach"]
    assert res.segmentations["overshoots"].boundaries["approach"] == tuple(want)
