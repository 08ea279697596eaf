"""Pinhole camera maths: intrinsics, back-projection and frames (spec §2.1, Eq. 27).

No simulator here: every function works on a depth image, an :class:`Intrinsics`
and a camera pose, wherever they come from (a MuJoCo render,
:mod:`gdil.sim.camera`, or a recorded camera).

Frames and conventions
----------------------
* **Optical frame {C}** (the one every function here uses): x right, y down,
  z forward along the optical axis (OpenCV / ROS ``*_optical_frame``).
* **Pixels**: ``u`` = column index (0 = left), ``v`` = row index (0 = image top).
  Pixel (u, v) covers [u, u+1) x [v, v+1); its centre in *integer-index*
  coordinates is (u, v), so the principal point of an ideal W x H camera is
  ``cx = W/2 - 0.5``, ``cy = H/2 - 0.5`` (319.5, 239.5 at 640 x 480).
* **Depth** is planar (distance along the optical axis, not the ray length), in
  metres, row 0 = image top.
* **Base frame {B}**: the robot base. ``^B T_C = ^B T_E(q) · ^E T_C`` for an
  eye-in-hand camera (hand pose by forward kinematics, fixed hand-eye transform).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (integer-index pixel centres, see module doc).

    From a MuJoCo camera: :func:`gdil.sim.camera.intrinsics`.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (u, v) of optical-frame points (n, 3) -> (n, 2)."""
        p = as_float_array("points", points, ndim=2, shape=(None, 3))
        z = p[:, 2]
        return np.c_[self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy]


@lru_cache(maxsize=8)
def _rays(K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel (u - cx) / fx and (v - cy) / fy, flattened row-major."""
    u = (np.arange(K.width) - K.cx) / K.fx
    v = (np.arange(K.height) - K.cy) / K.fy
    return np.tile(u, K.height), np.repeat(v, K.width)


def backproject(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    *,
    min_depth: float = 0.0,
    max_depth: float = np.inf,
    return_index: bool = False,
):
    """Back-project a depth image to optical-frame points by Eq. (27).

    ``x = d (u - cx) / fx``, ``y = d (v - cy) / fy``, ``z = d`` for every pixel
    (u = column, v = row) whose depth is finite and in (``min_depth``,
    ``max_depth``); 0 and NaN mark missing pixels.

    Args:
        depth: array, shape (H, W), metres (planar depth).
        intrinsics: the camera's :class:`Intrinsics` (size must match).
        min_depth, max_depth: valid range (m), exclusive.
        return_index: also return the flat pixel index (v * W + u) of each point.

    Returns:
        points : array, shape (N, 3), in the optical frame; and, with
        ``return_index``, index : array, shape (N,), int64.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise InvalidInputError(f"depth must be 2-D (H, W), got shape {d.shape}")
    if d.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"depth is {d.shape[1]} x {d.shape[0]} but the intrinsics are "
            f"{intrinsics.width} x {intrinsics.height}"
        )
    flat = d.astype(np.float64, copy=False).ravel()
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(flat) & (flat > max(min_depth, 0.0)) & (flat < max_depth)
    idx = np.flatnonzero(valid)
    z = flat[idx]
    rx, ry = _rays(intrinsics)
    pts = np.empty((idx.size, 3))
    pts[:, 0] = rx[idx] * z
    pts[:, 1] = ry[idx] * z
    pts[:, 2] = z
    return (pts, idx) if return_index else pts


def to_base(points: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """Transform optical-frame points (n, 3) to the base frame with ^B T_C (4, 4)."""
    p = as_float_array("points", points, ndim=2, shape=(None, 3), finite=False)
    T = as_float_array("T_base_cam", T_base_cam, shape=(4, 4))
    # Column arithmetic instead of ``p @ R.T``: a BLAS call with an inner size of
    # 3 is slow (and thread-hungry) for the ~300k points of a 640 x 480 image.
    out = np.empty_like(p)
    for i in range(3):
        out[:, i] = p[:, 0] * T[i, 0] + p[:, 1] * T[i, 1] + p[:, 2] * T[i, 2] + T[i, 3]
    return out


def looking_down(x: float, y: float, z: float) -> np.ndarray:
    """^B T_C (4, 4) of an optical frame at (x, y, z) looking straight down.

    The optical axis (camera +z) points along base −z, the image x axis along
    base +x (so image y along base −y): the look-out view of a hand camera.
    """
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (x, y, z)
    return T


@dataclass
class DepthNoise:
    """D435i-like depth corruption for robustness tests.

    Each valid pixel gets Gaussian noise of standard deviation
    ``sigma * z`` (+ ``sigma_quadratic * z**2``), is quantised to ``quantum``
    (1 mm, the D435 depth unit) and dropped (set to ``missing``: 0 or NaN) with
    probability ``dropout``; pixels beside depth edges (jump > ``edge_jump``) are
    dropped with probability ``edge_dropout``, like the D435's invalid band at
    object borders.
    """

    sigma: float = 0.002
    dropout: float = 0.01
    seed: int | None = 0
    sigma_quadratic: float = 0.0
    quantum: float = 0.001
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    missing: float = 0.0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        d = np.array(depth, dtype=np.float32, copy=True)
        valid = np.isfinite(d) & (d > 0)
        z = d[valid].astype(np.float64)
        std = self.sigma * z + self.sigma_quadratic * z * z
        z = z + self._rng.standard_normal(z.size) * std
        if self.quantum > 0:
            z = np.round(z / self.quantum) * self.quantum
        d[valid] = z
        drop = self._rng.random(d.shape) < self.dropout
        if self.edge_dropout > 0:
            dd = np.where(np.isfinite(depth), depth, 0.0)
            edge = np.zeros(d.shape, dtype=bool)
            gx = np.abs(np.diff(dd, axis=1)) > self.edge_jump
            gy = np.abs(np.diff(dd, axis=0)) > self.edge_jump
            edge[:, 1:] |= gx
            edge[:, :-1] |= gx
            edge[1:, :] |= gy
            edge[:-1, :] |= gy
            drop |= edge & (self._rng.random(d.shape) < self.edge_dropout)
        d[drop | ~valid] = self.missing
        return d


__all__ = ["DepthNoise", "Intrinsics", "backproject", "looking_down", "to_base"]
