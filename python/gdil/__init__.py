"""gdil: GD-IL grasp detection and two-stage imitation learning for 7-DoF arms.

The numerical kernels live in the Rust extension :mod:`gdil._core`; the
package is laid out by stage (see README, "Architecture"):

- :mod:`gdil.geometry`: rotations, slerp, min-jerk, RMSE
- :mod:`gdil.learn`: GMM/EM, GMR, DTW, DMP, demonstrations
- :mod:`gdil.robot`: the robot model (pinocchio → Rust chain), the Panda, the pose optimiser
- :mod:`gdil.perception`: pinhole camera maths and segmentation, no simulator
- :mod:`gdil.grasp`: manipulability–GMM grasp detection
- :mod:`gdil.plan`: TS-RIL and the GD-IL task loop
- :mod:`gdil.sim`: the MuJoCo scene, cameras, execution
- :mod:`gdil.experiments`: variants, trials, sweeps, metrics, reports
"""

from __future__ import annotations

import importlib as _importlib
import os as _os

# Headless rendering: with no display, MuJoCo must use EGL (Mesa llvmpipe works
# without a GPU). This runs before anything in gdil imports mujoco; a user who
# imports mujoco first, or wants OSMesa, sets MUJOCO_GL themselves.
if not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from . import (  # noqa: E402
    _compat,  # noqa: E402
    errors,
    geometry,
    grasp,
    learn,
    perception,
    plan,
    robot,
)
from ._core import __version__  # noqa: E402
from .grasp import Grasp, GraspBox, GraspConfig, GraspDetector, plot_detection  # noqa: E402
from .learn import DMP, GMR, GaussianMixture, align, demos, dtw, dtw_distance  # noqa: E402
from .plan import (  # noqa: E402
    GDIL,
    TSRIL,
    Environment,
    GDILConfig,
    GraspTarget,
    JointTrajectory,
    Judge,
    LimitReport,
    Segment,
    TSRILConfig,  # noqa: E402
)
from .robot import (  # noqa: E402  # noqa: E402
    IkSolution,
    PathSolution,
    PoseOptimizer,
    PoseOptimizerConfig,
    Robot,
    RobotLimits,
    RobotModelError,
    RobotState,
    SelfMotionConfig,
    SelfMotionOptimizer,
    Solution,
    SwarmConfig,
)
from .robot import franka as _franka  # noqa: E402
from .robot import pose_optimizer as pso  # noqa: E402

_compat.install()

#: ``gdil.robots.panda()``: the ready-made robots (module :mod:`gdil.robot.franka`).
robots = _franka
# Public short paths that are plain aliases of their modules (``import gdil.pso`` works).
_compat.alias({"gdil.robots": robots, "gdil.pso": pso, "gdil.demos": demos})

__all__ = ["__version__", "errors", "geometry"]
__all__ += ["experiments", "grasp", "learn", "perception", "plan", "robot", "sim"]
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
__all__ += ["SelfMotionConfig", "SelfMotionOptimizer", "SwarmConfig"]
__all__ += ["Environment", "GDIL", "GDILConfig", "GraspTarget", "JointTrajectory", "Judge"]
__all__ += ["LimitReport", "RobotLimits", "Segment"]
__all__ += ["TSRIL", "TSRILConfig"]


def __getattr__(name: str):
    # ``gdil.experiments`` and ``gdil.sim`` are imported on first use: they pull
    # in the evaluation stack and MuJoCo, which a user of the pieces (or of the
    # loop on a robot, behind the environment seam) never needs.
    if name in ("experiments", "sim"):
        return _importlib.import_module(f".{name}", __name__)
    if name == "detect_from_camera":
        return _importlib.import_module(".sim.camera", __name__).detect_from_camera
    if f"{__name__}.{name}" in _compat.MOVED:  # an old module path, e.g. gdil.scene
        return _importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'gdil' has no attribute {name!r}")
