"""Seeded multi-trial evaluation: ``gdil bench`` and ``gdil sweep`` (issues 6, 8).

One runner, three schedulers. :func:`run_spec` runs one :class:`TrialSpec`
(a seeded scene solved by one variant under one setting of the config
overrides) and returns its row; it never raises, a crash becomes a recorded
error. :func:`run_trials` skips the specs already in the results file and
hands the rest to a backend, which only schedules: ``serial`` (this process),
``processes`` (a ``spawn`` pool, so no rayon thread pool is ever forked) or
``ray`` (each trial a Ray task, local instance or an existing cluster).
Every finished trial is appended to ``results.jsonl`` at once, so a crash or
an interruption loses nothing, and a rerun skips the trials already recorded
(keyed by setting, variant and seed: no loss, no duplicates).

A worker that dies mid-trial (killed, out of memory) gets its trial retried
up to ``max_retries`` times; after that the trial is recorded as failed with
the reason and the run goes on.

The report is a Markdown table in the layout of the paper's Table 1 with one
row per variant (or per setting of a sweep), all on the same seeds.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError
from ..learn.teaching import load_demonstration_set
from .factory import build_gdil
from .metrics import JudgedPair, TrialResult, blind_markdown, summarize, table_markdown
from .trial import run_trial
from .variants import JUDGES, SCENES, VARIANTS

#: The schedulers of :func:`run_trials`.
BACKENDS = ("processes", "serial", "ray")

#: Retries of a trial whose worker died (processes and Ray backends).
DEFAULT_MAX_RETRIES = 2

RAY_EXTRA_HINT = "install the extra: pip install 'gdil[ray]'"


class BackendUnavailableError(RuntimeError):
    """A backend's optional dependency is missing (e.g. Ray without ``gdil[ray]``)."""


@dataclass(frozen=True)
class TrialSpec:
    """One unit of work: a seeded scene solved by one variant under one setting.

    Attributes:
        seed: scene, object count and planner seed.
        variant: one of :data:`VARIANTS`.
        min_objects, max_objects: objects per scene (drawn from ``seed``).
        setting: the setting's id in a sweep ("" = the defaults, ``gdil bench``).
        settings: dotted config overrides of the setting (``{"grasp.f_s": 1.5}``,
            see :mod:`gdil.sweep`); empty = the variant's defaults.
        judge: who keeps the task's books, ``"truth"`` or ``"blind"``
            (:func:`gdil.experiments.trial.run_on_scene`).
        scenes: ``"tabletop"`` or ``"clutter"`` (:func:`gdil.experiments.trial.trial_scene`).
    """

    seed: int
    variant: str = "gdil"
    min_objects: int = 3
    max_objects: int = 5
    setting: str = ""
    settings: Mapping[str, Any] = field(default_factory=dict, hash=False, compare=False)
    judge: str = "truth"
    scenes: str = "tabletop"

    @property
    def key(self) -> str:
        return trial_key(self.setting, self.variant, self.seed, self.judge, self.scenes)


def trial_key(
    setting: str, variant: str, seed: int, judge: str = "truth", scenes: str = "tabletop"
) -> str:
    """The resume key of a trial: ``variant/seed`` (bench) or ``setting/variant/seed``;
    a blind-judged trial's variant is ``variant@blind``, a cluttered scene's seed
    ``clutter:seed``."""
    if judge != "truth":
        variant = f"{variant}@{judge}"
    where = f"{scenes}:{seed}" if scenes != "tabletop" else str(seed)
    return f"{setting}/{variant}/{where}" if setting else f"{variant}/{where}"


def result_key(r: TrialResult) -> str:
    return trial_key(r.setting, r.variant, r.seed, r.judge, r.scenes)


def _failed_row(spec: TrialSpec, error: str, wall_s: float = 0.0) -> dict:
    r = TrialResult(
        seed=spec.seed,
        variant=spec.variant,
        n_objects=0,
        error=error,
        setting=spec.setting,
        settings=dict(spec.settings),
        host=socket.gethostname(),
        wall_s=wall_s,
        judge=spec.judge,
        scenes=spec.scenes,
    )
    return r.to_dict()


def run_spec(spec: TrialSpec) -> dict:
    """Run one trial and return its row (the one runner of every backend).

    Never raises: a crash becomes a row with ``error`` set. Deterministic in
    everything but the wall-clock fields (``ct_s``, ``wall_s``, ``host``).
    """
    t0 = time.perf_counter()
    try:
        gdil = build_gdil(spec.variant, spec.settings)
        result = run_trial(
            spec.seed,
            variant=spec.variant,
            n_objects=(spec.min_objects, spec.max_objects),
            gdil=gdil,
            judge=spec.judge,
            scenes=spec.scenes,
        )
    except Exception as exc:  # noqa: BLE001 - recorded, never lost
        return _failed_row(
            spec,
            f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=5)}",
            time.perf_counter() - t0,
        )
    result.setting = spec.setting
    result.settings = dict(spec.settings)
    result.host = socket.gethostname()
    result.wall_s = time.perf_counter() - t0
    return result.to_dict()


# Kept for callers of the issue-6 harness.
_run_one = run_spec

Runner = Callable[[TrialSpec], dict]


# What TrialResult.to_dict writes: the fields and the derived success columns.
_ROW_FIELDS = frozenset(TrialResult(0, "", 0).to_dict())


def _parse_row(line: str) -> TrialResult:
    """One results line as a :class:`TrialResult`; ``ValueError`` says why it is not one."""
    try:
        d = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not valid JSON ({exc.msg})") from None
    if not isinstance(d, dict):
        raise ValueError(f"not a JSON object ({type(d).__name__})")
    unknown = sorted(set(d) - _ROW_FIELDS)
    if unknown:
        raise ValueError(f"unknown fields {', '.join(unknown)}")
    missing = [k for k in ("seed", "variant", "n_objects") if k not in d]
    if missing:
        raise ValueError(f"missing fields {', '.join(missing)}")
    try:
        return TrialResult.from_dict(d)
    except (TypeError, KeyError, AttributeError) as exc:
        raise ValueError(f"malformed objects ({exc})") from None


def _rows(
    path: Path, skipped: list[tuple[int, str]] | None = None
) -> Iterator[tuple[str, TrialResult]]:
    """(line, parsed row) of a results file; torn, garbled or foreign lines are skipped.

    ``skipped`` collects ``(line number, reason)`` of every skipped line.
    """
    if not path.exists():
        return
    text = path.read_bytes().decode("utf-8", errors="replace")
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = _parse_row(line)
        except ValueError as exc:
            if skipped is not None:
                skipped.append((i, str(exc)))
            continue
        yield line, row


def load_results(path: Path, *, skipped: list[tuple[int, str]] | None = None) -> list[TrialResult]:
    """Read a results file (one JSON object per line); bad lines are skipped.

    ``skipped`` collects ``(line number, reason)`` of every skipped line (see
    :func:`skipped_note`).
    """
    return [r for _, r in _rows(Path(path), skipped)]


def skipped_note(skipped: Sequence[tuple[int, str]], shown: int = 3) -> str:
    """``"skipped 2 bad rows: line 3 not valid JSON (…); line 7 unknown fields foo"``."""
    if not skipped:
        return ""
    parts = [f"line {i} {why}" for i, why in skipped[:shown]]
    if len(skipped) > shown:
        parts.append(f"{len(skipped) - shown} more")
    rows = "row" if len(skipped) == 1 else "rows"
    return f"skipped {len(skipped)} bad {rows}: " + "; ".join(parts)


def _progress(done: int, total: int, t0: float, stream=sys.stderr) -> None:
    width = 30
    frac = done / total if total else 1.0
    bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
    eta = (time.perf_counter() - t0) / done * (total - done) if done else 0.0
    stream.write(f"\r[{bar}] {done}/{total} trials, eta {eta:5.0f} s")
    if done == total:
        stream.write("\n")
    stream.flush()


# ------------------------------------------------------------------ backends
# A backend only schedules: ``run(specs, runner)`` yields ``(spec, row)`` as
# each trial finishes (in completion order), exactly once per spec.


class SerialBackend:
    """Every trial in this process, one after the other."""

    name = "serial"

    def run(self, specs: Sequence[TrialSpec], runner: Runner) -> Iterator[tuple[TrialSpec, dict]]:
        for spec in specs:
            yield spec, runner(spec)


class ProcessBackend:
    """A pool of ``spawn`` worker processes on this machine.

    A worker that dies breaks the whole pool, and every trial then in flight
    with it. Those trials are rerun one at a time in a fresh single-worker
    pool, where a death is attributable: the culprit is retried up to
    ``max_retries`` times in all and then recorded as failed; its innocent
    neighbours just finish. The pool is rebuilt for the remaining trials.
    """

    name = "processes"

    def __init__(self, processes: int = 2, max_retries: int = DEFAULT_MAX_RETRIES) -> None:
        self.processes = max(1, int(processes))
        self.max_retries = max(0, int(max_retries))

    def _pool_run(self, specs: list[TrialSpec], runner: Runner, workers: int):
        """Yield ``(spec, row)`` of finished trials; return (died, never started)."""
        ctx = mp.get_context("spawn")
        queue = specs[::-1]  # pop() from the end keeps the submission order
        pending: dict[Any, TrialSpec] = {}
        died: list[TrialSpec] = []
        broken = False
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
        try:
            while (queue or pending) and not broken:
                while queue and len(pending) < 2 * workers:
                    spec = queue.pop()
                    pending[pool.submit(runner, spec)] = spec
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    spec = pending.pop(fut)
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        died.append(spec)
                        continue
                    except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable row
                        row = _worker_died(spec, exc, 0)
                    yield spec, row
            if broken:
                for fut, spec in pending.items():
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        yield spec, fut.result()
                    else:
                        died.append(spec)
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)
        return died, queue[::-1]

    def run(self, specs: Sequence[TrialSpec], runner: Runner) -> Iterator[tuple[TrialSpec, dict]]:
        todo = list(specs)
        while todo:
            died, todo = yield from self._pool_run(todo, runner, self.processes)
            for spec in died:  # alone in a pool, a death is the trial's own
                for _ in range(self.max_retries):
                    again, _ = yield from self._pool_run([spec], runner, 1)
                    if not again:
                        break
                else:
                    yield spec, _worker_died(spec, _ABRUPT, self.max_retries)


_ABRUPT = BrokenProcessPool("a worker process terminated abruptly (killed or out of memory)")


def _worker_died(spec: TrialSpec, exc: BaseException, retries: int) -> dict:
    msg = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
    return _failed_row(spec, f"worker died (after {retries} retries): {msg}")


def _is_loopback(address: str | None) -> bool:
    """No address (a new local instance) or one on this machine's loopback interface."""
    if address is None:
        return True
    host = address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


def _import_ray(local: bool = False):
    """Import Ray with its network-facing extras off (usage stats).

    ``local``: the instance is (or will be) on the loopback interface, so make
    Ray use the loopback address for this node too (Ray otherwise swaps a
    loopback address for the machine's outward one; it reads the switch when it
    is first imported).
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if local and "ray" not in sys.modules:
        # Ray's own switch for a single-machine instance: the node address is
        # the loopback one and every Ray socket binds to it.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError as exc:
        raise BackendUnavailableError(
            f"the ray backend needs Ray, which is not installed: {RAY_EXTRA_HINT}"
        ) from exc
    return ray


def init_ray(
    address: str | None = None,
    num_cpus: int | None = None,
    *,
    max_retries: int = DEFAULT_MAX_RETRIES,
):
    """Start (no ``address``) or join (``address``) a Ray instance; returns ``ray``.

    A local instance gets ``num_cpus`` (default: this machine's cores), no
    dashboard and loopback-only sockets (nothing is reachable from outside and
    nothing phones home: usage stats are off), provided Ray was not imported
    before by something else; trials its memory monitor kills are retried
    ``max_retries`` times too (``RAY_task_oom_retries``, unless set). Does
    nothing when Ray is already initialised in this process.
    """
    ray = _import_ray(local=_is_loopback(address))
    if ray.is_initialized():
        return ray
    if address is None:
        os.environ.setdefault("RAY_task_oom_retries", str(max(0, int(max_retries))))
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    if address is None:
        ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1, **kw)
    else:
        ray.init(address=address, **kw)
    return ray


def _gdil_trial(runner: Runner, spec: TrialSpec) -> dict:
    """The Ray task: any runner (a plain function, a ``functools.partial``…) on one spec."""
    return runner(spec)


class RayBackend:
    """Each trial a Ray task (``max_retries`` on worker death), streamed with ``ray.wait``.

    ``address``: an existing cluster (``ray://…`` or ``host:port``, or
    ``"auto"``); ``None`` starts a local instance with ``num_cpus`` (default:
    this machine's cores) and shuts it down afterwards. If Ray is already
    initialised in this process, that session is used and left running.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        max_retries: int = DEFAULT_MAX_RETRIES,
        max_in_flight: int | None = None,
    ) -> None:
        _import_ray(local=_is_loopback(address))  # fail early, with the install hint
        self.address = address
        self.num_cpus = num_cpus
        self.max_retries = max(0, int(max_retries))
        self.max_in_flight = max_in_flight

    def run(self, specs: Sequence[TrialSpec], runner: Runner) -> Iterator[tuple[TrialSpec, dict]]:
        import ray  # noqa: F401 - imported by _import_ray in __init__

        owned = not ray.is_initialized()
        init_ray(self.address, self.num_cpus, max_retries=self.max_retries)
        try:
            task = ray.remote(max_retries=self.max_retries, retry_exceptions=False)(_gdil_trial)
            rx = ray.exceptions
            died = tuple(
                getattr(rx, n)
                for n in (
                    "WorkerCrashedError",
                    "OutOfMemoryError",
                    "NodeDiedError",
                    "LocalRayletDiedError",
                )
                if hasattr(rx, n)
            )
            window = self.max_in_flight or max(
                4, 2 * int(ray.cluster_resources().get("CPU", 1) or 1)
            )
            queue = list(specs)[::-1]
            pending: dict[Any, TrialSpec] = {}
            try:
                while queue or pending:
                    while queue and len(pending) < window:
                        spec = queue.pop()
                        pending[task.remote(runner, spec)] = spec
                    done, _ = ray.wait(list(pending), num_returns=1)
                    for ref in done:
                        spec = pending.pop(ref)
                        try:
                            row = ray.get(ref)
                        except died as exc:  # retries exhausted
                            row = _worker_died(spec, exc, self.max_retries)
                        except Exception as exc:  # noqa: BLE001 - e.g. a runner that raised
                            row = _failed_row(spec, f"ray task failed: {type(exc).__name__}: {exc}")
                        yield spec, row
            finally:
                for ref in pending:  # interrupted: drop what is still queued
                    ray.cancel(ref, force=True)
        finally:
            if owned:
                ray.shutdown()


def make_backend(
    backend: str = "processes",
    *,
    processes: int = 2,
    address: str | None = None,
    num_cpus: int | None = None,
    max_retries: int = DEFAULT_MAX_RETRIES,
):
    """The scheduler named ``backend`` (one of :data:`BACKENDS`)."""
    if backend == "serial":
        return SerialBackend()
    if backend == "processes":
        return SerialBackend() if processes <= 1 else ProcessBackend(processes, max_retries)
    if backend == "ray":
        return RayBackend(address, num_cpus=num_cpus, max_retries=max_retries)
    raise ValueError(f"backend: unknown {backend!r}; choose from {list(BACKENDS)}")


# -------------------------------------------------------------------- runner
def run_trials(
    specs: Sequence[TrialSpec],
    results_path: Path,
    *,
    processes: int = 2,
    progress: bool = True,
    runner: Runner = run_spec,
    backend: str | Any = "processes",
    address: str | None = None,
    max_retries: int = DEFAULT_MAX_RETRIES,
    retry_failed: bool = False,
) -> list[TrialResult]:
    """Run ``specs`` (skipping those already in ``results_path``) and return all their results.

    ``backend``: a name of :data:`BACKENDS` (with ``processes`` workers, Ray's
    ``address``) or a backend object. Rows are appended and flushed as trials
    finish; the returned results are those of ``specs``, in the file's order.
    ``retry_failed``: first drop the recorded rows of ``specs`` that crashed
    (``error`` set, e.g. a worker that kept dying) so that they run again.
    """
    results_path = Path(results_path)
    results_path.parent.mkdir(parents=True, exist_ok=True)
    sched = (
        make_backend(backend, processes=processes, address=address, max_retries=max_retries)
        if isinstance(backend, str)
        else backend
    )
    wanted = {s.key for s in specs}
    if retry_failed:
        _drop_rows(results_path, lambda r: bool(r.error) and result_key(r) in wanted)
    skipped: list[tuple[int, str]] = []
    done_keys = {result_key(r) for r in load_results(results_path, skipped=skipped)}
    if skipped:
        print(f"{results_path}: {skipped_note(skipped)} (their trials run again)", file=sys.stderr)
    todo, seen = [], set(done_keys)
    for s in specs:
        if s.key not in seen:  # also drops duplicated specs
            seen.add(s.key)
            todo.append(s)
    t0 = time.perf_counter()
    if todo:
        _end_torn_line(results_path)
        with results_path.open("a") as fh:
            for n, (_spec, row) in enumerate(sched.run(todo, runner), 1):
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                if progress:
                    _progress(n, len(todo), t0)
    return [r for r in load_results(results_path) if result_key(r) in wanted]


def _end_torn_line(path: Path) -> None:
    """Terminate a torn last line (a crash mid-write) so the next row starts a line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with path.open("rb+") as fh:
        fh.seek(-1, os.SEEK_END)
        if fh.read(1) != b"\n":
            fh.write(b"\n")


def _drop_rows(path: Path, drop: Callable[[TrialResult], bool]) -> int:
    """Rewrite ``path`` (atomically) without the rows ``drop`` selects and torn lines."""
    keep, dropped = [], 0
    for line, r in _rows(path):
        if drop(r):
            dropped += 1
        else:
            keep.append(line)
    if dropped:
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text("".join(line + "\n" for line in keep))
        os.replace(tmp, path)
    return dropped


def group_labels(results: Sequence[TrialResult], by_setting: bool) -> list[str]:
    """The report row of each result: its variant, or its setting id (with the
    variant when the results mix variants)."""
    if not by_setting:
        return [r.variant for r in results]
    mixed = len({r.variant for r in results}) > 1
    return [f"{r.setting or 'default'} · {r.variant}" if mixed else r.setting for r in results]


def report(
    results: Sequence[TrialResult],
    variants: Sequence[str] | None = None,
    *,
    by_setting: bool | None = None,
) -> str:
    """The Table-1-style Markdown report of ``results``.

    One row per variant, or (``by_setting``, default: when any result has a
    setting id) one row per setting and variant, in first-seen order.
    """
    if by_setting is None:
        by_setting = any(r.setting for r in results)
    blind = [r for r in results if r.judge == "blind"]
    if blind:  # the main table is the truth-judged loop's; the blind judge's SR beside it
        truth = [r for r in results if r.judge != "blind"]
        names = list(variants or dict.fromkeys(r.variant for r in results))
        pairs = [
            JudgedPair(
                v,
                summarize(v, [r for r in truth if r.variant == v]),
                summarize(v, [r for r in blind if r.variant == v]),
                [r for r in blind if r.variant == v],
            )
            for v in names
        ]
        head = report(truth, variants, by_setting=by_setting) if truth else ""
        return (head + "\n\n" if head else "") + blind_markdown(pairs)
    if by_setting:
        labs = group_labels(results, True)
        summaries = [
            summarize(lab, [r for r, lr in zip(results, labs, strict=True) if lr == lab])
            for lab in dict.fromkeys(labs)
        ]
        return table_markdown(summaries)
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
    backend: str = "processes",
    address: str | None = None,
    max_retries: int = DEFAULT_MAX_RETRIES,
    demos: str | Path | None = None,
    judges: Sequence[str] = JUDGES,
    scenes: str = "tabletop",
) -> str:
    """Run ``n_trials`` seeded trials of every variant and write ``report.md``.

    Returns the Markdown report (also written to ``out_dir/report.md``; the
    per-trial rows are in ``out_dir/results.jsonl``). ``demos``: a directory of
    taught demonstrations (``gdil teach --out``) every variant learns from instead
    of the synthetic ones (the ``gdil.demos`` setting; use its own ``out_dir``:
    the resume key is variant and seed). ``judges``: run the loop with the scene's
    truth keeping the books, with the blind judge (:class:`gdil.plan.BlindJudge`,
    scored by the truth), or both (the report puts their SR side by side).
    ``scenes``: ``"tabletop"`` or ``"clutter"`` (:func:`gdil.experiments.trial.trial_scene`;
    RealSense-like depth noise in clutter).
    """
    if scenes not in SCENES:
        raise InvalidInputError(f"scenes: unknown {scenes!r}; choose from {list(SCENES)}")
    bad = [j for j in judges if j not in JUDGES]
    if bad or not judges:
        raise InvalidInputError(f"judges: unknown {bad}; choose from {list(JUDGES)}")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise InvalidInputError(f"variants: unknown {unknown}; choose from {list(VARIANTS)}")
    if n_trials < 1:
        raise InvalidInputError(f"n_trials: must be ≥ 1, got {n_trials}")
    out = Path(out_dir)
    settings: dict[str, Any] = {}
    if demos is not None:
        load_demonstration_set(demos)  # a bad directory fails here, not in every trial
        settings["gdil.demos"] = str(Path(demos).resolve())
    specs = [
        TrialSpec(seed, v, min_objects, max_objects, "", settings, judge, scenes)
        for seed in range(first_seed, first_seed + n_trials)
        for v in variants
        for judge in judges
    ]
    results = run_trials(
        specs,
        out / "results.jsonl",
        processes=processes,
        progress=progress,
        backend=backend,
        address=address,
        max_retries=max_retries,
    )
    text = report(results, variants, by_setting=False)
    if scenes == "clutter":
        text = f"Cluttered scenes (gdil.sim.clutter_scene, RealSense-like depth).\n\n{text}"
    if demos is not None:
        text = f"Demonstrations taught in {demos}.\n\n{text}"
    (out / "report.md").write_text(text + "\n")
    return text
