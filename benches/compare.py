"""Time gdil against its reference peers in one run and print one table.

Each topic lives in ``benches/compare_<topic>.py`` and exposes
``run(quick: bool) -> list[Row]``; this script collects them, prints a
Markdown table of medians and ratios, and writes it to ``--out``.

Usage: ``python benches/compare.py [--quick] [--cpu-time] [--only gmm,dtw]
[--out bench-out/compare.md]``

``--cpu-time`` (or ``GDIL_BENCH_CPU_TIME=1``) makes :func:`median_time` measure
process CPU time instead of wall time: steadier on a shared machine (run with
``RAYON_NUM_THREADS=1`` so a parallel kernel's CPU time is its one-thread cost).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
# Read when the topics import this module (after main() has parsed --cpu-time).
_clock = time.process_time if os.environ.get("GDIL_BENCH_CPU_TIME") else time.perf_counter


@dataclass
class Row:
    """One benchmark case: gdil's median time against one peer's."""

    case: str
    gdil_s: float
    peer: str
    peer_s: float | None
    note: str = ""

    @property
    def ratio(self) -> float | None:
        return None if self.peer_s is None else self.peer_s / self.gdil_s


def median_time(fn, *, repeat: int = 7, min_time: float = 0.05) -> float:
    """Median time of ``fn()`` over ``repeat`` rounds (each looped to ``min_time``).

    Wall time, or process CPU time under ``--cpu-time``.
    """
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        n, t0 = 0, _clock()
        while True:
            fn()
            n += 1
            dt = _clock() - t0
            if dt >= min_time:
                break
        times.append(dt / n)
    times.sort()
    return times[len(times) // 2]


def _topics(only: set[str] | None):
    for path in sorted(HERE.glob("compare_*.py")):
        topic = path.stem.removeprefix("compare_")
        if only and topic not in only:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(spec)
        assert spec.loader is not None
        spec.loader.exec_module(mod)
        yield topic, mod


def _fmt(t: float | None) -> str:
    if t is None:
        return "n/a"
    return f"{t * 1e3:.3f} ms" if t < 1 else f"{t:.3f} s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller problems, fewer rounds")
    ap.add_argument(
        "--cpu-time", action="store_true", help="time by process CPU time, not wall time"
    )
    ap.add_argument("--only", default="", help="comma-separated topics (e.g. gmm,dtw)")
    ap.add_argument("--out", default="bench-out/compare.md", help="where to write the table")
    args = ap.parse_args(argv)
    if args.cpu_time:
        os.environ["GDIL_BENCH_CPU_TIME"] = "1"
    cpu_time = bool(os.environ.get("GDIL_BENCH_CPU_TIME"))
    sys.path.insert(0, str(HERE))
    only = {t for t in args.only.split(",") if t} or None
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, "
        f"{'CPU' if cpu_time else 'wall'} time, load average {os.getloadavg()[0]:.1f}",
        "",
        "| case | gdil | peer | peer time | ratio (peer/gdil) | note |",
        "|---|---:|---|---:|---:|---|",
    ]
    for topic, mod in _topics(only):
        print(f"[{topic}] ...", file=sys.stderr, flush=True)
        for row in mod.run(args.quick):
            ratio = "n/a" if row.ratio is None else f"{row.ratio:.1f}×"
            lines.append(
                f"| {row.case} | {_fmt(row.gdil_s)} | {row.peer} | {_fmt(row.peer_s)} "
                f"| {ratio} | {row.note} |"
            )
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
