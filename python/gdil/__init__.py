"""gdil: GD-IL grasp detection and two-stage imitation learning for 7-DoF arms.

The numerical kernels live in the Rust extension :mod:`gdil._core`; this
package holds the Python front (estimators, robot model, camera, MuJoCo scene).
"""

from __future__ import annotations

from . import errors, pso, robots
from ._core import __version__
from .pso import PathSolution, PoseOptimizer, PoseOptimizerConfig, Solution
from .robot import IkSolution, Robot, RobotModelError, RobotState

__all__ = ["__version__", "errors"]
__all__ += ["IkSolution", "Robot", "RobotModelError", "RobotState", "robots"]
__all__ += ["PathSolution", "PoseOptimizer", "PoseOptimizerConfig", "Solution", "pso"]
