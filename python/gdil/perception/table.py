"""A base frame from the support plane, for a depth camera without a hand–eye calibration.

Spec §2.2 removes the table as a known plane of the robot base frame, so the
camera pose ^B T_C must be known. Without a calibration, :func:`table_frame`
fits the support plane to the depth image and makes a frame {T} on it:

* z is the plane's normal, pointing to the camera's side (up, for a camera
  that looks down at a table);
* the origin is under the workspace centre: the foot on the plane of the
  centroid of the plane's pixels inside ``mask`` (the whole image without one);
* x is the image's "up" direction (−y of the optical frame) projected onto the
  plane: the far side of the table for a camera tilted down at it; y = z × x.

The plane is fitted by the segmenter's own RANSAC
(:func:`gdil.perception.segmentation.fit_plane_ransac`, with
``PerceptionConfig.plane_threshold``, ``ransac_iterations`` and ``seed``) on
every third pixel of every third row, so the frame and the segmentation agree
on what the table is. Objects are then segmented with the table at z = 0 of {T}
(``segment_depth(depth, K, frame.T_table_cam, PerceptionConfig(table_height=0))``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, NumericalError
from .camera import Intrinsics, _rays
from .segmentation import PerceptionConfig, fit_plane_ransac

__all__ = ["TableFrame", "table_frame"]

#: Pixels sampled for the plane fit: every this many rows and columns.
STRIDE = 3


@dataclass(frozen=True)
class TableFrame:
    """The support plane and the frame {T} made on it (module doc).

    Attributes:
        T_cam_table: array, shape (4, 4): ^C T_T, the table frame in the optical frame.
        plane: (a, b, c, d), shape (4,): the plane in the optical frame,
            a x + b y + c z + d = 0 with the unit normal toward the camera (d > 0).
        support: fraction of the sampled valid pixels (inside the mask) on the plane.
    """

    T_cam_table: np.ndarray
    plane: np.ndarray
    support: float

    @property
    def T_table_cam(self) -> np.ndarray:
        """^T T_C (4, 4): the camera pose in the table frame (``T_base_cam`` of the segmenter)."""
        R, t = self.T_cam_table[:3, :3], self.T_cam_table[:3, 3]
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ t
        return T

    @property
    def camera_height(self) -> float:
        """Distance (m) of the camera's optical centre from the plane."""
        return float(self.plane[3])

    @property
    def tilt(self) -> float:
        """Angle (rad) between the optical axis and the plane's downward normal
        (0: the camera looks straight down at the table)."""
        return float(math.acos(min(1.0, max(-1.0, -float(self.plane[2])))))


def table_frame(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    *,
    mask: np.ndarray | None = None,
    config: PerceptionConfig | None = None,
    min_support: float = 0.1,
) -> TableFrame:
    """Fit the support plane of a depth image and make the table frame {T} on it.

    Args:
        depth: array, shape (H, W): planar depth in metres (0 or NaN = missing).
        intrinsics: the depth camera's :class:`Intrinsics` (its size must match).
        mask: optional boolean array (H, W): the workspace; only its pixels are
            fitted, and the origin is under their centre.
        config: :class:`PerceptionConfig` (``min_depth``, ``max_depth``,
            ``plane_threshold``, ``ransac_iterations``, ``seed``).
        min_support: smallest fraction of the valid sampled pixels that must lie
            on the plane (a frame without a dominant plane is refused).

    Returns:
        :class:`TableFrame`.

    Raises:
        InvalidInputError: the depth, the intrinsics and the mask differ in size.
        NumericalError: too few valid pixels, or no dominant plane.
    """
    cfg = PerceptionConfig() if config is None else config
    d = np.asarray(depth)
    if d.ndim != 2 or d.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"depth: the image is {d.shape[-1] if d.ndim else 0} x {d.shape[0] if d.ndim else 0} "
            f"but the intrinsics are {intrinsics.width} x {intrinsics.height}"
        )
    sub = np.zeros(d.shape, dtype=bool)
    sub[::STRIDE, ::STRIDE] = True
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != d.shape:
            raise InvalidInputError(
                f"mask: {m.shape[1]} x {m.shape[0]} but the depth image is {d.shape[1]} x "
                f"{d.shape[0]}"
            )
        sub &= m
    flat = d.astype(np.float64, copy=False).ravel()
    with np.errstate(invalid="ignore"):
        idx = np.flatnonzero(sub.ravel() & (flat > cfg.min_depth) & (flat < cfg.max_depth))
    if idx.size < 100:
        raise NumericalError(
            f"depth: only {idx.size} valid pixels to fit the table to (of every {STRIDE}rd pixel"
            f"{' in the mask' if mask is not None else ''}); check the depth image and its scale"
        )
    rx, ry = _rays(intrinsics)
    z = flat[idx]
    pts = np.column_stack([rx[idx] * z, ry[idx] * z, z])
    # the normal toward the camera (at the origin of the optical frame)
    toward = -pts.mean(axis=0)
    plane, inl = fit_plane_ransac(
        pts, cfg.plane_threshold, cfg.ransac_iterations, cfg.seed, up=tuple(toward)
    )
    support = float(np.count_nonzero(inl) / len(pts))
    if support < min_support:
        raise NumericalError(
            f"depth: no dominant plane in view (the best holds {100 * support:.0f} % of the "
            f"pixels, {100 * min_support:.0f} % needed); the camera must see the table top"
        )
    n = plane[:3]
    c = pts[inl].mean(axis=0)
    origin = c - (n @ c + plane[3]) * n
    x = np.array([0.0, -1.0, 0.0]) - n * (-n[1])  # image up, projected on the plane
    if np.linalg.norm(x) < 0.2:  # looking along the table: use the optical axis
        x = np.array([0.0, 0.0, 1.0]) - n * n[2]
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(n, x), n])
    T[:3, 3] = origin
    return TableFrame(T, np.asarray(plane, dtype=float), support)
