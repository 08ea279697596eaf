"""The GD-IL loop on a live robot (issue 21): a transport-neutral core and its ROS 1 adapter.

- :mod:`gdil.live.link`: :class:`RobotLink`, what a robot's middleware offers
  (its clock, joint states, depth frames, tf, trajectory and gripper goals,
  publishing plain data);
- :mod:`gdil.live.environment`: :class:`LiveEnvironment`, the loop's
  :class:`gdil.plan.Environment` over a link: freshness, timeouts and the named
  outcomes of :data:`gdil.plan.FAULTS`;
- :mod:`gdil.live.judge`: :class:`LiveJudge`, the books from what a robot knows;
- :mod:`gdil.live.task`: :class:`LiveTask`, a task with its status and live view;
- :mod:`gdil.live.view`: :class:`ViewWorker`, which builds and publishes that view
  off the loop's thread, once the robot moves;
- :mod:`gdil.live.markers`, :mod:`gdil.live.goals`: markers as plain data; the
  controller's interpolation and libfranka's checks of a goal;
- :mod:`gdil.live.simrobot`: :class:`SimRobot`, gdil's MuJoCo scene as such a robot;
- :mod:`gdil.live.ros1`: the ROS 1 adapter (``gdil ros node``, ``gdil ros sim``);
  importing it needs ROS 1 (:mod:`gdil.live.ros_install`). A ROS 2 adapter would be
  one more subpackage over the same core.
"""

from __future__ import annotations

from .environment import DEFAULT_PLACES, LiveConfig, LiveEnvironment
from .goals import check_goal, controller_reference
from .judge import LiveJudge
from .link import DepthSample, GoalHandle, GoalStatus, JointSample, RobotLink, TrajectoryGoal
from .markers import Marker
from .ros_install import APT_INSTALL, RosUnavailableError, ros1_unavailable
from .task import LiveTask, Status
from .view import ViewWorker

__all__ = [
    "APT_INSTALL",
    "DEFAULT_PLACES",
    "DepthSample",
    "GoalHandle",
    "GoalStatus",
    "JointSample",
    "LiveConfig",
    "LiveEnvironment",
    "LiveJudge",
    "LiveTask",
    "Marker",
    "RobotLink",
    "RosUnavailableError",
    "Status",
    "TrajectoryGoal",
    "ViewWorker",
    "check_goal",
    "controller_reference",
    "ros1_unavailable",
]
