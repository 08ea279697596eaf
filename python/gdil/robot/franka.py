"""Ready-made robots.

:func:`panda` is the Franka Emika Panda of ``example-robot-data`` (URDF read
by pinocchio, nothing downloaded), with its seven arm joints as the chain and
the hand and both fingers rigidly attached, locked fully open.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from ..errors import InvalidInputError
from .assets import panda_urdf_path
from .limits import RobotLimits
from .model import Robot

#: Panda "ready" pose (inside the joint limits): [0, -π/4, 0, -3π/4, 0, π/2, π/4], the
#: hand pointing down. The one copy: the robot model's ``q_home`` (the posture
#: factor's reference) and the MuJoCo scene's initial configuration.
PANDA_Q_HOME = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])

#: Maximum jaw opening of the Franka Hand (m): two fingers of 0.04 m each.
PANDA_GRIPPER_MAX_OPENING = 0.08


#: Franka's published joint position limits (rad), equal to the URDF's.
PANDA_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Franka's published joint velocity (rad/s), acceleration (rad/s²) and jerk
#: (rad/s³) limits (the libfranka / FCI "robot and interface specifications").
PANDA_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
PANDA_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
PANDA_JERK = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
#: The accelerations of MoveIt's ``panda_moveit_config`` ``joint_limits.yaml``
#: (a quarter of Franka's), for the conservative profile.
PANDA_MOVEIT_ACCELERATION = np.array([3.75, 1.875, 2.5, 3.125, 3.75, 5.0, 5.0])

#: The Panda's limit profiles by name: Franka's published limits, and the
#: conservative one with MoveIt's accelerations (Franka's velocity and jerk).
PANDA_LIMIT_PROFILES = {
    "franka": RobotLimits(
        PANDA_LOWER, PANDA_UPPER, PANDA_VELOCITY, PANDA_ACCELERATION, PANDA_JERK, name="franka"
    ),
    "conservative": RobotLimits(
        PANDA_LOWER,
        PANDA_UPPER,
        PANDA_VELOCITY,
        PANDA_MOVEIT_ACCELERATION,
        PANDA_JERK,
        name="conservative",
    ),
}


def panda_limits(profile: str = "franka") -> RobotLimits:
    """The Panda's :class:`RobotLimits` profile ``"franka"`` or ``"conservative"``."""
    try:
        return PANDA_LIMIT_PROFILES[profile]
    except KeyError:
        raise InvalidInputError(
            f"profile: unknown limit profile {profile!r}; "
            f"choose from {sorted(PANDA_LIMIT_PROFILES)}"
        ) from None


@cache
def _panda(gripper_opening: float, limits: str) -> Robot:
    return Robot.from_urdf(
        panda_urdf_path(),
        ee_frame="panda_hand_tcp",
        joints=[f"panda_joint{i}" for i in range(1, 8)],
        gripper_opening=gripper_opening,
        gripper_max_opening=PANDA_GRIPPER_MAX_OPENING,
        q_home=PANDA_Q_HOME,
        limits=panda_limits(limits),
    )


def panda(gripper_opening: float = PANDA_GRIPPER_MAX_OPENING, limits: str = "franka") -> Robot:
    """The Franka Panda with ``ee_frame="panda_hand_tcp"``.

    Args:
        gripper_opening: jaw opening (m) at which the two fingers are locked
            into the model (their masses then sit at ±opening/2); default
            fully open, 0.08 m. It only moves the 15 g fingers.
        limits: the limit profile, ``"franka"`` (Franka's published limits,
            default) or ``"conservative"`` (MoveIt's accelerations);
            :attr:`Robot.limits`.

    The instance is cached per opening (it is immutable in practice).
    """
    panda_limits(limits)  # a clear error for an unknown name
    return _panda(float(gripper_opening), limits)
