"""The ``gdil`` command line: ``gdil demo`` and ``gdil bench``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _objects(text: str) -> tuple[int, int]:
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected N or LO-HI, got {text!r}") from exc
    if not 1 <= a <= b <= 6:
        raise argparse.ArgumentTypeError("object counts must satisfy 1 <= LO <= HI <= 6")
    return a, b


def _parser() -> argparse.ArgumentParser:
    from .evaluation import VARIANTS

    ap = argparse.ArgumentParser(
        prog="gdil",
        description="GD-IL: manipulability-GMM grasp detection + TS-RIL imitation learning "
        "on a Franka Panda in MuJoCo (headless).",
    )
    sub = ap.add_subparsers(dest="command", required=True)

    demo = sub.add_parser(
        "demo",
        help="run one trial of the default scene, print the metrics, write plots",
        description="Run one full GD-IL pick-and-place trial on a seeded random scene: look, "
        "detect and rank the objects, plan each with TS-RIL, execute in MuJoCo, and print "
        "the metrics table. Plots (joint profiles, end-effector path and velocity, D along "
        "the path with and without the pose optimiser, detected boxes) go to --out.",
    )
    demo.add_argument("--seed", type=int, default=0, help="scene and planner seed (default 0)")
    demo.add_argument(
        "--objects", type=_objects, default=(4, 4), help="object count N or LO-HI (default 4)"
    )
    demo.add_argument("--out", default="gdil-out", help="output folder (default gdil-out)")
    demo.add_argument("--video", action="store_true", help="also write an MP4 (needs gdil[video])")
    demo.add_argument("--no-plots", action="store_true", help="skip the PNG plots")

    bench = sub.add_parser(
        "bench",
        help="run N seeded trials of the method and its ablations, write a report",
        description="Run seeded multi-object trials in parallel processes for the full "
        "method and its ablations (same seeds) and write a Table-1-style Markdown report. "
        "Each trial's row is appended to results.jsonl as it finishes; a rerun resumes.",
    )
    bench.add_argument("--trials", type=int, default=20, help="trials per variant (default 20)")
    bench.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    bench.add_argument(
        "--objects", type=_objects, default=(3, 5), help="objects per scene, N or LO-HI (3-5)"
    )
    bench.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated subset of {','.join(VARIANTS)} (default: all)",
    )
    bench.add_argument(
        "--processes", type=int, default=os.cpu_count() or 1, help="worker processes"
    )
    bench.add_argument("--out", default="bench-out", help="output folder (default bench-out)")
    bench.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gdil`` console script."""
    args = _parser().parse_args(argv)
    if args.command == "demo":
        from .pipeline import demo

        text = demo(
            seed=args.seed,
            n_objects=args.objects,
            out_dir=Path(args.out),
            plots=not args.no_plots,
            video=args.video,
        )
        print(text)
        return 0
    if args.command == "bench":
        from .evaluation import bench

        text = bench(
            args.trials,
            variants=[v for v in args.variants.split(",") if v],
            first_seed=args.first_seed,
            min_objects=args.objects[0],
            max_objects=args.objects[1],
            processes=max(1, args.processes),
            out_dir=args.out,
            progress=not args.no_progress,
        )
        print(text)
        print(f"\nreport: {Path(args.out) / 'report.md'}", file=sys.stderr)
        return 0
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
