"""``gdil teach REC... --out DIR``: teaching recordings in, per-segment demonstrations out."""

from __future__ import annotations

import argparse
from typing import Any

from .. import inputs
from ..errors import InvalidInputError
from ..learn.teaching import teach
from ..robot.franka import panda

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Register ``teach`` on the CLI's sub-parsers."""
    p = sub.add_parser(
        "teach",
        help="segment kinesthetic-teaching recordings into per-segment demonstrations",
        description="Read teaching recordings (ROS 1 .bag, ROS 2 bag directories or .db3/.mcap, "
        "or CSV of t, 7 joint angles, gripper_width), find approach, grasp descent, lift, "
        "transport, place and retreat in each (gripper events, pauses and vertical strokes; "
        "corrections, blends and hesitations allowed), and write DIR/<segment>/<recording>.npz, "
        "a plot per recording (DIR/plots) and DIR/teach.json. A recording that lacks a "
        "segment is refused with the reason, naming it; "
        "the others are still written; an unreadable file is refused the same way. Learn with "
        "gdil demo --demos DIR or gdil "
        "bench --demos DIR. Exit status 0 when at least two recordings were accepted (TS-RIL "
        "needs two per segment), 1 otherwise, 2 on bad arguments.",
    )
    p.add_argument("recordings", nargs="+", metavar="REC", help="recording files or bag folders")
    p.add_argument("--out", required=True, help="output folder of the demonstrations")
    p.add_argument(
        "--marks",
        default=None,
        help="JSON file of your own segment times: {recording stem: {segment: [start, end]}} "
        "or {stem: [7 boundary times]} (s from the recording's first sample); a teach.json "
        "of an earlier run, edited, works too (its boundaries are used)",
    )
    p.add_argument("--joint-topic", default=None, help="arm JointState topic (/joint_states)")
    p.add_argument(
        "--gripper-topic",
        default=None,
        help="gripper topic: a JointState with the finger joints or a std_msgs/Float64 width "
        "(default: the finger joints wherever they are, or a *width* topic)",
    )
    p.add_argument(
        "--tool-frame",
        default="panda_hand_tcp",
        help="TCP frame taken from /tf when the bag has it (default panda_hand_tcp)",
    )
    p.add_argument("--base-frame", default="panda_link0", help="robot base frame in tf")
    p.add_argument("--no-tf", action="store_true", help="TCP from forward kinematics always")
    p.add_argument(
        "--plot",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write DIR/plots/<recording>.png (default on): the TCP path by segment, the "
        "gripper width, the TCP height and speed with every stroke, gripper event and "
        "boundary marked; for a refused recording too, with where the missing segment was "
        "searched",
    )
    p.add_argument("--no-plots", dest="plot", action="store_false", help=argparse.SUPPRESS)


def _marks(path: str | None) -> dict[str, Any] | None:
    if path is None:
        return None
    data = inputs.load_document(path)  # missing, empty or garbled: one line naming it
    if not isinstance(data, dict):
        raise InvalidInputError(f"--marks {path}: must hold a mapping {{recording stem: marks}}")
    return data


def run(args: argparse.Namespace) -> int:
    """Run ``gdil teach``; prints the per-recording table and where things went."""
    read = {
        "joint_topic": args.joint_topic,
        "gripper_topic": args.gripper_topic,
        "tool_frame": None if args.no_tf else args.tool_frame,
        "base_frame": args.base_frame,
    }
    marks = _marks(args.marks)
    out = inputs.output_dir(args.out)
    res = teach(
        args.recordings,
        out,
        robot=panda(),
        marks=marks,
        plots=args.plot,
        read_options=read,
    )
    print(res.report())
    print(f"\ndemonstrations: {out}/<segment>/<recording>.npz ({len(res.written)} files)")
    if res.plots:
        print(f"plots: {out / 'plots'}")
    for p in res.removed:
        print(f"removed stale {p}")
    if len(res.accepted) >= 2:
        print(f"next: gdil demo --demos {out}")
        return 0
    return 1
