"""Decode the generic ROS messages of a recording: transforms and joint states.

Works on the message objects of :mod:`gdil.bags.bag` (rosbags), from ROS 1 and ROS 2
bags alike. Camera messages (depth images, CameraInfo) are decoded in
:mod:`gdil.io.messages`, beside the perception they feed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..geometry import _matrix_from_quat
from .bag import BagError

__all__ = ["joint_positions", "quaternion_matrix", "transform_matrix"]


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation (3, 3) of the quaternion (x, y, z, w) (ROS order; normalised first)."""
    q = np.array([w, x, y, z], dtype=float)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-9:
        raise BagError(f"a transform has an invalid rotation quaternion {[x, y, z, w]}")
    return _matrix_from_quat(q / n)


def transform_matrix(tf: Any) -> np.ndarray:
    """Homogeneous matrix (4, 4) of a ``geometry_msgs/Transform``."""
    t, r = tf.translation, tf.rotation
    T = np.eye(4)
    T[:3, :3] = quaternion_matrix(r.x, r.y, r.z, r.w)
    T[:3, 3] = (t.x, t.y, t.z)
    return T


def joint_positions(msg: Any, names: list[str], topic: str = "joint states") -> np.ndarray:
    """Positions (n,) of the joints ``names`` (in that order) from a ``sensor_msgs/JointState``.

    Raises:
        BagError: a joint is missing or its position is not finite.
    """
    have = [str(n) for n in msg.name]
    pos = np.asarray(msg.position, dtype=float)
    if len(pos) != len(have):
        raise BagError(f"{topic}: {len(have)} joint names but {len(pos)} positions")
    index = {n: i for i, n in enumerate(have)}
    missing = [n for n in names if n not in index]
    if missing:
        raise BagError(
            f"{topic}: no position for {', '.join(missing)} (the message names {have}); "
            "choose the arm's joint-states topic"
        )
    q = pos[[index[n] for n in names]]
    if not np.all(np.isfinite(q)):
        raise BagError(f"{topic}: non-finite joint positions {q.tolist()}")
    return q
