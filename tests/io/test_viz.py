"""gdil.viz: rerun recordings, read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
pytest.importorskip("rosbags")
import _recordings as R  # noqa: E402
from gdil import viz  # noqa: E402
from gdil.io import detect_frame, plan_frame, read_frame  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402


def contents(path):
    """{entity: {column: (rows, instances)}} of the temporal data, and the static entities."""
    store = RrdReader(path).store()
    out: dict = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    static = set()
    for ch in store.stream().to_chunks():
        if ch.is_static:
            static.add(ch.entity_path)
            continue
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if ":" not in name:
                continue
            col = rb.column(name).to_pylist()
            cell = out[ch.entity_path][name]
            cell[0] += len(col)
            cell[1] += sum(len(c) if isinstance(c, list) else 1 for c in col if c is not None)
    return out, static


def static_columns(path, entity):
    store = RrdReader(path).store()
    names = set()
    for ch in store.stream().to_chunks():
        if ch.entity_path == entity and ch.is_static:
            names |= set(ch.to_record_batch().schema.names)
    return names


def labels(path, entity, column):
    store = RrdReader(path).store()
    found = []
    for ch in store.stream().to_chunks():
        if ch.entity_path == entity and not ch.is_static:
            for row in ch.to_record_batch().column(column).to_pylist():
                found += row
    return found


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    look = R.render_look()
    path = R.write_recording(tmp_path_factory.mktemp("b") / "r.bag", look, encoding="32FC1")
    frame = read_frame(path)
    det = detect_frame(frame)
    return frame, det, plan_frame(frame, det)


def test_recorded_frame_view(tmp_path, planned):
    frame, det, plan = planned
    out = tmp_path / "view.rrd"
    with viz.recording(out) as rec:
        viz.log_frame(rec, frame, t=0.0)
        viz.log_detection(rec, det, t=0.0)
        robot = viz.RobotModel(rec)
        rec.set_time("time", duration=0.0)
        robot.pose(frame.q)
        viz.log_plan(rec, plan.trajectory, 0, robot=robot)
    assert out.exists() and not (tmp_path / ".view.rrd.partial").exists()
    data, static = contents(out)
    # the robot's URDF meshes (visual geometry, one Asset3D per link) and its joint tree
    assert "/tf_static" in static
    links = [e for e in static if e.startswith("/robot/panda/visual_geometries/")]
    assert {e.split("/")[4] for e in links} >= {f"panda_link{i}" for i in range(8)}
    assert "Asset3D:blob" in static_columns(out, links[0])
    for i, o in enumerate(det.objects):
        base = f"/detection/object_{i}"
        assert data[f"{base}/points"]["Points3D:positions"][1] == len(o.points)
        n_cand = len(o.candidates)
        assert data[f"{base}/candidates"]["Boxes3D:centers"][1] == n_cand
        got = labels(out, f"{base}/candidates", "Boxes3D:labels")
        assert got == [f"D={c.d:.3f}" for c in o.candidates]
        assert data[f"{base}/gmm"]["Ellipsoids3D:centers"][1] == o.kloop.step.K
        kl = [e for e in data if e.startswith(f"{base}/kloop/")]
        assert len(kl) == len([s for s in o.kloop.steps if len(s.boxes)])
        assert data[f"{base}/grasp"]["Boxes3D:centers"][1] == 1
        (g,) = labels(out, f"{base}/grasp", "Boxes3D:labels")
        assert f"D_max={o.d_max:.3f}" in g
    traj = plan.trajectory
    assert data["/plan/0/tcp"]["LineStrips3D:strips"][1] == 1
    assert data["/plots/D/planned"]["Scalars:scalars"][0] == len(traj)
    assert data["/plots/joints/panda_joint4"]["Scalars:scalars"][0] == len(traj)
    # one pose at the recorded configuration + one at each waypoint (they are < 25 Hz apart)
    assert np.all(np.diff(traj.times) >= 1 / 25)
    rows = data["/robot/joints/panda_joint1"]["Transform3D:quaternion"][0]
    assert rows == 1 + len(traj)
    assert data["/scene/points"]["Points3D:positions"][1] > 10_000


def test_log_trial_from_a_trial_log(tmp_path, planned):
    """A TrialLog as the loop records it (dense execution log), here from the plan itself."""
    from gdil.io import sample_trajectory
    from gdil.plan.environment import ExecutionLog
    from gdil.plan.loop import PickLog, TaskLog

    frame, det, plan = planned
    traj = plan.trajectory
    ts, qs = sample_trajectory(traj, 500.0)
    tcp = np.interp(ts, traj.times - traj.times[0], traj.ee_actual[:, 0])
    dense_tcp = np.c_[tcp, np.zeros((len(ts), 2))]
    due = traj.times - traj.times[0] + 2.0
    due[-5:] = np.nan  # a guarded stop: the last five waypoints were not reached
    execution = ExecutionLog(ts + 2.0, qs, np.zeros_like(qs), dense_tcp, due)
    pick = PickLog(
        object="obj0",
        trajectory=traj,
        execution=execution,
        executed_q=traj.q[:-5],
        executed_tcp=traj.ee_actual[:-5],
        executed_d=traj.manipulability[:-5],
        outcome="basket",
        plan_s=0.1,
    )
    out = viz.log_trial(tmp_path / "trial.rrd", TaskLog(detections=[det], picks=[pick]))
    data, static = contents(out)
    assert data["/executed/0/tcp"]["LineStrips3D:strips"][1] == 1
    assert data["/plots/D/executed"]["Scalars:scalars"][0] == len(traj) - 5
    assert data["/plots/joints_executed/panda_joint7"]["Scalars:scalars"][0] == len(ts)
    assert data["/detection/0/object_0/points"]["Points3D:positions"][1] == len(
        det.objects[0].points
    )
    n_anim = int(np.floor((ts[-1] - ts[0]) * 25 + 1e-6)) + 1
    rows = data["/robot/joints/panda_joint1"]["Transform3D:quaternion"][0]
    assert 1 + n_anim <= rows <= 2 + n_anim


def test_recording_is_all_or_nothing(tmp_path):
    out = tmp_path / "x.rrd"
    with pytest.raises(RuntimeError), viz.recording(out) as rec:
        rec.log("a", rr.Points3D([[0, 0, 0]]))
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match=".rrd"):
        with viz.recording(tmp_path / "x.png"):
            pass


@pytest.mark.slow
def test_demo_rerun(tmp_path):
    from gdil.cli import main

    out = tmp_path / "demo.rrd"
    assert (
        main(["demo", "--objects", "1", "--no-plots", "--out", str(tmp_path), "--rerun", str(out)])
        == 0
    )
    data, static = contents(out)
    assert "/executed/0/tcp" in data and "/detection/0/object_0/grasp" in data
    assert data["/robot/joints/panda_joint1"]["Transform3D:quaternion"][0] > 100
