"""Trial throughput of the sweep backends (issue 8): serial, local processes, Ray.

Runs the same seeded trials (default: 12 trials of 3-object scenes, the full
method) on each backend into a fresh results file, and prints trials per
minute, the backend start-up share (Ray's local instance), the load average
around each run, and whether the per-trial metrics (CT and wall time aside)
equal the serial backend's.

Usage: ``python benches/sweep_throughput.py [--trials 12] [--objects 3] [--workers 2]
[--backends serial,processes,ray] [--out bench-out/sweep_throughput.md]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from gdil.experiments.metrics import without_wall_clock
from gdil.experiments.trials import (
    ProcessBackend,
    RayBackend,
    SerialBackend,
    TrialSpec,
    init_ray,
    run_trials,
)


def _rows(path: Path) -> dict[str, dict]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {f"{r['variant']}/{r['seed']}": r for r in rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--objects", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2, help="processes / Ray CPUs")
    ap.add_argument("--backends", default="serial,processes,ray")
    ap.add_argument("--out", default="bench-out/sweep_throughput.md")
    args = ap.parse_args(argv)

    specs = [TrialSpec(s, "gdil", args.objects, args.objects) for s in range(args.trials)]
    rows_by: dict[str, dict[str, dict]] = {}
    table = []
    tmp = Path(tempfile.mkdtemp(prefix="gdil-throughput-"))
    for name in [b for b in args.backends.split(",") if b]:
        load0 = os.getloadavg()
        startup = 0.0
        if name == "serial":
            backend = SerialBackend()
        elif name == "processes":
            backend = ProcessBackend(args.workers)
        elif name == "ray":
            t = time.perf_counter()
            ray = init_ray(num_cpus=args.workers)
            startup = time.perf_counter() - t
            backend = RayBackend()
        else:
            raise SystemExit(f"unknown backend {name!r}")
        path = tmp / f"{name}.jsonl"
        t = time.perf_counter()
        run_trials(specs, path, backend=backend, progress=False)
        wall = time.perf_counter() - t
        if name == "ray":
            ray.shutdown()
        load1 = os.getloadavg()
        rows = rows_by[name] = _rows(path)
        errors = sum(bool(r["error"]) for r in rows.values())
        per_trial = sum(r["wall_s"] for r in rows.values()) / max(1, len(rows))
        same = "—"
        if "serial" in rows_by and name != "serial":
            ref = rows_by["serial"]
            same = (
                "yes"
                if all(without_wall_clock(rows[k]) == without_wall_clock(ref[k]) for k in ref)
                and rows.keys() == ref.keys()
                else "NO"
            )
        workers = 1 if name == "serial" else args.workers
        table.append(
            f"| {name} | {workers} | {len(rows)} | {errors} | {wall:.1f} | {startup:.1f} "
            f"| {60 * len(rows) / wall:.2f} | {60 * len(rows) / (wall + startup):.2f} "
            f"| {per_trial:.2f} | {load0[0]:.2f} → {load1[0]:.2f} | {same} |"
        )
        print(table[-1], flush=True)
    head = [
        f"# Sweep throughput: {args.trials} trials of {args.objects}-object scenes (gdil)",
        "",
        f"{platform.node()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        "",
        "| backend | workers | trials | errors | wall (s) | start-up (s) | trials/min "
        "| trials/min incl. start-up | mean trial wall (s) | load avg (1 min) before → after "
        "| rows = serial's |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    text = "\n".join(head + table)
    print("\n" + text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
