"""Object extraction from a depth image without simulator segmentation (spec §2.2).

Pipeline (:func:`segment_depth`, or :func:`observe` which renders first):

1. Back-project every valid depth pixel by Eq. (27) (:func:`gdil.perception.camera.backproject`)
   and transform to the base frame with ^B T_C. Pixels nearer than ``min_depth``
   (0.1 m, a D435's minimum range; it also masks the gripper fingers that the
   wrist camera sees) or missing (0/NaN) are dropped.
   Pixels in ``exclude`` (the robot's own pixels, see :mod:`gdil.perception.self_filter`
   and :func:`gdil.sim.camera.observe`) are dropped too.
2. Crop to the workspace box: its x-y footprint, and a height band relative to
   the table top.
3. Remove the table plane. Default ``plane="horizontal"``: the table top is the
   plane z = ``table_height`` of the base frame; with ``table_height=None``
   (default) its height is estimated from the data (:func:`estimate_table_height`:
   RANSAC on the workspace's points, the dominant plane must be horizontal, its
   height the median of its inliers) and that one estimate is reported
   (:attr:`Segmentation.table_height`) for everything downstream that needs the
   table (the grasp height). Every point within ``plane_threshold`` (5 mm) above
   the plane, or below it, is table. Option ``plane="ransac"``: fit the dominant
   plane by RANSAC (threshold 5 mm, seeded, refined by least squares on its
   inliers), tilted or not, and drop its inliers and everything below it; use it
   when the camera pose is off.
4. Euclidean clustering with tolerance 1 cm and at least 100 points (by default of
   the points projected on the table plane, see
   :attr:`PerceptionConfig.cluster_on_plane`), implemented
   as connected components of the occupied voxel grid (numpy only, no scipy):
   points are binned into cubic cells of ``cluster_tolerance / 2``, cells sharing
   a face, edge or corner (26-connectivity) are joined by union-find with path
   halving. Gaps wider than ``sqrt(3) * cluster_tolerance`` (1.7 cm) never join
   two clusters, gaps narrower than half the tolerance always do, so objects
   separated by 3 cm stay apart while a surface sampled every few mm stays whole.
   Then each cluster is split again at ``split_tolerance`` (3 mm: gaps wider than
   √2 · 3 = 4.2 mm between the projections always separate): objects standing
   4–10 mm apart merge at 1 cm. Pieces smaller than ``min_cluster_points``
   (sparse grazing faces, dropout islands) join the nearest big piece, so nothing
   is lost; and pieces that two neighbouring pixels of the depth image join
   (closer than ``split_link``, 4 mm, on the table plane: one surface sampled
   coarsely far from the camera) are joined again. Across a gap the neighbouring
   pixels jump by at least its width. (Depth images only: the check needs the
   pixel grid.)
5. Each cluster is downsampled on a 2 mm voxel grid (centroid per voxel) and
   capped at 5000 points by a seeded random subset.

``PerceptionConfig(method="organized")`` replaces steps 3-4 of a depth image by
the image-space segmentation of :mod:`gdil.perception.organized`: depth jumps,
concave creases between surfaces, colour edges (with an RGB image), the
height map above the table and the other supports, fixtures (bins' walls,
walls, mounts) removed by size, clusters cut by the image border, the
workspace or the robot flagged partial. It separates touching objects, which
step 4 joins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .._validation import as_float_array, check_config
from ..errors import InvalidInputError, NumericalError
from .camera import Intrinsics, _rays, backproject, to_base
from .organized import OrganizedConfig, partial_flags, segment_surfaces

#: The segmentation methods of :attr:`PerceptionConfig.method`.
METHODS = ("euclidean", "organized")


@dataclass(frozen=True)
class PerceptionConfig:
    """Parameters of the object-extraction pipeline (spec §2.2 defaults).

    Attributes:
        workspace_min, workspace_max: crop box (m): x and y in the base frame,
            z *relative to the table top*; default the 0.9 m x 0.6 m table of
            :mod:`gdil.sim` from 1 cm below its top to 0.35 m above it.
        table_height: z of the table top in the base frame (m); ``None`` (default)
            estimates it from the data (:func:`estimate_table_height`). An
            explicit value wins.
        plane: ``"horizontal"`` (default; ``"known"`` is the same) or ``"ransac"``.
        plane_threshold: distance to the plane counted as table (m).
        ransac_iterations, seed: RANSAC budget and seed.
        cluster_tolerance: Euclidean clustering tolerance (m).
        min_cluster_points: smallest cluster kept (raw points).
        max_cluster_points: largest cluster kept (raw points; bigger = not an object).
        voxel_size: downsampling voxel (m); 0 disables it.
        max_points: cap on points per object after downsampling.
        cluster_on_plane: cluster the points' projections on the table plane
            (default) instead of the raw 3-D points. For objects standing apart on
            the table this only joins what 3-D clustering splits: side faces seen
            at grazing angles are sampled more sparsely than the tolerance and
            came out as separate small clusters (3 of 200 scenes). Set False for
            plain 3-D Euclidean clustering (e.g. stacked objects).
        split_tolerance: the finer tolerance each cluster is split at (m; step 4
            of the module doc); ``None`` keeps the 1 cm clusters (objects closer
            than ~1 cm then merge). Depth images only.
        split_link: neighbouring pixels whose points are closer than this on the
            table plane (m) belong to one object; a split between such pieces is undone.
        min_depth, max_depth: valid depth range (m).
        self_filter: drop the robot's own pixels before segmenting. Used by
            :func:`gdil.sim.camera.observe` (segmentation render); for a real
            camera pass ``exclude=`` to :func:`segment_depth`, e.g. from
            :func:`gdil.perception.self_filter.robot_pixels`.
        horizontal_tolerance: largest tilt (rad) of an estimated table plane from
            the base's x-y plane (``table_height=None``).
        method: how a depth image is split into objects: ``"euclidean"``
            (steps 3-4 of the module doc: clusters of the points above the table
            plane) or ``"organized"`` (image-space segmentation,
            :mod:`gdil.perception.organized`: touching objects apart, every
            support and fixture removed). Point sets (:func:`extract_objects`)
            always use Euclidean clustering.
        organized: the settings of ``method="organized"``
            (:class:`~gdil.perception.organized.OrganizedConfig`).
    """

    workspace_min: tuple[float, float, float] = (0.1, -0.3, -0.01)
    workspace_max: tuple[float, float, float] = (1.0, 0.3, 0.35)
    table_height: float | None = None
    plane: str = "horizontal"
    plane_threshold: float = 0.005
    ransac_iterations: int = 200
    seed: int = 0
    cluster_tolerance: float = 0.01
    min_cluster_points: int = 100
    max_cluster_points: int = 400_000
    voxel_size: float = 0.002
    max_points: int = 5000
    cluster_on_plane: bool = True
    split_tolerance: float | None = 0.003
    split_link: float = 0.004
    min_depth: float = 0.1
    max_depth: float = 3.0
    self_filter: bool = True
    horizontal_tolerance: float = 0.17
    method: str = "euclidean"
    organized: OrganizedConfig = field(default_factory=OrganizedConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.organized, OrganizedConfig):
            raise InvalidInputError(
                f"PerceptionConfig.organized must be an OrganizedConfig, got {self.organized!r}"
            )
        check_config(
            self,
            choices={"plane": ("horizontal", "known", "ransac"), "method": METHODS},
            positive=(
                "plane_threshold",
                "cluster_tolerance",
                "horizontal_tolerance",
                "split_tolerance",
                "split_link",
            ),
            nonneg=("voxel_size",),
            finite=("table_height",),
            ints={"max_points": 1, "min_cluster_points": 1},
            optional=("table_height", "split_tolerance"),
        )


@dataclass
class Segmentation:
    """Result of object extraction.

    Attributes:
        objects: per-object point sets, base frame, each (n_i, 3), downsampled.
        pixels: per object, the flat pixel indices (v * W + u) of its raw points
            (only when segmenting a depth image; empty arrays otherwise).
        raw_counts: raw points per cluster before downsampling.
        plane: table plane as (a, b, c, d) with a x + b y + c z + d = 0, c > 0.
        n_points: valid points considered (valid depth pixels for a depth image).
        table_height: the table top's height in the base frame (m): the given
            ``table_height``, or the estimate (for a tilted RANSAC plane, its
            height under the workspace centre); NaN when nothing was in the workspace.
        partial: per object, True when it touches the image border, the
            excluded pixels (the robot) or the workspace's edge: part of it is
            not seen (depth images only).
        labels: (H, W) int32 object index per pixel, -1 elsewhere; the
            organized method also marks fixtures -2 and supports -3 (depth images only).
        supports: support planes above the table (organized method), each a
            :class:`~gdil.perception.supports.SupportPlane`.
        n_fixtures: regions removed as fixtures (organized method).
        removes_fixtures: made by a method that removes fixtures (``organized``):
            what stands above the table and is no object is a fixture
            (:meth:`Observation.fixture_points`).
    """

    objects: list[np.ndarray]
    pixels: list[np.ndarray] = field(default_factory=list)
    raw_counts: list[int] = field(default_factory=list)
    plane: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0, 0.0]))
    n_points: int = 0
    table_height: float = 0.0
    partial: list[bool] = field(default_factory=list)
    labels: np.ndarray | None = None
    supports: list = field(default_factory=list)
    n_fixtures: int = 0
    removes_fixtures: bool = False

    def __len__(self) -> int:
        return len(self.objects)


def crop(points: np.ndarray, lower, upper) -> np.ndarray:
    """Boolean mask of the points (n, 3) inside the axis-aligned box [lower, upper]."""
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    m = (points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0])
    for i in (1, 2):
        m &= (points[:, i] >= lo[i]) & (points[:, i] <= hi[i])
    return m


def fit_plane_ransac(
    points: np.ndarray,
    threshold: float = 0.005,
    iterations: int = 200,
    seed: int = 0,
    up: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC plane fit; returns (plane (4,), inlier mask (n,)).

    The plane (a, b, c, d) has a unit normal oriented along ``up``. The best
    sample's inliers are refitted by least squares (SVD).
    """
    p = as_float_array("points", points, ndim=2, shape=(None, 3))
    n = len(p)
    if n < 3:
        raise InvalidInputError("fit_plane_ransac: needs at least 3 points")
    rng = np.random.default_rng(seed)
    sub = p if n <= 5000 else p[rng.choice(n, 5000, replace=False)]
    sx, sy, sz = sub[:, 0].copy(), sub[:, 1].copy(), sub[:, 2].copy()
    best, best_count = None, -1
    samples = rng.integers(0, len(sub), size=(int(iterations), 3))
    for i, j, k in samples:
        if i == j or j == k or i == k:
            continue
        a, b, c = sub[i], sub[j], sub[k]
        u, v = b - a, c - a
        nrm = np.array(
            [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
        )
        norm = math.sqrt(nrm @ nrm)
        if norm < 1e-12:
            continue
        nrm /= norm
        off = nrm @ a
        # column arithmetic: BLAS with an inner size of 3 is slow here
        dist = np.abs(sx * nrm[0] + sy * nrm[1] + sz * nrm[2] - off)
        count = int(np.count_nonzero(dist < threshold))
        if count > best_count:
            best, best_count = (nrm, a), count
    if best is None:
        raise InvalidInputError("fit_plane_ransac: the points are degenerate (collinear)")
    nrm, a = best
    inl = np.abs(p[:, 0] * nrm[0] + p[:, 1] * nrm[1] + p[:, 2] * nrm[2] - nrm @ a) < threshold
    q = p[inl]
    if len(q) < 3:  # no inliers left after the refit threshold (overflowed distances)
        raise NumericalError("fit_plane_ransac: no inliers; rescale the points")
    c = q.mean(axis=0)
    qc = q - c
    _, vecs = np.linalg.eigh(qc.T @ qc)  # smallest eigenvector = plane normal
    nrm = vecs[:, 0]
    if nrm @ np.asarray(up) < 0:
        nrm = -nrm
    plane = np.r_[nrm, -nrm @ c]
    if not np.isfinite(plane).all():
        raise NumericalError(
            "fit_plane_ransac: the plane fit over/underflowed (coordinates near ±1e300?); "
            "rescale the points"
        )
    inl = np.abs(p[:, 0] * nrm[0] + p[:, 1] * nrm[1] + p[:, 2] * nrm[2] + plane[3]) < threshold
    return plane, inl


def _voxel_keys(points: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer voxel coordinates (n, 3) (>= 1, padded) and the padded grid dims (3,)."""
    k = np.floor(points / cell).astype(np.int64)
    k -= k.min(axis=0) - 1
    dims = k.max(axis=0) + 2
    return k, dims


def euclidean_clusters(
    points: np.ndarray,
    tolerance: float = 0.01,
    min_points: int = 100,
    max_points: int | None = None,
) -> list[np.ndarray]:
    """Cluster points (n, 3) by voxel-grid connected components (see module doc).

    Returns:
        A list of index arrays into ``points``, one per cluster with
        ``min_points`` <= size (<= ``max_points``), largest first (ties by lowest index).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInputError(f"points must have shape (n, 3), got {p.shape}")
    if len(p) == 0:
        return []
    cell = tolerance / 2.0
    k, dims = _voxel_keys(p, cell)
    lin = (k[:, 0] * dims[1] + k[:, 1]) * dims[2] + k[:, 2]
    vox, inv = np.unique(lin, return_inverse=True)
    nv = len(vox)
    a_list, b_list = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                if (dx, dy, dz) <= (0, 0, 0):
                    continue  # each unordered neighbour pair once (13 offsets)
                off = (dx * dims[1] + dy) * dims[2] + dz
                tgt = vox + off
                pos = np.searchsorted(vox, tgt)
                pos[pos >= nv] = nv - 1
                hit = vox[pos] == tgt
                a_list.append(np.flatnonzero(hit))
                b_list.append(pos[hit])
    a = np.concatenate(a_list)
    b = np.concatenate(b_list)
    parent = np.arange(nv)
    while a.size:
        ra, rb = parent[a], parent[b]
        lo, hi = np.minimum(ra, rb), np.maximum(ra, rb)
        diff = lo != hi
        if not diff.any():
            break
        np.minimum.at(parent, hi[diff], lo[diff])
        while True:  # pointer jumping to the roots
            nxt = parent[parent]
            if np.array_equal(nxt, parent):
                break
            parent = nxt
        a, b = a[diff], b[diff]
    labels = parent[inv]
    uniq, counts = np.unique(labels, return_counts=True)
    keep = counts >= min_points
    if max_points is not None:
        keep &= counts <= max_points
    order = np.argsort(-counts[keep], kind="stable")
    out = []
    for lab in uniq[keep][order]:
        out.append(np.flatnonzero(labels == lab))
    return out


def voxel_downsample(
    points: np.ndarray, voxel: float = 0.002, max_points: int = 5000, seed: int = 0
) -> np.ndarray:
    """Centroid per ``voxel`` cell, then a seeded random subset of at most ``max_points``."""
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return p.reshape(0, 3)
    if voxel > 0:
        k, dims = _voxel_keys(p, voxel)
        lin = (k[:, 0] * dims[1] + k[:, 1]) * dims[2] + k[:, 2]
        _, inv, counts = np.unique(lin, return_inverse=True, return_counts=True)
        sums = np.zeros((len(counts), 3))
        np.add.at(sums, inv, p)
        p = sums / counts[:, None]
    if len(p) > max_points:
        rng = np.random.default_rng(seed)
        p = p[np.sort(rng.choice(len(p), max_points, replace=False))]
    return p


def estimate_table_height(
    points: np.ndarray, config: PerceptionConfig | None = None
) -> tuple[float, np.ndarray]:
    """Height (m) of the horizontal support plane under base-frame points (n, 3).

    RANSAC (:func:`fit_plane_ransac`, ``plane_threshold``, seeded) finds the
    dominant plane; it must be horizontal within ``horizontal_tolerance`` (the
    base stands upright on or beside the table), and its height is the median z
    of its inliers. Returns ``(height, inlier mask (n,))``.

    Raises:
        NumericalError: too few points, or the dominant plane is not horizontal
            (the camera does not see the table): set ``PerceptionConfig.table_height``.
    """
    cfg = PerceptionConfig() if config is None else config
    p = np.asarray(points, dtype=float)
    _, inl, p = _dominant_plane(p, cfg)
    return float(np.median(p[inl, 2])), inl


def _dominant_plane(p: np.ndarray, cfg: PerceptionConfig):
    """RANSAC's dominant plane of base-frame points (n, 3), which must be horizontal
    within ``horizontal_tolerance``; returns (plane, inliers, the points fitted)."""
    p = p[np.isfinite(p).all(axis=1)] if p.ndim == 2 else p
    if p.ndim != 2 or len(p) < 100:
        raise NumericalError(
            f"cannot estimate the table height from {len(p)} point(s) in the workspace; "
            "set PerceptionConfig.table_height (the table top's z in the base frame)"
        )
    if len(p) > 2000:  # the table is the dominant plane: 2000 points find it as well
        p = p[np.random.default_rng(cfg.seed).choice(len(p), 2000, replace=False)]
    plane, inl = fit_plane_ransac(p, cfg.plane_threshold, cfg.ransac_iterations, cfg.seed)
    tilt = math.acos(min(1.0, abs(float(plane[2]))))
    if tilt > cfg.horizontal_tolerance:
        raise NumericalError(
            f"the dominant plane in view is tilted {math.degrees(tilt):.0f} deg from the "
            "base's x-y plane, not a table; set PerceptionConfig.table_height (the table "
            "top's z in the base frame) or plane='ransac'"
        )
    return plane, inl, p


def _horizontal(height: float) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0, -float(height)])


def _table_plane(points_xy_cropped: np.ndarray, cfg: PerceptionConfig) -> tuple[np.ndarray, float]:
    """(plane, table height) from the config or estimated from the points (n, 3)."""
    if cfg.plane == "ransac":
        if len(points_xy_cropped) < 3:
            return _horizontal(cfg.table_height or 0.0), float(cfg.table_height or 0.0)
        plane, _ = fit_plane_ransac(
            points_xy_cropped, cfg.plane_threshold, cfg.ransac_iterations, cfg.seed
        )
        cx = 0.5 * (cfg.workspace_min[0] + cfg.workspace_max[0])
        cy = 0.5 * (cfg.workspace_min[1] + cfg.workspace_max[1])
        return plane, float(-(plane[0] * cx + plane[1] * cy + plane[3]) / plane[2])
    if cfg.table_height is not None:
        return _horizontal(cfg.table_height), float(cfg.table_height)
    if not len(points_xy_cropped):  # nothing in the workspace: no table, no objects
        return _horizontal(math.nan), math.nan
    if cfg.method == "organized":
        # the image-space segmentation takes the table as it is, a little off level
        # included (its height map is the distance to this plane)
        plane, _, tilt = _dominant_plane(points_xy_cropped, cfg)
        cx = 0.5 * (cfg.workspace_min[0] + cfg.workspace_max[0])
        cy = 0.5 * (cfg.workspace_min[1] + cfg.workspace_max[1])
        return plane, float(-(plane[0] * cx + plane[1] * cy + plane[3]) / plane[2])
    h, _ = estimate_table_height(points_xy_cropped, cfg)
    return _horizontal(h), h


def _xy_crop(points: np.ndarray, cfg: PerceptionConfig) -> np.ndarray:
    lo, hi = cfg.workspace_min, cfg.workspace_max
    return crop(points, (lo[0], lo[1], -np.inf), (hi[0], hi[1], np.inf))


def _find(root: list[int], i: int) -> int:
    """Union-find root of ``i``."""
    while root[i] != i:
        i = root[i]
    return i


def _split_close(
    q: np.ndarray,
    clusters: list[np.ndarray],
    cfg: PerceptionConfig,
    pixels: np.ndarray | None,
    width: int | None,
    missing: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Step 4's second pass: split each cluster at ``split_tolerance`` (module doc).

    A split stands only between pieces that no pair of neighbouring pixels joins:
    two 4-neighbours of the image whose points are closer than ``split_link`` on
    the table plane lie on one surface (a top face sampled more coarsely than
    the fine tolerance far from the camera), while across a gap between two
    objects the neighbouring pixels jump by the gap's width at least. Pixels
    up to 3 apart along a row or column are compared the same way when every
    pixel between them is ``missing`` (no depth: dropout, a lost row); across a
    real gap they are still farther apart than ``split_link``.
    """
    if cfg.split_tolerance is None or pixels is None or width is None:
        return clusters
    out: list[np.ndarray] = []
    for c in clusters:
        qc = q[c]
        fine = euclidean_clusters(qc, cfg.split_tolerance, 1, None)
        if sum(len(f) >= cfg.min_cluster_points for f in fine) < 2:
            out.append(c)
            continue
        label = np.empty(len(c), dtype=np.int64)
        for k, f in enumerate(fine):
            label[f] = k
        root = list(range(len(fine)))
        pc = pixels[c]
        order = np.argsort(pc)
        spc = pc[order]
        steps = [(1, 1), (width, 1)]
        if missing is not None:
            steps += [(k * unit, k) for unit in (1, width) for k in (2, 3)]
        for off, k in steps:
            nb = spc + off
            pos = np.minimum(np.searchsorted(spc, nb), len(spc) - 1)
            ok = spc[pos] == nb
            if off < width:
                ok &= spc % width < width - off  # no wrap-around at the row end
            if k > 1 and missing is not None:  # only across pixels without depth
                unit = off // k
                for j in range(1, k):
                    ok &= missing[np.minimum(spc + j * unit, len(missing) - 1)]
            a, b = order[ok], order[pos[ok]]
            cross = label[a] != label[b]
            a, b = a[cross], b[cross]
            near = np.linalg.norm(qc[a] - qc[b], axis=1) < cfg.split_link
            pairs = zip(label[a[near]].tolist(), label[b[near]].tolist(), strict=True)
            for la, lb in set(pairs):
                ra, rb = _find(root, la), _find(root, lb)
                if ra != rb:
                    root[max(ra, rb)] = min(ra, rb)
        group = np.array([_find(root, k) for k in range(len(fine))])[label]
        ids, sizes = np.unique(group, return_counts=True)
        big = ids[sizes >= cfg.min_cluster_points]
        if len(big) < 2:
            out.append(c)
            continue
        centres = np.array([qc[group == g].mean(axis=0) for g in big])
        for g in ids[sizes < cfg.min_cluster_points]:  # small groups join the nearest big one
            sel = group == g
            group[sel] = big[int(np.argmin(np.linalg.norm(centres - qc[sel].mean(axis=0), axis=1)))]
        for g in big:
            out.append(c[group == g])
    out.sort(key=lambda c: (-len(c), int(c[0])))
    return out


def extract_objects(
    points: np.ndarray,
    config: PerceptionConfig | None = None,
    *,
    index: np.ndarray | None = None,
    plane: np.ndarray | None = None,
    image_width: int | None = None,
    missing: np.ndarray | None = None,
) -> Segmentation:
    """Steps 2-5 of the pipeline on base-frame points (n, 3).

    Args:
        points: base-frame points; non-finite rows are ignored.
        config: :class:`PerceptionConfig` (defaults if ``None``).
        index: optional per-point labels (e.g. pixel indices) reported per object.
        image_width: when ``index`` holds the flat pixel indices of a depth image
            this wide, close objects are split (step 4; the check needs the pixel grid).
        missing: flat mask of that image's pixels without depth (step 4's check).
        plane: the table plane (a, b, c, d) if already known (skips the fit);
            the table height is then its height under the workspace centre.
    """
    cfg = PerceptionConfig() if config is None else config
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInputError(f"points must have shape (n, 3), got {p.shape}")
    idx = np.arange(len(p)) if index is None else np.asarray(index)
    good = _xy_crop(p, cfg)  # False for NaN rows too
    p, idx = p[good], idx[good]
    if plane is not None:
        plane = as_float_array("plane", plane, shape=(4,))
        cx = 0.5 * (cfg.workspace_min[0] + cfg.workspace_max[0])
        cy = 0.5 * (cfg.workspace_min[1] + cfg.workspace_max[1])
        table_h = float(-(plane[0] * cx + plane[1] * cy + plane[3]) / plane[2])
    else:
        plane, table_h = _table_plane(p, cfg)
    band = (p[:, 2] >= table_h + cfg.workspace_min[2]) & (p[:, 2] <= table_h + cfg.workspace_max[2])
    p, idx = p[band], idx[band]
    n_points = len(p)
    dist = p[:, 0] * plane[0] + p[:, 1] * plane[1] + p[:, 2] * plane[2] + plane[3]
    above = dist > cfg.plane_threshold
    p, idx = p[above], idx[above]
    seg = Segmentation(objects=[], plane=plane, n_points=n_points, table_height=table_h)
    q = p
    if cfg.cluster_on_plane and len(p):
        dist = p[:, 0] * plane[0] + p[:, 1] * plane[1] + p[:, 2] * plane[2] + plane[3]
        q = p - dist[:, None] * plane[None, :3]
    clusters = euclidean_clusters(
        q, cfg.cluster_tolerance, cfg.min_cluster_points, cfg.max_cluster_points
    )
    clusters = _split_close(q, clusters, cfg, idx if image_width else None, image_width, missing)
    for i, c in enumerate(clusters):
        seg.objects.append(voxel_downsample(p[c], cfg.voxel_size, cfg.max_points, cfg.seed + i))
        seg.pixels.append(idx[c])
        seg.raw_counts.append(len(c))
    return seg


def segment_depth(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_base_cam: np.ndarray,
    config: PerceptionConfig | None = None,
    *,
    exclude: np.ndarray | None = None,
    rgb: np.ndarray | None = None,
) -> Segmentation:
    """The whole pipeline on a depth image (H, W) seen from ^B T_C (4, 4).

    Needs no simulator: a real camera's depth image, its :class:`Intrinsics` and
    the camera pose in the robot base frame suffice. ``exclude`` is an optional
    boolean mask (H, W) of pixels to ignore (the robot's own pixels; pixels
    outside a workspace mask). ``rgb``: an optional colour image (H, W, 3)
    uint8 registered to the depth, whose edges ``method="organized"`` uses.
    """
    cfg = PerceptionConfig() if config is None else config
    T = as_float_array("T_base_cam", T_base_cam, shape=(4, 4))
    d = np.asarray(depth)
    if d.ndim != 2 or d.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"depth has shape {d.shape}, the intrinsics are "
            f"{intrinsics.height} x {intrinsics.width}"
        )
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[:2] != d.shape or rgb.shape[2] < 3:
            raise InvalidInputError(f"rgb has shape {rgb.shape}, the depth image {d.shape}")
        rgb = rgb[..., :3]
    flat = d.astype(np.float64, copy=False).ravel()
    rx, ry = _rays(intrinsics)
    with np.errstate(invalid="ignore"):
        valid = (flat > cfg.min_depth) & (flat < cfg.max_depth)
    if exclude is not None:
        ex = np.asarray(exclude, dtype=bool)
        if ex.shape != d.shape:
            raise InvalidInputError(f"exclude has shape {ex.shape}, the depth image {d.shape}")
        valid &= ~ex.ravel()
    if cfg.plane == "ransac" or cfg.table_height is None:
        # Fit the plane on every 3rd pixel of every 3rd row (cropped to the workspace).
        sub = np.zeros((d.shape[0], d.shape[1]), dtype=bool)
        sub[::3, ::3] = True
        idx = np.flatnonzero(valid & sub.ravel())
        z = flat[idx]
        pb = to_base(np.column_stack([rx[idx] * z, ry[idx] * z, z]), T)
        plane, table_h = _table_plane(pb[_xy_crop(pb, cfg)], cfg)
        if cfg.table_height is None and table_h >= T[2, 3]:
            raise NumericalError(
                f"the dominant horizontal plane in view (z = {table_h:.3f} m) is not below "
                f"the camera (z = {T[2, 3]:.3f} m): the camera sees no table; check "
                "T_base_cam or set PerceptionConfig.table_height"
            )
    else:
        plane, table_h = _table_plane(np.zeros((0, 3)), cfg)
    if cfg.method == "organized":
        return _segment_organized(d, intrinsics, T, valid, plane, table_h, cfg, exclude, rgb)
    # Per pixel, a base-frame point is z_C * (R r) + t with the ray r = ((u - cx)/fx,
    # (v - cy)/fy, 1): its height and its distance to the plane are z_C times a
    # per-pixel factor plus a constant, so the table pixels (most of the image) are
    # dropped before any point is formed. Same result as Eq. (27) on every pixel
    # followed by the crop and the plane test.
    R, t = T[:3, :3], T[:3, 3]
    nR = plane[:3] @ R
    with np.errstate(invalid="ignore"):
        dist = flat * (rx * nR[0] + ry * nR[1] + nR[2]) + (plane[:3] @ t + plane[3])
        zb = flat * (rx * R[2, 0] + ry * R[2, 1] + R[2, 2]) + t[2]
        keep = valid & (dist > cfg.plane_threshold) & (zb <= table_h + cfg.workspace_max[2])
    pix = np.flatnonzero(keep)
    z = flat[pix]
    pts = np.column_stack([rx[pix] * z, ry[pix] * z, z])
    with np.errstate(invalid="ignore"):
        no_depth = ~(np.isfinite(flat) & (flat > 0))
    seg = extract_objects(
        to_base(pts, T),
        cfg,
        index=pix,
        plane=plane,
        image_width=intrinsics.width,
        missing=no_depth,
    )
    seg.table_height = table_h
    seg.n_points = int(np.count_nonzero(valid))
    labels = np.full(flat.size, -1, dtype=np.int32)
    for i, p in enumerate(seg.pixels):
        labels[p] = i
    seg.labels = labels.reshape(d.shape)
    seg.partial = partial_flags(seg.labels, exclude, cfg.organized.border)
    return seg


def _segment_organized(d, K, T, valid, plane, table_h, cfg, exclude, rgb) -> Segmentation:
    """``method="organized"``: :func:`gdil.perception.organized.segment_surfaces`, then
    each region's points as in step 5."""
    if not math.isfinite(table_h):  # nothing in the workspace
        return Segmentation(objects=[], plane=plane, table_height=table_h)
    found = segment_surfaces(
        d,
        K,
        T,
        valid.reshape(d.shape),
        plane,
        config=cfg.organized,
        workspace=(cfg.workspace_min, cfg.workspace_max),
        table_height=table_h,
        plane_threshold=cfg.plane_threshold,
        exclude=exclude,
        rgb=rgb,
    )
    seg = Segmentation(objects=[], plane=plane, table_height=table_h)
    flat = d.astype(np.float64, copy=False).ravel()
    rx, ry = _rays(K)
    for i, pix in enumerate(found.pixels()):
        z = flat[pix]
        pts = to_base(np.column_stack([rx[pix] * z, ry[pix] * z, z]), T)
        seg.objects.append(voxel_downsample(pts, cfg.voxel_size, cfg.max_points, cfg.seed + i))
        seg.pixels.append(pix)
        seg.raw_counts.append(len(pix))
    seg.partial = found.partial
    seg.labels = found.labels
    seg.supports = found.supports
    seg.n_fixtures = found.n_fixtures
    seg.removes_fixtures = True
    seg.n_points = int(np.count_nonzero(valid))
    return seg


def _footprint_length(xy: np.ndarray) -> float:
    """Length (m) of planar points (n, 2) along their principal axis (0.5 to 99.5 %)."""
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 3:
        return 0.0
    c = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    lo, hi = np.percentile(c @ vecs[:, -1], [0.5, 99.5])
    return float(hi - lo)


@dataclass
class Observation:
    """One look: the depth image, the camera model and pose, and the segmentation.

    An :class:`gdil.plan.Frame` (what the GD-IL loop reads: ``objects``),
    whether the depth came from a renderer, a camera or a recording.

    Attributes:
        robot_pixels: mask (h, w) of the pixels dropped as the robot's own
            (``exclude`` of :func:`segment_depth`), or None.
        sensing_s: wall time (s) spent capturing the depth (a simulator's
            render); 0 for a frame a camera delivered (:mod:`gdil.plan.phases`).
    """

    depth: np.ndarray
    intrinsics: Intrinsics
    T_base_cam: np.ndarray
    segmentation: Segmentation
    robot_pixels: np.ndarray | None = None
    sensing_s: float = 0.0

    @property
    def objects(self) -> list[np.ndarray]:
        return self.segmentation.objects

    @property
    def table_height(self) -> float:
        """The table top's height in the base frame (given or estimated), m."""
        return self.segmentation.table_height

    def fixture_points(
        self,
        stride: int = 3,
        min_height: float = 0.015,
        min_pixels: int = 400,
        min_extent: float = 0.25,
    ) -> np.ndarray:
        """Points (n, 3), base frame, of what stands above the table but is no object:
        a bin's walls, a wall, a mount (every ``stride``-th row and column).

        Not objects, but a hand must not come down on them (``fixtures`` of
        :meth:`gdil.grasp.GraspDetector.detect`). The pixels are those of no object
        and not the robot's, more than ``min_height`` above the table, in connected
        regions of at least ``min_pixels`` after an opening of 5 x 5 pixels (the
        flying pixels along object edges are thin strips and go) whose footprint
        is longer than ``min_extent`` (m; the organized method's largest object,
        ``OrganizedConfig.max_object_size``: a piece of an object the
        segmentation missed is no fixture). Empty unless the
        segmentation removes fixtures (``removes_fixtures``: the organized method;
        the Euclidean one keeps every cluster an object) and labels the pixels.
        """
        lab = self.segmentation.labels
        d = np.asarray(self.depth, dtype=np.float64)
        if not self.segmentation.removes_fixtures or lab is None or lab.shape != d.shape:
            return np.zeros((0, 3))
        pts, idx = backproject(d, self.intrinsics, return_index=True)
        pb = to_base(pts, self.T_base_cam)
        high = np.zeros(d.size, dtype=bool)
        high[idx] = pb[:, 2] > self.table_height + min_height
        mask = high.reshape(d.shape) & (lab < 0)
        if self.robot_pixels is not None and self.robot_pixels.shape == d.shape:
            mask &= ~self.robot_pixels
        mask = ndimage.binary_opening(mask, structure=np.ones((5, 5), dtype=bool))
        regions, n = ndimage.label(mask)
        if n == 0:
            return np.zeros((0, 3))
        sizes = np.bincount(regions.ravel(), minlength=n + 1)
        xy = np.full((d.size, 2), np.nan)
        xy[idx] = pb[:, :2]
        big = np.zeros(n + 1, dtype=bool)
        for r in np.flatnonzero(sizes >= min_pixels):
            if r > 0:
                big[r] = _footprint_length(xy[(regions == r).ravel()]) > min_extent
        keep = big[regions]
        step = max(1, int(stride))
        sub = np.zeros_like(keep)
        sub[::step, ::step] = True
        flat = (keep & sub).ravel()
        return pb[flat[idx]]

    @classmethod
    def from_depth(
        cls,
        depth: np.ndarray,
        intrinsics: Intrinsics,
        T_base_cam: np.ndarray,
        config: PerceptionConfig | None = None,
        *,
        exclude: np.ndarray | None = None,
        rgb: np.ndarray | None = None,
        sensing_s: float = 0.0,
    ) -> Observation:
        """Segment a depth image (h, w) seen with ``intrinsics`` from ``T_base_cam`` (4, 4);
        ``exclude``: optional mask (h, w) of the robot's own pixels; ``rgb``: optional
        registered colour image (h, w, 3); ``sensing_s``: the time its capture took (s)."""
        seg = segment_depth(depth, intrinsics, T_base_cam, config, exclude=exclude, rgb=rgb)
        return cls(depth, intrinsics, T_base_cam, seg, exclude, sensing_s)


@dataclass
class SegmentationScore:
    """Comparison of a :class:`Segmentation` with ground-truth labels.

    Attributes:
        found: object names matched by a cluster (majority label of the cluster).
        missed: object names no cluster matched.
        mixed: indices of clusters holding pixels of two or more objects.
        extra: indices of clusters whose majority is not an object (or duplicates).
    """

    found: list[str]
    missed: list[str]
    mixed: list[int]
    extra: list[int]

    @property
    def ok(self) -> bool:
        """Every object found and no cluster mixes two objects."""
        return not self.missed and not self.mixed


def score_segmentation(
    seg: Segmentation, body_image: np.ndarray, objects: dict
) -> SegmentationScore:
    """Score clusters against a ground-truth body-id image (evaluation only).

    Args:
        seg: the segmentation of a depth image (its ``pixels`` are used).
        body_image: (H, W) body id per pixel, e.g. from
            :func:`gdil.camera.render_segmentation` (simulator ground truth).
        objects: body id -> object name, for the objects that should be found.
    """
    flat = np.asarray(body_image).ravel()
    found: list[str] = []
    mixed, extra = [], []
    for i, pix in enumerate(seg.pixels):
        labs, cnt = np.unique(flat[pix], return_counts=True)
        is_obj = np.array([int(lab) in objects for lab in labs], dtype=bool)
        if is_obj.sum() > 1:
            mixed.append(i)
        if not is_obj.any():
            extra.append(i)
            continue
        best = objects[int(labs[is_obj][np.argmax(cnt[is_obj])])]
        if best in found:
            extra.append(i)
        else:
            found.append(best)
    missed = [n for n in objects.values() if n not in found]
    return SegmentationScore(found, missed, mixed, extra)


__all__ = [
    "METHODS",
    "OrganizedConfig",
    "PerceptionConfig",
    "estimate_table_height",
    "Segmentation",
    "crop",
    "euclidean_clusters",
    "extract_objects",
    "fit_plane_ransac",
    "SegmentationScore",
    "score_segmentation",
    "segment_depth",
    "voxel_downsample",
]
