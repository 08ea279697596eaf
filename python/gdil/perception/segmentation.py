"""Object extraction from a depth image without simulator segmentation (spec §2.2).

Pipeline (:func:`segment_depth`, or :func:`observe` which renders first):

1. Back-project every valid depth pixel by Eq. (27) (:func:`gdil.perception.camera.backproject`)
   and transform to the base frame with ^B T_C. Pixels nearer than ``min_depth``
   (0.1 m, a D435's minimum range; it also masks the gripper fingers that the
   wrist camera sees) or missing (0/NaN) are dropped.
2. Crop to the workspace box (the table footprint plus a height band).
3. Remove the table plane. Default ``plane="known"``: the table height is known
   in the base frame (z = ``table_height``), so every point within
   ``plane_threshold`` (5 mm) above it, or below it, is table. Option
   ``plane="ransac"``: fit the dominant plane by RANSAC (threshold 5 mm, seeded,
   refined by least squares on its inliers) and drop its inliers and everything
   below it; use it when the table height is unknown or the camera pose is off.
4. Euclidean clustering with tolerance 1 cm and at least 100 points (by default of
   the points projected on the table plane, see
   :attr:`PerceptionConfig.cluster_on_plane`), implemented
   as connected components of the occupied voxel grid (numpy only, no scipy):
   points are binned into cubic cells of ``cluster_tolerance / 2``, cells sharing
   a face, edge or corner (26-connectivity) are joined by union-find with path
   halving. Gaps wider than ``sqrt(3) * cluster_tolerance`` (1.7 cm) never join
   two clusters, gaps narrower than half the tolerance always do, so objects
   separated by 3 cm stay apart while a surface sampled every few mm stays whole.
5. Each cluster is downsampled on a 2 mm voxel grid (centroid per voxel) and
   capped at 5000 points by a seeded random subset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError, NumericalError
from .camera import Intrinsics, _rays, to_base


@dataclass
class PerceptionConfig:
    """Parameters of the object-extraction pipeline (spec §2.2 defaults).

    Attributes:
        workspace_min, workspace_max: crop box in the base frame (m); default the
            0.9 m x 0.6 m table of :mod:`gdil.scene` from 1 cm below its top to
            0.35 m above it.
        table_height: z of the table top in the base frame (``plane="known"``).
        plane: ``"known"`` (default) or ``"ransac"``.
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
        min_depth, max_depth: valid depth range (m).
    """

    workspace_min: tuple[float, float, float] = (0.1, -0.3, -0.01)
    workspace_max: tuple[float, float, float] = (1.0, 0.3, 0.35)
    table_height: float = 0.0
    plane: str = "known"
    plane_threshold: float = 0.005
    ransac_iterations: int = 200
    seed: int = 0
    cluster_tolerance: float = 0.01
    min_cluster_points: int = 100
    max_cluster_points: int = 400_000
    voxel_size: float = 0.002
    max_points: int = 5000
    cluster_on_plane: bool = True
    min_depth: float = 0.1
    max_depth: float = 3.0

    def __post_init__(self) -> None:
        if self.plane not in ("known", "ransac"):
            raise InvalidInputError(f"plane must be 'known' or 'ransac', got {self.plane!r}")
        for name in ("plane_threshold", "cluster_tolerance"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"{name} must be positive")
        if self.voxel_size < 0 or self.max_points < 1 or self.min_cluster_points < 1:
            raise InvalidInputError("voxel_size >= 0, max_points >= 1, min_cluster_points >= 1")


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
    """

    objects: list[np.ndarray]
    pixels: list[np.ndarray] = field(default_factory=list)
    raw_counts: list[int] = field(default_factory=list)
    plane: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0, 0.0]))
    n_points: int = 0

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


def extract_objects(
    points: np.ndarray,
    config: PerceptionConfig | None = None,
    *,
    index: np.ndarray | None = None,
    plane: np.ndarray | None = None,
) -> Segmentation:
    """Steps 2-5 of the pipeline on base-frame points (n, 3).

    Args:
        points: base-frame points; non-finite rows are ignored.
        config: :class:`PerceptionConfig` (defaults if ``None``).
        index: optional per-point labels (e.g. pixel indices) reported per object.
        plane: the table plane (a, b, c, d) if already known (skips the fit).
    """
    cfg = PerceptionConfig() if config is None else config
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInputError(f"points must have shape (n, 3), got {p.shape}")
    idx = np.arange(len(p)) if index is None else np.asarray(index)
    good = crop(p, cfg.workspace_min, cfg.workspace_max)  # False for NaN rows too
    p, idx = p[good], idx[good]
    n_points = len(p)
    if plane is not None:
        plane = as_float_array("plane", plane, shape=(4,))
    elif cfg.plane == "ransac" and len(p) >= 3:
        plane, _ = fit_plane_ransac(p, cfg.plane_threshold, cfg.ransac_iterations, cfg.seed)
    else:
        plane = np.array([0.0, 0.0, 1.0, -cfg.table_height])
    dist = p[:, 0] * plane[0] + p[:, 1] * plane[1] + p[:, 2] * plane[2] + plane[3]
    above = dist > cfg.plane_threshold
    p, idx = p[above], idx[above]
    seg = Segmentation(objects=[], plane=plane, n_points=n_points)
    q = p
    if cfg.cluster_on_plane and len(p):
        dist = p[:, 0] * plane[0] + p[:, 1] * plane[1] + p[:, 2] * plane[2] + plane[3]
        q = p - dist[:, None] * plane[None, :3]
    clusters = euclidean_clusters(
        q, cfg.cluster_tolerance, cfg.min_cluster_points, cfg.max_cluster_points
    )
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
) -> Segmentation:
    """The whole pipeline on a depth image (H, W) seen from ^B T_C (4, 4)."""
    cfg = PerceptionConfig() if config is None else config
    T = as_float_array("T_base_cam", T_base_cam, shape=(4, 4))
    d = np.asarray(depth)
    if d.ndim != 2 or d.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"depth has shape {d.shape}, the intrinsics are "
            f"{intrinsics.height} x {intrinsics.width}"
        )
    flat = d.astype(np.float64, copy=False).ravel()
    rx, ry = _rays(intrinsics)
    with np.errstate(invalid="ignore"):
        valid = (flat > cfg.min_depth) & (flat < cfg.max_depth)
    plane = np.array([0.0, 0.0, 1.0, -cfg.table_height])
    if cfg.plane == "ransac":
        # Fit the plane on every 3rd pixel of every 3rd row (cropped to the workspace).
        sub = np.zeros((d.shape[0], d.shape[1]), dtype=bool)
        sub[::3, ::3] = True
        idx = np.flatnonzero(valid & sub.ravel())
        z = flat[idx]
        pb = to_base(np.column_stack([rx[idx] * z, ry[idx] * z, z]), T)
        pb = pb[crop(pb, cfg.workspace_min, cfg.workspace_max)]
        if len(pb) >= 3:
            plane, _ = fit_plane_ransac(pb, cfg.plane_threshold, cfg.ransac_iterations, cfg.seed)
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
        keep = valid & (dist > cfg.plane_threshold) & (zb <= cfg.workspace_max[2])
    pix = np.flatnonzero(keep)
    z = flat[pix]
    pts = np.column_stack([rx[pix] * z, ry[pix] * z, z])
    seg = extract_objects(to_base(pts, T), cfg, index=pix, plane=plane)
    seg.n_points = int(np.count_nonzero(valid))
    return seg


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
    "PerceptionConfig",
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
