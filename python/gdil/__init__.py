"""gdil: GD-IL grasp detection and two-stage imitation learning for 7-DoF arms.

The numerical kernels live in the Rust extension :mod:`gdil._core`; this
package holds the Python front (estimators, robot model, camera, MuJoCo scene).
"""

from __future__ import annotations

import os as _os

# Headless rendering: with no display, MuJoCo must use EGL (Mesa llvmpipe works
# without a GPU). This runs before anything in gdil imports mujoco; a user who
# imports mujoco first, or wants OSMesa, sets MUJOCO_GL themselves.
if not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from . import demos, errors, pso, robots  # noqa: E402
from ._core import __version__  # noqa: E402
from .dmp import DMP  # noqa: E402
from .dtw import align, dtw, dtw_distance  # noqa: E402  (the function shadows the module name)
from .gmm import GaussianMixture  # noqa: E402
from .gmr import GMR  # noqa: E402
from .grasp import (  # noqa: E402
    Grasp,
    GraspBox,
    GraspConfig,
    GraspDetector,
    detect_from_camera,
    plot_detection,
)
from .pso import PathSolution, PoseOptimizer, PoseOptimizerConfig, Solution  # noqa: E402
from .robot import IkSolution, Robot, RobotModelError, RobotState  # noqa: E402
from .tsril import TSRIL, GraspTarget, JointTrajectory, Segment, TSRILConfig  # noqa: E402

__all__ = ["__version__", "errors"]
__all__ += ["GMR", "GaussianMixture"]
__all__ += ["DMP"]
__all__ += ["align", "demos", "dtw", "dtw_distance"]
__all__ += ["IkSolution", "Robot", "RobotModelError", "RobotState", "robots"]
__all__ += [
    "Grasp",
    "GraspBox",
    "GraspConfig",
    "GraspDetector",
    "detect_from_camera",
    "plot_detection",
]
__all__ += ["PathSolution", "PoseOptimizer", "PoseOptimizerConfig", "Solution", "pso"]
__all__ += ["GraspTarget", "JointTrajectory", "Segment", "TSRIL", "TSRILConfig"]
