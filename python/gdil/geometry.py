"""Rigid-body geometry shared by every stage: rotations, slerp, min-jerk, RMSE.

One copy of each helper; the stages import them from here.
"""

from __future__ import annotations

import math

import numpy as np

from ._validation import as_float_array


def top_down_rotation(yaw: float) -> np.ndarray:
    """Tool z along −z_B, tool x at angle ``yaw`` in the base XY plane, shape (3, 3)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def hand_yaw(rot: np.ndarray) -> float:
    """Hand yaw of a rotation (3, 3): the angle of the tool x axis projected on the
    base XY plane (the ``yaw`` of :func:`top_down_rotation`)."""
    if math.hypot(rot[0, 0], rot[1, 0]) > 1e-6:
        return math.atan2(rot[1, 0], rot[0, 0])
    # tool x vertical: use the y axis (rotated back by 90°)
    return math.atan2(rot[1, 1], rot[0, 1]) - math.pi / 2


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _matrix_from_quat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def slerp_rotations(R0: np.ndarray, R1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rotations along the shortest arc from R0 to R1 at fractions ``u``, shape (n, 3, 3)."""
    q0, q1 = _quat_from_matrix(R0), _quat_from_matrix(R1)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    dot = min(1.0, dot)
    theta = math.acos(dot)
    out = []
    for a in np.asarray(u, dtype=float):
        if theta < 1e-9:
            q = q0
        else:
            q = (math.sin((1 - a) * theta) * q0 + math.sin(a * theta) * q1) / math.sin(theta)
        out.append(_matrix_from_quat(q / np.linalg.norm(q)))
    return np.stack(out)


def _orthonormalize(R: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(R)
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Min-jerk time scaling 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


def rmse(actual: object, target: object, *, finite: bool = True) -> float:
    """Root-mean-square Euclidean deviation of waypoints, Eq. (55).

    Args:
        actual: array, shape (n, 3) — executed end-effector waypoints.
        target: array, shape (n, 3) — planned end-effector waypoints.
        finite: reject NaN/inf (False: they propagate, e.g. into the RMSE of
            a diverged simulation, which is then NaN).

    Returns:
        sqrt(1/n · Σ‖p_wp,i − p_target,i‖²), in the units of the inputs (metres).
    """
    a = as_float_array("actual", actual, ndim=2, min_rows=1, finite=finite)
    t = as_float_array("target", target, shape=a.shape, finite=finite)
    return float(np.sqrt(np.mean(np.sum((a - t) ** 2, axis=1))))


__all__ = ["min_jerk", "rmse", "slerp_rotations", "top_down_rotation"]
