"""Singulation: which part of a clump to pick first when the clump cannot be grasped whole.

A clump is a detection the segmentation could not split into objects (a pile,
an object leaning on another, objects pressed together) and that no grasp box
fits as a whole. A person would lift off what lies on top first and look
again; :func:`singulation_parts` proposes those parts, the one on top first:

1. the clump is peeled from its top (the 99th percentile of its heights): the
   points within a depth d of the top, for d = ``layer``, 2·``layer``, 4·``layer``, …
   up to the clump's height, are clustered in the table plane (connected
   components at ``tolerance``, :func:`gdil.perception.euclidean_clusters`);
2. each such top cluster stands for one object on top; its part is the column
   of the clump under it, above what the rest of the clump rises to: every
   point within ``tolerance`` of the cluster's footprint in the table plane
   and higher than the rest's top (the 99th percentile of the other points'
   heights; a quarter ``layer`` above it), so the part has the object's outline,
   not the support's surface around it;
3. a part must stand at least ``layer`` above the rest of the clump (a
   separate object on top, not the crown of a round one), and is neither the
   whole clump nor an earlier part again;
4. parts are ordered by decreasing depth (the whole top object before a sliver
   of its top), then by size.

:meth:`gdil.grasp.GraspDetector.detect` (``GraspConfig.singulate``) detects each
part in that order, with the rest of the clump as an obstacle for the fingers,
and keeps the first graspable one; the loop picks it and looks again, so the
clump is taken apart from the top.
"""

from __future__ import annotations

import numpy as np

from ..perception.segmentation import euclidean_clusters

__all__ = ["singulation_parts"]


def _near(xy: np.ndarray, footprint: np.ndarray, radius: float) -> np.ndarray:
    """Mask of the points ``xy`` (n, 2) within about ``radius`` of any point of ``footprint``."""
    cell = radius
    lo = footprint.min(axis=0) - 2 * cell
    occ_idx = np.floor((footprint - lo) / cell).astype(np.int64)
    shape = occ_idx.max(axis=0) + 3
    grid = np.zeros((int(shape[0]), int(shape[1])), dtype=bool)
    grid[occ_idx[:, 0], occ_idx[:, 1]] = True
    dil = grid.copy()  # one cell of dilation: within ~radius (up to 2 cells diagonally)
    dil[1:] |= grid[:-1]
    dil[:-1] |= grid[1:]
    dil[:, 1:] |= grid[:, :-1]
    dil[:, :-1] |= grid[:, 1:]
    idx = np.floor((xy - lo) / cell).astype(np.int64)
    ok = (idx >= 0).all(axis=1) & (idx[:, 0] < shape[0]) & (idx[:, 1] < shape[1])
    out = np.zeros(len(xy), dtype=bool)
    out[ok] = dil[idx[ok, 0], idx[ok, 1]]
    return out


def singulation_parts(
    points: np.ndarray,
    *,
    layer: float = 0.015,
    tolerance: float = 0.008,
    min_points: int = 30,
    max_parts: int = 4,
) -> list[np.ndarray]:
    """The parts of a clump to try picking first, the one on top first (module doc).

    Args:
        points: the clump's points (n, 3) in the base frame (z up).
        layer: the first peeling depth below the clump's top (m).
        tolerance: planar distance (m) that joins top points into one object,
            and that a column reaches beyond its top's footprint.
        min_points: smallest top cluster (and part) considered.
        max_parts: at most this many parts are returned.

    Returns:
        Index arrays into ``points``, in the order to try.
    """
    p = np.asarray(points, dtype=float)
    keep = np.flatnonzero(np.isfinite(p).all(axis=1))
    p = p[keep]
    if len(p) < 2 * min_points:
        return []
    z = p[:, 2]
    top, bottom = np.percentile(z, 99.0), np.percentile(z, 1.0)
    depths = []
    d = layer
    while d < top - bottom:
        depths.append(d)
        d *= 2.0
    found: list[tuple[float, int, np.ndarray]] = []
    seen: set[bytes] = set()
    flat = np.zeros((len(p), 1))
    for d in depths:
        sel = np.flatnonzero(z >= top - d)
        if len(sel) < min_points:
            continue
        xy0 = np.hstack([p[sel, :2], flat[: len(sel)]])
        for c in euclidean_clusters(xy0, tolerance, min_points):
            under = _near(p[:, :2], p[sel[c], :2], tolerance)
            if under.sum() > len(p) - min_points:
                continue  # the whole clump again, or almost
            support = np.percentile(z[~under], 99.0)  # what the rest rises to
            col = np.flatnonzero(under & (z > support + 0.25 * layer))
            if len(col) < min_points or np.percentile(z[col], 99.0) - support < layer:
                continue  # not an object standing above the rest
            key = np.packbits(np.isin(np.arange(len(p)), col)).tobytes()
            if key in seen:
                continue
            seen.add(key)
            found.append((d, len(col), col))
    found.sort(key=lambda f: (-f[0], -f[1]))
    return [keep[col] for _, _, col in found[:max_parts]]
