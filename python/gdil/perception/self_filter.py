"""Robot self-filter for real depth cameras: drop the points on the robot's own body.

A simulator can label every pixel with the geom it sees (gdil's MuJoCo path does);
a real camera cannot, so the robot model is projected instead, as a robot self
filter does: the arm is approximated by capsules along its kinematic skeleton
(base, every joint origin, the tool centre point) at configuration ``q``, padded
by a radius, and every point inside one of them is the robot's. It is coarse
on purpose (no meshes): objects closer than the padding to the arm are lost too,
which for a look-out pose above the table concerns only what the hand touches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError
from .camera import Intrinsics, backproject, to_base


@dataclass(frozen=True)
class SelfFilter:
    """Capsule model of the arm for :func:`robot_points`.

    Attributes:
        link_radius: capsule radius around the segments between joint origins (m).
        hand_radius: radius around the last joint → TCP segment (the hand and
            open fingers, 0.2 m wide on the Panda) (m).
    """

    link_radius: float = 0.08
    hand_radius: float = 0.12

    def __post_init__(self) -> None:
        for name in ("link_radius", "hand_radius"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"SelfFilter.{name}: must be > 0")


def skeleton(robot, q) -> np.ndarray:
    """Base origin, every joint origin and the TCP of ``robot`` at ``q``, base frame, (n + 2, 3)."""
    import pinocchio as pin

    q = as_float_array("q", q, shape=(robot.dof,))
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    joints = [np.asarray(data.oMi[i].translation) for i in range(1, robot.model.njoints)]
    return np.vstack([np.zeros(3), *joints, np.asarray(robot.fk(q))[:3, 3]])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def robot_points(
    points: np.ndarray, joints: np.ndarray, config: SelfFilter | None = None
) -> np.ndarray:
    """Mask (n,) of the base-frame ``points`` (n, 3) inside the arm's capsules.

    Args:
        points: base-frame points.
        joints: the skeleton (m, 3) from :func:`skeleton` (base → TCP).
        config: :class:`SelfFilter` radii.
    """
    cfg = SelfFilter() if config is None else config
    p = as_float_array("points", points, ndim=2, shape=(None, 3), finite=False)
    s = as_float_array("joints", joints, ndim=2, shape=(None, 3))
    hit = np.zeros(len(p), bool)
    for i in range(len(s) - 1):
        r = cfg.hand_radius if i == len(s) - 2 else cfg.link_radius
        hit |= _segment_distance(p, s[i], s[i + 1]) < r
    return hit


def robot_pixels(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_base_cam: np.ndarray,
    joints: np.ndarray,
    config: SelfFilter | None = None,
) -> np.ndarray:
    """Mask (H, W) of the depth pixels that see the robot, for ``segment_depth(exclude=)``.

    Args:
        depth: planar depth (H, W), metres. intrinsics: the camera's :class:`Intrinsics`.
        T_base_cam: ^B T_C (4, 4). joints: the arm skeleton (m, 3) (:func:`skeleton`).
    """
    pts, idx = backproject(depth, intrinsics, return_index=True)
    mask = np.zeros(intrinsics.height * intrinsics.width, dtype=bool)
    mask[idx[robot_points(to_base(pts, T_base_cam), joints, config)]] = True
    return mask.reshape(intrinsics.height, intrinsics.width)


__all__ = ["SelfFilter", "robot_pixels", "robot_points", "skeleton"]
