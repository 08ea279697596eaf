"""The ``gdil`` command line: ``gdil demo``, ``gdil bench``, ``gdil sweep``, ``gdil summary``."""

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
    p.add_argument("--processes", type=int, default=os.cpu_count() or 1, help="worker processes")
    p.add_argument(
        "--max-retries",
        type=int,
        default=DEFAULT_MAX_RETRIES,
        help=f"retries of a trial whose worker died (default {DEFAULT_MAX_RETRIES})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _parser() -> argparse.ArgumentParser:
    from .experiments.variants import VARIANTS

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
        description="Run seeded multi-object trials for the full method and its ablations "
        "(same seeds) on local processes, serially or on Ray (--backend) and write a "
        "Table-1-style Markdown report. Each trial's row is appended to results.jsonl as it "
        "finishes; a rerun resumes.",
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
    bench.add_argument("--out", default="bench-out", help="output folder (default bench-out)")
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
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gdil`` console script."""
    args = _parser().parse_args(argv)
    try:
        return _run(args)
    except Exception as exc:
        from .experiments.settings import SweepConfigError
        from .experiments.trials import BackendUnavailableError

        if isinstance(exc, (BackendUnavailableError, SweepConfigError)):
            print(f"gdil {args.command}: error: {exc}", file=sys.stderr)
            return 2
        raise


def _run(args: argparse.Namespace) -> int:
    if args.command == "demo":
        from .experiments.demo import demo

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
        from .experiments.trials import bench

        text = bench(
            args.trials,
            variants=[v for v in args.variants.split(",") if v],
            first_seed=args.first_seed,
            min_objects=args.objects[0],
            max_objects=args.objects[1],
            processes=max(1, args.processes),
            out_dir=args.out,
            progress=not args.no_progress,
            backend=args.backend,
            address=args.address,
            max_retries=args.max_retries,
        )
        print(text)
        print(f"\nreport: {Path(args.out) / 'report.md'}", file=sys.stderr)
        return 0
    if args.command == "sweep":
        from .experiments.sweep import load_sweep, run_sweep

        cfg = load_sweep(args.config)
        out = Path(args.out) if args.out else Path("sweep-out") / cfg.name
        text = run_sweep(
            cfg,
            out,
            backend=args.backend,
            processes=max(1, args.processes),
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

        path = Path(args.results)
        if not path.is_file():
            print(f"gdil summary: error: no such results file: {path}", file=sys.stderr)
            return 2
        out = Path(args.out) if args.out else path.parent
        print(write_summary(path, out))
        print(f"\nsummary: {out / 'summary.md'}", file=sys.stderr)
        return 0
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
