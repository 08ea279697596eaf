"""The ``gdil`` command line: demo, detect, plan, bench, sweep, summary, teach and ros.

Bad input never ends in a traceback: a bad argument, input file or output
folder is one line on stderr naming it, and exit status 2 (checks in
:mod:`gdil.inputs`; ``--debug`` shows the traceback). Ctrl-C stops cleanly
with exit status 130; ``gdil bench`` and ``gdil sweep`` keep every finished
trial and say how to resume.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import traceback
from pathlib import Path
from typing import Any

from . import inputs
from .errors import CommandLineError, GdilError, InputFileError, InvalidInputError

#: Exit statuses: bad input (as argparse) and interrupted (128 + SIGINT).
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (no usage block), exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _objects(text: str, most: int = 6) -> tuple[int, int]:
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected N or LO-HI, got {text!r}") from exc
    if not 1 <= a <= b <= most:
        raise argparse.ArgumentTypeError(f"object counts must satisfy 1 <= LO <= HI <= {most}")
    return a, b


def _clutter_objects(text: str) -> tuple[int, int]:
    return _objects(text, most=10)  # clutter draws up to 10; the tabletop is checked later


_DEMOS_HELP = (
    "learn from the demonstrations in DIR (DIR/<segment>/*.npz, as gdil teach writes them) "
    "instead of the synthetic ones; their DMPs are fitted once and cached"
)


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    from .experiments.trials import BACKENDS, DEFAULT_MAX_RETRIES

    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="processes",
        help="scheduler: local worker processes (default), serial (this process), or Ray "
        "(needs gdil[ray]; each trial a Ray task)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join (e.g. ray://head:10001, host:6379 or auto); default: start "
        "a local Ray instance with this machine's cores",
    )
    p.add_argument(
        "--processes", type=inputs.count, default=os.cpu_count() or 1, help="worker processes"
    )
    p.add_argument(
        "--max-retries",
        type=inputs.non_negative,
        default=DEFAULT_MAX_RETRIES,
        help=f"retries of a trial whose worker died (default {DEFAULT_MAX_RETRIES})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _floats(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    return vals


def _floats3(text: str) -> tuple[float, float, float]:
    vals = _floats(text)
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}")
    return vals  # type: ignore[return-value]


def _add_recording_args(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--bag",
        help="the recording: a ROS 1 .bag (RealSense Viewer's too), a ROS 2 bag directory, "
        "or a .db3 / .mcap file",
    )
    src.add_argument(
        "--depth",
        metavar="FILE",
        help="or a depth image: a 16-bit PNG/TIFF (depth units, see --depth-scale), a 32-bit "
        "float TIFF (m) or a .npy array (integers: depth units, floats: m); needs --intrinsics",
    )
    p.add_argument(
        "--intrinsics",
        metavar="FILE",
        help="with --depth: the depth camera's K, as a ROS CameraInfo YAML (camera_calibration "
        'or a rostopic echo dump), JSON {"K": 3x3, "width": W, "height": H} or a '
        "text file of the 3 x 3 matrix",
    )
    p.add_argument(
        "--color",
        metavar="FILE",
        help="with --depth: a colour image registered to the depth (same size); "
        "detection.png then draws the objects and grasps on it",
    )
    p.add_argument(
        "--mask",
        metavar="FILE",
        help="with --depth: the workspace, an image or .npy of the depth's size "
        "(non-zero = in the workspace); only its pixels are segmented",
    )
    pose = p.add_mutually_exclusive_group()
    pose.add_argument(
        "--camera-pose",
        metavar="FILE",
        help="with --depth: the camera pose in the robot base frame, ^B T_C (JSON "
        '{"matrix": 4x4} or {"translation": [...], "rotation": [qx,qy,qz,qw]}, or 16 numbers)',
    )
    pose.add_argument(
        "--table-frame",
        action="store_true",
        help="with --depth (the default without --camera-pose): fit the table plane and use "
        "it as the base frame (z up, origin under the workspace centre); grasps are written "
        "in it and in the camera frame",
    )
    p.add_argument(
        "--depth-topic",
        default=None,
        help="depth image topic (sensor_msgs/Image 16UC1/mono16 mm or 32FC1 m, or a "
        "compressedDepth png); default: the bag's one depth image topic",
    )
    p.add_argument(
        "--camera-info-topic",
        default=None,
        help="its sensor_msgs/CameraInfo; default: the camera_info beside the depth topic",
    )
    p.add_argument(
        "--joint-states-topic",
        default=None,
        help="the arm's sensor_msgs/JointState; default /joint_states",
    )
    p.add_argument(
        "--q",
        type=_floats,
        default=None,
        metavar="Q1,...,Q7",
        help="the arm's joint positions (rad) when the bag has no joint states (e.g. a "
        "RealSense Viewer recording made with the arm at rest); with --depth, default the "
        "robot's home configuration",
    )
    p.add_argument(
        "--hand-eye",
        default=None,
        metavar="FILE",
        help="camera pose in the end-effector frame (panda_hand_tcp), for bags whose tf does "
        'not reach the camera: JSON {"translation": [x,y,z], "rotation": [qx,qy,qz,qw]} or '
        '{"matrix": 4x4}, or a text file of a 4x4 matrix',
    )
    p.add_argument(
        "--base-frame",
        default="panda_link0",
        help="tf frame of the robot base; grasps are given in it (default panda_link0)",
    )
    p.add_argument(
        "--at",
        type=inputs.non_negative_real,
        default=0.0,
        metavar="SECONDS",
        help="use the depth frame nearest this many seconds into the bag (default 0: the first)",
    )
    p.add_argument(
        "--table-height",
        type=inputs.finite,
        default=0.0,
        help="z of the table top in the base frame, m (default 0; 0 in the table frame)",
    )
    p.add_argument(
        "--depth-scale",
        type=inputs.positive_real,
        default=None,
        help="metres per unit of 16-bit depth (default 0.001; RealSense bags: recorded)",
    )
    p.add_argument(
        "--segmentation",
        choices=("euclidean", "organized"),
        default="euclidean",
        help="how the depth is split into objects: euclidean (clusters above the table, "
        "default) or organized (image-space: touching objects apart, bins, walls and mounts "
        "removed; uses --color's edges too)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also record the 3-D view")


def _add_recording_parsers(sub: Any) -> None:
    """Add the ``detect`` and ``plan`` sub-commands to an argparse sub-parser set."""
    det = sub.add_parser(
        "detect",
        help="detect grasps on one frame of a recorded ROS bag or a depth image, write "
        "grasps.json + PNG",
        description="Read one depth frame of a ROS 1 / ROS 2 bag (depth, CameraInfo, joint "
        "states, tf or a hand-eye transform), or a depth image with its intrinsics (--depth, "
        "--intrinsics; the camera pose from --camera-pose, or the table frame fitted to the "
        "depth), segment the objects on the table and run manipulability-GMM grasp "
        "detection. Writes OUT/grasps.json (base frame: centre, yaw, width, height, K, D per "
        "object in pick order) and OUT/detection.png.",
    )
    _add_recording_args(det)
    plan = sub.add_parser(
        "plan",
        help="detect on a recorded frame, plan the best object with TS-RIL, write trajectories",
        description="gdil detect, then plan the pick-and-place of the best-ranked object "
        "(or --object N) with TS-RIL from the recorded arm configuration. Writes the "
        "trajectory as trajectory_msgs/JointTrajectory in a ROS 2 bag (OUT/trajectory, MCAP) "
        "and a ROS 1 bag (OUT/trajectory.bag), as JSON and as a 1 kHz joint-position CSV "
        "for libfranka (OUT/trajectory_1khz.csv), with the detection outputs.",
    )
    _add_recording_args(plan)
    plan.add_argument(
        "--object", type=inputs.non_negative, default=None, help="object index (default: best)"
    )
    plan.add_argument(
        "--place",
        type=_floats3,
        default=None,
        metavar="X,Y,Z",
        help="the surface to put the object down on, base frame m (default 0.45,-0.46,0: "
        "the basket floor of gdil's scene); the release is the grasp's height above the "
        "table plus a clearance above it",
    )
    plan.add_argument(
        "--topic",
        default="/joint_trajectory",
        help="topic of the JointTrajectory in the bags (default /joint_trajectory)",
    )


def _parser() -> argparse.ArgumentParser:
    from .experiments.variants import JUDGES, SCENES, VARIANTS

    ap = _Parser(
        prog="gdil",
        description="GD-IL: manipulability-GMM grasp detection + TS-RIL imitation learning "
        "on a Franka Panda in MuJoCo (headless).",
    )
    debug_help = "show the traceback of an error instead of its one-line message"
    ap.add_argument("--debug", action="store_true", help=debug_help)
    # Also accepted after the subcommand; SUPPRESS keeps a top-level --debug.
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    sub = ap.add_subparsers(dest="command", required=True)
    add_parser = sub.add_parser

    def add_command(name: str, **kw) -> argparse.ArgumentParser:
        return add_parser(name, parents=[common], **kw)

    sub.add_parser = add_command  # every subcommand, also those added later, takes --debug

    demo = sub.add_parser(
        "demo",
        help="run one trial of the default scene, print the metrics, write plots",
        description="Run one full GD-IL pick-and-place trial on a seeded random scene: look, "
        "detect and rank the objects, plan each with TS-RIL, execute in MuJoCo, and print "
        "the metrics table. Plots (joint profiles, end-effector path and velocity, D along "
        "the path with and without the pose optimiser, detected boxes) go to --out.",
    )
    demo.add_argument(
        "--seed", type=inputs.seed, default=0, help="scene and planner seed (default 0)"
    )
    demo.add_argument(
        "--objects", type=_objects, default=(4, 4), help="object count N or LO-HI (default 4)"
    )
    demo.add_argument("--out", default="gdil-out", help="output folder (default gdil-out)")
    demo.add_argument("--video", action="store_true", help="also write an MP4 (needs gdil[video])")
    demo.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    demo.add_argument(
        "--rerun",
        default=None,
        metavar="FILE.rrd",
        help="also record the trial's 3-D view (needs gdil[viz]; open with: rerun FILE.rrd)",
    )
    demo.add_argument("--demos", default=None, metavar="DIR", help=_DEMOS_HELP)

    _add_recording_parsers(sub)  # gdil detect, gdil plan: recorded bags in, trajectories out

    bench = sub.add_parser(
        "bench",
        help="run N seeded trials of the method and its ablations, write a report",
        description="Run seeded multi-object trials for the full method and its ablations "
        "(same seeds) on local processes, serially or on Ray (--backend) and write a "
        "Table-1-style Markdown report. Each trial's row is appended to results.jsonl as it "
        "finishes; a rerun resumes.",
    )
    bench.add_argument(
        "--trials", type=inputs.count, default=20, help="trials per variant (default 20)"
    )
    bench.add_argument("--first-seed", type=inputs.seed, default=0, help="first seed (default 0)")
    bench.add_argument(
        "--objects",
        type=_clutter_objects,
        default=None,
        help="objects per scene, N or LO-HI (default 3-5 on the tabletop, 4-8 in clutter)",
    )
    bench.add_argument(
        "--scenes",
        choices=SCENES,
        default="tabletop",
        help="tabletop (objects standing apart, default) or clutter (touching and leaning "
        "objects, a bin, a wall, a mount; RealSense-like depth noise)",
    )
    bench.add_argument(
        "--variants",
        type=inputs.names(VARIANTS, "variant"),
        default=list(VARIANTS),
        help=f"comma-separated subset of {','.join(VARIANTS)} (default: all)",
    )
    bench.add_argument(
        "--judge",
        type=inputs.names(JUDGES, "judge"),
        default=list(JUDGES),
        help="who keeps the task's books: truth (the scene's), blind (the robot's own looks "
        "and gripper readings, scored by the truth), or truth,blind (default: both, their SR "
        "side by side in the report)",
    )
    bench.add_argument("--out", default="bench-out", help="output folder (default bench-out)")
    bench.add_argument("--demos", default=None, metavar="DIR", help=_DEMOS_HELP)
    _add_backend_args(bench)

    sweep = sub.add_parser(
        "sweep",
        help="run a grid or list of settings x seeds, write results.jsonl and a summary",
        description="Run every (setting, seed) trial of a sweep config (YAML or JSON: grid: "
        "and/or settings: of dotted config keys such as grasp.f_s, pso.n_particles, "
        "dmp.n_basis; seeds:; objects:; variants:). Rows stream into OUT/results.jsonl; "
        "a rerun skips the trials already recorded. Ends with the summary of gdil summary.",
    )
    sweep.add_argument("config", help="sweep config file (.yaml/.yml or .json)")
    sweep.add_argument("--out", default=None, help="output folder (default sweep-out/NAME)")
    sweep.add_argument("--no-summary", action="store_true", help="skip summary.md and plots")
    sweep.add_argument(
        "--retry-failed",
        action="store_true",
        help="rerun the recorded trials that crashed (e.g. a worker that kept dying)",
    )
    _add_backend_args(sweep)

    summary = sub.add_parser(
        "summary",
        help="Table-1 report and plots per setting of a results file",
        description="Turn a results.jsonl of gdil sweep or gdil bench into summary.md (the "
        "Table-1 layout, one row per setting, SR with 95% Wilson intervals) and PNG plots "
        "(SR, CT, manipulability, RMSE per setting).",
    )
    summary.add_argument("results", help="a results.jsonl file")
    summary.add_argument("--out", default=None, help="output folder (default: beside RESULTS)")

    from .experiments.teach import add_parser as add_teach

    add_teach(sub)  # gdil teach: teaching recordings in, demonstrations out
    from .live.cli import add_parser as add_ros

    add_ros(sub, _objects)  # gdil ros sim / node / rviz: the live loop on ROS 1
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gdil`` console script; returns the exit status."""
    from .experiments.trials import BackendUnavailableError

    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    args.argv = argv
    try:
        return _run(args)
    except KeyboardInterrupt:
        if args.debug:
            traceback.print_exc()
        print(_interrupted(args), file=sys.stderr)
        return EXIT_INTERRUPTED
    except (InvalidInputError, BackendUnavailableError, GdilError) as exc:
        if isinstance(exc, GdilError) and not isinstance(exc, InvalidInputError):
            if args.command not in ("detect", "plan", "ros"):  # the input's fault, not gdil's
                raise
        if args.debug:
            traceback.print_exc()
        message = " ".join(str(exc).split())  # one line, whatever the exception holds
        print(f"gdil {args.command}: error: {message}", file=sys.stderr)
        return EXIT_USAGE


def _interrupted(args: argparse.Namespace) -> str:
    """The message of Ctrl-C: what was kept and, for bench/sweep, how to resume."""
    results = getattr(args, "results_path", None)
    if results is None:
        return f"gdil {args.command}: interrupted"
    from .experiments.trials import load_results

    n = len(load_results(results)) if results.exists() else 0
    kept = "1 finished trial is" if n == 1 else f"{n} finished trials are"
    again = shlex.join(["gdil", *args.argv])
    end_bar = "" if args.no_progress else "\n"  # the progress bar has no newline yet
    return (
        f"{end_bar}gdil {args.command}: interrupted; {kept} kept in {results}; "
        f"to resume, run the same command again: {again}"
    )


def _run(args: argparse.Namespace) -> int:
    if args.command == "demo":
        from .experiments.demo import demo

        out = inputs.output_dir(args.out)
        text = demo(
            seed=args.seed,
            n_objects=args.objects,
            out_dir=out,
            plots=not args.no_plots,
            video=args.video,
            rerun=args.rerun,
            demos=args.demos,
        )
        print(text)
        return 0
    if args.command == "teach":
        from .experiments.teach import run

        return run(args)
    if args.command == "ros":
        from .live.cli import run as run_ros

        return run_ros(args)
    if args.command in ("detect", "plan"):
        from .io.commands import run_detect, run_plan

        print((run_detect if args.command == "detect" else run_plan)(args))
        return 0
    if args.command == "bench":
        from .experiments.trials import bench

        inputs.check_seed_range(args.first_seed, args.trials, "--first-seed/--trials")
        if args.objects is None:
            args.objects = (4, 8) if args.scenes == "clutter" else (3, 5)
        elif args.scenes == "tabletop" and args.objects[1] > 6:
            raise CommandLineError(
                f"--objects: the tabletop holds at most 6 objects, got {args.objects[1]} "
                "(--scenes clutter draws up to 10)"
            )
        out = inputs.output_dir(args.out)
        args.results_path = out / "results.jsonl"
        text = bench(
            args.trials,
            variants=args.variants,
            first_seed=args.first_seed,
            min_objects=args.objects[0],
            max_objects=args.objects[1],
            processes=args.processes,
            out_dir=out,
            progress=not args.no_progress,
            backend=args.backend,
            address=args.address,
            max_retries=args.max_retries,
            demos=args.demos,
            judges=args.judge,
            scenes=args.scenes,
        )
        print(text)
        print(f"\nreport: {out / 'report.md'}", file=sys.stderr)
        return 0
    if args.command == "sweep":
        from .experiments.sweep import load_sweep, run_sweep

        cfg = load_sweep(args.config)
        out = inputs.output_dir(args.out or Path("sweep-out") / cfg.name)
        args.results_path = out / "results.jsonl"
        text = run_sweep(
            cfg,
            out,
            backend=args.backend,
            processes=args.processes,
            address=args.address,
            max_retries=args.max_retries,
            progress=not args.no_progress,
            summary=not args.no_summary,
            retry_failed=args.retry_failed,
        )
        print(text)
        print(f"\nresults: {out / 'results.jsonl'}", file=sys.stderr)
        return 0
    if args.command == "summary":
        from .experiments.sweep import write_summary
        from .experiments.trials import load_results, skipped_note

        path = Path(args.results)
        inputs.read_text(path)  # missing, unreadable or empty: one line, exit 2
        skipped: list[tuple[int, str]] = []
        if not load_results(path, skipped=skipped):
            raise InputFileError(path, f"no valid result rows; {skipped_note(skipped)}")
        out = inputs.output_dir(args.out or path.parent)
        print(write_summary(path, out))
        print(f"\nsummary: {out / 'summary.md'}", file=sys.stderr)
        return 0
    return EXIT_USAGE


if __name__ == "__main__":
    raise SystemExit(main())
