"""Detection and planning on a recorded frame: the real-robot side of GD-IL, no simulator.

:class:`RecordedEnvironment` is the world as one recorded :class:`~gdil.io.frames.Frame`
shows it: it observes by segmenting the frame's depth (spec §2.2, the same
``segment_depth`` the MuJoCo camera path uses) and reports the recorded arm
configuration. :func:`detect_frame` runs the manipulability–GMM detector on it
(§3), :func:`plan_frame` then plans the best-ranked (or a chosen) object with
TS-RIL (§4–5). Nothing here starts MuJoCo.

:func:`grasps_json` is the machine-readable result ``gdil detect`` writes: per
object in pick order, the grasp in the base frame (centre, yaw, width W,
height H, opening, K, D).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..perception.camera import _rays
from ..perception.segmentation import PerceptionConfig, segment_depth
from ..sim.camera import Observation
from .bag import BagError
from .frames import Frame

__all__ = [
    "PlanResult",
    "RecordedEnvironment",
    "detect_frame",
    "grasps_json",
    "plan_frame",
    "table_fraction",
]

#: Default place position for ``plan_frame`` (base frame, m): the basket of gdil's scene.
DEFAULT_PLACE = (0.45, -0.46, 0.06)


def table_fraction(frame: Frame, config: PerceptionConfig) -> float:
    """Fraction of the frame's valid depth pixels within 1 cm of the table plane z = table_height.

    Spec §2.2 removes the table as the known plane of the base frame; a camera
    pose that is off (wrong tf, hand–eye or base frame) or a camera that looks
    away leaves almost no pixel there.
    """
    K, T = frame.intrinsics, frame.T_base_cam
    d = frame.depth.astype(np.float64).ravel()
    rx, ry = _rays(K)
    ok = (d > config.min_depth) & (d < config.max_depth)
    R, t = T[:3, :3], T[:3, 3]
    zb = d[ok] * (rx[ok] * R[2, 0] + ry[ok] * R[2, 1] + R[2, 2]) + t[2]
    if zb.size == 0:
        return 0.0
    return float(np.count_nonzero(np.abs(zb - config.table_height) < 0.01) / zb.size)


class RecordedEnvironment:
    """The world as one recorded frame shows it (observation only; it cannot act).

    Args:
        frame: the recorded :class:`Frame` (it must carry joint positions).
        perception: segmentation settings; on a real robot set ``table_height``
            (the table top's z in the base frame) and the workspace box.
        min_table: smallest :func:`table_fraction` accepted with ``plane="known"``.
    """

    def __init__(
        self, frame: Frame, perception: PerceptionConfig | None = None, *, min_table: float = 0.05
    ) -> None:
        if frame.q is None:
            raise BagError(
                "joint_states_topic: detection needs the arm's joint positions; record "
                "/joint_states with the depth stream (--joint-states-topic) or give them (--q)"
            )
        self.frame = frame
        self.perception = perception or PerceptionConfig()
        self.min_table = float(min_table)

    def arm_q(self) -> np.ndarray:
        """The recorded arm configuration, shape (dof,)."""
        return np.asarray(self.frame.q, dtype=float).copy()

    def observe(self) -> Observation:
        """Segment the frame's depth into per-object base-frame points (spec §2.2).

        Raises:
            BagError: the camera sees no table (the pose or ``table_height`` is off).
        """
        f, cfg = self.frame, self.perception
        if cfg.plane == "known":
            frac = table_fraction(f, cfg)
            if frac < self.min_table:
                raise BagError(
                    f"camera pose: only {100 * frac:.1f} % of the depth pixels lie on the table "
                    f"plane z = {cfg.table_height:.3f} m of {f.base_frame!r}: the camera sees no "
                    "table; check the camera pose (tf / --hand-eye), --base-frame and "
                    "--table-height"
                )
        seg = segment_depth(f.depth, f.intrinsics, f.T_base_cam, cfg)
        return Observation(f.depth, f.intrinsics, f.T_base_cam, seg)


def detect_frame(
    frame: Frame | RecordedEnvironment,
    detector: Any = None,
    perception: PerceptionConfig | None = None,
):
    """Segment a recorded frame and detect every object's grasp (ranked by D_max).

    Args:
        frame: a :class:`Frame` or a :class:`RecordedEnvironment`.
        detector: a :class:`gdil.grasp.GraspDetector` (default: the Panda's, default config).
        perception: segmentation settings (ignored for an environment).

    Returns:
        :class:`gdil.grasp.DetectionResult`; ``extras["observation"]`` holds the segmentation.
    """
    env = (
        frame if isinstance(frame, RecordedEnvironment) else RecordedEnvironment(frame, perception)
    )
    if detector is None:
        from ..grasp import GraspConfig, GraspDetector
        from ..robot.franka import panda

        detector = GraspDetector(panda(), GraspConfig())
    obs = env.observe()
    if not obs.objects:
        raise BagError(
            "detection: no object on the table in this frame (nothing above the table plane "
            "within the workspace); choose another frame (--at) or check --table-height"
        )
    res = detector.detect(obs.objects, env.arm_q())
    res.extras["observation"] = obs
    return res


@dataclass
class PlanResult:
    """A TS-RIL plan for one detected object.

    Attributes:
        trajectory: the :class:`gdil.tsril.JointTrajectory`.
        object_index: index of the planned object in ``detection.objects``.
        detection: the detection it was planned from.
    """

    trajectory: Any
    object_index: int
    detection: Any


def plan_frame(
    detection: Any,
    *,
    object: int | None = None,
    place: Sequence[float] = DEFAULT_PLACE,
    gdil: Any = None,
) -> PlanResult:
    """Plan the pick-and-place of one detected object with TS-RIL from the recorded configuration.

    Args:
        detection: the result of :func:`detect_frame`.
        object: index into ``detection.objects`` (default: the best-ranked object).
        place: where the object is put down, base frame (m).
        gdil: a :class:`gdil.pipeline.GDIL` (default ``make_gdil()``); its TS-RIL is
            fitted, if it is not yet, on the synthetic demonstrations from the
            recorded TCP (as the simulated loop fits from its look-out pose).

    Raises:
        BagError: no graspable object, or ``object`` is out of range or ungraspable.
    """
    from ..experiments.factory import make_gdil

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
    p = np.asarray(place, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise BagError(f"place: need a finite x, y, z (m), got {list(place)}")
    g = gdil or make_gdil()
    q0 = np.asarray(detection.q_current, dtype=float)
    start = np.asarray(g.robot.fk(q0))
    if getattr(g.tsril, "dmps_", None) is None:
        g.tsril.fit(g.demonstrations(start[:3, 3]))
    traj = g.tsril.plan(start, objs[index].grasp, p, q_start=q0)
    return PlanResult(traj, index, detection)


def grasps_json(detection: Any, frame: Frame | None = None) -> dict[str, Any]:
    """The detection as a JSON-ready dict: objects in pick order, then the ungraspable ones."""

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
        )
        return out

    ranked = [obj(i, detection.objects[i], r) for r, i in enumerate(detection.order)]
    rest = [obj(i, o, None) for i, o in enumerate(detection.objects) if not o.graspable]
    doc: dict[str, Any] = {"objects": ranked + rest, "q_current": detection.q_current.tolist()}
    if frame is not None:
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
