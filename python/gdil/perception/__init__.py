"""Perception without a simulator: pinhole camera maths, object segmentation (spec §2) and
the table frame of an uncalibrated camera."""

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
from .table import TableFrame, table_frame

__all__ = [
    "DepthNoise",
    "Intrinsics",
    "Observation",
    "PerceptionConfig",
    "Segmentation",
    "SegmentationScore",
    "TableFrame",
    "backproject",
    "crop",
    "estimate_table_height",
    "euclidean_clusters",
    "extract_objects",
    "fit_plane_ransac",
    "score_segmentation",
    "segment_depth",
    "table_frame",
    "to_base",
    "voxel_downsample",
]
