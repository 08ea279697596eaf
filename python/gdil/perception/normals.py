"""Surface geometry of an organised depth image: points, normals, edges, convexity.

Everything works on the pixel grid with numpy array shifts and ``scipy.ndimage``
filters, no per-pixel Python; vector images are channel-first, (3, H, W), so
each component is one contiguous image:

- :func:`organized_points`: the optical-frame point of every pixel (Eq. 27), NaN
  where the depth is missing;
- :func:`depth_jumps`: 4-neighbours whose depths differ by more than a
  fraction of the depth (an occluding edge, a gap between objects);
- :func:`surface_normals`: unit normals from the depth smoothed over the valid
  pixels of a window (normalised convolution). With the depth's derivatives
  z_u, z_v (central differences ``step`` pixels apart) the normal of the
  surface P(u, v) = z (u - cx)/fx, z (v - cy)/fy, z) is
  P_u x P_v ~ (fx z_u, fy z_v, -(z + fx z_u (u - cx)/fx + fy z_v (v - cy)/fy)),
  turned toward the camera;
- :func:`concavity`: per pixel and image axis, how the normals turn across it,
  ``(n_b - n_a) . (x_b - x_a) / |x_b - x_a|`` for the pixels ``a``, ``b`` a step
  either side: about 0 on a plane, positive across a convex edge, negative
  across a concave crease (the convexity criterion of LCCP, Stein et al.
  2014, on pixel pairs instead of supervoxels). A crease of angle phi gives
  about -2 sin(phi / 2).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from . import _kernels
from .camera import Intrinsics, _rays


def _ray_images(intrinsics: Intrinsics, dtype) -> tuple[np.ndarray, np.ndarray]:
    shape = (intrinsics.height, intrinsics.width)
    rx, ry = _rays(intrinsics)
    return rx.reshape(shape).astype(dtype), ry.reshape(shape).astype(dtype)


def organized_points(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Optical-frame points (3, H, W) of a planar depth image; NaN where depth <= 0 or NaN.

    The points have the depth's float type (float32 stays float32, others become float64)."""
    d = np.asarray(depth)
    if d.dtype != np.float32:
        d = d.astype(np.float64)
    rx, ry = _ray_images(intrinsics, d.dtype)
    with np.errstate(invalid="ignore"):
        z = np.where(np.isfinite(d) & (d > 0), d, np.nan)
    return np.stack([rx * z, ry * z, z])


def depth_jumps(
    depth: np.ndarray, valid: np.ndarray, relative: float
) -> tuple[np.ndarray, np.ndarray]:
    """Depth jumps between 4-neighbours: both differ in depth by more than ``relative``
    times the nearer one.

    Returns ``(far, both)``: ``far`` (H, W) marks the farther pixel of each jump (one
    pixel of every jump suffices to cut the pixel grid there, and the nearer
    side, an object's rim or a thin part in front, stays whole); ``both`` marks
    both pixels and the pixels beside one without depth.
    """
    if _kernels.applies((depth, np.float32), (valid, bool)) and _kernels.weak(relative):
        return _kernels._core.depth_jumps_f32(depth, valid, relative)  # same values, one pass
    d = np.where(valid, depth, 0)
    far = np.zeros(d.shape, dtype=bool)
    both = np.zeros(d.shape, dtype=bool)
    for a, b, va, vb, sa, sb in (
        (d[:, :-1], d[:, 1:], valid[:, :-1], valid[:, 1:], np.s_[:, :-1], np.s_[:, 1:]),
        (d[:-1], d[1:], valid[:-1], valid[1:], np.s_[:-1], np.s_[1:]),
    ):
        jump = (np.abs(a - b) > relative * np.minimum(a, b)) & va & vb
        far[sa] |= jump & (a > b)
        far[sb] |= jump & (b > a)
        edge = jump | (va != vb)
        both[sa] |= edge
        both[sb] |= edge
    return far, both


def smooth_depth(depth: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Depth averaged over the valid pixels of a ``window`` x ``window`` box (NaN where
    under a fifth of the box is valid)."""
    dt = depth.dtype if depth.dtype == np.float32 else np.float64
    num = ndimage.uniform_filter(np.where(valid, depth, 0).astype(dt), window, mode="nearest")
    den = ndimage.uniform_filter(valid.astype(dt), window, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0.2, num / den, np.nan).astype(dt)


def surface_normals(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    valid: np.ndarray,
    *,
    window: int = 5,
    step: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (3, H, W) in the optical frame, turned toward the camera, and the
    smoothed points (3, H, W) they belong to; NaN where a difference lacks depth."""
    su, sv = (_kernels.scale_f32(f / (2 * step)) for f in (intrinsics.fx, intrinsics.fy))
    fast = _kernels.applies((depth, np.float32), (valid, bool)) and None not in (su, sv)
    if fast and depth.shape == (intrinsics.height, intrinsics.width):
        # the same values in one pass (float32, scipy's box filter): gdil._core
        K = intrinsics
        args = (float(K.fx), float(K.fy), float(K.cx), float(K.cy), window, step, su, sv)
        return _kernels._core.surface_normals_f32(depth, valid, *args)
    z = smooth_depth(depth, valid, window)
    rx, ry = _ray_images(intrinsics, z.dtype)
    s = step
    zu = np.full(z.shape, np.nan, dtype=z.dtype)
    zv = np.full(z.shape, np.nan, dtype=z.dtype)
    zu[:, s:-s] = (z[:, 2 * s :] - z[:, : -2 * s]) * (intrinsics.fx / (2 * s))
    zv[s:-s] = (z[2 * s :] - z[: -2 * s]) * (intrinsics.fy / (2 * s))
    nz = -(z + zu * rx + zv * ry)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = 1.0 / np.sqrt(zu * zu + zv * zv + nz * nz)
    # written in place of np.stack's copies (same values)
    normals = np.empty((3, *z.shape), dtype=np.result_type(zu, inv))
    points = np.empty((3, *z.shape), dtype=np.result_type(rx, z))
    for k, c in enumerate((zu, zv, nz)):
        np.multiply(c, inv, out=normals[k])
    np.multiply(rx, z, out=points[0])
    np.multiply(ry, z, out=points[1])
    points[2] = z
    return normals, points


def concavity(points: np.ndarray, normals: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Convexity (H, W) across each pixel along the image rows and columns (module doc),
    from points and normals (3, H, W); NaN where either neighbour lacks a normal."""
    s = step
    out = []
    for lo, hi, mid in (
        (np.s_[:, :, : -2 * s], np.s_[:, :, 2 * s :], np.s_[:, s:-s]),
        (np.s_[:, : -2 * s], np.s_[:, 2 * s :], np.s_[s:-s]),
    ):
        # per component, summed in the order of .sum(axis=0): the same values, fewer
        # (3, H, W) temporaries
        dot = sq = None
        for k in range(3):
            dxk = points[k][hi[1:]] - points[k][lo[1:]]
            dnk = normals[k][hi[1:]] - normals[k][lo[1:]]
            dot = dnk * dxk if dot is None else dot + dnk * dxk
            sq = dxk * dxk if sq is None else sq + dxk * dxk
        c = np.full(points.shape[1:], np.nan, dtype=points.dtype)
        with np.errstate(invalid="ignore", divide="ignore"):
            c[mid] = dot / np.sqrt(sq)
        out.append(c)
    return out[0], out[1]


__all__ = ["concavity", "depth_jumps", "organized_points", "smooth_depth", "surface_normals"]
