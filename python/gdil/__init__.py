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

from . import errors, robots  # noqa: E402
from ._core import __version__  # noqa: E402
from .robot import IkSolution, Robot, RobotModelError, RobotState  # noqa: E402

__all__ = ["__version__", "errors"]
__all__ += ["IkSolution", "Robot", "RobotModelError", "RobotState", "robots"]

# grasp detection (spec §3)
from .grasp import (  # noqa: E402
    Grasp,
    GraspBox,
    GraspConfig,
    GraspDetector,
    detect_from_camera,
    plot_detection,
)

__all__ += [
    "Grasp",
    "GraspBox",
    "GraspConfig",
    "GraspDetector",
    "detect_from_camera",
    "plot_detection",
]

from .gmm import GaussianMixture  # noqa: E402

__all__ += ["GaussianMixture"]
from .gmr import GMR  # noqa: E402

__all__ += ["GMR"]
