"""Manipulability–GMM grasp detection (spec §3).

- :mod:`~gdil.grasp.geometry`: grasp boxes (Eqs. 1, 13), Criterion 1, exact
  oriented-box overlap (Criterion 2), trimming of sliver overlaps at the joints
  of composite parts (``GraspConfig.joint_trim``).
- :mod:`~gdil.grasp.kloop`: the K-increment loop with K_max, fallback, the
  three Criterion-1 modes and optional extra EM restarts.
- :mod:`~gdil.grasp.detector`: :class:`GraspDetector` (IK + dynamic manipulability
  scoring, g_opt, grasp depth, pick order), :class:`GraspConfig`.
- :mod:`~gdil.grasp.plot`: :func:`plot_detection` (like Figs. 3/6 of the paper).

Straight from a MuJoCo camera: :func:`gdil.sim.camera.detect_from_camera`
(depth → objects → grasps); scoring against the true object poses of a
simulated scene: :mod:`gdil.experiments.grasp_eval`.

Example::

    import gdil
    robot = gdil.robots.panda()
    det = gdil.GraspDetector(robot, gdil.GraspConfig())
    res = det.detect({"bar": points_bar, "cube": points_cube}, robot.q_home)
    for obj in res.ranked:                 # pick order: descending D_max
        g = obj.grasp                      # g_opt: g.g == (x, y, z, θ, W, H)
        print(obj.key, g.g, g.d, g.opening, g.q)
    for obj in res.ungraspable:
        print(obj.key, obj.reason)         # "ungraspable: ..."
    gdil.plot_detection(res, "detection.png")

    # straight from a MuJoCo camera (any model; e.g. gdil.sim.random_scene)
    res = gdil.detect_from_camera(det, scene.model, scene.data, "wrist")
"""

from __future__ import annotations

from .config import GraspConfig
from .detector import (
    DetectionResult,
    Grasp,
    GraspCandidate,
    GraspDetector,
    ObjectDetection,
    Occupancy,
    dynamic_manipulability,
    plane_points,
    top_down_pose,
)
from .geometry import (
    GraspBox,
    boxes_overlap,
    criterion1,
    criterion2,
    intersection_area,
    wrap_half_pi,
)
from .kloop import KLoopResult, KStep, run_kloop, sample_gaussian
from .plot import plot_detection

__all__ = [
    "DetectionResult",
    "Grasp",
    "GraspBox",
    "GraspCandidate",
    "GraspConfig",
    "GraspDetector",
    "KLoopResult",
    "KStep",
    "ObjectDetection",
    "Occupancy",
    "boxes_overlap",
    "criterion1",
    "criterion2",
    "dynamic_manipulability",
    "intersection_area",
    "plane_points",
    "plot_detection",
    "run_kloop",
    "sample_gaussian",
    "top_down_pose",
    "wrap_half_pi",
]
