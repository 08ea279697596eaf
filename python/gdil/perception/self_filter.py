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
from .camera import Intrinsics, to_base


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
    # Column arithmetic: a BLAS product with an inner size of 3 is slow for the
    # ~300k points of a depth image (as in perception.camera.to_base).
    ab = b - a
    d = [p[:, i] - a[i] for i in range(3)]
    t = (d[0] * ab[0] + d[1] * ab[1] + d[2] * ab[2]) / max(float(ab @ ab), 1e-12)
    np.clip(t, 0.0, 1.0, out=t)
    return np.sqrt(sum((d[i] - t * ab[i]) ** 2 for i in range(3)))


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
        # only the points in the capsule's bounding box (few: the table is far from the arm)
        lo, hi = np.minimum(s[i], s[i + 1]) - r, np.maximum(s[i], s[i + 1]) + r
        near = (p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] <= hi[1])
        near &= (p[:, 2] >= lo[2]) & (p[:, 2] <= hi[2])
        idx = np.flatnonzero(near)
        if idx.size:
            hit[idx[_segment_distance(p[idx], s[i], s[i + 1]) < r]] = True
    return hit


def robot_pixels(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_base_cam: np.ndarray,
    joints: np.ndarray,
    config: SelfFilter | None = None,
    *,
    region: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Mask (H, W) of the depth pixels that see the robot, for ``segment_depth(exclude=)``.

    Args:
        depth: planar depth (H, W), metres. intrinsics: the camera's :class:`Intrinsics`.
        T_base_cam: ^B T_C (4, 4). joints: the arm skeleton (m, 3) (:func:`skeleton`).
        region: (lower, upper) corners of a base-frame box: only the robot's
            pixels inside it are looked for (the segmentation's workspace: it
            drops the rest anyway), which skips the links above it.

    Each capsule is tested only on the pixels its bounding box projects to
    (none when it is behind the camera) at the box's depths, so
    a look down at a table costs little; the mask equals :func:`robot_points`
    of the whole back-projected image.
    """
    cfg = SelfFilter() if config is None else config
    K = intrinsics
    d = np.asarray(depth)
    if d.shape != (K.height, K.width):
        raise InvalidInputError(f"depth is {d.shape} but the intrinsics are {K.width} x {K.height}")
    s = as_float_array("joints", joints, ndim=2, shape=(None, 3))
    T = as_float_array("T_base_cam", T_base_cam, shape=(4, 4))
    R_cb, t_cb = T[:3, :3].T, -T[:3, :3].T @ T[:3, 3]
    mask = np.zeros((K.height, K.width), dtype=bool)
    for i in range(len(s) - 1):
        r = cfg.hand_radius if i == len(s) - 2 else cfg.link_radius
        lo, hi = np.minimum(s[i], s[i + 1]) - r, np.maximum(s[i], s[i + 1]) + r
        if region is not None:
            lo, hi = np.maximum(lo, region[0]), np.minimum(hi, region[1])
            if np.any(lo > hi):  # the capsule is outside the region
                continue
        box = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        c = box @ R_cb.T + t_cb
        if np.all(c[:, 2] <= 0):  # behind the camera
            continue
        if np.any(c[:, 2] <= 1e-3):  # around the camera: every pixel may see it
            u0, u1, v0, v1 = 0, K.width, 0, K.height
        else:
            u, v = K.fx * c[:, 0] / c[:, 2] + K.cx, K.fy * c[:, 1] / c[:, 2] + K.cy
            u0, u1 = max(0, int(np.floor(u.min()))), min(K.width, int(np.ceil(u.max())) + 1)
            v0, v1 = max(0, int(np.floor(v.min()))), min(K.height, int(np.ceil(v.max())) + 1)
            if u0 >= u1 or v0 >= v1:
                continue
        sub = d[v0:v1, u0:u1]
        # a point inside the box has a depth between its corners' (planar depth = z)
        z_lo, z_hi = max(float(c[:, 2].min()), 0.0), float(c[:, 2].max())
        vv, uu = np.nonzero((sub > 0) & (sub >= z_lo) & (sub <= z_hi))
        z = sub[vv, uu].astype(float)
        uu, vv = uu + u0, vv + v0
        pts = np.column_stack([(uu - K.cx) / K.fx * z, (vv - K.cy) / K.fy * z, z])
        inside = _segment_distance(to_base(pts, T), s[i], s[i + 1]) < r
        mask[vv[inside], uu[inside]] = True
    return mask


__all__ = ["SelfFilter", "robot_pixels", "robot_points", "skeleton"]
