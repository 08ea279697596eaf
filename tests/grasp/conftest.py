"""Fixtures shared by the grasp-detection tests."""

from __future__ import annotations

import numpy as np
import pytest
from gdil.grasp import GraspConfig, GraspDetector


@pytest.fixture(scope="module")
def robot():
    from gdil.robot import franka as robots

    return robots.panda()


@pytest.fixture(scope="module")
def q_home():
    return np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])


@pytest.fixture(scope="module")
def detector(robot):
    return GraspDetector(robot, GraspConfig())
