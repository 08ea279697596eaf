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
from scipy import ndimage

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
    ``sigma * z`` (+ ``sigma_quadratic * z**2``, a stereo camera's disparity
    noise), is quantised to ``quantum`` (1 mm, the D435 depth unit) and dropped
    (set to ``missing``: 0 or NaN) with probability ``dropout``; pixels beside
    depth edges (jump > ``edge_jump``) are dropped with probability
    ``edge_dropout``, like the D435's invalid band at object borders.

    With the camera's :class:`Intrinsics` (``noise(depth, intrinsics)``), three
    effects of a real stereo camera can be added (off by default;
    :meth:`realsense` turns them on):

    - ``shadow``: the stereo baseline (m). The background beside the left edge
      of a nearer surface is seen by one imager only and has no depth: a band
      ``fx * shadow * (1/z_far - 1/z_near)`` pixels wide (D435: 50 mm, 2-8 px for
      objects 4-13 cm tall seen from 0.68 m).
    - ``flying``: the probability that a pixel on a depth edge takes a depth
      between the two sides (a mixed pixel floating in the air).
    - ``tilt``: the standard deviation (rad) of a small rotation of the scene
      about the optical centre, drawn once per call: a table a little off level
      in the base frame, or the hand-eye calibration's error. To first order it
      scales the depth by ``1 + a (v - cy)/fy - b (u - cx)/fx``.
    """

    sigma: float = 0.002
    dropout: float = 0.01
    seed: int | None = 0
    sigma_quadratic: float = 0.0
    quantum: float = 0.001
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    missing: float = 0.0
    shadow: float = 0.0
    flying: float = 0.0
    tilt: float = 0.0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    @classmethod
    def realsense(cls, seed: int | None = 0, **overrides) -> DepthNoise:
        """A D435 at short range: disparity noise 0.08 px RMS over a 50 mm baseline at
        ~430 px focal length (sigma 0.0037 z^2 m, 1.3 mm at 0.6 m), 1 mm depth
        units, 0.5 % random holes, half the pixels at depth edges lost, the
        50 mm stereo shadow, 30 % flying pixels on edges and a 0.5 deg tilt."""
        kw = dict(
            sigma=0.0,
            sigma_quadratic=0.0037,
            dropout=0.005,
            edge_jump=0.01,
            edge_dropout=0.5,
            shadow=0.05,
            flying=0.3,
            tilt=float(np.radians(0.5)),
        )
        kw.update(overrides)
        return cls(seed=seed, **kw)

    def __call__(self, depth: np.ndarray, intrinsics: Intrinsics | None = None) -> np.ndarray:
        d = np.array(depth, dtype=np.float32, copy=True)
        valid = np.isfinite(d) & (d > 0)
        needs_k = self.shadow > 0 or self.tilt > 0
        if needs_k and intrinsics is None:
            raise InvalidInputError(
                "DepthNoise: shadow and tilt need the camera's intrinsics: call noise(depth, K)"
            )
        clean = np.where(valid, d, 0.0).astype(np.float64)
        edge = _depth_edges(clean, self.edge_jump)
        if self.tilt > 0 and intrinsics is not None:
            rx, ry = _rays(intrinsics)
            a, b = self._rng.normal(0.0, self.tilt, 2)
            d *= (1.0 + a * ry - b * rx).reshape(d.shape).astype(np.float32)
        holes = np.zeros(d.shape, dtype=bool)
        if self.shadow > 0 and intrinsics is not None:
            holes |= _stereo_shadow(clean, valid, intrinsics.fx * self.shadow)
        if self.flying > 0:
            fly = edge & valid & (self._rng.random(d.shape) < self.flying)
            near = ndimage.minimum_filter(np.where(valid, clean, np.inf), size=3)
            far = ndimage.maximum_filter(clean, size=3)
            t = self._rng.uniform(0.2, 0.8, int(fly.sum()))
            d[fly] = (near[fly] + t * (far[fly] - near[fly])).astype(np.float32)
        z = d[valid].astype(np.float64)
        std = self.sigma * z + self.sigma_quadratic * z * z
        z = z + self._rng.standard_normal(z.size) * std
        if self.quantum > 0:
            z = np.round(z / self.quantum) * self.quantum
        d[valid] = z
        drop = self._rng.random(d.shape) < self.dropout
        if self.edge_dropout > 0:
            drop |= edge & (self._rng.random(d.shape) < self.edge_dropout)
        d[drop | holes | ~valid] = self.missing
        return d


def _depth_edges(depth: np.ndarray, jump: float) -> np.ndarray:
    """Pixels (H, W) on either side of a jump larger than ``jump`` between 4-neighbours."""
    edge = np.zeros(depth.shape, dtype=bool)
    gx = np.abs(np.diff(depth, axis=1)) > jump
    gy = np.abs(np.diff(depth, axis=0)) > jump
    edge[:, 1:] |= gx
    edge[:, :-1] |= gx
    edge[1:, :] |= gy
    edge[:-1, :] |= gy
    return edge


def _stereo_shadow(depth: np.ndarray, valid: np.ndarray, fb: float) -> np.ndarray:
    """The pixels left of a nearer surface's left edge that one imager of a stereo
    pair (focal length x baseline ``fb``, px m) cannot see."""
    out = np.zeros(depth.shape, dtype=bool)
    left, right = depth[:, :-1], depth[:, 1:]
    step = valid[:, :-1] & valid[:, 1:] & (right < left)
    width = np.where(
        step, fb * (1.0 / np.where(step, right, 1.0) - 1.0 / np.where(step, left, 1.0)), 0.0
    )
    width = np.rint(width).astype(np.int64)
    for k in range(1, int(width.max(initial=0)) + 1):
        # the band of k pixels left of the edge between columns u and u + 1
        band = width[:, k - 1 :] >= k
        out[:, : band.shape[1]] |= band
    return out


__all__ = ["DepthNoise", "Intrinsics", "backproject", "looking_down", "to_base"]
