"""Ready-made robots.

:func:`panda` is the Franka Emika Panda of ``example-robot-data`` (URDF read
by pinocchio, nothing downloaded), with its seven arm joints as the chain and
the hand and both fingers rigidly attached, locked fully open.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from .assets import panda_urdf_path
from .model import Robot

#: Panda "ready" pose (inside the joint limits): [0, -π/4, 0, -3π/4, 0, π/2, π/4], the
#: hand pointing down. The one copy: the robot model's ``q_home`` (the posture
#: factor's reference) and the MuJoCo scene's initial configuration.
PANDA_Q_HOME = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])

#: Maximum jaw opening of the Franka Hand (m): two fingers of 0.04 m each.
PANDA_GRIPPER_MAX_OPENING = 0.08


@cache
def _panda(gripper_opening: float) -> Robot:
    return Robot.from_urdf(
        panda_urdf_path(),
        ee_frame="panda_hand_tcp",
        joints=[f"panda_joint{i}" for i in range(1, 8)],
        gripper_opening=gripper_opening,
        gripper_max_opening=PANDA_GRIPPER_MAX_OPENING,
        q_home=PANDA_Q_HOME,
    )


def panda(gripper_opening: float = PANDA_GRIPPER_MAX_OPENING) -> Robot:
    """The Franka Panda with ``ee_frame="panda_hand_tcp"``.

    Args:
        gripper_opening: jaw opening (m) at which the two fingers are locked
            into the model (their masses then sit at ±opening/2); default
            fully open, 0.08 m. It only moves the 15 g fingers.

    The instance is cached per opening (it is immutable in practice).
    """
    return _panda(float(gripper_opening))
