"""The robot: the model pinocchio reads and Rust evaluates, the Panda, the pose optimisers."""

from __future__ import annotations

from .franka import (
    PANDA_GRIPPER_MAX_OPENING,
    PANDA_LIMIT_PROFILES,
    PANDA_Q_HOME,
    panda,
    panda_limits,
)
from .limits import RobotLimits
from .model import IkConfig, IkSolution, Robot, RobotModelError, RobotState
from .pose_optimizer import PathSolution, PoseOptimizer, PoseOptimizerConfig, Solution
from .self_motion import SelfMotionConfig, SelfMotionGrid, SelfMotionOptimizer, self_motion_grid
from .swarm import SwarmConfig

__all__ = [
    "PANDA_GRIPPER_MAX_OPENING",
    "PANDA_LIMIT_PROFILES",
    "PANDA_Q_HOME",
    "IkConfig",
    "IkSolution",
    "PathSolution",
    "PoseOptimizer",
    "PoseOptimizerConfig",
    "Robot",
    "RobotLimits",
    "RobotModelError",
    "RobotState",
    "SelfMotionConfig",
    "SelfMotionGrid",
    "SelfMotionOptimizer",
    "Solution",
    "SwarmConfig",
    "panda",
    "panda_limits",
    "self_motion_grid",
]
