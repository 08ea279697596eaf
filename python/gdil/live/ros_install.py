"""Where ROS 1's Python packages are, and how to get them (no ROS import here).

Debian 12 packages ROS 1 Noetic's core (rospy, actionlib, tf2_ros, the
standard messages) for its own Python 3.11, in ``/usr/lib/python3/dist-packages``;
a ROS install from packages.ros.org puts them in
``/opt/ros/<distro>/lib/python3/dist-packages``. Neither is on the path of a
virtual environment or a pyenv Python. :func:`find_rospy` appends the first
that holds rospy to the *end* of ``sys.path``, after the environment's own
packages (its numpy 2 stays first: Debian's ``python3-numpy`` is numpy 1 and
breaks ``rospy.numpy_msg``), without running that directory's ``.pth``
files. ``$GDIL_ROS_PYTHONPATH`` (a ``:`` list) is searched first.
"""

from __future__ import annotations

import glob
import importlib
import os
import sys
from pathlib import Path

from ..errors import GdilError

__all__ = [
    "APT_INSTALL",
    "RosUnavailableError",
    "find_rospy",
    "ros1_unavailable",
    "ros_python_dirs",
]

#: The Debian packages gdil's ROS 1 node and simulator need (about 2 minutes, 25 MB).
APT_INSTALL = (
    "apt-get install -y --no-install-recommends ros-core python3-rospy python3-actionlib "
    "python3-tf2-ros python3-sensor-msgs python3-trajectory-msgs python3-geometry-msgs "
    "python3-visualization-msgs python3-std-srvs python3-rosbag python3-rostest "
    "python3-genpy python3-genmsg ros-std-msgs ros-actionlib-msgs ros-trajectory-msgs "
    "ros-geometry-msgs"
)
#: What the shipped RViz view needs on top (``gdil ros rviz``, the screenshot).
APT_INSTALL_RVIZ = "apt-get install -y --no-install-recommends rviz xvfb imagemagick"

#: The modules the adapter imports: a missing one names its Debian package.
_MODULES = {
    "rospy": "python3-rospy",
    "actionlib": "python3-actionlib",
    "tf2_ros": "python3-tf2-ros",
    "sensor_msgs.msg": "python3-sensor-msgs",
    "trajectory_msgs.msg": "python3-trajectory-msgs",
    "visualization_msgs.msg": "python3-visualization-msgs",
    "std_srvs.srv": "python3-std-srvs",
    "genpy": "python3-genpy",
    "genmsg": "python3-genmsg",
}


class RosUnavailableError(GdilError, ImportError):
    """ROS 1's Python packages are missing or do not load in this Python."""


def ros_python_dirs() -> list[Path]:
    """Candidate directories of ROS 1's Python packages, in search order."""
    dirs = [Path(p) for p in os.environ.get("GDIL_ROS_PYTHONPATH", "").split(":") if p]
    dirs += [Path(p) for p in sorted(glob.glob("/opt/ros/*/lib/python3/dist-packages"))]
    dirs.append(Path("/usr/lib/python3/dist-packages"))
    return dirs


def find_rospy() -> None:
    """Make rospy and its companions importable, or raise :class:`RosUnavailableError`.

    Already importable (a sourced ROS setup, a ``.pth``): nothing changes.
    Otherwise the first of :func:`ros_python_dirs` that holds rospy is
    appended to ``sys.path``. Every module the adapter needs is then imported
    once, so that a missing one is named with its package and the install line.
    """
    try:
        importlib.import_module("rospy")
    except ImportError:
        for d in ros_python_dirs():
            if (d / "rospy" / "__init__.py").is_file():
                if str(d) not in sys.path:
                    sys.path.append(str(d))
                break
    missing = []
    for module, package in _MODULES.items():
        try:
            importlib.import_module(module)
        except ImportError as exc:
            missing.append(f"{module} ({package}: {exc})")
    if missing:
        py = f"{sys.version_info.major}.{sys.version_info.minor}"
        raise RosUnavailableError(
            f"ROS 1 is not usable from this Python {py}: cannot import {'; '.join(missing)}. "
            f"On Debian 12 install it with: {APT_INSTALL} (Debian builds it for Python 3.11; "
            "a ROS elsewhere: set GDIL_ROS_PYTHONPATH to its dist-packages)"
        )


def ros1_unavailable() -> str | None:
    """Why ROS 1 cannot be used here (the message of :func:`find_rospy`), or None."""
    try:
        find_rospy()
    except RosUnavailableError as exc:
        return str(exc)
    return None
