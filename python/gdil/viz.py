"""A 3-D record of GD-IL with rerun: what RViz shows in the paper, on a timeline.

``pip install 'gdil[viz]'`` (rerun-sdk). A recording is an ``.rrd`` file; open it
with ``rerun FILE.rrd`` (the native viewer installed with rerun-sdk) or drag it
into the web viewer at https://rerun.io/viewer (the same version as the SDK).

What is logged (entity paths; all data in the robot base frame ``panda_link0``):

* ``robot``: the Panda's meshes from its URDF (example-robot-data), posed at
  the executed (or planned) configurations on the ``time`` timeline;
* ``scene/points``: the recorded depth frame as a point cloud, and the camera;
* ``detection/object_<i>/points``: each object's segmented points (spec §2.2);
* ``detection/object_<i>/gmm``: the accepted K's GMM components (§3.2) as flat
  ellipsoids, the f_s-scaled 1-σ ellipses of Eq. (13) (as in ``detection.png``)
  in the table plane, spanning the object's height;
* ``detection/object_<i>/kloop/K<k>``: every box of every K tried (§3.3–3.4),
  coloured like ``detection.png``: green when it passes Criterion 1 (W fits
  the gripper) and the fit passes Criterion 2 (no overlap), orange when it
  fails Criterion 1, red when only Criterion 2 fails;
* ``detection/object_<i>/candidates``: the scored grasp candidates labelled
  with their D (Eq. 26): green with IK and the fingers clear, purple with a
  finger over the object, grey where IK failed;
* ``detection/object_<i>/grasp``: the chosen grasp g_opt (gold) with D_max;
* ``plan/<k>/tcp``: the planned TCP path Γ_Gen; ``executed/<k>/tcp`` the executed one;
* ``plots/D/planned``, ``plots/D/executed``, ``plots/joints/<name>``: D and the
  joint angles over time.

:func:`log_trial` records a whole simulated trial (``gdil demo --rerun``);
:func:`log_frame`, :func:`log_detection` and :func:`log_plan` record a
recorded-frame detection and plan (``gdil detect/plan --rerun``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InvalidInputError
from .perception.camera import backproject, to_base
from .robot.assets import example_robot_data_dir, panda_urdf_path

__all__ = [
    "RobotModel",
    "criterion_colour",
    "log_detection",
    "log_frame",
    "log_plan",
    "log_trial",
    "recording",
]

BASE_FRAME = "panda_link0"
#: Colours (RGB) of the criterion outcomes.
PASS = (40, 180, 60)
FAIL_C1 = (240, 150, 30)
FAIL_C2 = (220, 40, 40)
FINGER = (170, 60, 200)
NO_IK = (140, 140, 140)
GRASP = (250, 200, 20)
PLANNED = (60, 120, 250)
EXECUTED = (250, 90, 40)


def criterion_colour(width_fits: bool, no_overlap: bool) -> tuple[int, int, int]:
    """The colour of a K-loop box: :data:`PASS`, :data:`FAIL_C1` (Criterion 1
    fails: W does not fit the gripper) or :data:`FAIL_C2` (only Criterion 2 fails)."""
    return PASS if (width_fits and no_overlap) else (FAIL_C1 if not width_fits else FAIL_C2)


#: Per-object point colours (tab10).
PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]


def _rr():
    try:
        import rerun as rr
    except ImportError as exc:  # pragma: no cover - optional extra
        raise InvalidInputError(
            f"rerun recordings need rerun-sdk ({exc}); pip install 'gdil[viz]'"
        ) from None
    return rr


@contextmanager
def recording(path: str | Path, application_id: str = "gdil") -> Iterator[Any]:
    """A rerun recording stream saved to ``path`` (.rrd), complete or not at all.

    The stream writes to a temporary file beside ``path``; it is renamed into
    place when the block ends without an error and deleted otherwise.
    """
    rr = _rr()
    p = Path(path)
    if p.suffix != ".rrd":
        raise InvalidInputError(f"rerun: the recording must be a .rrd file, got {p.name!r}")
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.partial")
    rec = rr.RecordingStream(application_id, recording_id=p.stem)
    rec.save(tmp)
    ok = False
    try:
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        yield rec
        ok = True
    finally:
        rec.disconnect()
        if ok:
            os.replace(tmp, p)
        else:
            tmp.unlink(missing_ok=True)


def _in_base(rec: Any, entity: str) -> None:
    """Declare ``entity``'s data to be in the robot base frame (where the URDF root is)."""
    rr = _rr()
    rec.log(entity, rr.CoordinateFrame(BASE_FRAME), static=True)


def _quat_z(angle: float) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation by ``angle`` about z."""
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


def _set_time(rec: Any, t: float | None) -> None:
    if t is not None:
        rec.set_time("time", duration=float(t))


# ------------------------------------------------------------------- robot
class RobotModel:
    """The robot's URDF meshes in a recording, posed by joint positions.

    Args:
        rec: the recording stream.
        urdf: the URDF (default: example-robot-data's Panda; its ``package://``
            meshes are resolved in the installed package).
        joint_names: the arm joints that ``q`` holds (default panda_joint1..7).
        finger_joints: prismatic finger joints, set to half the gripper opening.
    """

    def __init__(
        self,
        rec: Any,
        urdf: str | Path | None = None,
        joint_names: Sequence[str] | None = None,
        finger_joints: Sequence[str] = ("panda_finger_joint1", "panda_finger_joint2"),
    ) -> None:
        rr = _rr()
        if urdf is None:
            urdf = panda_urdf_path()
            # package://example-robot-data/... resolves against ROS_PACKAGE_PATH.
            share = str(example_robot_data_dir().parent.parent)
            paths = os.environ.get("ROS_PACKAGE_PATH", "")
            if share not in paths.split(os.pathsep):
                os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (share, paths) if p)
        self.rec = rec
        self.tree = rr.urdf.UrdfTree.from_file_path(Path(urdf), "robot")
        self.tree.log_to_recording(rec)
        names = list(joint_names or [f"panda_joint{i}" for i in range(1, 8)])
        self.joints = [self.tree.get_joint_by_name(n) for n in names]
        self.fingers = [self.tree.get_joint_by_name(n) for n in finger_joints]
        self.fingers = [f for f in self.fingers if f is not None]
        if any(j is None for j in self.joints):
            raise InvalidInputError(f"joint_names: {names} are not all joints of {urdf}")

    def pose(self, q: Sequence[float], opening: float = 0.08) -> None:
        """Log the joint transforms of configuration ``q`` at the current time."""
        for j, v in zip(self.joints, q, strict=True):
            self.rec.log(f"robot/joints/{j.name}", j.compute_transform(float(v), clamp=False))
        for f in self.fingers:
            self.rec.log(f"robot/joints/{f.name}", f.compute_transform(opening / 2, clamp=True))

    def animate(self, t: np.ndarray, Q: np.ndarray, rate: float = 25.0, opening: float = 0.08):
        """Pose the robot along (t, Q) at ``rate`` Hz of the timeline (and at the last sample)."""
        rr = _rr()
        t = np.asarray(t, float)
        if len(t) == 0:
            return
        keep = [0]
        for i in range(1, len(t)):
            if t[i] - t[keep[-1]] >= 1.0 / rate - 1e-9:
                keep.append(i)
        if keep[-1] != len(t) - 1:
            keep.append(len(t) - 1)
        tk, Qk = t[keep], np.asarray(Q, float)[keep]
        index = [rr.TimeColumn("time", duration=tk)]
        for j, joint in enumerate(self.joints):
            cols = joint.compute_transform_columns(Qk[:, j], clamp=False)
            self.rec.send_columns(f"robot/joints/{joint.name}", indexes=index, columns=cols)
        for f in self.fingers:
            cols = f.compute_transform_columns(np.full(len(tk), opening / 2), clamp=True)
            self.rec.send_columns(f"robot/joints/{f.name}", indexes=index, columns=cols)


# --------------------------------------------------------------- detection
def _box_rows(boxes, bottom: float, top: float) -> dict[str, Any]:
    rr = _rr()
    h = max(top - bottom, 0.002)
    return dict(
        centers=[[b.x, b.y, bottom + h / 2] for b in boxes],
        half_sizes=[[b.W / 2, b.H / 2, h / 2] for b in boxes],
        quaternions=[rr.Quaternion(xyzw=_quat_z(b.theta)) for b in boxes],
    )


def log_detection(
    rec: Any,
    detection: Any,
    prefix: str = "detection",
    t: float | None = None,
    *,
    f_s: float = 1.25,
) -> None:
    """Log every object's points, GMM, K-loop boxes, candidates and chosen grasp.

    Args:
        rec: the recording stream (:func:`recording`).
        detection: a :class:`gdil.grasp.DetectionResult`.
        prefix: entity path prefix.
        t: time on the ``time`` timeline (s); None: the current time.
        f_s: the ellipse scale of Eq. (13) (``GraspConfig.f_s``).
    """
    rr = _rr()
    _set_time(rec, t)
    rank = {int(i): r for r, i in enumerate(detection.order)}
    for i, o in enumerate(detection.objects):
        base = f"{prefix}/object_{i}"
        pts = np.asarray(o.points, float)
        if len(pts) == 0:
            continue
        for sub in ("points", "gmm", "candidates", "grasp"):
            _in_base(rec, f"{base}/{sub}")
        color = PALETTE[i % len(PALETTE)]
        rec.log(f"{base}/points", rr.Points3D(pts, colors=color, radii=0.0015))
        bottom = float(np.min(pts[:, 2]))
        top = float(np.max(pts[:, 2]))
        kl = o.kloop
        if kl is not None:
            for s in kl.steps:
                if not len(s.boxes):
                    continue
                path = f"{base}/kloop/K{s.K}" + (f"_{s.attempt}" if s.attempt else "")
                _in_base(rec, path)
                cols = [criterion_colour(w, s.s_o) for w in s.s_w]
                labels = [
                    f"K={s.K} C1={'ok' if w else 'fail'} C2={'ok' if s.s_o else 'fail'}"
                    for w in s.s_w
                ]
                rec.log(
                    path,
                    rr.Boxes3D(**_box_rows(s.boxes, bottom, top), colors=cols, labels=labels),
                )
            step = kl.step
            if step is not None and len(step.means):
                ev, evec = np.linalg.eigh(np.asarray(step.covariances, float))
                half = f_s * np.sqrt(np.maximum(ev[:, ::-1], 0.0))  # major first
                angles = np.arctan2(evec[:, 1, 1], evec[:, 0, 1])  # major-axis direction
                zc = (bottom + top) / 2
                rec.log(
                    f"{base}/gmm",
                    rr.Ellipsoids3D(
                        centers=[[m[0], m[1], zc] for m in step.means],
                        half_sizes=[[a, b, max((top - bottom) / 2, 0.001)] for a, b in half],
                        quaternions=[rr.Quaternion(xyzw=_quat_z(a)) for a in angles],
                        colors=color,
                        labels=[f"w={w:.2f}" for w in step.weights],
                    ),
                )
        if o.candidates:
            cols = [
                NO_IK
                if not c.ik_success
                else (FINGER if not c.fingers_clear else (PASS if c.s_w and c.s_o else FAIL_C1))
                for c in o.candidates
            ]
            rec.log(
                f"{base}/candidates",
                rr.Boxes3D(
                    **_box_rows([c.box for c in o.candidates], bottom, top),
                    colors=cols,
                    labels=[f"D={c.d:.3f}" for c in o.candidates],
                ),
            )
        if o.grasp is not None:
            g = o.grasp
            rec.log(
                f"{base}/grasp",
                rr.Boxes3D(
                    centers=[[g.x, g.y, g.z]],
                    half_sizes=[[g.W / 2, g.H / 2, 0.004]],
                    quaternions=[rr.Quaternion(xyzw=_quat_z(g.theta))],
                    colors=GRASP,
                    radii=0.002,
                    labels=[f"#{rank.get(i, -1) + 1} g_opt D_max={o.d_max:.3f} K={g.K}"],
                ),
            )


def log_frame(rec: Any, frame: Any, stride: int = 4, t: float | None = None) -> None:
    """Log a recorded :class:`gdil.io.Frame`: its depth as base-frame points and the camera."""
    rr = _rr()
    _set_time(rec, t)
    K = frame.intrinsics
    sub = np.zeros_like(frame.depth)
    sub[::stride, ::stride] = frame.depth[::stride, ::stride]
    pts = to_base(backproject(sub, K, min_depth=0.1, max_depth=3.0), frame.T_base_cam)
    _in_base(rec, "scene/points")
    rec.log("scene/points", rr.Points3D(pts, colors=(170, 170, 170), radii=0.001))
    # Named frames, as the URDF's links: base -> the camera's optical frame -> its image.
    T = frame.T_base_cam
    cam = frame.camera_frame or "camera_optical_frame"
    rec.log(
        "scene/camera",
        rr.Transform3D(
            translation=T[:3, 3], mat3x3=T[:3, :3], parent_frame=BASE_FRAME, child_frame=cam
        ),
    )
    rec.log(
        "scene/camera/image",
        rr.Pinhole(
            image_from_camera=K.matrix,
            width=K.width,
            height=K.height,
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=0.1,
            parent_frame=cam,
            child_frame=f"{cam}/image",
        ),
        rr.CoordinateFrame(f"{cam}/image"),
    )
    rec.log("scene/camera/image", rr.DepthImage(frame.depth, meter=1.0))


def _scalars(rec: Any, entity: str, t: np.ndarray, values: np.ndarray) -> None:
    rr = _rr()
    if len(t):
        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn("time", duration=np.asarray(t, float))],
            columns=rr.Scalars.columns(scalars=np.asarray(values, float)),
        )


def log_plan(
    rec: Any,
    traj: Any,
    key: str | int = 0,
    *,
    t0: float = 0.0,
    robot: RobotModel | None = None,
    joint_names: Sequence[str] | None = None,
    rate: float = 25.0,
) -> None:
    """Log a planned :class:`gdil.tsril.JointTrajectory`: TCP path, D and joints over time.

    With ``robot``, the robot is posed at every waypoint configuration of the
    plan, starting at ``t0`` on the ``time`` timeline (at most ``rate`` Hz).
    """
    rr = _rr()

    _set_time(rec, t0)
    _in_base(rec, f"plan/{key}/tcp")
    rec.log(f"plan/{key}/tcp", rr.LineStrips3D([traj.ee_path], colors=PLANNED, radii=0.002))
    rec.log(f"plan/{key}/waypoints", rr.Points3D(traj.ee_actual, colors=PLANNED, radii=0.003))
    _in_base(rec, f"plan/{key}/waypoints")
    _scalars(rec, "plots/D/planned", t0 + traj.times, traj.manipulability)
    names = list(joint_names or [f"panda_joint{i}" for i in range(1, traj.q.shape[1] + 1)])
    for j, n in enumerate(names):
        _scalars(rec, f"plots/joints/{n}", t0 + traj.times, traj.q[:, j])
    if robot is not None:
        robot.animate(t0 + traj.times - traj.times[0], traj.q, rate)


def log_trial(
    target: str | Path | Any,
    log: Any,
    *,
    rate: float = 25.0,
    robot: bool = True,
    joint_names: Sequence[str] | None = None,
) -> Any:
    """Record a whole simulated trial (a :class:`gdil.plan.TaskLog`) on the ``time`` timeline.

    Every detection is logged when it was made (at the start of the pick it
    led to), every pick's planned and executed TCP paths, D along the plan and
    at the executed configurations, the joint angles, and the robot's meshes at
    the executed configurations (``rate`` Hz).

    Args:
        target: a ``.rrd`` path (written atomically) or an open recording stream.
        log: the task log (``GDIL.run(env, judge, record=True)``).
        rate: robot-pose rate on the timeline (Hz).
        robot: log the robot meshes.

    Returns:
        the path written (or the stream given).
    """
    if isinstance(target, (str, Path)):
        with recording(target) as rec:
            _log_trial(rec, log, rate, robot, joint_names)
        return Path(target)
    _log_trial(target, log, rate, robot, joint_names)
    return target


def _log_trial(rec: Any, log: Any, rate: float, robot: bool, joint_names) -> None:
    rr = _rr()
    model = RobotModel(rec, joint_names=joint_names) if robot else None
    names = list(joint_names or [f"panda_joint{i}" for i in range(1, 8)])
    picks = list(getattr(log, "picks", []))
    starts = [float(p.dense_t[0]) if len(p.dense_t) else 0.0 for p in picks]
    for k, det in enumerate(getattr(log, "detections", [])):
        t = starts[k] if k < len(starts) else (starts[-1] if starts else 0.0)
        log_detection(rec, det, prefix=f"detection/{k}", t=t)
        if model is not None and k == 0:
            _set_time(rec, 0.0)
            model.pose(det.q_current)
    for k, p in enumerate(picks):
        t0 = starts[k]
        traj = p.trajectory
        log_plan(rec, traj, k, t0=t0, joint_names=names)
        _set_time(rec, t0)
        _in_base(rec, f"executed/{k}/tcp")
        if len(p.dense_tcp):
            rec.log(
                f"executed/{k}/tcp", rr.LineStrips3D([p.dense_tcp], colors=EXECUTED, radii=0.002)
            )
        if len(p.executed_d):
            ex = getattr(p, "execution", None)  # D at the reached waypoints, when due
            te = ex.due[ex.reached] if ex is not None else (t0 + traj.times)[: len(p.executed_d)]
            ok = np.isfinite(p.executed_d)
            _scalars(rec, "plots/D/executed", te[ok], np.asarray(p.executed_d)[ok])
        for j, n in enumerate(names):
            _scalars(rec, f"plots/joints_executed/{n}", p.dense_t, p.dense_q[:, j])
        if model is not None and len(p.dense_t):
            model.animate(p.dense_t, p.dense_q, rate)
