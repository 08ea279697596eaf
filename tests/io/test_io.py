"""gdil.io: recorded bags in (ROS 1 / ROS 2, both depth encodings), trajectories out.

The bags are written here with rosbags from frames rendered in gdil's MuJoCo
scene (tests/io/_recordings.py); nothing is downloaded.
"""

from __future__ import annotations

import json
import shutil
import time

import numpy as np
import pytest

pytest.importorskip("rosbags")

import _recordings as R  # noqa: E402
from gdil.errors import InvalidInputError  # noqa: E402
from gdil.io import (  # noqa: E402
    BagError,
    BagWriter,
    detect_frame,
    open_bag,
    plan_frame,
    read_frame,
    read_frames,
    read_trajectory,
    sample_trajectory,
    write_trajectory,
)
from gdil.io.messages import camera_model, depth_image  # noqa: E402


@pytest.fixture(scope="module")
def reference(look, loop):
    """Detection straight from the MuJoCo camera, float depth and 1 mm-quantised depth."""
    from gdil.perception import PerceptionConfig
    from gdil.sim.camera import detect_from_camera

    s = look.scene
    known = PerceptionConfig(table_height=0.0)  # as the bag path (--table-height 0)
    exact = detect_from_camera(loop.detector, s.model, s.data, s.camera, perception=known)
    mm = detect_from_camera(
        loop.detector, s.model, s.data, s.camera, perception=known, noise=R.quantise_mm
    )
    return {"32FC1": exact, "16UC1": mm}


@pytest.fixture(scope="module")
def bags(tmp_path_factory, look):
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for ros, storage, enc in [
        (1, "mcap", "16UC1"),
        (1, "mcap", "32FC1"),
        (2, "mcap", "16UC1"),
        (2, "mcap", "32FC1"),
        (2, "sqlite3", "16UC1"),
    ]:
        name = f"ros{ros}_{storage}_{enc}" + (".bag" if ros == 1 else "")
        out[(ros, storage, enc)] = R.write_recording(
            root / name, look, ros=ros, storage=storage, encoding=enc
        )
    return out


def _same_detection(a, b, atol=1e-6):
    assert a.order == b.order
    assert len(a.objects) == len(b.objects)
    for oa, ob in zip(a.objects, b.objects, strict=True):
        assert len(oa.points) == len(ob.points)
        np.testing.assert_allclose(oa.points, ob.points, atol=atol)
        assert (oa.grasp is None) == (ob.grasp is None)
        if oa.grasp is not None:
            np.testing.assert_allclose(oa.grasp.g, ob.grasp.g, atol=atol)
            assert oa.grasp.K == ob.grasp.K
            assert oa.d_max == pytest.approx(ob.d_max, rel=1e-6)
            assert len(oa.candidates) == len(ob.candidates)


# ------------------------------------------------------------------ bag reading
def test_open_bag_lists_topics_both_versions(bags):
    for (ros, _, _), path in bags.items():
        with open_bag(path) as bag:
            assert bag.ros_version == ros
            topics = bag.topics
            assert topics["/camera/depth/image_rect_raw"].msgtype == "sensor_msgs/msg/Image"
            assert topics["/camera/depth/image_rect_raw"].count == 3
            assert topics["/joint_states"].count == 6
            text = bag.describe()
            assert "/tf_static" in text and "sensor_msgs/msg/CameraInfo" in text
            stamps = [m.stamp for m in bag.messages("/camera/depth/image_rect_raw")]
            assert stamps == [R.T0 + int(i * 1e9 / 30) for i in range(3)]


@pytest.mark.parametrize(
    "key",
    [
        (1, "mcap", "16UC1"),
        (1, "mcap", "32FC1"),
        (2, "mcap", "16UC1"),
        (2, "mcap", "32FC1"),
        (2, "sqlite3", "16UC1"),
    ],
    ids=lambda k: f"ros{k[0]}-{k[1]}-{k[2]}",
)
def test_detection_from_bag_equals_camera(bags, look, loop, reference, key):
    frame = read_frame(bags[key])
    assert frame.pose_source == "tf"
    assert frame.offsets["joint_states"] == pytest.approx(1 / 300, abs=1e-6)
    np.testing.assert_allclose(frame.T_base_cam, look.T_base_cam, atol=1e-7)
    np.testing.assert_allclose(frame.q, look.q, atol=0)
    enc = key[2]
    if enc == "32FC1":
        np.testing.assert_array_equal(frame.depth, look.depth)
    else:
        np.testing.assert_array_equal(frame.depth, R.quantise_mm(look.depth))
    res = detect_frame(frame, loop)
    _same_detection(res, reference[enc])


def test_hand_eye_when_tf_does_not_reach_the_camera(tmp_path, look, loop, reference):
    path = R.write_recording(tmp_path / "he.bag", look, ros=1, encoding="32FC1", tf="none")
    with pytest.raises(BagError, match="--hand-eye"):
        read_frame(path)
    from gdil.robot import panda

    he = np.linalg.inv(np.asarray(panda().fk(look.q))) @ look.T_base_cam
    f = tmp_path / "hand_eye.json"
    q = R._quat_xyzw(he[:3, :3])
    f.write_text(json.dumps({"translation": he[:3, 3].tolist(), "rotation": q.tolist()}))
    frame = read_frame(path, hand_eye=f)
    assert frame.pose_source == "hand_eye"
    np.testing.assert_allclose(frame.T_base_cam, look.T_base_cam, atol=1e-7)
    _same_detection(detect_frame(frame, loop), reference["32FC1"])


def test_frames_by_time_stamp(bags):
    path = bags[(2, "mcap", "32FC1")]
    frames = read_frames(path)
    assert len(frames) == 3
    assert [round(f.stamp - R.T0 / 1e9, 6) for f in frames] == [0.0, 0.033333, 0.066667]
    # `at` is seconds into the bag; its first message is a joint state 1/60 s early
    f = read_frame(path, at=1 / 60 + 0.034)
    assert f.stamp == pytest.approx(R.T0 / 1e9 + 1 / 30, abs=1e-6)
    assert set(f.offsets) == {"camera_info", "joint_states", "tf"}
    with pytest.raises(BagError, match="past the last depth frame"):
        read_frame(path, at=5.0)


def test_realsense_viewer_layout(tmp_path, look, loop, reference):
    """RealSense Viewer's bags: mono16 Z16 on /device_0/sensor_0/Depth_0/image/data, its
    CameraInfo under .../Depth_0/info/camera_info ("Brown Conrady", zero coefficients),
    the depth unit as an option topic; no tf and no joint states in the bag itself."""
    path = tmp_path / "realsense.bag"
    depth = look.depth
    units = 0.0001  # a D405-like 0.1 mm unit
    t = R.T0
    with BagWriter(path, ros=1) as w:
        F32 = w.types["std_msgs/msg/Float32"]
        w.write("/device_0/sensor_0/option/Depth Units/value", t, F32(data=units))
        info = R.camera_info_msg(w, t, look.intrinsics, model="Brown Conrady")
        w.write("/device_0/sensor_0/Depth_0/info/camera_info", t, info)
        arr = np.round(depth / units).astype("<u2")
        img = R.image_msg(w, t, arr.astype(np.float32) / 1000.0, "mono16")  # raw units
        w.write("/device_0/sensor_0/Depth_0/image/data", t, img)
    from gdil.robot import panda

    he = np.linalg.inv(np.asarray(panda().fk(look.q))) @ look.T_base_cam
    with pytest.raises(BagError, match="joint states"):
        detect_frame(read_frame(path, hand_eye=he))
    frame = read_frame(path, hand_eye=he, q=look.q)  # the arm's pose at capture
    assert frame.topics["depth"] == "/device_0/sensor_0/Depth_0/image/data"
    assert frame.topics["camera_info"] == "/device_0/sensor_0/Depth_0/info/camera_info"
    np.testing.assert_allclose(frame.depth, arr * np.float32(units), rtol=1e-6)
    res = detect_frame(frame, loop)
    assert res.order == reference["32FC1"].order
    for a, b in zip(res.grasps, reference["32FC1"].grasps, strict=True):
        np.testing.assert_allclose(a.g[:3], b.g[:3], atol=2e-3)


def test_distortion_and_compressed_depth(tmp_path, look):
    w = BagWriter(tmp_path / "unused", ros=2)  # never opened: only its message types
    info = R.camera_info_msg(w, 0, look.intrinsics, model="equidistant", D=(0.1, 0, 0, 0))
    with pytest.raises(BagError, match="equidistant"):
        camera_model(info)
    info = R.camera_info_msg(w, 0, look.intrinsics, model="plumb_bob", D=(0.05, 0, 0, 0, 0))
    cam = camera_model(info)
    assert cam.distorted
    # a distorted image of a plane at 1 m stays 1 m after undistortion (planar depth)
    img = R.image_msg(w, 0, np.ones_like(look.depth), "32FC1")
    d = depth_image(img, camera=cam)
    inner = d[100:380, 100:540]
    assert np.all(inner == 1.0)
    # compressedDepth png of 16UC1 (compressed_depth_image_transport)
    import io

    from PIL import Image

    mm = np.round(look.depth * 1000).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(mm).save(buf, format="PNG")
    header = np.array([0], "<i4").tobytes() + np.array([0.0, 0.0], "<f4").tobytes()
    msg = w.types["sensor_msgs/msg/CompressedImage"](
        header=w.header(0),
        format="16UC1; compressedDepth png",
        data=np.frombuffer(header + buf.getvalue(), dtype=np.uint8),
    )
    np.testing.assert_array_equal(depth_image(msg), mm.astype(np.float32) * np.float32(0.001))
    jpeg = w.types["sensor_msgs/msg/CompressedImage"](
        header=w.header(0), format="jpeg", data=np.zeros(10, np.uint8)
    )
    with pytest.raises(BagError, match="lossless"):
        depth_image(jpeg)


# ---------------------------------------------------------------- hostile input
def test_truncated_and_garbled_bags(tmp_path, bags):
    for key in [(1, "mcap", "16UC1"), (2, "mcap", "16UC1"), (2, "sqlite3", "16UC1")]:
        src = bags[key]
        files = [src] if src.is_file() else sorted(src.glob("*.mcap")) + sorted(src.glob("*.db3"))
        f = files[0]
        cut = tmp_path / f"cut{f.suffix}"
        cut.write_bytes(f.read_bytes()[: f.stat().st_size // 3])
        with pytest.raises(BagError, match="cannot be read|damaged|truncated"):
            read_frame(cut)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="cannot be read"):
        read_frame(junk)
    with pytest.raises(BagError, match="does not exist"):
        read_frame(tmp_path / "missing.bag")
    (tmp_path / "empty.bag").write_bytes(b"")
    with pytest.raises(BagError, match="empty"):
        read_frame(tmp_path / "empty.bag")


def test_empty_bag_and_missing_topics(tmp_path, look):
    with BagWriter(tmp_path / "empty.bag", ros=1):
        pass
    with pytest.raises(BagError, match="no messages"):
        read_frame(tmp_path / "empty.bag")
    with BagWriter(tmp_path / "nodepth", ros=2) as w:
        w.write("/joint_states", R.T0, R.joint_state_msg(w, R.T0, look.joint_names, look.q))
    with pytest.raises(BagError, match="depth-topic") as e:
        read_frame(tmp_path / "nodepth")
    assert "image topics: none" in str(e.value)
    path = R.write_recording(tmp_path / "ok.bag", look, n_frames=1)
    with pytest.raises(BagError, match="has no topic '/depth'.*image_rect_raw"):
        read_frame(path, depth_topic="/depth")
    with pytest.raises(BagError, match="holds sensor_msgs/msg/JointState"):
        read_frame(path, depth_topic="/joint_states")
    with pytest.raises(BagError, match=r"names all of \['a', 'b'\] \(it names \['panda_joint1"):
        read_frame(path, joint_names=["a", "b"])


def test_wrong_encoding(tmp_path, look):
    path = R.write_recording(tmp_path / "rgb.bag", look, encoding="rgb8", n_frames=1)
    with pytest.raises(BagError, match="encoding 'rgb8' is not a depth image"):
        read_frame(path)


@pytest.mark.parametrize("enc,fill", [("32FC1", np.nan), ("16UC1", 0.0), ("32FC1", 0.0)])
def test_nan_or_zero_depth(tmp_path, look, enc, fill):
    bad = np.full_like(look.depth, fill)
    path = R.write_recording(tmp_path / "bad.bag", look, encoding=enc, n_frames=1, depth=bad)
    with pytest.raises(BagError, match=r"depth on 0\.00 % of its pixels"):
        read_frame(path)


def test_partial_nan_depth_is_missing_pixels(tmp_path, look, loop):
    d = look.depth.copy()
    d[::7, :] = np.nan
    path = R.write_recording(tmp_path / "holes.bag", look, encoding="32FC1", n_frames=1, depth=d)
    frame = read_frame(path)
    assert np.all(frame.depth[::7] == 0) and 0.8 < frame.valid_fraction < 0.9
    assert len(detect_frame(frame, loop).order) == 3


def test_camera_that_sees_no_table(tmp_path, look, loop):
    path = R.write_recording(tmp_path / "ok.bag", look, n_frames=1, tf="none")
    up = np.eye(4)
    up[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical axis up: sees no table
    up[:3, 3] = (0.5, 0.0, 0.6)
    frame = read_frame(path, T_base_cam=up)
    with pytest.raises(BagError, match="sees no table"):
        detect_frame(frame, loop)


def test_non_monotonic_stamps(tmp_path, look):
    stamps = [R.T0, R.T0 + 66_000_000, R.T0 + 33_000_000]
    path = R.write_recording(tmp_path / "jump.bag", look, stamps=stamps)
    with pytest.raises(BagError, match="go backwards"):
        read_frame(path)


def test_offset_beyond_max(tmp_path, look):
    path = R.write_recording(tmp_path / "late.bag", look, n_frames=1)
    with pytest.raises(BagError, match="max_offset"):
        read_frame(path, max_offset=0.001)


def test_hand_eye_file_errors(tmp_path):
    from gdil.io import load_hand_eye

    bad = tmp_path / "he.json"
    bad.write_text('{"matrix": [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}')
    with pytest.raises(BagError, match="not a rigid transform"):
        load_hand_eye(bad)
    txt = tmp_path / "he.txt"
    txt.write_text("1 0 0 0.1\n0 1 0 0\n0 0 1 0.05\n")
    np.testing.assert_allclose(load_hand_eye(txt)[:3, 3], [0.1, 0, 0.05])


# --------------------------------------------------------------- trajectories
@pytest.fixture(scope="module")
def plan(bags, loop):
    frame = read_frame(bags[(2, "mcap", "32FC1")])
    return frame, plan_frame(frame, detect_frame(frame, loop), gdil=loop)


@pytest.mark.parametrize("fmt,name", [("ros2", "traj"), ("ros1", "traj.bag"), ("json", "t.json")])
def test_trajectory_round_trip(tmp_path, plan, fmt, name):
    from gdil.robot import panda

    traj = plan[1].trajectory
    before = time.time()
    out = write_trajectory(tmp_path / name, traj, fmt)
    back = read_trajectory(out)
    assert back.joint_names == panda().joint_names
    np.testing.assert_array_equal(back.q, traj.q)
    np.testing.assert_array_equal(back.qd, traj.qd)
    np.testing.assert_allclose(back.times, traj.times, atol=1e-9, rtol=0)
    # every point carries the quintic curve's acceleration (zero at the rests)
    _, _, _, qdd = traj.points()
    np.testing.assert_array_equal(back.qdd, qdd)
    assert np.abs(qdd).max() > 0.1 and np.abs(qdd[list(traj.joint_curve.rests)]).max() < 1e-9
    # a real stamp: the write time (header and bag time alike), or the one given
    assert before - 1e-3 <= back.stamp <= time.time()
    at = write_trajectory(tmp_path / f"at-{name}", traj, fmt, stamp=1_700_000_000.25)
    assert read_trajectory(at).stamp == pytest.approx(1_700_000_000.25, abs=1e-6)
    if fmt == "json":
        assert [e["action"] for e in back.gripper_events] == ["close", "open"]
    else:
        with open_bag(out) as bag:
            (t,) = bag.topics_of_type("trajectory_msgs/msg/JointTrajectory")
            assert t.name == "/joint_trajectory" and t.count == 1
            assert bag.ros_version == (1 if fmt == "ros1" else 2)
            (m,) = bag.messages(t.name)
            assert m.log_time == m.stamp and abs(m.stamp - back.stamp * 1e9) < 1e3


def test_trajectory_csv_1khz(tmp_path, plan):
    from gdil.io.trajectory import PANDA_LIMITS, limit_time_scale

    traj = plan[1].trajectory
    # the plan's own timing, on its joint curve: passes through every waypoint
    raw = read_trajectory(write_trajectory(tmp_path / "raw.csv", traj, limits=None))
    assert raw.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    np.testing.assert_allclose(np.diff(raw.times), 1e-3, atol=1e-12)  # no short last step
    assert traj.duration <= raw.times[-1] < traj.duration + 1e-3
    np.testing.assert_array_equal(raw.q, sample_trajectory(traj)[1])
    k = np.rint((traj.times - traj.times[0]) * 1000).astype(int)
    on_grid = np.abs(k / 1000 - (traj.times - traj.times[0])) < 1e-9
    np.testing.assert_allclose(raw.q[k[on_grid]], traj.q[on_grid], atol=1e-12)
    # the default CSV respects Franka's published joint limits at 1 kHz (from and to rest)
    back = read_trajectory(write_trajectory(tmp_path / "t.csv", traj))
    s = limit_time_scale(traj)
    assert s >= 1 and back.times[-1] == pytest.approx(s * traj.duration, abs=1e-3)
    np.testing.assert_allclose(back.q[0], traj.q[0], atol=1e-12)
    np.testing.assert_allclose(back.q[-1], traj.q[-1], atol=1e-9)
    # the planned curve is already within the limits: the CSV keeps its timing
    assert s == 1.0
    np.testing.assert_allclose(back.q, traj.sample(1000.0)[1][: len(back.q)], atol=1e-12)
    q = np.concatenate([back.q[:1], back.q[:1], back.q, back.q[-1:], back.q[-1:]])
    v = np.diff(q, axis=0) / 1e-3
    a = np.diff(v, axis=0) / 1e-3
    j = np.diff(a, axis=0) / 1e-3
    for x, lim in zip((v, a, j), PANDA_LIMITS, strict=True):
        assert np.all(np.abs(x) <= lim)


def test_trajectory_writer_leaves_nothing_half(tmp_path, plan):
    traj = plan[1].trajectory
    with pytest.raises(InvalidInputError, match="joint_names"):
        write_trajectory(tmp_path / "x.bag", traj, joint_names=["a"])
    with pytest.raises(InvalidInputError, match="format"):
        write_trajectory(tmp_path / "x.txt", traj)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "y", ros=2) as w:
        w.write("/joint_states", 0, R.joint_state_msg(w, 0, ["a"], [0.0]))
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------ CLI
def _cli(args):
    import argparse

    from gdil.cli import _add_recording_parsers
    from gdil.io.commands import run_detect, run_plan

    ap = argparse.ArgumentParser()
    _add_recording_parsers(ap.add_subparsers(dest="command"))
    ns = ap.parse_args(args)
    return (run_detect if ns.command == "detect" else run_plan)(ns)


def test_cli_detect_and_plan(tmp_path, bags, reference):
    out = tmp_path / "out"
    text = _cli(["detect", "--bag", str(bags[(1, "mcap", "16UC1")]), "--out", str(out)])
    assert "3 graspable" in text
    doc = json.loads((out / "grasps.json").read_text())
    ref = reference["16UC1"]
    assert [o["object"] for o in doc["objects"]] == list(ref.order)
    g = ref.grasps[0]
    first = doc["objects"][0]
    np.testing.assert_allclose(first["center"], [g.x, g.y, g.z], atol=1e-6)
    assert first["K"] == g.K and first["width"] == pytest.approx(g.W, abs=1e-6)
    assert set(first) >= {"center", "yaw", "width", "height", "K", "D", "object", "pose"}
    from gdil.io.messages import quaternion_matrix

    R_json = quaternion_matrix(*first["pose"]["orientation_xyzw"])
    np.testing.assert_allclose(R_json, g.pose[:3, :3], atol=1e-9)
    np.testing.assert_allclose(first["pose"]["position"], g.pose[:3, 3], atol=1e-6)
    assert doc["frame"]["pose_source"] == "tf"
    assert (out / "detection.png").stat().st_size > 10_000
    out2 = tmp_path / "plan"
    _cli(["plan", "--bag", str(bags[(2, "mcap", "32FC1")]), "--out", str(out2), "--object", "1"])
    names = sorted(p.name for p in out2.iterdir())
    assert names == [
        "detection.png",
        "grasps.json",
        "trajectory",
        "trajectory.bag",
        "trajectory.json",
        "trajectory_1khz.csv",
    ]
    a, b = read_trajectory(out2 / "trajectory"), read_trajectory(out2 / "trajectory.bag")
    np.testing.assert_array_equal(a.q, b.q)


def test_cli_bad_input_writes_nothing(tmp_path, bags):
    out = tmp_path / "out"
    cut = tmp_path / "cut.bag"
    src = bags[(1, "mcap", "16UC1")]
    cut.write_bytes(src.read_bytes()[:5000])
    with pytest.raises(BagError):
        _cli(["plan", "--bag", str(cut), "--out", str(out)])
    assert not out.exists() or list(out.iterdir()) == []
    with pytest.raises(BagError, match="out of range"):
        _cli(["plan", "--bag", str(src), "--out", str(out), "--object", "9"])
    assert not out.exists() or list(out.iterdir()) == []
    shutil.rmtree(out, ignore_errors=True)


def test_cli_main_one_line_error(tmp_path, bags, capsys):
    from gdil.cli import main

    out = tmp_path / "out"
    rc = main(
        [
            "detect",
            "--bag",
            str(bags[(2, "mcap", "16UC1")]),
            "--depth-topic",
            "/nope",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith("gdil detect: error: depth_topic (--depth-topic)")
    assert "/camera/depth/image_rect_raw" in err  # the bag's depth topics are listed
    assert not out.exists() or list(out.iterdir()) == []


def test_recorded_environment_is_a_read_only_environment(bags):
    from gdil.io import RecordedEnvironment
    from gdil.io.recorded import ReadOnlyEnvironmentError
    from gdil.plan.environment import Environment, Frame

    frame = read_frame(bags[(2, "mcap", "32FC1")])
    env = RecordedEnvironment(frame, place=(0.4, -0.4, 0.01))
    assert isinstance(env, Environment)
    obs = env.observe()
    assert isinstance(obs, Frame) and len(obs.objects) == 3
    np.testing.assert_array_equal(env.look_configuration(), frame.q)
    np.testing.assert_allclose(env.place_point(3), [0.4, -0.4, 0.01])
    for call in (
        lambda: env.move_to(frame.q, 1.0),
        lambda: env.open_gripper(),
        lambda: env.close_gripper(0.02),
        lambda: env.wait(0.5),
    ):
        with pytest.raises(ReadOnlyEnvironmentError, match="recorded frame cannot"):
            call()


def test_quaternion_matrix_matches_pytransform3d():
    pr = pytest.importorskip("pytransform3d.rotations")
    from gdil.io.messages import quaternion_matrix

    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 4)):
        x, y, z, w = q  # ROS order (x, y, z, w); pytransform3d's is (w, x, y, z)
        ref = pr.matrix_from_quaternion(np.array([w, x, y, z]) / np.linalg.norm(q))
        np.testing.assert_allclose(quaternion_matrix(x, y, z, w), ref, atol=1e-12)
    with pytest.raises(BagError, match="quaternion"):
        quaternion_matrix(0, 0, 0, 0)


def test_compressed_depth_topic(tmp_path, look, loop, reference):
    """image_transport's compressedDepth (PNG of 16UC1) instead of the raw topic."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(R.millimetres(look.depth)).save(buf, format="PNG")
    payload = np.array([0], "<i4").tobytes() + np.zeros(2, "<f4").tobytes() + buf.getvalue()
    path = tmp_path / "compressed"
    t = R.T0
    with BagWriter(path, ros=2) as w:
        w.write("/camera/depth/camera_info", t, R.camera_info_msg(w, t, look.intrinsics))
        msg = w.types["sensor_msgs/msg/CompressedImage"](
            header=w.header(t, R.CAMERA_FRAME),
            format="16UC1; compressedDepth png",
            data=np.frombuffer(payload, dtype=np.uint8),
        )
        w.write("/camera/depth/image_rect_raw/compressedDepth", t, msg)
        w.write("/joint_states", t, R.joint_state_msg(w, t, look.joint_names, look.q))
    frame = read_frame(path, T_base_cam=look.T_base_cam)
    assert frame.topics["depth"].endswith("compressedDepth")
    np.testing.assert_array_equal(frame.depth, R.quantise_mm(look.depth))
    _same_detection(detect_frame(frame, loop), reference["16UC1"])


def test_cli_bad_hand_eye_and_out(tmp_path, bags, capsys):
    from gdil.cli import main

    bag = str(bags[(1, "mcap", "16UC1")])
    assert (
        main(
            [
                "detect",
                "--bag",
                bag,
                "--hand-eye",
                str(tmp_path / "no.json"),
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    assert "no.json: no such file" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["detect", "--bag", bag, "--out", str(blocker)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
