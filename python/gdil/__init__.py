"""gdil: GD-IL grasp detection and two-stage imitation learning for 7-DoF arms.

The numerical kernels live in the Rust extension :mod:`gdil._core`; this
package holds the Python front (estimators, robot model, camera, MuJoCo scene).
"""

from __future__ import annotations

from . import demos, errors, pso, robots
from ._core import __version__
from .dmp import DMP
from .dtw import align, dtw, dtw_distance  # noqa: E402  (the function shadows the module name)
from .gmm import GaussianMixture
from .gmr import GMR
from .pso import PathSolution, PoseOptimizer, PoseOptimizerConfig, Solution
from .robot import IkSolution, Robot, RobotModelError, RobotState
from .tsril import TSRIL, GraspTarget, JointTrajectory, Segment, TSRILConfig

__all__ = ["__version__", "errors"]
__all__ += ["DMP"]
__all__ += ["align", "demos", "dtw", "dtw_distance"]
__all__ += ["IkSolution", "Robot", "RobotModelError", "RobotState", "robots"]
__all__ += ["GaussianMixture"]
__all__ += ["PathSolution", "PoseOptimizer", "PoseOptimizerConfig", "Solution", "pso"]
__all__ += ["GraspTarget", "JointTrajectory", "Segment", "TSRIL", "TSRILConfig"]

__all__ += ["GMR"]
