"""Seeded multi-trial evaluation: ``gdil bench`` (issue 6).

Trials run in worker processes (``spawn``, so no rayon thread pool is ever
forked); every finished trial is appended to ``results.jsonl`` at once, so a
crash or an interruption loses nothing, and a rerun skips the trials already
recorded. The report is a Markdown table in the layout of the paper's Table 1
with one row per variant (the full method and its ablations, on the same seeds).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from .metrics import TrialResult, summarize, table_markdown

#: The full method and the ablations of issue 6, by name.
VARIANTS = ("gdil", "no-optimizer", "no-gmm-criteria", "no-dtw", "lwr-only")


@dataclass(frozen=True)
class TrialSpec:
    """One unit of work: a seeded scene solved by one variant."""

    seed: int
    variant: str = "gdil"
    min_objects: int = 3
    max_objects: int = 5

    @property
    def key(self) -> str:
        return f"{self.variant}/{self.seed}"


def _run_one(spec: TrialSpec) -> dict:
    """Worker entry point: never raises, a crash becomes a recorded error."""
    t0 = time.perf_counter()
    try:
        from .pipeline import run_trial

        result = run_trial(
            spec.seed,
            variant=spec.variant,
            n_objects=(spec.min_objects, spec.max_objects),
        )
    except Exception as exc:  # noqa: BLE001 - recorded, never lost
        result = TrialResult(
            seed=spec.seed,
            variant=spec.variant,
            n_objects=0,
            error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=5)}",
        )
    result.wall_s = time.perf_counter() - t0
    return result.to_dict()


def load_results(path: Path) -> list[TrialResult]:
    """Read a results file (one JSON object per line; torn last lines are skipped)."""
    out = []
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        try:
            out.append(TrialResult.from_dict(json.loads(line)))
        except (json.JSONDecodeError, TypeError, KeyError):
            continue
    return out


def _progress(done: int, total: int, t0: float, stream=sys.stderr) -> None:
    width = 30
    frac = done / total if total else 1.0
    bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
    eta = (time.perf_counter() - t0) / done * (total - done) if done else 0.0
    stream.write(f"\r[{bar}] {done}/{total} trials, eta {eta:5.0f} s")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_trials(
    specs: Sequence[TrialSpec],
    results_path: Path,
    *,
    processes: int = 2,
    progress: bool = True,
    runner: Callable[[TrialSpec], dict] = _run_one,
) -> list[TrialResult]:
    """Run ``specs`` (skipping those already in ``results_path``) and return all results."""
    results_path.parent.mkdir(parents=True, exist_ok=True)
    done_keys = {f"{r.variant}/{r.seed}" for r in load_results(results_path)}
    todo = [s for s in specs if s.key not in done_keys]
    t0 = time.perf_counter()
    with results_path.open("a") as fh:

        def record(row: dict) -> None:
            fh.write(json.dumps(row) + "\n")
            fh.flush()

        if processes <= 1:
            for i, spec in enumerate(todo, 1):
                record(runner(spec))
                if progress:
                    _progress(i, len(todo), t0)
        else:
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(max_workers=processes, mp_context=ctx) as pool:
                pending = {pool.submit(runner, s): s for s in todo}
                n = 0
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        spec = pending.pop(fut)
                        try:
                            row = fut.result()
                        except Exception as exc:  # worker died (killed, OOM)
                            row = TrialResult(
                                seed=spec.seed,
                                variant=spec.variant,
                                n_objects=0,
                                error=f"worker died: {type(exc).__name__}: {exc}",
                            ).to_dict()
                        record(row)
                        n += 1
                        if progress:
                            _progress(n, len(todo), t0)
    wanted = {s.key for s in specs}
    return [r for r in load_results(results_path) if f"{r.variant}/{r.seed}" in wanted]


def report(results: Sequence[TrialResult], variants: Sequence[str] | None = None) -> str:
    """The Table-1-style Markdown report of ``results``, one row per variant."""
    names = list(variants or dict.fromkeys(r.variant for r in results))
    summaries = [summarize(v, [r for r in results if r.variant == v]) for v in names]
    return table_markdown(summaries)


def bench(
    n_trials: int = 20,
    *,
    variants: Sequence[str] = VARIANTS,
    first_seed: int = 0,
    min_objects: int = 3,
    max_objects: int = 5,
    processes: int = 2,
    out_dir: str | Path = "bench-out",
    progress: bool = True,
) -> str:
    """Run ``n_trials`` seeded trials of every variant and write ``report.md``.

    Returns the Markdown report (also written to ``out_dir/report.md``; the
    per-trial rows are in ``out_dir/results.jsonl``).
    """
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"variants: unknown {unknown}; choose from {list(VARIANTS)}")
    out = Path(out_dir)
    specs = [
        TrialSpec(seed, v, min_objects, max_objects)
        for seed in range(first_seed, first_seed + n_trials)
        for v in variants
    ]
    results = run_trials(specs, out / "results.jsonl", processes=processes, progress=progress)
    text = report(results, variants)
    (out / "report.md").write_text(text + "\n")
    return text
