"""Time gdil against its reference peers in one run and print one table.

Each topic lives in ``benches/compare_<topic>.py`` and exposes
``run(quick: bool) -> list[Row]``; this script collects them, prints a
Markdown table of medians and ratios, and writes it to ``--out``.

Usage: ``python benches/compare.py [--quick] [--only gmm,dtw] [--out bench-out/compare.md]``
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
    """Median wall time of ``fn()`` over ``repeat`` rounds (each looped to ``min_time``)."""
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        n, t0 = 0, time.perf_counter()
        while True:
            fn()
            n += 1
            dt = time.perf_counter() - t0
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
    ap.add_argument("--only", default="", help="comma-separated topics (e.g. gmm,dtw)")
    ap.add_argument("--out", default="bench-out/compare.md", help="where to write the table")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    only = {t for t in args.only.split(",") if t} or None
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}",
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
