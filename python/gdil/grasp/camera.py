"""Grasp detection straight from a MuJoCo camera (depth → points → grasps)."""

from __future__ import annotations

from typing import Any

from .detector import DetectionResult, GraspDetector


def detect_from_camera(
    detector: GraspDetector, model: Any, data: Any, camera: str, q_current: Any = None, **kwargs
) -> DetectionResult:
    """Render depth from ``camera``, segment the objects and detect their grasps.

    Placeholder until the scene branch's :mod:`gdil.camera` / :mod:`gdil.perception`
    are merged.
    """
    raise NotImplementedError("detect_from_camera needs gdil.camera and gdil.perception")
