"""Learning from recorded kinesthetic teaching (issue 17).

The recordings come from a stand-in for a person (``_teaching.py``): the MuJoCo Panda
driven through five pick-and-place takes with human quirks, written as ROS 1 and ROS 2
bags and CSV. Nothing is downloaded.
"""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest
from _teaching import five_scripts, perform, write_csv, write_ros1, write_ros2
from gdil.errors import InvalidInputError
from gdil.learn.demos import SEGMENTS, load_dir
from gdil.learn.fit_cache import cache_key, fit_cached
from gdil.learn.recording import Recording, RecordingReadError, read_csv, read_recording
from gdil.learn.segmentation import SegmentationConfig, SegmentationError, _savgol, segment
from gdil.learn.teaching import load_demonstration_set, teach
from gdil.plan.tsril import TSRIL, TSRILConfig
from gdil.robot.franka import panda

#: (writer, file name, options): every reader path once over the five takes.
FORMATS = [
    (write_ros1, "take0.bag", {"gripper": "joints"}),
    (write_ros2, "take1", {"gripper": "topic"}),
    (write_csv, "take2.csv", {}),
    (write_ros1, "take3.bag", {"gripper": "topic", "tf": True}),
    (write_ros2, "take4", {"gripper": "width", "tf": True, "storage": "mcap"}),
]


@pytest.fixture(scope="session")
def takes():
    return [perform(s) for s in five_scripts()]


@pytest.fixture(scope="session")
def recorded(takes, tmp_path_factory):
    """The five takes on disk, one format each: [(path, take)]."""
    d = tmp_path_factory.mktemp("teaching")
    return [
        (writer(d / name, tk, **opts), tk)
        for (writer, name, opts), tk in zip(FORMATS, takes, strict=True)
    ]


@pytest.fixture(scope="session")
def robot():
    return panda()


def _rec(tk, **changes) -> Recording:
    base = {"t": tk.t, "q": tk.q, "gripper_width": tk.width, "name": "r"}
    return Recording(**{**base, **changes})


# ----------------------------------------------------------------- readers


def test_readers_give_back_the_recorded_joint_states(recorded, robot):
    for path, tk in recorded:
        rec = read_recording(path)
        assert rec.name == path.stem and len(rec) == len(tk.t)
        np.testing.assert_allclose(rec.t, tk.t, atol=1e-9)
        np.testing.assert_allclose(rec.q, tk.q, atol=1e-9)
        np.testing.assert_allclose(rec.gripper_width, tk.width, atol=1e-9)
        # TCP from tf where the bag has the tool frame, else from FK of the joints
        want = "tf" if path.name in ("take3.bag", "take4") else "fk"
        assert rec.tcp_source == want
        err = np.abs(rec.tcp_poses(robot)[:, :3, 3] - tk.tcp[:, :3, 3]).max()
        assert err < (1e-9 if want == "tf" else 5e-4)  # FK of noisy joints: 5e-5 rad


def test_reader_errors_name_what_to_change(recorded, tmp_path):
    bag = recorded[0][0]
    with pytest.raises(RecordingReadError, match=r"/joint_states \(sensor_msgs/msg/JointState\)"):
        read_recording(bag, joint_topic="/arm/states")
    with pytest.raises(RecordingReadError, match="arm_joints"):
        read_recording(bag, arm_joints=[f"fr3_joint{i}" for i in range(1, 8)])
    with pytest.raises(RecordingReadError, match="no gripper data"):
        read_recording(recorded[1][0], finger_joints=["left", "right"])
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag")
    with pytest.raises(RecordingReadError, match="junk.bag cannot be read"):
        read_recording(junk)
    bad = tmp_path / "bad.csv"
    bad.write_text("time,a,b\n0,1,2\n")
    with pytest.raises(RecordingReadError, match="gripper width column"):
        read_csv(bad)
    with pytest.raises(FileNotFoundError):
        read_recording(tmp_path / "missing.bag")
    notes = tmp_path / "notes.txt"
    notes.write_text("")
    with pytest.raises(RecordingReadError, match="neither a .csv nor a ROS bag"):
        read_recording(notes)


# ------------------------------------------------------------ segmentation


def test_boundaries_within_a_tenth_of_a_second_of_the_script(recorded, robot):
    worst = 0.0
    for path, tk in recorded:
        seg = segment(read_recording(path), robot=robot)
        assert list(seg.boundaries) == list(SEGMENTS) and seg.source == "detected"
        assert [e.action for e in seg.events] == ["close", "open"]
        for name, (a, b) in tk.truth.items():
            got = seg.boundaries[name]
            worst = max(worst, abs(got[0] - a), abs(got[1] - b))
            assert abs(got[0] - a) < 0.1 and abs(got[1] - b) < 0.1, (path.name, name, got, (a, b))
    assert worst > 0  # detected, not copied


def test_savgol_matches_scipy(rng):
    signal = pytest.importorskip("scipy.signal")
    x = rng.normal(size=(300, 3)).cumsum(axis=0)
    for deriv in (0, 1):
        ref = signal.savgol_filter(x, 11, 3, deriv=deriv, delta=0.01, axis=0, mode="interp")
        np.testing.assert_allclose(_savgol(x, 0.01, 0.1, deriv), ref, atol=1e-9)


def _refusal(rec: Recording) -> str:
    with pytest.raises(SegmentationError) as info:
        segment(rec, robot=panda())
    assert info.value.recording == rec.name
    return info.value.reason


def test_every_refusal_has_its_reason(takes):
    tk = takes[0]
    n = len(tk.t)
    assert "no gripper event" in _refusal(_rec(tk, gripper_width=np.full(n, 0.08)))
    closed = np.where(tk.t > tk.events["close"], 0.04, 0.08)
    assert "a single gripper event (close" in _refusal(_rec(tk, gripper_width=closed))
    twice = np.where((tk.t > 3.5) & (tk.t < 5) | (tk.t > 6) & (tk.t < 8), 0.04, 0.08)
    assert "expected one close then one open" in _refusal(_rec(tk, gripper_width=twice))
    k = n // 20
    assert "motion too short: 0." in _refusal(
        _rec(tk, t=tk.t[:k], q=tk.q[:k], gripper_width=tk.width[:k])
    )
    still = np.repeat(tk.q[:1], n, axis=0)
    assert "motion too short: the TCP travels" in _refusal(_rec(tk, q=still))
    keep = np.r_[0:400, 440:n]
    gap = _rec(tk, t=tk.t[keep], q=tk.q[keep], gripper_width=tk.width[keep])
    assert "gap in the stamps: 0.41" in _refusal(gap)
    t = tk.t.copy()
    t[[300, 301]] = t[[301, 300]]
    assert "non-monotonic time: stamp 301" in _refusal(_rec(tk, t=t))
    t = tk.t.copy()
    t[500] = t[499]
    assert "non-monotonic time" in _refusal(_rec(tk, t=t))
    # no descent: the hand never comes down to the object before the fingers close
    early = np.where((tk.t > 1.0) & (tk.t < tk.events["open"]), 0.04, 0.08)
    assert "no vertical descent before the gripper closed" in _refusal(
        _rec(tk, gripper_width=early)
    )


def test_user_marks_replace_detection(takes):
    tk = takes[1]
    rec = _rec(tk)
    with pytest.raises(InvalidInputError, match="no tool-frame poses; pass the robot"):
        segment(rec)
    seg = segment(rec, marks=tk.truth)
    assert seg.source == "marks" and seg.boundaries == {k: tuple(v) for k, v in tk.truth.items()}
    edges = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    seg = segment(rec, marks=edges)
    assert seg.boundaries["lift"] == (3.0, 4.0)
    with pytest.raises(InvalidInputError, match="missing segment"):
        segment(rec, marks={"approach": (0.0, 1.0)})
    with pytest.raises(InvalidInputError, match="increasing"):
        segment(rec, marks=[1.0, 2.0, 1.5, 4.0, 5.0, 6.0, 7.0])
    # marks do not excuse broken stamps
    t = tk.t.copy()
    t[10] = t[9]
    with pytest.raises(SegmentationError, match="non-monotonic"):
        segment(_rec(tk, t=t), marks=edges)


def test_config_validates():
    with pytest.raises(InvalidInputError, match="still_speed"):
        SegmentationConfig(still_speed=0)
    with pytest.raises(InvalidInputError, match="dip_ratio"):
        SegmentationConfig(dip_ratio=1.0)


# ------------------------------------------------------------------ teach


def test_teach_writes_demonstrations_that_load_back(recorded, tmp_path, robot):
    paths = [p for p, _ in recorded]
    bad = write_csv(
        tmp_path / "no_gripper.csv",
        dataclasses.replace(recorded[0][1], fingers=np.full_like(recorded[0][1].fingers, 0.04)),
    )
    out = tmp_path / "demos"
    res = teach([*paths, bad], out, robot=robot)
    assert res.accepted == [p.stem for p in paths]
    assert list(res.refused) == ["no_gripper"] and "no gripper event" in res.refused["no_gripper"]
    assert len(res.written) == 5 * len(SEGMENTS)
    back = load_demonstration_set(out)
    for s in SEGMENTS:
        assert [d.name for d in load_dir(out / s)] == sorted(p.stem for p in paths)
        mine = {d.name.split(":")[0]: d for d in res.demonstrations[s]}
        for d in back[s]:
            np.testing.assert_array_equal(d.times, mine[d.name].times)
            np.testing.assert_array_equal(d.positions, mine[d.name].positions)
            np.testing.assert_array_equal(d.quat_wxyz, mine[d.name].quat_wxyz)
            assert d.times[0] == 0.0 and d.duration > 0.5
    # each segment's samples lie inside its detected boundaries
    take, tk = recorded[2]
    seg = res.segmentations[take.stem]
    lift = next(d for d in res.demonstrations["lift"] if d.name.startswith(take.stem))
    a, b = seg.boundaries["lift"]
    assert lift.duration <= b - a + 1e-9 and lift.positions[-1, 2] > lift.positions[0, 2] + 0.08
    summary = json.loads((out / "teach.json").read_text())
    assert summary["no_gripper"]["refused"].startswith("no gripper event")
    assert summary[take.stem]["gripper_events"][0]["action"] == "close"
    assert sorted(p.name for p in res.plots) == sorted(
        f"{n}.png" for n in [*res.accepted, "no_gripper"]
    )
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in res.plots)
    # a rerun in which a recording is refused removes its earlier demonstrations
    t = tk.t.copy()
    t[100] = t[99]
    broken = dataclasses.replace(tk, t=t)
    write_csv(take, broken)
    res2 = teach([take], out, robot=robot, plots=False)
    assert "non-monotonic" in res2.refused[take.stem]
    assert len(res2.removed) == len(SEGMENTS) and not (out / "lift" / f"{take.stem}.npz").exists()
    write_csv(take, tk)


def test_teach_refuses_duplicate_stems_and_unknown_marks(recorded, tmp_path):
    p = recorded[2][0]
    other = tmp_path / "x"
    other.mkdir()
    twin = other / p.name
    twin.write_bytes(p.read_bytes())
    with pytest.raises(InvalidInputError, match="rename the files"):
        teach([p, twin], robot=panda())
    with pytest.raises(InvalidInputError, match="no recording named"):
        teach([p], robot=panda(), marks={"nope": [0, 1, 2, 3, 4, 5, 6]})
    with pytest.raises(InvalidInputError, match="robot"):
        teach([p], robot=None)


def test_cli_teach(recorded, tmp_path, capsys):
    from gdil.cli import main

    paths = [str(p) for p, _ in recorded[:2]]
    marks = tmp_path / "marks.json"
    marks.write_text(json.dumps({recorded[0][0].stem: recorded[0][1].truth}))
    rc = main(["teach", *paths, "--out", str(tmp_path / "d"), "--marks", str(marks), "--no-plots"])
    out = capsys.readouterr().out
    assert rc == 0 and "| take0 | marks |" in out and "| take1 | detected |" in out
    assert "gdil demo --demos" in out
    assert main(["teach", paths[0], "--out", str(tmp_path / "e"), "--no-plots"]) == 1
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2")
    assert main(["teach", paths[0], "--out", str(tmp_path / "f"), "--marks", str(bad)]) == 2
    assert "not valid JSON" in capsys.readouterr().err


# -------------------------------------------------------- fitting, cache


@pytest.fixture(scope="session")
def taught(recorded, tmp_path_factory):
    out = tmp_path_factory.mktemp("taught")
    teach([p for p, _ in recorded], out, robot=panda(), plots=False)
    return out


def test_dmp_model_pickles_bit_for_bit(taught, robot):
    ts = TSRIL(robot).fit(load_demonstration_set(taught))
    back = pickle.loads(pickle.dumps(ts.dmps_))
    for name, dmp in ts.dmps_.items():
        start, goal = dmp.start_ + 0.01, dmp.goal_ - 0.02
        for a, b in zip(dmp.rollout(start, goal), back[name].rollout(start, goal), strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(dmp.model_.weights, back[name].model_.weights)
    from gdil import _core

    state = ts.dmps_["lift"].model_.__reduce__()[1][0]
    state["weights"] = state["weights"][:-1]
    with pytest.raises(InvalidInputError, match="inconsistent array lengths"):
        _core._dmp_from_state(state)


def test_fit_cache_hits_on_the_same_content_only(taught, robot, tmp_path):
    demos = load_demonstration_set(taught)
    a, b = TSRIL(robot), TSRIL(robot)
    assert fit_cached(a, demos, tmp_path) is False
    assert fit_cached(b, demos, tmp_path) is True
    for name in a.dmps_:
        np.testing.assert_array_equal(a.dmps_[name].rollout()[1], b.dmps_[name].rollout()[1])
        np.testing.assert_array_equal(a.aligned_[name][1], b.aligned_[name][1])
    other = TSRIL(robot, config=TSRILConfig(use_dtw=False))
    assert cache_key(other, demos) != cache_key(a, demos)
    moved = {**demos, "lift": [dataclasses.replace(demos["lift"][0])] + demos["lift"][1:]}
    assert cache_key(a, moved) == cache_key(a, demos)  # same arrays, same key
    from gdil.learn.demos import Demonstration

    d0 = demos["lift"][0]
    nudged = Demonstration(d0.times, d0.positions + 1e-9, d0.quat_wxyz, d0.name)
    assert cache_key(a, {**demos, "lift": [nudged, *demos["lift"][1:]]}) != cache_key(a, demos)
    # an unreadable entry is refitted and replaced
    entry = tmp_path / f"{cache_key(a, demos)}.pkl"
    entry.write_bytes(b"garbage")
    assert fit_cached(TSRIL(robot), demos, tmp_path) is False
    assert fit_cached(TSRIL(robot), demos, tmp_path) is True
    assert not list(tmp_path.glob(".*.tmp"))


def test_main_job_runs_on_taught_demonstrations(taught, tmp_path, monkeypatch):
    from gdil.experiments.factory import make_gdil
    from gdil.experiments.trial import run_on_scene
    from gdil.plan.loop import GDILConfig
    from gdil.sim import build_scene
    from gdil.sim.objects import box

    monkeypatch.setenv("GDIL_CACHE_DIR", str(tmp_path))
    g = make_gdil("gdil", GDILConfig(demos=str(taught)))
    assert g.fit_from_cache_ is False and g.tsril.dmps_ is not None
    assert make_gdil("gdil", GDILConfig(demos=str(taught))).fit_from_cache_ is True
    # taught near (0.62, 0.12); grasped elsewhere on the table
    result, _ = run_on_scene(g, build_scene([box("b0").at(0.48, -0.12, 0.4)]))
    assert [o.reason for o in result.objects] == [""] and result.success
    with pytest.raises(InvalidInputError, match="no folder for segment"):
        make_gdil("gdil", GDILConfig(demos=str(tmp_path)))


def test_hesitations_inside_a_segment_are_cut(recorded, robot):
    from gdil.learn.teaching import demonstrations_from

    path, tk = recorded[3]  # hesitates 0.4 s half way through the approach
    rec = read_recording(path)
    seg = segment(rec, robot=robot)
    cut = demonstrations_from(rec, seg, robot)["approach"]
    kept = demonstrations_from(rec, seg, robot, cut_pauses=None)["approach"]
    a, b = tk.truth["approach"]
    assert abs(kept.duration - (b - a)) < 0.1
    assert abs(cut.duration - (b - a - 0.4)) < 0.1
    np.testing.assert_allclose(cut.positions[[0, -1]], kept.positions[[0, -1]])
    assert np.all(np.diff(cut.times) > 0) and np.diff(cut.times).max() < 0.011
    # the other segments have no inner pause: nothing is cut
    for s in SEGMENTS[1:]:
        assert len(demonstrations_from(rec, seg, robot)[s]) == len(
            demonstrations_from(rec, seg, robot, cut_pauses=None)[s]
        )


@pytest.mark.slow
def test_main_job_from_five_recordings_matches_the_synthetic_demonstrations(
    taught, tmp_path, monkeypatch
):
    """SR over 20 seeded trials within 5 points of the synthetic demonstrations'."""
    from gdil.experiments.trials import bench, load_results

    monkeypatch.setenv("GDIL_CACHE_DIR", str(tmp_path / "cache"))
    sr = {}
    for label, demos in (("taught", taught), ("synthetic", None)):
        out = tmp_path / label
        bench(20, variants=["gdil"], processes=2, out_dir=out, progress=False, demos=demos)
        rows = load_results(out / "results.jsonl")
        assert len(rows) == 20 and not [r.error for r in rows if r.error]
        sr[label] = 100 * np.mean([o.success for r in rows for o in r.objects])
    assert abs(sr["taught"] - sr["synthetic"]) <= 5, sr
