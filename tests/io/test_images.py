"""Depth images in (``gdil detect --depth``): readers, table frame, colour overlay, bad input.

The frames are rendered in gdil's MuJoCo scene (tests/io/_recordings.py) and
written as the files a camera SDK or an RGB-D data set holds; one test runs on
a real RealSense frame (GraspNet-1Billion's example) when it is on this machine.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import _recordings as R
import numpy as np
import pytest
from gdil.errors import InputFileError, InvalidInputError
from gdil.io.images import read_color, read_depth, read_image_frame, read_intrinsics, read_mask
from gdil.perception import Intrinsics, PerceptionConfig, table_frame
from PIL import Image

#: A real frame: graspnet-baseline's doc/example_data (see its README there); never committed.
REAL = Path(os.environ.get("GDIL_REAL_DATA", "/work/shared/data")) / "graspnet-example"


@pytest.fixture(scope="module")
def files(tmp_path_factory, look):
    """The look as files: a 16-bit PNG (mm), CameraInfo YAML, the camera pose as JSON."""
    d = tmp_path_factory.mktemp("frame")
    Image.fromarray(R.millimetres(look.depth)).save(d / "depth.png")
    K = look.intrinsics
    (d / "camera_info.yaml").write_text(
        f"image_width: {K.width}\nimage_height: {K.height}\ncamera_name: depth\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n"
        f"  data: [{K.fx}, 0.0, {K.cx}, 0.0, {K.fy}, {K.cy}, 0.0, 0.0, 1.0]\n"
        "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
        "  data: [0.0, 0.0, 0.0, 0.0, 0.0]\n"
    )
    (d / "pose.json").write_text(json.dumps({"matrix": look.T_base_cam.tolist()}))
    rgb = np.zeros((K.height, K.width, 3), dtype=np.uint8)
    rgb[..., 1] = 120
    Image.fromarray(rgb).save(d / "color.png")
    return d


def _cli(args):
    from gdil.cli import main

    return main(args)


def _one_line_error(capsys, rc, out: Path) -> str:
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("gdil detect: error: ")
    assert not out.exists() or list(out.iterdir()) == []  # nothing written
    return err


# --------------------------------------------------------------------- readers
def test_16bit_png_keeps_every_bit(tmp_path):
    raw = np.arange(0, 65536, 17, dtype=np.uint16)[:3840].reshape(48, 80)
    Image.fromarray(raw).save(tmp_path / "d.png")
    with Image.open(tmp_path / "d.png") as im:
        assert im.mode.startswith("I;16")  # Pillow keeps the 16 bits
    d = read_depth(tmp_path / "d.png", depth_scale=1.0)
    assert d.dtype == np.float32
    np.testing.assert_array_equal(d, raw.astype(np.float32))
    assert d.max() > 255
    mm = read_depth(tmp_path / "d.png")  # default: 1 mm units
    np.testing.assert_allclose(mm, raw * np.float32(0.001), rtol=1e-6)


def test_depth_formats_agree(tmp_path, look):
    metres = look.depth.astype(np.float32)
    Image.fromarray(R.millimetres(metres)).save(tmp_path / "d.png")
    Image.fromarray(R.millimetres(metres)).save(tmp_path / "d16.tif")
    Image.fromarray(metres).save(tmp_path / "f.tif")  # 32-bit float, metres
    np.save(tmp_path / "u.npy", R.millimetres(metres))
    with_nan = metres.copy()
    with_nan[:5] = np.nan
    np.save(tmp_path / "f.npy", with_nan)
    mm = R.quantise_mm(metres)
    np.testing.assert_array_equal(read_depth(tmp_path / "d.png"), mm)
    np.testing.assert_array_equal(read_depth(tmp_path / "d16.tif"), mm)
    np.testing.assert_array_equal(read_depth(tmp_path / "u.npy"), mm)
    np.testing.assert_array_equal(read_depth(tmp_path / "f.tif"), metres)
    f = read_depth(tmp_path / "f.npy")
    assert np.all(f[:5] == 0) and np.array_equal(f[5:], metres[5:])  # NaN = missing


def test_intrinsics_formats(tmp_path, files, look):
    K = look.intrinsics
    size = (K.width, K.height)
    dump = (  # `rostopic echo -n1 /camera/depth/camera_info` (ROS 1), document end included
        "header:\n  seq: 1\n  stamp: {secs: 0, nsecs: 0}\n  frame_id: cam\n"
        f"height: {K.height}\nwidth: {K.width}\ndistortion_model: plumb_bob\n"
        "D: [0.0, 0.0, 0.0, 0.0, 0.0]\n"
        f"K: [{K.fx}, 0.0, {K.cx}, 0.0, {K.fy}, {K.cy}, 0.0, 0.0, 1.0]\n"
        "R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n---\n"
    )
    (tmp_path / "echo.yaml").write_text(dump)
    (tmp_path / "k.json").write_text(json.dumps({"K": K.matrix.tolist(), "width": K.width}))
    (tmp_path / "f.json").write_text(
        json.dumps(
            {"fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy, "width": K.width, "height": K.height}
        )
    )
    np.savetxt(tmp_path / "k.txt", K.matrix)
    for name in ("echo.yaml", "k.json", "f.json", "k.txt"):
        got = read_intrinsics(tmp_path / name, size).intrinsics
        assert got == K, name
    assert read_intrinsics(files / "camera_info.yaml", size).intrinsics == K
    with pytest.raises(InputFileError, match="9"):
        (tmp_path / "bad.txt").write_text("1 2 3\n4 5 6\n")
        read_intrinsics(tmp_path / "bad.txt", size)


def test_color_and_mask_readers(tmp_path):
    Image.fromarray(np.full((4, 6, 3), 7, np.uint8)).save(tmp_path / "c.jpg")
    assert read_color(tmp_path / "c.jpg", (4, 6)).shape == (4, 6, 3)
    m = np.zeros((4, 6), np.uint8)
    m[1:3, 2:5] = 255
    Image.fromarray(m).save(tmp_path / "m.png")
    np.testing.assert_array_equal(read_mask(tmp_path / "m.png", (4, 6)), m > 0)
    Image.fromarray(m > 0).save(tmp_path / "m1.png")  # a 1-bit PNG, as GraspNet's
    np.testing.assert_array_equal(read_mask(tmp_path / "m1.png", (4, 6)), m > 0)


# ------------------------------------------------------------------ detection
def test_detect_with_camera_pose_equals_camera(tmp_path, files, look, loop):
    from gdil.io import detect_frame
    from gdil.sim.camera import detect_from_camera

    s = look.scene
    ref = detect_from_camera(
        loop.detector,
        s.model,
        s.data,
        s.camera,
        perception=PerceptionConfig(table_height=0.0),
        noise=R.quantise_mm,
    )
    frame, table = read_image_frame(
        files / "depth.png",
        files / "camera_info.yaml",
        camera_pose=files / "pose.json",
        q=look.q,
    )
    assert table is None and frame.pose_source == "given"
    np.testing.assert_allclose(frame.T_base_cam, look.T_base_cam, atol=1e-12)
    det = detect_frame(frame, loop)
    assert det.order == ref.order
    for a, b in zip(det.grasps, ref.grasps, strict=True):
        np.testing.assert_allclose(a.g, b.g, atol=1e-9)


def test_table_frame_is_the_table(look):
    tf = table_frame(look.depth, look.intrinsics)
    T = look.T_base_cam @ tf.T_cam_table  # the fitted frame in the true base frame
    tilt = np.degrees(np.arccos(T[2, 2]))
    assert tilt < 0.2
    assert abs(T[2, 3]) < 1e-3  # its origin is on the table top (z = 0)
    assert 0.3 < T[0, 3] < 0.8 and abs(T[1, 3]) < 0.2  # under the visible table's middle
    assert tf.camera_height == pytest.approx(look.T_base_cam[2, 3], abs=1e-3)
    assert tf.support > 0.5 and tf.tilt < np.radians(1)
    np.testing.assert_allclose(tf.T_table_cam @ tf.T_cam_table, np.eye(4), atol=1e-12)


def test_cli_table_frame_and_colour(tmp_path, files, look, capsys):
    out = tmp_path / "out"
    rc = _cli(
        [
            "detect",
            "--depth",
            str(files / "depth.png"),
            "--intrinsics",
            str(files / "camera_info.yaml"),
            "--color",
            str(files / "color.png"),
            "--table-frame",
            "--q",
            ",".join(map(str, look.q)),
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0 and "3 graspable" in text and "table frame" in text
    assert sorted(p.name for p in out.iterdir()) == [
        "detection.png",
        "detection_plane.png",
        "grasps.json",
    ]
    with Image.open(out / "detection.png") as im:
        assert im.size == (look.intrinsics.width, look.intrinsics.height)
        img = np.asarray(im.convert("RGB"))
    assert (np.abs(img.astype(int) - [0, 120, 0]).sum(axis=2) > 60).mean() > 0.01  # drawn on
    doc = json.loads((out / "grasps.json").read_text())
    assert doc["frame"]["pose_source"] == "table_frame"
    T_table_base = np.array(doc["frame"]["frames"]["table"])
    T_cam_base = np.array(doc["frame"]["frames"]["camera"])
    # (the basket's wall is in view too: without a calibration the workspace box lies
    # along the table frame's axes, and it comes out as an ungraspable sliver)
    for o in [o for o in doc["objects"] if "pose" in o]:
        P = np.eye(4)
        P[:3, 3] = o["pose"]["position"]
        in_table = T_table_base @ P
        np.testing.assert_allclose(o["poses"]["table"]["position"], in_table[:3, 3], atol=1e-9)
        # the camera-frame grasp, seen from the true base frame, lies on an object
        cam = np.r_[o["poses"]["camera"]["position"], 1.0]
        base = look.T_base_cam @ cam
        d = [
            np.linalg.norm(base[:2] - look.scene.object_pose(n)[:2, 3])
            for n in look.scene.object_names
        ]
        assert min(d) < 0.05
    # the camera sits at its true height above the table in the table frame
    T_table_cam = T_table_base @ np.linalg.inv(T_cam_base)
    assert T_table_cam[2, 3] == pytest.approx(look.T_base_cam[2, 3], abs=1e-3)


# ------------------------------------------------------------------ bad input
def _args(files, out, *extra, depth=None, intr=None):
    return [
        "detect",
        "--depth",
        str(depth or files / "depth.png"),
        "--intrinsics",
        str(intr or files / "camera_info.yaml"),
        "--out",
        str(out),
        *extra,
    ]


def test_depth_size_differs_from_intrinsics(tmp_path, files, look, capsys):
    small = R.millimetres(look.depth)[::2, ::2]
    Image.fromarray(np.ascontiguousarray(small)).save(tmp_path / "half.png")
    out = tmp_path / "out"
    err = _one_line_error(capsys, _cli(_args(files, out, depth=tmp_path / "half.png")), out)
    assert "320 x 240" in err and "640 x 480" in err


def test_principal_point_outside_the_image(tmp_path, files, look, capsys):
    K = look.intrinsics
    np.savetxt(tmp_path / "k.txt", np.array([[K.fx, 0, 1.5 * K.width], [0, K.fy, K.cy], [0, 0, 1]]))
    out = tmp_path / "out"
    err = _one_line_error(capsys, _cli(_args(files, out, intr=tmp_path / "k.txt")), out)
    assert "principal point" in err


@pytest.mark.parametrize("what", ["zero-png", "nan-npy", "zero-npy"])
def test_empty_depth(tmp_path, files, look, capsys, what):
    shape = look.depth.shape
    if what == "zero-png":
        path = tmp_path / "z.png"
        Image.fromarray(np.zeros(shape, np.uint16)).save(path)
    elif what == "nan-npy":
        path = tmp_path / "n.npy"
        np.save(path, np.full(shape, np.nan, np.float32))
    else:
        path = tmp_path / "z.npy"
        np.save(path, np.zeros(shape, np.uint16))
    out = tmp_path / "out"
    err = _one_line_error(capsys, _cli(_args(files, out, depth=path)), out)
    assert "no depth" in err


def test_mask_of_another_size(tmp_path, files, capsys):
    Image.fromarray(np.full((100, 100), 255, np.uint8)).save(tmp_path / "m.png")
    out = tmp_path / "out"
    err = _one_line_error(capsys, _cli(_args(files, out, "--mask", str(tmp_path / "m.png"))), out)
    assert "--mask" in err and "100 x 100" in err


def test_camera_that_looks_up(tmp_path, files, look, capsys):
    # the pose of a camera turned over (optical axis up), as an inverted transform gives
    T = look.T_base_cam.copy()
    T[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    T[2, 3] = -0.5
    (tmp_path / "up.json").write_text(json.dumps({"matrix": T.tolist()}))
    out = tmp_path / "out"
    err = _one_line_error(
        capsys, _cli(_args(files, out, "--camera-pose", str(tmp_path / "up.json"))), out
    )
    assert "looks up" in err
    # no pose known: the camera under a table top sees its underside and nothing on it
    K = look.intrinsics
    Image.fromarray(np.full((K.height, K.width), 700, np.uint16)).save(tmp_path / "under.png")
    err = _one_line_error(capsys, _cli(_args(files, out, depth=tmp_path / "under.png")), out)
    assert "no object" in err


@pytest.mark.parametrize("role", ["--depth", "--intrinsics", "--color", "--mask", "--camera-pose"])
def test_file_that_is_not_an_image(tmp_path, files, capsys, role):
    junk = tmp_path / ("junk.png" if role != "--intrinsics" else "junk.yaml")
    junk.write_text("this: is [not an image\n")
    out = tmp_path / "out"
    args = _args(files, out)
    if role in ("--depth", "--intrinsics"):
        args[args.index(role) + 1] = str(junk)
    else:
        args += [role, str(junk)]
    err = _one_line_error(capsys, _cli(args), out)
    assert str(junk) in err


def test_8bit_image_is_not_depth(tmp_path, files, look, capsys):
    Image.fromarray(np.full(look.depth.shape, 90, np.uint8)).save(tmp_path / "gray.png")
    out = tmp_path / "out"
    err = _one_line_error(capsys, _cli(_args(files, out, depth=tmp_path / "gray.png")), out)
    assert "8-bit" in err


def test_option_combinations(tmp_path, files, capsys):
    out = tmp_path / "out"
    rc = _cli(["detect", "--depth", str(files / "depth.png"), "--out", str(out)])
    assert "--intrinsics" in _one_line_error(capsys, rc, out)
    rc = _cli(_args(files, out, "--hand-eye", str(files / "pose.json")))
    assert "only with --bag" in _one_line_error(capsys, rc, out)


def test_python_api_errors(look):
    K = look.intrinsics
    with pytest.raises(InvalidInputError, match="mask"):
        table_frame(look.depth, K, mask=np.ones((3, 3), bool))
    with pytest.raises(InvalidInputError, match="intrinsics"):
        table_frame(look.depth, Intrinsics(K.fx, K.fy, K.cx, K.cy, 10, 10))


# ------------------------------------------------------------------ a real frame
@pytest.mark.skipif(not (REAL / "depth.png").exists(), reason="the real frame is not here")
def test_real_realsense_frame(tmp_path, capsys):
    """GraspNet-1Billion's example (RealSense D435, 1280 x 720, 9 objects on a table)."""
    out = tmp_path / "out"
    rc = _cli(
        [
            "detect",
            "--depth",
            str(REAL / "depth.png"),
            "--intrinsics",
            str(REAL / "intrinsics.txt"),
            "--color",
            str(REAL / "color.png"),
            "--mask",
            str(REAL / "workspace_mask.png"),
            "--out",
            str(out),
        ]
    )
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "grasps.json").read_text())
    assert len(doc["objects"]) >= 4
    with Image.open(out / "detection.png") as im:
        assert im.size == (1280, 720)
