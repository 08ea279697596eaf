"""Supports above the table: a bin's floor, a mount's top, a shelf (never objects).

The table itself is the plane of :func:`gdil.perception.segmentation.segment_depth`
(given, or fitted by :func:`~gdil.perception.segmentation.fit_plane_ransac`, the
one plane fit of gdil). :func:`remove_supports` finds the other large
horizontal surfaces among the pixels above it: the pixels whose normal is
within ``support_tilt`` of the base's z are split where their (smoothed) heights
jump (more than 5 mm between 4-neighbours) and labelled; a component whose area
exceeds ``support_area`` or whose footprint is longer than ``support_size`` is
a support plane, at the median height of its pixels, and so is one of more
than :data:`SUNKEN_AREA` that what stands around rises from (a bin's floor
between the objects in it). Every pixel within 5 mm of that height and inside
the plane's footprint box (grown by 2 cm) is then support too (its edges,
whose normals mix in what stands beside them, included), so the floor seen
between the objects in a bin goes with the floor, while an object's top at the
same height elsewhere stays. Object tops are smaller than a support (a book lying flat, 0.2 x
0.14 m, is 0.028 m^2; the defaults ask for 0.04 m^2 or 0.25 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .camera import Intrinsics

#: Height band (m) of a support plane's pixels, and its footprint margin (m).
SUPPORT_BAND = 0.005
SUPPORT_MARGIN = 0.02
#: A smaller horizontal surface is a support when what stands around it is higher:
#: the floor of a bin seen between the objects in it (a mug's or a bowl's inner
#: bottom is smaller than this, m^2).
SUNKEN_AREA = 0.005


def _sunken(height: np.ndarray, comp: np.ndarray, k: int, sl, h: float) -> bool:
    """True when hardly anything in the ring 2-6 pixels around component ``k`` is lower
    than ``h`` (less than 10 % by more than :data:`SUPPORT_BAND`) and some of it is
    higher (walls and objects rise from it; an object's top falls away at its edges)."""
    r0, r1 = max(sl[0].start - 6, 0), min(sl[0].stop + 6, comp.shape[0])
    c0, c1 = max(sl[1].start - 6, 0), min(sl[1].stop + 6, comp.shape[1])
    m = comp[r0:r1, c0:c1] == k
    ring = ndimage.binary_dilation(m, iterations=6) & ~ndimage.binary_dilation(m, iterations=1)
    z = height[r0:r1, c0:c1][ring]
    z = z[np.isfinite(z)]
    if z.size == 0:
        return False
    return (
        float(np.mean(z < h - SUPPORT_BAND)) < 0.1 and float(np.mean(z > h + SUPPORT_BAND)) > 0.15
    )


@dataclass(frozen=True)
class SupportPlane:
    """A horizontal support above the table.

    Attributes:
        height: z of the surface in the base frame (m).
        area: area of its largest connected part in view (m^2).
        lower, upper: (x, y) corners of its footprint box, base frame (m).
    """

    height: float
    area: float
    lower: tuple[float, float]
    upper: tuple[float, float]


def remove_supports(
    height: np.ndarray,
    raw_height: np.ndarray,
    xy: np.ndarray,
    depth: np.ndarray,
    up: np.ndarray,
    candidates: np.ndarray,
    intrinsics: Intrinsics,
    config,
) -> tuple[list[SupportPlane], np.ndarray]:
    """Support planes among ``candidates`` (module doc) and the mask (H, W) of their pixels.

    Args:
        height: (H, W) base-frame z of the smoothed surface at each pixel (m);
            ``raw_height``: the same unsmoothed (the support's own pixels).
        xy: (2, H, W) base-frame x, y of each pixel (m).
        depth: (H, W) planar depth (m).
        up: (H, W) z component of each pixel's unit normal in the base frame
            (NaN where unknown).
        candidates: (H, W) pixels above the table.
        intrinsics: the camera (for a pixel's area on a surface).
        config: an :class:`~gdil.perception.organized.OrganizedConfig`
            (``support_area``, ``support_size``, ``support_tilt``).
    """
    with np.errstate(invalid="ignore"):
        flat = candidates & (up > np.cos(config.support_tilt))
    mask = np.zeros(candidates.shape, dtype=bool)
    if not flat.any():
        return [], mask
    z = np.where(flat, height, np.nan)
    cut = np.zeros(flat.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        jx = np.abs(z[:, 1:] - z[:, :-1]) > SUPPORT_BAND
        jy = np.abs(z[1:] - z[:-1]) > SUPPORT_BAND
    cut[:, 1:] |= jx
    cut[:, :-1] |= jx
    cut[1:] |= jy
    cut[:-1] |= jy
    comp, n = ndimage.label(flat & ~cut)
    if n == 0:
        return [], mask
    # a pixel's area on a surface facing the camera: (depth / f)^2 (less when seen aslant,
    # so a support seen aslant must be larger still)
    area_px = np.where(flat, depth, 0.0) ** 2 / (intrinsics.fx * intrinsics.fy)
    planes: list[SupportPlane] = []
    for k, sl in enumerate(ndimage.find_objects(comp), start=1):
        if sl is None:
            continue
        m = comp[sl] == k
        if m.sum() < 50:
            continue
        area = float(area_px[sl][m].sum())
        x, y = xy[0][sl][m], xy[1][sl][m]
        lo, hi = (x.min(), y.min()), (x.max(), y.max())
        h = float(np.median(height[sl][m]))
        big = area > config.support_area or max(np.ptp(x), np.ptp(y)) > config.support_size
        if big or (area > SUNKEN_AREA and _sunken(height, comp, k, sl, h)):
            planes.append(SupportPlane(h, area, tuple(map(float, lo)), tuple(map(float, hi))))
    for s in planes:  # every pixel on it, the edges with their mixed normals too
        lo = np.subtract(s.lower, SUPPORT_MARGIN)
        hi = np.add(s.upper, SUPPORT_MARGIN)
        with np.errstate(invalid="ignore"):
            mask |= (
                candidates
                & (np.abs(raw_height - s.height) < SUPPORT_BAND)
                & (xy[0] >= lo[0])
                & (xy[0] <= hi[0])
                & (xy[1] >= lo[1])
                & (xy[1] <= hi[1])
            )
    return planes, mask


__all__ = ["SUPPORT_BAND", "SUPPORT_MARGIN", "SupportPlane", "remove_supports"]
