"""Orientation of a planar footprint from its minimum-area rectangle.

The grasp box of Eq. (13) takes its angle θ_t from the major eigenvector of the
footprint's covariance. For a near-square footprint (λ_max/λ_min near 1) that
axis is ill-defined: on cubes with sides 40–44 mm it pointed anywhere, and the
jaws met the corners. The minimum-area enclosing rectangle of the footprint's
convex hull (one of its sides is collinear with a hull edge, Freeman & Shapira
1975) gives the faces' directions instead; :func:`min_area_rectangle` finds it
by trying every hull edge.

:func:`fill_holes` closes the holes of a footprint: a thin-walled open carton
seen from above shows its rim while its floor, a few mm above the table, goes
with the table; the region a top-down grasp must straddle is the whole outline.
"""

from __future__ import annotations

import math

import numpy as np

from .._validation import as_float_array


def convex_hull(xy: np.ndarray) -> np.ndarray:
    """Convex hull of planar points (n, 2), counter-clockwise, shape (h, 2) (monotone chain)."""
    p = as_float_array("xy", xy, ndim=2, shape=(None, 2))
    if len(p) > 64:
        # Only the lowest and highest point of each narrow x column can be a hull
        # vertex (up to the column width, 0.1 % of the extent): a few hundred
        # candidates instead of thousands for the Python loop below.
        span = float(np.ptp(p[:, 0])) or 1.0
        col = np.floor((p[:, 0] - p[:, 0].min()) / (1e-3 * span)).astype(np.int64)
        order = np.lexsort((p[:, 1], col))
        c = col[order]
        first = np.r_[True, c[1:] != c[:-1]]
        last = np.r_[c[1:] != c[:-1], True]
        p = p[order[first | last]]
    p = np.unique(p, axis=0)
    if len(p) < 3:
        return p

    def half(points: np.ndarray) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for q in points:
            while len(out) >= 2:
                a, b = out[-2], out[-1]
                if (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]) > 0:
                    break
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


def min_area_rectangle(xy: np.ndarray) -> tuple[float, float, float, np.ndarray]:
    """Minimum-area rectangle enclosing planar points (n, 2).

    Returns:
        ``(theta, length, width, center)``: the angle of the rectangle's longer
        side in (−π/2, π/2], its side lengths (length ≥ width) and its centre (2,).
    """
    hull = convex_hull(xy)
    if len(hull) < 3:
        c = hull.mean(axis=0) if len(hull) else np.zeros(2)
        d = hull[-1] - hull[0] if len(hull) == 2 else np.zeros(2)
        return math.atan2(d[1], d[0]), float(np.hypot(*d)), 0.0, c
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), math.pi / 2))
    best = None
    for a in angles:
        c, s = math.cos(a), math.sin(a)
        u = hull[:, 0] * c + hull[:, 1] * s
        v = -hull[:, 0] * s + hull[:, 1] * c
        area = (u.max() - u.min()) * (v.max() - v.min())
        if best is None or area < best[0]:
            best = (area, a, u, v)
    assert best is not None
    _, a, u, v = best
    lu, lv = float(u.max() - u.min()), float(v.max() - v.min())
    cu, cv = 0.5 * (u.max() + u.min()), 0.5 * (v.max() + v.min())
    center = np.array([cu * math.cos(a) - cv * math.sin(a), cu * math.sin(a) + cv * math.cos(a)])
    theta = a if lu >= lv else a + math.pi / 2
    theta = math.atan2(math.sin(2 * theta), math.cos(2 * theta)) / 2  # wrap to (−π/2, π/2]
    if theta <= -math.pi / 2:
        theta += math.pi
    return theta, max(lu, lv), min(lu, lv), center


def _grow(mask: np.ndarray, cells: int) -> np.ndarray:
    """``mask`` grown by ``cells`` cells (8-neighbours)."""
    for _ in range(cells):
        rows = mask.copy()
        rows[1:, :] |= mask[:-1, :]
        rows[:-1, :] |= mask[1:, :]
        mask = rows.copy()
        mask[:, 1:] |= rows[:, :-1]
        mask[:, :-1] |= rows[:, 1:]
    return mask


def fill_holes(
    xy: np.ndarray, cell: float, spacing: float | None = None, *, close: int = 0
) -> np.ndarray:
    """Planar points (n, 2) plus points filling the enclosed empty cells of a ``cell`` grid.

    Cells of the grid not reachable from its border through empty cells
    (4-connectivity) are holes of the footprint; each is filled with points
    ``spacing`` apart (default ``cell``: its centre), so the footprint becomes
    the region its outline encloses. A ``cell`` coarser than the points' own
    spacing closes outlines sampled with small gaps (a 2 mm rim); ``close`` > 0
    first grows the occupied cells by that many cells (8-neighbours), so that
    gaps up to ``2 * close`` cells wide (depth dropout along a rim) still
    enclose (the band is filled too). Open shapes (an L,
    a U whose opening is wider than ``2 * close`` cells) are returned
    unchanged. Shape (n + m, 2).
    """
    p = as_float_array("xy", xy, ndim=2, shape=(None, 2))
    if len(p) < 3 or not cell > 0:
        return p
    pad = max(int(close), 0)
    origin = p.min(axis=0) - (1 + pad) * cell
    idx = np.floor((p - origin) / cell).astype(np.int64)
    shape = idx.max(axis=0) + 2 + pad
    if int(shape[0]) * int(shape[1]) > 4_000_000:  # absurdly large footprint: leave it
        return p
    occ0 = np.zeros((int(shape[0]), int(shape[1])), dtype=bool)
    occ0[idx[:, 0], idx[:, 1]] = True
    occ = _grow(occ0, pad)
    outside = np.zeros_like(occ)
    outside[0, :] = outside[-1, :] = outside[:, 0] = outside[:, -1] = True
    outside &= ~occ
    while True:  # flood fill of the empty cells from the border
        grown = outside.copy()
        grown[1:, :] |= outside[:-1, :]
        grown[:-1, :] |= outside[1:, :]
        grown[:, 1:] |= outside[:, :-1]
        grown[:, :-1] |= outside[:, 1:]
        grown &= ~occ
        if np.array_equal(grown, outside):
            break
        outside = grown
    enclosed = ~occ & ~outside
    if not enclosed.any():
        return p
    holes = np.argwhere(_grow(enclosed, pad) & ~occ0)  # the band the growth took back
    k = max(1, int(round(cell / spacing))) if spacing else 1
    grid = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 2)
    fill = (holes[:, None, :] + (grid[None, :, :] + 0.5) / k).reshape(-1, 2)
    return np.vstack([p, origin + fill * cell])


__all__ = ["convex_hull", "fill_holes", "min_area_rectangle"]
