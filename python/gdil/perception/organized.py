"""Image-space segmentation of an organised depth image: touching objects apart.

:func:`segment_surfaces` is the ``method="organized"`` step of
:func:`gdil.perception.segmentation.segment_depth` (which fits the table plane
and turns the segments into point sets). On the pixel grid, with the table
plane known:

1. **Height map.** Every pixel's base-frame point and its height above the
   table; pixels within ``plane_threshold`` of it, below it, or outside the
   workspace are not objects.
2. **Supports** (:mod:`gdil.perception.supports`): other large horizontal
   planes (a bin's floor, a mount's top, a shelf) are removed the same way.
3. **Boundaries.** A pixel is on a boundary when it is beside a depth jump
   (4-neighbours more than ``jump`` x depth apart: an occluding edge, a gap),
   on a concave crease (:func:`gdil.perception.normals.concavity` below
   ``-concave``: where one object stands against another, or against a wall),
   beside a colour edge (when an RGB image is given: the chromaticity or
   brightness of pixels ``color_step`` apart differ by more than
   ``color_jump``), or without depth.
4. **Regions.** The pixels off the boundaries are labelled by 4-connectivity
   (``scipy.ndimage.label``); then the boundary pixels above the support join
   the nearest region within ``grow_pixels`` whose point is within
   ``grow_distance`` of theirs (edges, the crease's own band).
5. **Small regions** (fewer than ``min_pixels``: a handle seen apart, a patch
   between two creases) join the neighbouring region they share the most
   border with where the depth is continuous, or are dropped; so is, at the
   end, a region seen over less than ``min_area`` (the flying pixels along an
   object's edge). Regions lifted
   off every support (a bottle's neck, a mug's rim) join a neighbour only
   where they are attached along their width (``part_contact``). A region
   seen inside another (a bottle's cap inside its shoulder, a mug's inside in
   its rim) joins it, also where the ring around it is closed only by pixels
   without depth (the stereo shadow), when it lies over the other's footprint;
   a region that took in such a part is not split at a neck.
6. **Fixtures.** A region whose footprint on the table (its extent along its
   principal axis) is longer than ``max_object_size`` is a fixture (a bin's
   walls, a wall, a mount's sides) and never an object.
7. **Cavities and insides** (``fill_inside``). A low region ringed by thin wall
   regions over whose footprint it lies (a mug's floor and its inner wall, cut
   apart by the shadows of the rim) joins them; then the unlabelled pixels a
   region rings (a mug's floor level with the table, seen through its rim) join
   it. A region shaped like a wall but no longer than an object that hugs an
   object's footprint (``face_hug``: an object's side seen apart from its top)
   joins that object before the fixtures are told (step 6).
8. **Partial.** A region that touches the image border (``border`` pixels),
   the excluded pixels (the robot) or the workspace's edge is flagged partial:
   part of it is not seen.

Everything is numpy and ``scipy.ndimage`` on the bounding box of the pixels
above the support.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from .._validation import check_config
from . import _kernels
from .camera import Intrinsics, _rays
from .normals import concavity, depth_jumps, surface_normals
from .supports import SupportPlane, remove_supports


@dataclass(frozen=True)
class OrganizedConfig:
    """Parameters of the image-space segmentation (:func:`segment_surfaces`).

    Attributes:
        jump: depth jump between 4-neighbours, as a fraction of the depth
            (0.012: 7 mm at 0.6 m).
        window: box (pixels) the depth is smoothed over for the normals.
        step: half-baseline (pixels) of the normals' and the convexity's differences.
        concave: convexity below ``-concave`` is a crease (0.25: about 15 deg).
        color_jump: colour difference that is an edge (chromaticity and
            brightness, 0-1); None ignores the colour image.
        color_step: pixel distance of the colour comparison.
        grow_pixels, grow_distance: how far (pixels, m) boundary pixels join a region.
        min_pixels: smallest region kept on its own (pixels).
        min_area: smallest region kept on its own, as the area (m^2) its pixels
            cover facing the camera (Σ (z/fx)(z/fy)): a pixel count alone means
            less at a higher resolution (4 cm^2: 300 pixels of the 640 x 480
            wrist camera at 0.5 m, 400 of a D435 at 1280 x 720 and 0.6 m; the
            strips of flying pixels and edge shadows of a real frame cover 1-3 cm^2).
        max_object_size: longest footprint of an object (m); longer regions are fixtures.
        support_area: a horizontal plane larger than this (m^2) ...
        support_size: ... or longer than this (m) is a support, not an object's top.
        support_tilt: largest tilt (rad) of a support's normal from the base's z.
        border: pixels from the image border that make a region partial.
        stand_height: a region whose lowest pixel is higher than this above the
            table and every support does not stand on anything (a part of a
            neighbour seen apart from it: a handle, a bottle's neck).
        wall_thickness: a region whose footprint is thinner than this (m) and
            longer than 2 cm is a wall seen face on: a fixture.
        part_contact: a region lifted off every support (see ``stand_height``)
            joins a neighbour only where their continuous-depth contacts number at
            least ``part_contact`` x the square root of its pixels: a part seen
            apart is attached along its width (a handle, a rim), an object leaning
            on or touching another meets it along a short line.
        fill_inside: join a cavity's floor to its walls and fill what a region
            rings (module doc, step 7); False leaves them apart. On the 200
            clutter scenes: 89.8 -> 91.4 % segmented individually (mugs and bowls).
        face_hug: a wall-shaped region (:func:`_is_fixture`) no longer than an
            object, 90 % of whose points lie within this distance (m) of a
            neighbouring object's footprint hull and no higher than it, is that
            object's side and joins it; None calls every such region a fixture.
        neck, min_core: a region that narrows to fewer than ``2 neck + 1``
            pixels between two parts of at least ``min_core`` pixels is split
            there (objects touching at a corner); 0 turns it off.
    """

    jump: float = 0.012
    window: int = 5
    step: int = 2
    concave: float = 0.25
    color_jump: float | None = 0.12
    color_step: int = 1
    grow_pixels: int = 4
    grow_distance: float = 0.015
    min_pixels: int = 80
    min_area: float = 4e-4
    max_object_size: float = 0.25
    support_area: float = 0.04
    support_size: float = 0.25
    support_tilt: float = 0.2
    border: int = 2
    stand_height: float = 0.025
    neck: int = 3
    min_core: int = 150
    wall_thickness: float = 0.012
    part_contact: float = 1.2
    fill_inside: bool = True
    face_hug: float | None = 0.02

    def __post_init__(self) -> None:
        check_config(
            self,
            positive=(
                "jump",
                "concave",
                "grow_distance",
                "max_object_size",
                "support_area",
                "support_size",
                "support_tilt",
                "color_jump",
                "min_area",
                "stand_height",
                "wall_thickness",
                "part_contact",
                "face_hug",
            ),
            ints={
                "neck": 0,
                "min_core": 1,
                "window": 1,
                "step": 1,
                "color_step": 1,
                "min_pixels": 1,
                "grow_pixels": 0,
                "border": 0,
            },
            optional=("color_jump", "face_hug"),
            choices={"fill_inside": (True, False)},
        )


@dataclass
class SurfaceSegments:
    """What :func:`segment_surfaces` found.

    Attributes:
        labels: (H, W) int32 region per pixel: 0..n-1 objects, -1 nothing,
            -2 a fixture region, -3 a support plane.
        partial: per object region, True when part of it is not seen.
        supports: the support planes found above the table.
        n_fixtures: regions judged fixtures.
    """

    labels: np.ndarray
    partial: list[bool] = field(default_factory=list)
    supports: list[SupportPlane] = field(default_factory=list)
    n_fixtures: int = 0

    def pixels(self) -> list[np.ndarray]:
        """Flat pixel indices (v * W + u) of each object region."""
        flat = self.labels.ravel()
        idx = np.flatnonzero(flat >= 0)
        lab = flat[idx]
        order = np.argsort(lab, kind="stable")  # stable: pixel order within each object
        bounds = np.searchsorted(lab[order], np.arange(int(lab.max(initial=-1)) + 2))
        return [idx[order[bounds[i] : bounds[i + 1]]] for i in range(len(bounds) - 1)]


def _below(c: np.ndarray, threshold: float) -> np.ndarray:
    """Pixels whose convexity, averaged over the defined values of a 3 x 3 box, is below
    ``threshold`` (a crease is a line; speckles of noise are not)."""
    ok = np.isfinite(c)
    num = ndimage.uniform_filter(np.where(ok, c, 0).astype(np.float32), 3, mode="nearest")
    den = ndimage.uniform_filter(ok.astype(np.float32), 3, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        return ok & (num < threshold * den)


def _creases(points: np.ndarray, normals: np.ndarray, step: int, threshold: float) -> np.ndarray:
    """Pixels on a crease: :func:`_below` ``threshold`` the concavity across the rows or
    the columns (:func:`gdil.perception.normals.concavity`)."""
    if _kernels.applies((points, np.float32), (normals, np.float32)) and _kernels.weak(threshold):
        return _kernels._core.creases(points, normals, step, threshold)  # the same, one pass
    cu, cv = concavity(points, normals, step)
    return _below(cu, threshold) | _below(cv, threshold)


def _roi(mask: np.ndarray, margin: int) -> tuple[slice, slice]:
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    r0, r1 = max(rows[0] - margin, 0), min(rows[-1] + margin + 1, mask.shape[0])
    c0, c1 = max(cols[0] - margin, 0), min(cols[-1] + margin + 1, mask.shape[1])
    return slice(r0, r1), slice(c0, c1)


def _crop(K: Intrinsics, rows: slice, cols: slice) -> Intrinsics:
    return Intrinsics(
        K.fx,
        K.fy,
        K.cx - cols.start,
        K.cy - rows.start,
        cols.stop - cols.start,
        rows.stop - rows.start,
    )


def _color_edges(rgb: np.ndarray, threshold: float, step: int) -> np.ndarray:
    """Pixels (H, W) beside a colour edge: chromaticity or brightness of pixels
    ``step`` apart differ by more than ``threshold`` (shading changes brightness
    slowly, so a step of 1-2 pixels sees object borders, not gradients)."""
    if _kernels.ENABLED and rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3:
        return _kernels._core.color_edges(rgb, float(threshold), step)  # the same, in Rust
    c = ndimage.uniform_filter(rgb.astype(np.float64) / 255.0, size=(3, 3, 1), mode="nearest")
    s = c.sum(axis=2, keepdims=True)
    chroma = c[..., :2] / np.maximum(s, 1e-3)
    feat = np.concatenate([chroma * 2.0, s / 3.0], axis=2)  # chromaticity weighs double
    out = np.zeros(rgb.shape[:2], dtype=bool)
    for axis in (0, 1):
        a = feat[:-step] if axis == 0 else feat[:, :-step]
        b = feat[step:] if axis == 0 else feat[:, step:]
        e = np.abs(a - b).max(axis=2) > threshold
        if axis == 0:
            out[:-step] |= e
            out[step:] |= e
        else:
            out[:, :-step] |= e
            out[:, step:] |= e
    return out


def segment_surfaces(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_base_cam: np.ndarray,
    valid: np.ndarray,
    plane: np.ndarray,
    *,
    config: OrganizedConfig,
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]],
    table_height: float,
    plane_threshold: float,
    exclude: np.ndarray | None = None,
    rgb: np.ndarray | None = None,
) -> SurfaceSegments:
    """Segment the objects of ``depth`` (H, W) above the table ``plane`` (module doc).

    Args:
        depth: planar depth (m); ``valid``: (H, W) pixels to use.
        intrinsics, T_base_cam: the camera and its pose in the base frame (4, 4).
        plane: the table plane (a, b, c, d), base frame, normal up.
        config: :class:`OrganizedConfig`.
        workspace: (lower, upper) of the workspace box, x and y in the base
            frame, z relative to ``table_height``.
        plane_threshold: height above the table plane still counted as table (m).
        exclude: (H, W) pixels removed before (the robot's), for the partial flag.
        rgb: optional (H, W, 3) uint8 colour image registered to the depth.
    """
    cfg = config
    H, W = depth.shape
    out = SurfaceSegments(np.full((H, W), -1, dtype=np.int32))
    d = np.where(valid, depth, 0.0).astype(np.float32)
    # 1. base-frame coordinates are z_C times a per-pixel factor plus t (Eq. 27, then ^B T_C)
    rx, ry = (a.reshape(H, W).astype(np.float32) for a in _rays(intrinsics))
    R = T_base_cam[:3, :3].astype(np.float32)
    t = T_base_cam[:3, 3].astype(np.float32)
    xyz = [d * (rx * R[i, 0] + ry * R[i, 1] + R[i, 2]) + t[i] for i in range(3)]
    n = np.asarray(plane[:3], dtype=np.float32)
    height = xyz[0] * n[0] + xyz[1] * n[1] + xyz[2] * n[2] + np.float32(plane[3])
    lo, hi = workspace
    inside = (xyz[0] >= lo[0]) & (xyz[0] <= hi[0]) & (xyz[1] >= lo[1]) & (xyz[1] <= hi[1])
    above = valid & inside & (xyz[2] <= table_height + hi[2]) & (height > plane_threshold)
    if not above.any():
        return out
    margin = cfg.window + 2 * cfg.step + cfg.grow_pixels + 2
    rows, cols = _roi(above, margin)
    K = _crop(intrinsics, rows, cols)
    dr, vr, ar = d[rows, cols], valid[rows, cols], above[rows, cols]
    pb = np.stack([c[rows, cols] for c in xyz])  # (3, h, w) base frame
    # normals and convexity on the region of interest (optical frame); a jump cuts the
    # grid at its farther pixel, so a rim or a thin part in front stays whole
    far, _ = depth_jumps(dr, vr, cfg.jump)
    n_c, p_s = surface_normals(dr, K, vr, window=cfg.window, step=cfg.step)
    # 2. supports: large horizontal planes above the table (smoothed heights)
    up = n_c[0] * R[2, 0] + n_c[1] * R[2, 1] + n_c[2] * R[2, 2]
    z_s = p_s[0] * R[2, 0] + p_s[1] * R[2, 1] + p_s[2] * R[2, 2] + t[2]
    supports, support_px = remove_supports(z_s, pb[2], pb[:2], dr, up, ar, K, cfg)
    out.supports = supports
    ar = ar & ~support_px
    lift = height[rows, cols]
    for sp in supports:
        lift = np.minimum(lift, _lift(z_s, pb, sp))
    # 3. boundaries: the far side of depth jumps, creases
    crease = _creases(p_s, n_c, cfg.step, -cfg.concave)
    boundary = far | crease | ~ar
    # 4.-5. regions, their boundary bands, small, lifted and enclosed parts merged
    blind = ar | ~vr  # unlabelled pixels here hide what is there: no depth, a boundary
    area = (dr / np.float32(K.fx)) * (dr / np.float32(K.fy))  # m^2 each pixel covers
    regions = _regions(boundary, ar, dr, lift, cfg, xy=pb[:2], blind=blind, area=area)
    # 6. fixtures by size; then colour edges split what is left (fixtures' faces differ
    # in shading, objects standing together in colour)
    told = _faces_to_objects(regions, pb, cfg) if cfg.face_hug is not None else {}
    fixture = np.zeros(regions.shape, dtype=bool)
    for rid, sl in enumerate(_kernels.find_objects(regions), start=1):
        if sl is None:
            continue
        m = regions[sl] == rid
        is_fixture = told.get(rid)
        if is_fixture is None:
            is_fixture = _is_fixture(pb[0][sl][m], pb[1][sl][m], cfg)
        if is_fixture:
            fixture[sl] |= m
            out.n_fixtures += 1
        elif _on_support(pb[2][sl][m], supports):
            support_px[sl] |= m  # a piece of a support (a bin's floor between objects)
    regions[support_px] = 0
    if rgb is not None and cfg.color_jump is not None:
        edges = _color_edges(np.asarray(rgb)[rows, cols], cfg.color_jump, cfg.color_step)
        objects = (regions > 0) & ~fixture
        boundary |= edges | ~objects
        regions = _regions(
            boundary, ar & ~fixture, dr, lift, cfg, regions * objects, pb[:2], blind, area
        )
    else:
        regions[fixture] = 0
    if cfg.fill_inside:
        _join_cavities(regions, blind & ~fixture & (regions == 0), pb, cfg)
        _fill_inside(regions, blind & ~fixture, fixture)
    # 7. partial flags, per region
    outside = (valid & ~inside & (height > plane_threshold))[rows, cols]
    unseen = _unseen((H, W), cfg.border, exclude)[rows, cols] | outside
    unseen = _grow_square(unseen, 2)
    n_max = int(regions.max(initial=0))
    index = np.full(n_max + 1, -1, dtype=np.int32)
    partial, first = [], []
    k = 0
    for rid, sl in enumerate(_kernels.find_objects(regions), start=1):
        if sl is None:
            continue
        m = regions[sl] == rid
        index[rid] = k
        partial.append(bool(unseen[sl][m].any()))
        first.append(sl[0].start * W + sl[1].start)
        k += 1
    lab = index[regions]
    lab[regions == 0] = -1
    lab[fixture & (lab < 0)] = -2
    lab[support_px & (lab < 0)] = -3
    # objects largest first (ties by position), as the Euclidean clusters
    sizes = np.bincount(lab[lab >= 0], minlength=k)
    order = sorted(range(k), key=lambda i: (-sizes[i], first[i]))
    remap = np.arange(-3, k, dtype=np.int32)
    remap[3 + np.array(order, dtype=np.int64)] = np.arange(k, dtype=np.int32)
    out.labels[rows, cols] = remap[lab + 3]
    out.partial = [partial[i] for i in order]
    return out


def _regions(
    boundary, allowed, depth, lift, cfg, within=None, xy=None, blind=None, area=None
) -> np.ndarray:
    """Label the pixels off ``boundary`` (4-connectivity), grow the labels into the
    ``allowed`` boundary band, then merge the parts (:func:`_merge_parts`). With
    ``within`` (a previous labelling), labels never cross its regions."""
    regions, n = ndimage.label(~boundary)
    if n == 0:
        return regions
    if within is not None:
        regions[within == 0] = 0
    sizes = np.bincount(regions.ravel(), minlength=n + 1)
    regions[sizes[regions] < 5] = 0  # specks of noise are not seeds
    _grow(regions, allowed, depth, cfg.grow_pixels, cfg.jump, within)
    regions[~allowed] = 0
    holders: set[int] = set()
    regions = _merge_parts(regions, depth, lift, cfg, within, xy, blind, holders, area)
    if cfg.neck > 0:  # not a region holding a part seen inside it (a cap on its shoulder)
        regions = _split_necks(regions, cfg.neck, cfg.min_core, skip=holders)
    return regions


def _faces_to_objects(regions: np.ndarray, pb: np.ndarray, cfg: OrganizedConfig) -> dict:
    """A region shaped like a wall (thin footprint, :func:`_is_fixture`) but no longer
    than an object, whose footprint hugs a neighbouring object's (``face_hug`` of its
    points within ``face_hug`` m of that object's hull in the table plane) and which
    rises no higher than it, is that object's side seen apart from its top (a mug's
    outer wall below the rim's edge) and joins it (in place). A bin's or a mount's
    wall is longer than the objects beside it and does not hug one. ``pb``: (3, H, W)
    base-frame points. Returns ``{region: is a fixture}`` of the regions it left as
    they were, for the fixture step not to tell them again."""
    slices = _kernels.find_objects(regions)
    seen: dict[int, tuple] = {}

    def info(rid):  # (fixture, x, y, z) of a region, told once
        if rid not in seen:
            m = regions[slices[rid - 1]] == rid
            x, y, z = (c[slices[rid - 1]][m] for c in pb)
            seen[rid] = _is_fixture(x, y, cfg), x, y, z
        return seen[rid]

    h, w = regions.shape
    for rid, sl in enumerate(slices, start=1):
        if sl is None:
            continue
        fixture, x, y, z = info(rid)
        if not fixture or x.size < 3 or _extent(x, y) > cfg.max_object_size:
            continue
        r0, r1 = max(sl[0].start - 3, 0), min(sl[0].stop + 3, h)
        c0, c1 = max(sl[1].start - 3, 0), min(sl[1].stop + 3, w)
        win = regions[r0:r1, c0:c1]
        near = ndimage.binary_dilation(win == rid, iterations=3)
        cand, cnt = np.unique(win[near & (win > 0) & (win != rid)], return_counts=True)
        top = float(np.percentile(z, 95))
        for o in cand[np.argsort(-cnt, kind="stable")]:
            o_fixture, ox, oy, oz = info(int(o))
            if o_fixture or ox.size < 3 or top > float(np.percentile(oz, 95)) + 0.01:
                continue
            hull = _hull(ox, oy)
            if hull is None:
                continue
            d = (hull[:, :2] @ np.vstack([x, y]).astype(np.float64) + hull[:, 2:]).max(axis=0)
            if np.mean(d <= cfg.face_hug) >= 0.9:
                regions[sl][regions[sl] == rid] = o
                so = slices[o - 1]  # it grew: its box takes in the face's, tell it again
                slices[o - 1] = tuple(
                    slice(min(a.start, b.start), max(a.stop, b.stop))
                    for a, b in zip(so, sl, strict=True)
                )
                seen.pop(rid)
                seen.pop(int(o))
                break
    return {rid: v[0] for rid, v in seen.items()}


def _join_cavities(regions: np.ndarray, closers: np.ndarray, pb: np.ndarray, cfg) -> None:
    """A region ringed by other regions (with ``closers``: unlabelled pixels without
    depth or on a boundary), lower than the ring's top by ``stand_height`` or more,
    where the ring's regions and it are no longer together than an object, is a
    cavity's floor: a mug's or a bowl's inside seen from above, its walls cut apart
    by the shadows of its rim, when the ring's regions are thin arcs (each fills at
    most half its box) and the floor lies over their footprint. They join into one
    region (in place). Objects standing around a lower one are longer together than
    one object, their tops fill their boxes, and the lower one stands beside them."""
    h, w = regions.shape
    reach = 40  # pixels around a region where its ring is looked for
    for rid, sl in enumerate(_kernels.find_objects(regions), start=1):
        if sl is None:
            continue
        r0, r1 = max(sl[0].start - reach, 0), min(sl[0].stop + reach, h)
        c0, c1 = max(sl[1].start - reach, 0), min(sl[1].stop + reach, w)
        win = regions[r0:r1, c0:c1]
        mine = win == rid
        if not mine.any():
            continue  # joined into another already
        holes, n = ndimage.label(_holes(((win > 0) & ~mine) | closers[r0:r1, c0:c1]))
        if n == 0:
            continue
        inside = np.bincount(holes[mine], minlength=n + 1)
        k = int(np.argmax(inside[1:])) + 1
        if inside[k] < 0.9 * mine.sum():
            continue
        cavity = holes == k
        rim = ndimage.binary_dilation(cavity, iterations=6) & ~cavity  # across a shadow
        ring_ids = np.unique(win[rim & (win > 0) & ~mine])
        if ring_ids.size == 0:
            continue
        walls = np.isin(win, ring_ids)
        z = pb[2][r0:r1, c0:c1]
        if np.percentile(z[mine], 95) > np.percentile(z[walls], 95) - cfg.stand_height:
            continue
        every = walls | mine
        x, y = pb[0][r0:r1, c0:c1], pb[1][r0:r1, c0:c1]
        if _extent(x[every], y[every]) > cfg.max_object_size:
            continue
        # walls, not objects' tops: each a thin arc, filling little of its box
        arcs = (win == r for r in ring_ids)
        if any(_fill(x[a], y[a]) > 0.5 for a in arcs if a.sum() >= 3):
            continue
        # the floor lies over the walls' footprint (an object beside taller ones does not)
        hull = _hull(x[walls], y[walls])
        if hull is None or not _over(hull, x[mine], y[mine]):
            continue
        win[every] = rid


def _fill_inside(regions: np.ndarray, closers: np.ndarray, fixture: np.ndarray) -> None:
    """Unlabelled pixels ringed by one region join it (in place): a mug's inside,
    whose floor is level with the table (it went with the table's pixels), seen
    through its rim. The ring may be closed by ``closers`` (unlabelled pixels
    without depth or on a boundary: the rim's shadow); a hole holding another
    region or a ``fixture``'s pixels is not filled."""
    for rid, sl in enumerate(_kernels.find_objects(regions), start=1):
        if sl is None:
            continue
        win = regions[sl]
        free = win == 0
        holes, n = ndimage.label(_holes((win == rid) | (closers[sl] & free)))
        if n == 0:
            continue
        # a hole with another region's or a fixture's pixels is not this region's inside
        taken = np.bincount(holes[~free | fixture[sl]], minlength=n + 1) > 0
        taken[0] = True
        fill = ~taken[holes] & free
        win[fill] = rid


def _split_necks(regions: np.ndarray, neck: int, min_core: int, skip=()) -> np.ndarray:
    """Split a region where it narrows to fewer than ``2 neck + 1`` pixels between two
    cores of at least ``min_core`` pixels (and 15 % of the region) each: two objects
    touching at a corner or a round side. Erode by ``neck`` pixels, label the cores,
    give every pixel to its nearest core."""
    out = regions.copy()
    nxt = int(regions.max(initial=0)) + 1
    for rid, sl in enumerate(_kernels.find_objects(regions), start=1):
        if sl is None or rid in skip:
            continue
        m = regions[sl] == rid
        size = int(m.sum())
        if size < 2 * min_core:
            continue
        cores, n = ndimage.label(ndimage.binary_erosion(m, iterations=neck))
        if n < 2:
            continue
        csize = np.bincount(cores.ravel(), minlength=n + 1)
        big = np.flatnonzero((csize >= max(min_core, 0.15 * size)) & (np.arange(n + 1) > 0))
        if len(big) < 2:
            continue
        keep = np.isin(cores, big)
        _, (iy, ix) = ndimage.distance_transform_edt(~keep, return_indices=True)
        owner = cores[iy, ix]
        win = out[sl]
        for j, c in enumerate(big):
            if j == 0:
                continue  # the first core keeps the region's id
            win[m & (owner == c)] = nxt
            nxt += 1
    return out


def _grow(
    regions: np.ndarray,
    allowed: np.ndarray,
    depth: np.ndarray,
    steps: int,
    jump: float,
    within: np.ndarray | None = None,
) -> None:
    """Unlabelled ``allowed`` pixels take the region of a 4-neighbour whose depth is
    within ``jump`` x depth of theirs (and, with ``within``, in the same region of
    that labelling), ``steps`` times over (in place)."""
    h, w = regions.shape
    flat, dflat = regions.ravel(), depth.ravel()
    wflat = None if within is None else within.ravel()
    todo = np.flatnonzero(allowed.ravel() & (flat == 0))
    for _ in range(steps):
        if todo.size == 0:
            return
        got = np.zeros(todo.size, dtype=flat.dtype)
        col = todo % w
        for off, ok in ((1, col < w - 1), (-1, col > 0), (w, todo < (h - 1) * w), (-w, todo >= w)):
            nb = np.where(ok & (got == 0), todo + off, todo)
            lab = flat[nb]
            take = (lab > 0) & (got == 0)
            take &= np.abs(dflat[nb] - dflat[todo]) <= jump * dflat[todo]
            if wflat is not None:
                take &= wflat[nb] == wflat[todo]
            got[take] = lab[take]
        hit = got > 0
        if not hit.any():
            return
        flat[todo[hit]] = got[hit]
        todo = todo[~hit]


def _grow_square(mask: np.ndarray, r: int) -> np.ndarray:
    """``mask`` (H, W) dilated by a (2 r + 1) square, by shifts along each axis (what
    ``ndimage.maximum_filter(mask, size=2 r + 1)`` gives, several times faster)."""
    out = mask.copy()
    for axis in (0, 1):
        src = out.copy()
        for k in range(1, r + 1):
            if axis == 0:
                out[k:] |= src[:-k]
                out[:-k] |= src[k:]
            else:
                out[:, k:] |= src[:, :-k]
                out[:, :-k] |= src[:, k:]
    return out


def _unseen(shape, border: int, exclude) -> np.ndarray:
    """The image border (``border`` pixels, at least 1) and the excluded pixels."""
    out = np.zeros(shape, dtype=bool)
    b = max(int(border), 1)
    out[:b], out[-b:], out[:, :b], out[:, -b:] = True, True, True, True
    if exclude is not None:
        out |= np.asarray(exclude, dtype=bool)
    return out


def partial_flags(labels: np.ndarray, exclude: np.ndarray | None, border: int) -> list[bool]:
    """Per object of a label image (H, W) (0..n-1, -1 none), whether it comes within 2
    pixels of the image border (``border`` pixels) or of the ``exclude`` mask."""
    near = _grow_square(_unseen(labels.shape, border, exclude), 2)
    n = int(labels.max(initial=-1)) + 1
    hit = np.bincount(labels[near & (labels >= 0)], minlength=n)
    return [bool(h) for h in hit[:n]]


def _on_support(z: np.ndarray, supports: list[SupportPlane]) -> bool:
    """A flat piece (heights within 6 mm, 5-95 percentiles) lying on a support plane
    (median within 5 mm of its height): the floor of a bin seen between its objects.
    An object's region reaches up from its support by its height."""
    if not supports or z.size < 10:
        return False
    lo, mid, hi = np.percentile(z, [5, 50, 95])
    return hi - lo < 0.006 and any(abs(mid - s.height) < 0.005 for s in supports)


def _is_fixture(x: np.ndarray, y: np.ndarray, cfg: OrganizedConfig) -> bool:
    """A footprint (points x, y) longer than ``max_object_size``; a wall seen face on,
    a footprint thinner than ``wall_thickness`` but longer than 2 cm (no object is
    that thin; a bin's or a shelf's wall, a mount's side are); or walls meeting at a
    corner, longer than 10 cm but filling less than a fifth of their bounding box."""
    length, width = _extent(x, y, both=True)
    if length > cfg.max_object_size or (width < cfg.wall_thickness and length > 0.02):
        return True
    # walls meeting at a corner (a bin's, seen over the objects in it): thin strips
    # filling little of their bounding box, where an object's footprint is solid
    return length > 0.1 and _fill(x, y) < 0.2


def _fill(x: np.ndarray, y: np.ndarray, cell: float = 0.005) -> float:
    """Share of the bounding box (in its principal axes) of a footprint that the
    footprint covers, on a grid of ``cell`` (m)."""
    xy = np.c_[x - x.mean(), y - y.mean()].astype(np.float64)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    q = np.floor((xy @ vecs) / cell).astype(np.int64)
    q -= q.min(axis=0)
    dims = q.max(axis=0) + 1
    cells = np.unique(q[:, 0] * dims[1] + q[:, 1]).size
    return cells / float(dims[0] * dims[1])


def _extent(x: np.ndarray, y: np.ndarray, both: bool = False):
    """Length (m) of a footprint (points x, y) along its principal axis (the 0.5 and
    99.5 percentiles, so a few flying pixels do not make a fixture); with ``both``
    (length, width), the width across it between the 5 and 95 percentiles."""
    if x.size < 3:
        return (0.0, 0.0) if both else 0.0
    if x.size > 4000:  # the percentiles of a subsample are as good and cheaper
        step = x.size // 2000
        x, y = x[::step], y[::step]
    xy = np.c_[x - x.mean(), y - y.mean()].astype(np.float64)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    lo, hi = np.percentile(xy @ vecs[:, -1], [0.5, 99.5])
    if not both:
        return float(hi - lo)
    wlo, whi = np.percentile(xy @ vecs[:, 0], [5, 95])
    return float(hi - lo), float(whi - wlo)


def _lift(z: np.ndarray, pb: np.ndarray, support: SupportPlane) -> np.ndarray:
    """Height (H, W) above ``support`` inside its footprint box, +inf elsewhere."""
    lo, hi = support.lower, support.upper
    with np.errstate(invalid="ignore"):
        inside = (pb[0] >= lo[0]) & (pb[0] <= hi[0]) & (pb[1] >= lo[1]) & (pb[1] <= hi[1])
        inside &= z >= support.height - 0.005
    return np.where(inside, z - support.height, np.inf)


def _pair_counts(a: np.ndarray, b: np.ndarray, n1: int, weights: np.ndarray | None = None):
    """Distinct pairs (a, b) of labels < n1 and how often each occurs (sorted by a, then
    b); with ``weights`` (integer), their sum over each pair's occurrences."""
    if _kernels.ENABLED:  # the same, by sorting the keys (no n1 x n1 table): gdil._core
        a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
        w = None if weights is None else np.asarray(weights, dtype=np.int64)
        return _kernels._core.pair_counts(a, b, n1, w)
    key = a.astype(np.int64) * n1 + b
    if n1 * n1 <= 4_000_000:
        cnt = np.bincount(key, weights=weights, minlength=n1 * n1)
        uk = np.flatnonzero(cnt)
        return uk // n1, uk % n1, cnt[uk].astype(np.int64)
    uk, inv, c = np.unique(key, return_inverse=True, return_counts=True)
    if weights is not None:
        c = np.bincount(inv.ravel(), weights=weights, minlength=uk.size).astype(np.int64)
    return uk // n1, uk % n1, c


def _contacts(regions: np.ndarray, depth: np.ndarray, jump: float):
    """Region pairs (a, b, count) of 4-neighbour pixels with continuous depth, both ways."""
    if _kernels.applies((regions, np.int32), (depth, np.float32)) and _kernels.weak(jump):
        return _kernels._core.region_contacts(regions, depth, jump)  # the same, in one pass
    n1 = int(regions.max(initial=0)) + 1
    ka, kb = [], []
    for a, b, da, db in (
        (regions[:, :-1], regions[:, 1:], depth[:, :-1], depth[:, 1:]),
        (regions[:-1], regions[1:], depth[:-1], depth[1:]),
    ):
        m = (a != b) & (a > 0) & (b > 0)
        m &= np.abs(da - db) <= jump * np.minimum(da, db)
        ka += [a[m], b[m]]
        kb += [b[m], a[m]]
    return _pair_counts(np.concatenate(ka), np.concatenate(kb), n1)


def _merge_parts(
    regions: np.ndarray,
    depth: np.ndarray,
    lift: np.ndarray,
    cfg,
    within: np.ndarray | None = None,
    xy: np.ndarray | None = None,
    blind: np.ndarray | None = None,
    holders: set[int] | None = None,
    area: np.ndarray | None = None,
) -> np.ndarray:
    """Merge the parts of objects seen apart into their object, four rounds over:

    - a region smaller than ``min_pixels`` joins the neighbour it shares the most
      continuous-depth contacts with (at least 3; the larger on ties); so does a
      region lifted off every support (its lowest pixel more than ``stand_height``
      above it: a handle, a bottle's neck), when those contacts number at least
      ``part_contact`` x the square root of its size (attached along its width,
      not touching along a short line as a neighbouring object does);
    - a region enclosed by one other (most of the ring 2 pixels around it lies in
      that region), or lying in a hole of another's image mask (a mug's or a
      bowl's inside, seen across a jump from the rim), joins it.

    With ``within`` (a previous labelling) merges stay inside its regions. Small
    regions left alone at the end are dropped, and so, with ``area`` (the m^2 each
    pixel covers), are regions covering less than ``min_area``.
    """
    inner = np.zeros(regions.shape, dtype=bool)  # pixels of parts found inside another
    # a region keeps its pixels (and its masks, shape and hull) until it grows: merges
    # only join regions, so (id, size) names the same pixels in every round
    cache: dict = {}
    n = int(regions.max(initial=0))
    if n == 0:
        return regions
    sizes = np.bincount(regions.ravel(), minlength=n + 1)
    with np.errstate(invalid="ignore"):
        stands = np.bincount(regions[lift <= cfg.stand_height], minlength=n + 1) > 0
    for round_ in range(4):
        small = (sizes < cfg.min_pixels) & (sizes > 0)
        lifted = ~stands & (sizes > 0) & ~small
        small[0] = lifted[0] = False
        if round_ == 0:
            src, dst, cnt = _contacts(regions, depth, cfg.jump)
        # a part seen apart is attached along its width; an object touching it, along a
        # short line
        keep = (small[src] & (cnt >= 3)) | (
            lifted[src] & (cnt >= cfg.part_contact * np.sqrt(sizes[src]))
        )
        parent = np.arange(n + 1, dtype=np.int32)  # int32 labels: half the memory
        if keep.any():
            s_, d_, c_ = src[keep], dst[keep], cnt[keep]
            order = np.lexsort((-sizes[d_], -c_, s_))
            s_, d_ = s_[order], d_[order]
            firsts = np.r_[True, s_[1:] != s_[:-1]]
            parent[s_[firsts]] = d_[firsts]
        enclosed, seen_only = [], []
        slices = _kernels.find_objects(regions)
        for i, j, seen in _enclosed(regions, sizes, blind):
            # enclosed where seen only: a part over its object's footprint (a cap over
            # the shoulder), not an object beside a taller one, in its shadow
            if not seen:
                enclosed.append((i, j))
            elif xy is not None and _over_region(regions, i, j, xy, cfg, slices, sizes, cache):
                seen_only.append((i, j))
        if xy is not None:
            enclosed += _inside(regions, sizes, xy, cfg, blind, cache, slices)
        for i, j in enclosed + seen_only:
            if parent[i] == i:
                parent[i] = j
        if holders is not None and seen_only:
            inner |= np.isin(regions, [i for i, _ in seen_only])
        if within is not None:  # never across the previous labelling's regions
            home = np.zeros(n + 1, dtype=np.int64)
            home[regions.ravel()] = within.ravel()
            across = home[parent] != home
            parent[across] = np.flatnonzero(across)
        for i in np.flatnonzero(parent[parent] == np.arange(n + 1)):
            j = parent[i]  # two regions pointing at each other: the larger one stays
            if j != i and (sizes[i], i) > (sizes[j], j):
                parent[i] = i
        for _ in range(8):
            parent = parent[parent]
        changed = bool((parent != np.arange(n + 1)).any())
        if not changed:
            break
        regions = parent[regions]
        # the merged regions' contacts are the sums of their parts' (same pixels, depths)
        s2, d2 = parent[src], parent[dst]
        apart = s2 != d2
        src, dst, cnt = _pair_counts(s2[apart], d2[apart], n + 1, cnt[apart])
        # and their sizes and whether they stand on something, their parts'
        present = np.flatnonzero(sizes)
        to = parent[present]
        n = int(to.max(initial=0))
        stands = np.bincount(to, weights=stands[present], minlength=n + 1) > 0
        sizes = np.bincount(to, weights=sizes[present], minlength=n + 1).astype(np.int64)
    drop = sizes[regions] < cfg.min_pixels
    if area is not None:  # merges only join regions: sum each final region's pixels
        covered = np.bincount(regions.ravel(), weights=area.ravel(), minlength=n + 1)
        drop |= covered[regions] < cfg.min_area
    regions[drop] = 0
    if holders is not None:
        holders.update(int(r) for r in np.unique(regions[inner]) if r > 0)
    return regions


def _inside(regions, sizes, xy, cfg, blind, cache: dict, slices):
    """(region, encloser) pairs: a region lies in a hole of another region's image mask
    (a mug's or a bowl's inner bottom inside its rim), or in a hole closed by pixels
    ``blind`` and unlabelled (no depth: the stereo shadow beside a bottle's cap; a
    jump's band) when its points lie over the encloser's footprint (a cap over its
    shoulder; an object beside a tall one in its shadow lies beside it). Fixtures
    (:func:`_is_fixture`; ``xy``: (2, H, W) base-frame x, y) enclose nothing: the
    objects in a bin stay out of its walls. ``cache``: what :func:`_merge_parts`'s
    rounds share (a region's masks and shape while it keeps its size); ``slices``: the
    regions' boxes."""
    out = []
    for rid, sl in enumerate(slices, start=1):
        if sl is None or sizes[rid] < 200:
            continue
        key = ("holes", rid, int(sizes[rid]))
        if key not in cache:  # a region keeps its pixels until it grows
            own = regions[sl] == rid
            holes = _holes(own)
            closed = holes
            if blind is not None:
                closed = _holes(own | (blind[sl] & (regions[sl] == 0)))
            cache[key] = own, holes, closed, bool(closed.any())
        own, holes, closed, any_closed = cache[key]
        if not any_closed:
            continue
        found = []
        for other in np.unique(regions[sl][closed]):
            if other <= 0 or other == rid or sizes[other] >= sizes[rid]:
                continue
            osl = slices[other - 1]
            if not (
                osl[0].start >= sl[0].start
                and osl[0].stop <= sl[0].stop
                and osl[1].start >= sl[1].start
                and osl[1].stop <= sl[1].stop
            ):
                continue
            inner = regions[osl] == other
            r0, c0 = osl[0].start - sl[0].start, osl[1].start - sl[1].start
            win = (slice(r0, r0 + inner.shape[0]), slice(c0, c0 + inner.shape[1]))
            if holes[win][inner].all():
                found.append(int(other))
            elif closed[win][inner].all():
                hull = _shape(regions, rid, sl, sizes, xy, cfg, cache)[1]
                if hull is not None and _over(hull, xy[0][osl][inner], xy[1][osl][inner]):
                    found.append(int(other))
        if found and not _shape(regions, rid, sl, sizes, xy, cfg, cache)[0]:
            out += [(o, rid) for o in found]
    return out


def _over_region(regions, i: int, j: int, xy, cfg, slices, sizes, cache: dict) -> bool:
    """Whether region ``i``'s points lie over region ``j``'s footprint (:func:`_over`),
    ``j`` not a fixture (a bin's wall holds nothing); ``slices``: the regions' boxes."""
    fixture, hull = _shape(regions, j, slices[j - 1], sizes, xy, cfg, cache)
    if fixture or hull is None:
        return False
    si = slices[i - 1]
    mi = regions[si] == i
    return _over(hull, xy[0][si][mi], xy[1][si][mi])


def _shape(regions, rid: int, sl, sizes, xy, cfg, cache: dict):
    """(fixture, hull) of region ``rid`` (box ``sl``): :func:`_is_fixture` and
    :func:`_hull` of its footprint, computed once while it keeps its size."""
    key = ("shape", rid, int(sizes[rid]))
    if key not in cache:
        m = regions[sl] == rid
        x, y = xy[0][sl][m], xy[1][sl][m]
        fixture = _is_fixture(x, y, cfg)
        cache[key] = fixture, (None if fixture else _hull(x, y))
    return cache[key]


def _holes(mask: np.ndarray) -> np.ndarray:
    """The holes of ``mask`` (H, W): pixels off it whose 4-connected component of such
    pixels does not reach the array's border (``ndimage.binary_fill_holes(mask) &
    ~mask``, by one labelling instead of a dilation to convergence)."""
    comp, n = ndimage.label(~mask)
    if n == 0:
        return np.zeros(mask.shape, dtype=bool)
    outer = np.zeros(n + 1, dtype=bool)
    for edge in (comp[0], comp[-1], comp[:, 0], comp[:, -1]):
        outer[edge] = True
    outer[0] = True
    return ~outer[comp]


def _hull(x: np.ndarray, y: np.ndarray):
    """Half-planes (k, 3) of the convex hull of points (x, y): a x + b y + c <= 0 inside."""
    try:
        return ConvexHull(np.c_[x, y].astype(np.float64)).equations
    except QhullError:  # fewer than 3 points, or all on a line
        return None


def _over(hull: np.ndarray, x: np.ndarray, y: np.ndarray, share: float = 0.9) -> bool:
    """At least ``share`` of the points (x, y) lie 3 mm or more inside the convex ``hull``
    (a face at its edge, a wall an object leans on, does not)."""
    d = (hull[:, :2] @ np.vstack([x, y]).astype(np.float64) + hull[:, 2:]).max(axis=0)
    return bool(np.mean(d <= -0.003) >= share)


def _ring_pairs(regions: np.ndarray, blind, n1: int):
    """(region, other, count) of :func:`_enclosed`'s ring: the labels 2 pixels away from
    each labelled pixel near a border (``n1``: unlabelled and ``blind``)."""
    h, w = regions.shape
    # only the pixels within 2 of a border (a 4-neighbour of another label) matter
    edge = np.zeros(regions.shape, dtype=bool)
    dx = regions[:, 1:] != regions[:, :-1]
    dy = regions[1:] != regions[:-1]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:] |= dy
    edge[:-1] |= dy
    grown = edge.copy()  # binary_dilation by the 4-neighbourhood, by shifts
    grown[:, 1:] |= edge[:, :-1]
    grown[:, :-1] |= edge[:, 1:]
    grown[1:] |= edge[:-1]
    grown[:-1] |= edge[1:]
    edge = grown
    # gathers from the image padded by 2 (-1 outside; unseen pixels get the label n1)
    pad = np.full((h + 4, w + 4), -1, dtype=np.int64)
    pad[2:-2, 2:-2] = regions if blind is None else np.where((regions == 0) & blind, n1, regions)
    flat = pad.ravel()
    ys, xs = np.nonzero(edge & (regions > 0))
    idx = (ys + 2) * (w + 4) + (xs + 2)
    a = flat[idx]
    ka, kb = [], []
    for dy, dx in _RING:
        b = flat[idx + (dy * (w + 4) + dx)]
        m = (a != b) & (b >= 0)
        ka.append(a[m])
        kb.append(b[m])
    return _pair_counts(np.concatenate(ka), np.concatenate(kb), n1 + 1)


#: Offsets (dy, dx) to the pixels 2 away: the ring :func:`_enclosed` looks at.
_RING = [(dy, dx) for dy in (-2, 0, 2) for dx in (-2, 0, 2) if (dy, dx) != (0, 0)]


def _enclosed(regions: np.ndarray, sizes: np.ndarray, blind=None, share: float = 0.7):
    """(region, encloser, seen) triples: at least ``share`` of the pixels 2 away from a
    region's border (unlabelled ones included) lie in one other, larger region; or,
    with ``blind`` ((H, W) pixels where an unlabelled pixel hides what is there: no
    depth, a jump's band), at least ``share`` of those that are seen (``seen``
    True: the cap of a bottle, its shadow on the shoulder around it)."""
    n1 = int(regions.max(initial=0)) + 1
    if _kernels.applies((regions, np.int32)) and (blind is None or blind.dtype == bool):
        src, dst, cnt = _kernels._core.ring_pairs(regions, blind)  # the same, in one pass
    else:
        src, dst, cnt = _ring_pairs(regions, blind, n1)
    total = np.bincount(src, weights=cnt, minlength=n1)
    unseen = np.bincount(src[dst == n1], weights=cnt[dst == n1], minlength=n1)
    out = []
    keep = dst != n1
    src, dst, cnt = src[keep], dst[keep], cnt[keep]
    order = np.lexsort((-cnt, src))
    src, dst, cnt = src[order], dst[order], cnt[order]
    firsts = np.r_[True, src[1:] != src[:-1]] if len(src) else np.zeros(0, bool)
    for r, o, c in zip(src[firsts], dst[firsts], cnt[firsts], strict=True):
        if o == 0 or sizes[o] <= sizes[r]:
            continue
        if c >= share * total[r]:
            out.append((int(r), int(o), False))
        elif c >= share * (total[r] - unseen[r]) and c >= 0.1 * total[r]:
            out.append((int(r), int(o), True))
    return out


__all__ = ["OrganizedConfig", "SurfaceSegments", "partial_flags", "segment_surfaces"]
