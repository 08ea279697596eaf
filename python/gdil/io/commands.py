"""``gdil detect`` and ``gdil plan``: grasp detection and TS-RIL planning on a recorded bag.

The options are defined in :mod:`gdil.cli` (so that ``gdil --help`` loads nothing heavy).

``gdil detect --bag REC --out DIR`` reads one depth frame (with its CameraInfo,
the arm's joint states and the camera pose from tf or ``--hand-eye``; or
``--depth FILE --intrinsics FILE``, a depth image with its camera model, see
:mod:`gdil.io.images`), runs
perception and manipulability–GMM detection, and writes ``DIR/grasps.json``
(base frame: centre, yaw, width, height, K, D per object, in pick order) and
``DIR/detection.png``. ``gdil plan`` does the same, then plans the best-ranked
object (or ``--object N``) with TS-RIL and writes the joint trajectory as a
ROS 2 bag (MCAP, ``DIR/trajectory/``), a ROS 1 bag (``DIR/trajectory.bag``),
JSON (``DIR/trajectory.json``) and a 1 kHz CSV for libfranka
(``DIR/trajectory_1khz.csv``). ``--rerun FILE.rrd`` records the 3-D view.

Every output is computed before anything is written, and each file is written
to a temporary name and renamed: a failure leaves ``DIR`` as it was.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .. import inputs, viz
from ..errors import CommandLineError
from ..experiments.factory import build_gdil
from ..grasp.plot import plot_detection, plot_on_image
from ..perception.segmentation import PerceptionConfig
from ..plan.loop import GDIL
from .frames import read_frame
from .images import read_image_frame
from .recorded import DEFAULT_PLACE, RecordedEnvironment, detect_frame, grasps_json, plan_frame
from .trajectory import limit_time_scale, write_trajectory

__all__ = ["run_detect", "run_plan"]


def _read(args: argparse.Namespace):
    """The frame of ``--bag`` or of ``--depth`` (with its intrinsics, colour, mask, pose)."""
    bag_only = ("hand_eye", "depth_topic", "camera_info_topic", "joint_states_topic")
    if args.depth is not None:
        if args.intrinsics is None:
            raise CommandLineError("--depth needs --intrinsics FILE (the depth camera's K)")
        given = [f"--{k.replace('_', '-')}" for k in bag_only if getattr(args, k) is not None]
        if given or args.at:
            raise CommandLineError(
                f"{', '.join(given or ['--at'])}: only with --bag (a depth image has no topics, "
                "stamps or hand-eye camera; give its pose with --camera-pose)"
            )
        if args.camera_pose is None and not args.table_frame:
            args.table_frame = True  # no calibration given: the table is the base frame
        frame, _ = read_image_frame(
            args.depth,
            args.intrinsics,
            color=args.color,
            mask=args.mask,
            camera_pose=args.camera_pose,
            q=args.q,
            depth_scale=0.001 if args.depth_scale is None else args.depth_scale,
        )
        return frame
    image_only = ("intrinsics", "color", "mask", "camera_pose")
    given = [f"--{k.replace('_', '-')}" for k in image_only if getattr(args, k) is not None]
    if given or args.table_frame:
        raise CommandLineError(f"{', '.join(given or ['--table-frame'])}: only with --depth")
    hand_eye = args.hand_eye
    if hand_eye is not None:
        inputs.read_text(hand_eye)  # a missing, unreadable or empty file: one line naming it
    frame = read_frame(
        args.bag,
        at=args.at,
        depth_topic=args.depth_topic,
        camera_info_topic=args.camera_info_topic,
        joint_states_topic=args.joint_states_topic,
        hand_eye=hand_eye,
        q=args.q,
        base_frame=args.base_frame,
        depth_scale=args.depth_scale,
    )
    return frame


def _detect(args: argparse.Namespace, gdil: GDIL | None = None):
    frame = _read(args)
    # the table frame's table is z = 0 by construction
    height = 0.0 if frame.pose_source == "table_frame" else args.table_height
    cfg = PerceptionConfig(table_height=height, method=args.segmentation)
    place = getattr(args, "place", None)
    env = RecordedEnvironment(frame, cfg, place=DEFAULT_PLACE if place is None else place)
    return frame, env, detect_frame(env, gdil)


def _stage(out: Path) -> Path:
    return Path(tempfile.mkdtemp(prefix=".gdil-", dir=inputs.output_dir(out)))


def _commit(stage: Path, out: Path) -> list[Path]:
    """Move every staged output into ``out`` (each a rename), then drop the stage."""
    written = []
    for f in sorted(stage.iterdir()):
        dst = out / f.name
        if dst.is_dir():
            shutil.rmtree(dst)
        os.replace(f, dst)
        written.append(dst)
    shutil.rmtree(stage, ignore_errors=True)
    return written


def _write_detection(stage: Path, frame: Any, det: Any) -> None:

    (stage / "grasps.json").write_text(json.dumps(grasps_json(det, frame), indent=1) + "\n")
    if frame.source == "image":
        title = f"{Path(frame.topics['depth']).name}: {len(det.order)} graspable"
    else:
        title = f"{frame.topics.get('depth', '')} at {frame.time:.3f} s: {len(det.order)} graspable"
    if frame.color is None:
        plot_detection(det, stage / "detection.png", title=title)
        return
    obs = det.extras.get("observation")
    pixels = None if obs is None else obs.segmentation.pixels
    plot_on_image(
        det,
        stage / "detection.png",
        frame.color,
        frame.intrinsics,
        frame.T_base_cam,
        pixels=pixels,
        title=title,
    )
    plot_detection(det, stage / "detection_plane.png", title=title)


def _summary(frame: Any, det: Any) -> list[str]:
    offs = ", ".join(f"{k} {1e3 * v:.1f} ms" for k, v in frame.offsets.items())
    if frame.source == "image":
        K = frame.intrinsics
        where = (
            "the fitted table frame (grasps in it and in the camera frame; D ranks them for "
            "the arm 0.55 m behind its origin)"
            if frame.pose_source == "table_frame"
            else "--camera-pose"
        )
        head = f"frame: {frame.topics['depth']} ({K.width} x {K.height}); base frame: {where}"
    else:
        head = (
            f"frame: {frame.topics['depth']} at {frame.time:.3f} s into the bag "
            f"(stamp {frame.stamp:.6f}); camera pose from {frame.pose_source}; offsets: {offs}"
        )
    lines = [
        head,
        f"{len(det.objects)} objects, {len(det.order)} graspable (pick order by D_max):",
    ]
    for r, i in enumerate(det.order):
        o = det.objects[i]
        g = o.grasp
        lines.append(
            f"  #{r + 1} object {i}: centre ({g.x:.3f}, {g.y:.3f}, {g.z:.3f}) m, yaw "
            f"{np.degrees(g.yaw):.1f} deg, W {1e3 * g.W:.1f} mm, H {1e3 * g.H:.1f} mm, "
            f"K {g.K}, D_max {o.d_max:.4f}"
        )
    for i, o in enumerate(det.objects):
        if not o.graspable:
            lines.append(f"  object {i}: {o.reason}")
    return lines


def _record(path: str, frame: Any, det: Any, plan: Any = None) -> None:

    with viz.recording(path) as rec:
        viz.log_frame(rec, frame, t=0.0)
        viz.log_detection(rec, det, t=0.0)
        robot = viz.RobotModel(rec, joint_names=list(frame.joint_names))
        rec.set_time("time", duration=0.0)
        robot.pose(frame.q)
        if plan is not None:
            viz.log_plan(rec, plan.trajectory, plan.object_index, robot=robot)


def run_detect(args: argparse.Namespace) -> str:
    """``gdil detect``; returns the printed report."""
    out = inputs.output_dir(args.out)  # a bad --out fails before the work
    frame, _, det = _detect(args)
    stage = _stage(out)
    try:
        _write_detection(stage, frame, det)
        if args.rerun:
            _record(args.rerun, frame, det)
        written = _commit(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    lines = _summary(frame, det) + ["wrote:"] + [f"  {p}" for p in written]
    if args.rerun:
        lines.append(f"  {args.rerun} (open with: rerun {args.rerun})")
    return "\n".join(lines)


def run_plan(args: argparse.Namespace) -> str:
    """``gdil plan``; returns the printed report."""
    out = inputs.output_dir(args.out)
    g = build_gdil()
    frame, env, det = _detect(args, g)
    plan = plan_frame(env, det, object=args.object, gdil=g)
    traj = plan.trajectory
    names = list(frame.joint_names)
    stage = _stage(out)
    try:
        _write_detection(stage, frame, det)
        kw = dict(joint_names=names, topic=args.topic, frame_id=frame.base_frame)
        write_trajectory(stage / "trajectory", traj, "ros2", **kw)
        write_trajectory(stage / "trajectory.bag", traj, "ros1", **kw)
        write_trajectory(stage / "trajectory.json", traj, "json", **kw)
        scale = limit_time_scale(traj)
        write_trajectory(stage / "trajectory_1khz.csv", traj, "csv", time_scale=scale, **kw)
        if args.rerun:
            _record(args.rerun, frame, det, plan)
        written = _commit(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    ok = int(np.count_nonzero(traj.converged))
    lines = _summary(frame, det) + [
        f"planned object {plan.object_index}: {len(traj)} waypoints, {traj.duration:.2f} s, "
        f"mean D {traj.mean_manipulability:.4f}, RMSE {1e3 * traj.rmse:.3f} mm, "
        f"{ok}/{len(traj)} waypoints converged",
        f"the 1 kHz CSV plays it {scale:.2f} x slower ({scale * traj.duration:.1f} s) to stay "
        "within the Panda's joint velocity/acceleration/jerk limits"
        if scale > 1
        else "the 1 kHz CSV keeps the plan's timing (within the Panda's joint limits)",
        "wrote:",
        *[f"  {p}" for p in written],
    ]
    if args.rerun:
        lines.append(f"  {args.rerun} (open with: rerun {args.rerun})")
    return "\n".join(lines)
