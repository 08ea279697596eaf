"""Perception without a simulator: pinhole camera maths and object segmentation (spec §2)."""

from __future__ import annotations

from .camera import DepthNoise, Intrinsics, backproject, to_base
from .segmentation import (
    Observation,
    PerceptionConfig,
    Segmentation,
    SegmentationScore,
    crop,
    estimate_table_height,
    euclidean_clusters,
    extract_objects,
    fit_plane_ransac,
    score_segmentation,
    segment_depth,
    voxel_downsample,
)

__all__ = [
    "DepthNoise",
    "Intrinsics",
    "Observation",
    "PerceptionConfig",
    "Segmentation",
    "SegmentationScore",
    "backproject",
    "crop",
    "estimate_table_height",
    "euclidean_clusters",
    "extract_objects",
    "fit_plane_ransac",
    "score_segmentation",
    "segment_depth",
    "to_base",
    "voxel_downsample",
]
