"""Detection and planning on a recorded frame: the real-robot side of GD-IL, no simulator.

:class:`RecordedEnvironment` is the world as one :class:`~gdil.io.frames.RecordedFrame`
shows it, behind the loop's :class:`gdil.plan.Environment` protocol: it observes
by segmenting the frame's depth (spec §2.2, the same ``segment_depth`` as the
MuJoCo camera path), reports the recorded arm configuration and TCP pose, and
puts objects down at a given place; it cannot move (the motion methods raise).
:func:`detect_frame` runs the loop's detection step (manipulability–GMM, §3) on
it, :func:`plan_frame` the loop's planning step (TS-RIL, §4–5) for the
best-ranked or a chosen object. Nothing here starts MuJoCo.

:func:`grasps_json` is the machine-readable result ``gdil detect`` writes: per
object in pick order, the grasp in the base frame (centre, yaw, width W,
height H, opening, K, D, and the TCP pose as position + quaternion).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import NumericalError
from ..experiments.factory import build_gdil
from ..geometry import _quat_from_matrix
from ..grasp.detector import DetectionResult
from ..perception.camera import _rays
from ..perception.segmentation import Observation, PerceptionConfig
from ..plan.environment import ExecutionLog, PlaceGuard
from ..plan.loop import GDIL
from ..plan.trajectory import JointTrajectory
from ..robot.franka import panda
from ..robot.model import Robot
from .bag import BagError
from .frames import RecordedFrame

__all__ = [
    "DEFAULT_PLACE",
    "PlanResult",
    "ReadOnlyEnvironmentError",
    "RecordedEnvironment",
    "detect_frame",
    "grasps_json",
    "plan_frame",
    "table_fraction",
]

#: Default place surface (base frame, m): the basket floor of gdil's scene.
DEFAULT_PLACE = (0.45, -0.46, 0.0)


class ReadOnlyEnvironmentError(BagError):
    """A recorded frame was asked to move the arm or the gripper."""


def table_fraction(frame: RecordedFrame, config: PerceptionConfig) -> float:
    """Fraction of the frame's valid depth pixels within 1 cm of the table plane z = table_height.

    Spec §2.2 removes the table as the known plane of the base frame; a camera
    pose that is off (wrong tf, hand–eye or base frame) or a camera that looks
    away leaves almost no pixel there.
    """
    K, T = frame.intrinsics, frame.T_base_cam
    d = frame.depth.astype(np.float64).ravel()
    rx, ry = _rays(K)
    ok = (d > config.min_depth) & (d < config.max_depth)
    if frame.mask is not None:  # the workspace only
        ok &= frame.mask.ravel()
    R, t = T[:3, :3], T[:3, 3]
    zb = d[ok] * (rx[ok] * R[2, 0] + ry[ok] * R[2, 1] + R[2, 2]) + t[2]
    if zb.size == 0:
        return 0.0
    return float(np.count_nonzero(np.abs(zb - config.table_height) < 0.01) / zb.size)


class RecordedEnvironment:
    """The world as one recorded frame shows it: a read-only :class:`gdil.plan.Environment`.

    Args:
        frame: the :class:`RecordedFrame` (it must carry joint positions).
        perception: segmentation settings; on a real robot set ``table_height``
            (the table top's z in the base frame) and the workspace box.
        place: the place surface (x, y, z) in the base frame (m) for every object.
        robot: the arm model (default the Panda) for the TCP pose.
        min_table: smallest :func:`table_fraction` accepted with ``plane="known"``.
    """

    def __init__(
        self,
        frame: RecordedFrame,
        perception: PerceptionConfig | None = None,
        *,
        place: Sequence[float] = DEFAULT_PLACE,
        robot: Robot | None = None,
        min_table: float = 0.05,
    ) -> None:
        if frame.q is None:
            raise BagError(
                "joint_states_topic: detection needs the arm's joint positions; record "
                "/joint_states with the depth stream (--joint-states-topic) or give them (--q)"
            )
        p = np.asarray(place, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise BagError(f"place: need a finite x, y, z (m), got {list(place)}")
        self.frame = frame
        # a known table (z = 0 unless given) keeps the camera-pose check of observe();
        # PerceptionConfig(table_height=None) estimates it from the frame instead
        self.perception = perception or PerceptionConfig(table_height=0.0)
        self.robot = panda() if robot is None else robot
        self.min_table = float(min_table)
        self._place = p

    # ------------------------------------------------------------ sensing
    @property
    def time(self) -> float:
        """Seconds into the recording of the frame."""
        return float(self.frame.time)

    @property
    def table_height(self) -> float:
        h = self.perception.table_height  # None: the perception's estimate from the frame
        return float(self.observe().table_height if h is None else h)

    def arm_q(self) -> np.ndarray:
        """The recorded arm configuration, shape (dof,)."""
        return np.asarray(self.frame.q, dtype=float).copy()

    def tcp_pose(self) -> np.ndarray:
        """^B T_TCP (4, 4) of the recorded configuration (the robot model's FK)."""
        return np.asarray(self.robot.fk(self.arm_q()))

    def look_configuration(self) -> np.ndarray:
        """The configuration the frame was taken at."""
        return self.arm_q()

    def observe(self) -> Observation:
        """Segment the frame's depth into per-object base-frame points (spec §2.2).

        Raises:
            BagError: the camera sees no table (the pose or ``table_height`` is off).
        """
        f, cfg = self.frame, self.perception
        if cfg.plane in ("known", "horizontal") and cfg.table_height is not None:
            frac = table_fraction(f, cfg)
            if frac < self.min_table:
                raise BagError(
                    f"camera pose: only {100 * frac:.1f} % of the depth pixels lie on the table "
                    f"plane z = {cfg.table_height:.3f} m of {f.base_frame!r}: the camera sees no "
                    "table; check the camera pose (tf / --hand-eye), --base-frame and "
                    "--table-height"
                )
        exclude = None if f.mask is None else ~f.mask
        try:
            obs = Observation.from_depth(
                f.depth, f.intrinsics, f.T_base_cam, cfg, exclude=exclude, rgb=f.color
            )
        except NumericalError as exc:  # the table height could not be estimated
            raise BagError(f"camera pose: the camera sees no table ({exc})") from exc
        if not np.isfinite(obs.table_height):
            raise BagError(
                f"camera pose: no depth pixel lies in the workspace of {f.base_frame!r}: the "
                "camera sees no table; check the camera pose (tf / --hand-eye), --base-frame "
                "and --table-height"
            )
        return obs

    def place_point(self, k: int, name: str | None = None, kind: str | None = None) -> np.ndarray:
        """The place surface (3,) for every object."""
        return self._place.copy()

    # ------------------------------------------------------------- acting
    def _cannot(self, what: str):
        raise ReadOnlyEnvironmentError(
            f"a recorded frame cannot {what}; send the planned trajectory to the robot "
            "(gdil plan writes it as bags, JSON and a 1 kHz CSV)"
        )

    def move_to(self, q: np.ndarray, duration: float) -> None:
        self._cannot("move the arm")

    def execute(
        self,
        trajectory: JointTrajectory,
        guard: PlaceGuard | None = None,
        *,
        timeout: float | None = None,
        cancel: object = None,
    ) -> ExecutionLog:
        return self._cannot("execute a trajectory")

    def open_gripper(self, width: float | None = None) -> None:
        self._cannot("open the gripper")

    def close_gripper(self, width: float | None = None) -> None:
        self._cannot("close the gripper")

    def wait(self, duration: float) -> None:
        self._cannot("wait for the world to change")


def _environment(frame: RecordedFrame | RecordedEnvironment, **kw: Any) -> RecordedEnvironment:
    return frame if isinstance(frame, RecordedEnvironment) else RecordedEnvironment(frame, **kw)


def detect_frame(
    frame: RecordedFrame | RecordedEnvironment,
    gdil: GDIL | None = None,
    perception: PerceptionConfig | None = None,
) -> DetectionResult:
    """The loop's detection step on a recorded frame: segment it, detect every grasp.

    Args:
        frame: a :class:`RecordedFrame` or a :class:`RecordedEnvironment`.
        gdil: the :class:`gdil.plan.GDIL` loop whose detector is used (default
            :func:`gdil.experiments.build_gdil`, the full method on the Panda).
        perception: segmentation settings (for a frame; an environment has its own).

    Returns:
        :class:`gdil.grasp.DetectionResult` ranked by D_max;
        ``extras["observation"]`` holds the segmentation, ``extras["ct_s"]`` the time.

    Raises:
        BagError: the camera sees no table, or no object stands on it.
    """
    env = _environment(frame, perception=perception)
    g = build_gdil() if gdil is None else gdil
    obs = env.observe()
    if not obs.objects:
        raise BagError(
            "detection: no object on the table in this frame (nothing above the table plane "
            "within the workspace); choose another frame (--at) or check --table-height"
        )
    det = g.detector.detect(obs.objects, env.arm_q(), table_z=obs.table_height)
    det.extras["observation"] = obs
    return det


@dataclass
class PlanResult:
    """A TS-RIL plan for one detected object.

    Attributes:
        trajectory: the :class:`gdil.plan.JointTrajectory`.
        object_index: index of the planned object in ``detection.objects``.
        detection: the detection it was planned from.
        place: the release point the plan puts the object at (3,).
    """

    trajectory: JointTrajectory
    object_index: int
    detection: DetectionResult
    place: np.ndarray


def plan_frame(
    frame: RecordedFrame | RecordedEnvironment,
    detection: DetectionResult,
    *,
    object: int | None = None,
    gdil: GDIL | None = None,
    place: Sequence[float] = DEFAULT_PLACE,
) -> PlanResult:
    """The loop's planning step: TS-RIL for one detected object from the recorded configuration.

    The release point is the loop's (:meth:`GDIL.place_point`): the place
    surface, raised by the grasp's height above the table plus the place clearance.

    Args:
        frame: the frame (or its environment) the detection was made on.
        detection: the result of :func:`detect_frame`.
        object: index into ``detection.objects`` (default: the best-ranked object).
        gdil: the loop (default :func:`gdil.experiments.build_gdil`); its TS-RIL
            is fitted, if it is not yet, on the synthetic demonstrations from the
            recorded TCP, as the simulated loop fits from its look-out pose.
        place: the place surface (x, y, z), base frame (m), for a frame.

    Raises:
        BagError: no graspable object, or ``object`` is out of range or ungraspable.
    """
    env = _environment(frame, place=place)
    objs = detection.objects
    if object is None:
        if not detection.order:
            reasons = "; ".join(f"{i}: {o.reason}" for i, o in enumerate(objs))
            raise BagError(f"object: no graspable object in this frame ({reasons})")
        index = int(detection.order[0])
    else:
        index = int(object)
        if not 0 <= index < len(objs):
            raise BagError(f"object: {index} is out of range; this frame has {len(objs)} objects")
        if not objs[index].graspable:
            raise BagError(f"object: {index} is not graspable ({objs[index].reason})")
    g = build_gdil() if gdil is None else gdil
    traj = g.plan_pick(env, objs[index])
    return PlanResult(traj, index, detection, g.place_point(env, objs[index]))


def _quat_xyzw(R: np.ndarray) -> list[float]:
    """ROS-order unit quaternion (x, y, z, w), w >= 0, of a rotation matrix."""
    w, x, y, z = _quat_from_matrix(np.asarray(R, dtype=float))
    v = np.array([x, y, z, w])
    return [float(c) for c in (v if w >= 0 else -v)]


def grasps_json(detection: DetectionResult, frame: RecordedFrame | None = None) -> dict[str, Any]:
    """The detection as a JSON-ready dict: objects in pick order, then the ungraspable ones."""

    others = {} if frame is None else frame.frames

    def obj(i: int, o: Any, rank: int | None) -> dict[str, Any]:
        out: dict[str, Any] = {"object": i, "rank": rank, "points": int(len(o.points))}
        if o.grasp is None:
            out["reason"] = o.reason
            return out
        g = o.grasp
        out.update(
            center=[float(g.x), float(g.y), float(g.z)],
            yaw=float(g.yaw),
            theta=float(g.theta),
            width=float(g.W),
            height=float(g.H),
            opening=float(g.opening),
            z_top=float(g.z_top),
            K=int(g.K),
            D=float(g.d),
            D_max=float(o.d_max),
            q=[float(x) for x in g.q],
            # the TCP grasp pose as a geometry_msgs/Pose would hold it
            pose={
                "position": [float(x) for x in g.pose[:3, 3]],
                "orientation_xyzw": _quat_xyzw(g.pose[:3, :3]),
            },
        )
        if others:  # the same TCP pose in the frame's other frames (camera, table)
            out["poses"] = {}
            for name, T in others.items():
                P = np.asarray(T) @ g.pose
                out["poses"][name] = {
                    "position": [float(x) for x in P[:3, 3]],
                    "orientation_xyzw": _quat_xyzw(P[:3, :3]),
                }
        return out

    ranked = [obj(i, detection.objects[i], r) for r, i in enumerate(detection.order)]
    rest = [obj(i, o, None) for i, o in enumerate(detection.objects) if not o.graspable]
    doc: dict[str, Any] = {"objects": ranked + rest, "q_current": detection.q_current.tolist()}
    if frame is not None and frame.source == "image":
        doc["frame"] = {
            "base_frame": frame.base_frame,
            "pose_source": frame.pose_source,
            "files": frame.topics,
            "frames": {k: np.asarray(T).tolist() for k, T in others.items()},
        }
    elif frame is not None:
        doc["frame"] = {
            "base_frame": frame.base_frame,
            "camera_frame": frame.camera_frame,
            "stamp": frame.stamp,
            "time": frame.time,
            "offsets": frame.offsets,
            "pose_source": frame.pose_source,
            "topics": frame.topics,
        }
    return doc
