"""``gdil ros sim``, ``gdil ros node``, ``gdil ros rviz``: the live loop from the command line.

Only argument parsing here; ROS is imported when a command runs, so that
``gdil --help`` answers without it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from .. import inputs
from ..errors import CommandLineError
from .ros_install import APT_INSTALL, APT_INSTALL_RVIZ, RosUnavailableError

__all__ = ["RVIZ_CONFIG", "add_parser", "run"]

#: The shipped RViz view: robot, object cloud, detection markers, paths.
RVIZ_CONFIG = Path(__file__).parent / "ros1" / "gdil.rviz"

_ROS_ARGS = "ROS parameters and remappings, e.g. _camera_timeout:=5 (rospy's syntax)"


def add_parser(sub: Any, objects: Any) -> None:
    """Register ``gdil ros`` (``sim``, ``node``, ``rviz``) on the CLI's sub-parsers.

    ``objects``: the CLI's parser of an object count ``N`` or ``LO-HI``.
    """
    ros = sub.add_parser(
        "ros",
        help="the live loop on ROS 1: a MuJoCo robot (sim), the GD-IL node, RViz",
        description="Run GD-IL live on ROS 1 (Noetic; on Debian 12: "
        f"{APT_INSTALL}). Start a roscore, then `gdil ros sim &` (the MuJoCo Panda behind "
        "franka_ros's topics) and `gdil ros node` (the loop; call its ~pick_all service, "
        "or pass --pick-all). `gdil ros rviz` opens the shipped view.",
    )
    cmd = ros.add_subparsers(dest="ros_command", required=True)
    sim = cmd.add_parser(
        "sim",
        help="the MuJoCo scene as a franka_ros Panda with a wrist depth camera",
        description="Serve the seeded scene of gdil bench behind franka_ros's topics: a "
        "FollowJointTrajectory controller that checks goals against the Panda's limits like "
        "libfranka, the Franka Hand's move/grasp actions, joint states, tf, /clock and the "
        "wrist camera's depth. Runs until Ctrl-C.",
    )
    sim.add_argument("--seed", type=inputs.seed, default=0, help="scene seed (default 0)")
    sim.add_argument(
        "--objects", type=objects, default=(3, 5), help="objects, N or LO-HI (default 3-5)"
    )
    sim.add_argument(
        "--speed",
        type=inputs.non_negative_real,
        default=1.0,
        help="simulated time per wall second (default 1: real time; 0: as fast as it runs)",
    )
    sim.add_argument(
        "--camera-rate",
        type=inputs.positive_real,
        default=5.0,
        help="depth frames per simulated second (default 5)",
    )
    sim.add_argument(
        "--encoding",
        choices=("32FC1", "16UC1"),
        default="32FC1",
        help="depth encoding: 32FC1 metres (default) or 16UC1 millimetres (a RealSense's)",
    )
    sim.add_argument(
        "--limits",
        choices=("franka", "conservative"),
        default="franka",
        help="the limits goals are checked against (default franka: the published ones)",
    )
    sim.add_argument("ros_args", nargs="*", metavar="NAME:=VALUE", help=_ROS_ARGS)
    node = cmd.add_parser(
        "node",
        help="the GD-IL loop as a ROS 1 node (services ~pick_all, ~detect, ~cancel)",
        description="Subscribe to the depth image, its CameraInfo, /joint_states and tf; "
        "plan with GD-IL; send FollowJointTrajectory goals and franka_gripper move/grasp "
        "goals; publish markers, the object cloud, the planned trajectory and ~status. "
        "Parameters are private ROS parameters (_name:=value): variant, settings, the "
        "topics and actions, and the timeouts (camera_timeout, tf_timeout, ...).",
    )
    node.add_argument(
        "--pick-all",
        action="store_true",
        help="run one task at start, print its result as JSON and exit (status 1 when it "
        "stopped on a fault)",
    )
    node.add_argument("ros_args", nargs="*", metavar="NAME:=VALUE", help=_ROS_ARGS)
    rviz = cmd.add_parser(
        "rviz",
        help="open RViz with gdil's view (robot, cloud, boxes, paths)",
        description=f"Run rviz -d {RVIZ_CONFIG.name} (on Debian: {APT_INSTALL_RVIZ}).",
    )
    rviz.add_argument("--print-config", action="store_true", help="print the config's path")


def _ros_argv(args: argparse.Namespace) -> list[str]:
    bad = [a for a in args.ros_args if ":=" not in a]
    if bad:
        raise CommandLineError(
            f"{' '.join(bad)}: ROS arguments are NAME:=VALUE (e.g. _camera_timeout:=5)"
        )
    return [f"gdil-ros-{args.ros_command}", *args.ros_args]


def run(args: argparse.Namespace) -> int:
    """Run a ``gdil ros`` command; returns its exit status."""
    if args.ros_command == "rviz":
        if args.print_config:
            print(RVIZ_CONFIG)
            return 0
        if shutil.which("rviz") is None:
            raise CommandLineError(f"rviz is not installed; {APT_INSTALL_RVIZ}")
        return subprocess.call(["rviz", "-d", str(RVIZ_CONFIG)], env=os.environ.copy())
    argv = _ros_argv(args)
    try:
        from . import ros1  # noqa: F401 - finds rospy, generates the messages
    except RosUnavailableError as exc:
        raise CommandLineError(str(exc)) from None
    if args.ros_command == "sim":
        from .ros1 import sim

        lo, hi = args.objects
        return sim.main(
            argv,
            seed=args.seed,
            n_objects=(lo, hi),
            speed=args.speed,
            camera_rate=args.camera_rate,
            encoding=args.encoding,
            limits=args.limits,
        )
    from .ros1 import node

    sys.stdout.flush()
    return node.main(argv, pick_all=args.pick_all)
