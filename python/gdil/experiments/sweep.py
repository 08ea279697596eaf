"""Setting sweeps: ``gdil sweep CONFIG.yaml`` and ``gdil summary RESULTS.jsonl`` (issue 8).

A sweep compares settings of the grasp detector and the planners over seeded
random scenes. Its config (YAML, or JSON) lists the settings — a ``grid``
(every combination of the listed values), an explicit ``settings`` list, or
both (each explicit setting combined with every grid point) — and the seeds;
every (setting, variant, seed) is one trial, run by any backend of
:mod:`gdil.evaluation` and recorded as one row of ``results.jsonl``::

    name: fs-sweep
    seeds: 20                 # or [0, 3, 7], or {first: 100, count: 20}
    objects: 3-5              # N, "LO-HI" or [LO, HI]
    variants: [gdil]          # optional (default gdil): ablations of issue 6
    grid:
      grasp.f_s: [1.0, 1.25, 1.5]
      grasp.k_max: [6, 8]
    settings:                 # optional explicit list (id optional)
      - {id: small-swarm, pso.n_particles: 40}
      - {id: paper, variant: gdil}

A setting key is ``NAMESPACE.FIELD`` on the real configuration objects
(``grasp.f_s``, ``pso.n_particles``, ``dmp.n_basis``…; the namespaces are
listed in :mod:`gdil.experiments.settings`, the one place that applies
overrides). Unknown namespaces or fields are rejected before anything runs,
with the valid names in the message. A setting's overrides apply on top of
its variant's (:mod:`gdil.experiments.variants`).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..inputs import SEED_MAX, load_document
from .metrics import TrialResult, summarize
from .plots import _plt
from .settings import SweepConfigError, apply_settings, valid_keys
from .trials import (
    TrialSpec,
    group_labels,
    load_results,
    report,
    result_key,
    run_trials,
    skipped_note,
)
from .variants import VARIANTS

__all__ = [
    "Setting",
    "SweepConfig",
    "SweepConfigError",
    "apply_settings",
    "load_sweep",
    "parse_sweep",
    "run_sweep",
    "valid_keys",
    "write_summary",
]

TOP_LEVEL_KEYS = ("name", "seeds", "objects", "variant", "variants", "grid", "settings")


# ------------------------------------------------------------ sweep configs
@dataclass(frozen=True)
class Setting:
    """One setting of a sweep: an id, the dotted overrides and the variant."""

    id: str
    overrides: dict[str, Any]
    variant: str = "gdil"


@dataclass(frozen=True)
class SweepConfig:
    """A parsed sweep: settings × seeds (seed-major order, so a partial sweep is balanced)."""

    name: str
    settings: tuple[Setting, ...]
    seeds: tuple[int, ...]
    min_objects: int = 3
    max_objects: int = 5

    def specs(self) -> list[TrialSpec]:
        return [
            TrialSpec(seed, s.variant, self.min_objects, self.max_objects, s.id, s.overrides)
            for seed in self.seeds
            for s in self.settings
        ]

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "seeds": list(self.seeds),
            "objects": [self.min_objects, self.max_objects],
            "settings": [{"id": s.id, "variant": s.variant, **s.overrides} for s in self.settings],
        }


def _seeds(v: Any) -> tuple[int, ...]:
    if isinstance(v, bool):
        raise SweepConfigError(f"seeds: expected a count, a list or {{first, count}}, got {v!r}")
    if isinstance(v, int):
        if v < 1:
            raise SweepConfigError(f"seeds: the count must be ≥ 1, got {v}")
        return tuple(range(v))
    if isinstance(v, Mapping):
        extra = set(v) - {"first", "count"}
        if extra or "count" not in v:
            raise SweepConfigError(f"seeds: expected {{first: INT, count: INT}}, got {dict(v)}")
        first, count = v.get("first", 0), v["count"]
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in (first, count)):
            raise SweepConfigError(f"seeds: first and count must be integers, got {dict(v)}")
        if count < 1:
            raise SweepConfigError(f"seeds: count must be ≥ 1, got {count}")
        if not 0 <= first <= first + count - 1 <= SEED_MAX:
            raise SweepConfigError(f"seeds: {first}..{first + count - 1} leave [0, {SEED_MAX}]")
        return tuple(range(first, first + count))
    if isinstance(v, list) and v:
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in v):
            raise SweepConfigError(f"seeds: a list of seeds must hold integers, got {v}")
        if len(set(v)) != len(v):
            raise SweepConfigError(f"seeds: duplicated seeds in {v}")
        bad = [x for x in v if not 0 <= x <= SEED_MAX]
        if bad:
            raise SweepConfigError(f"seeds: {bad} outside [0, {SEED_MAX}]")
        return tuple(v)
    raise SweepConfigError(f"seeds: expected a count, a list or {{first, count}}, got {v!r}")


def _objects(v: Any) -> tuple[int, int]:
    if isinstance(v, int) and not isinstance(v, bool):
        lo = hi = v
    elif isinstance(v, str):
        a, _, b = v.partition("-")
        try:
            lo, hi = int(a), int(b or a)
        except ValueError as exc:
            raise SweepConfigError(f"objects: expected N, 'LO-HI' or [LO, HI], got {v!r}") from exc
    elif isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) for x in v):
        lo, hi = v
    else:
        raise SweepConfigError(f"objects: expected N, 'LO-HI' or [LO, HI], got {v!r}")
    if not 1 <= lo <= hi <= 6:
        raise SweepConfigError(f"objects: counts must satisfy 1 <= LO <= HI <= 6, got {v!r}")
    return lo, hi


def _auto_id(overrides: Mapping[str, Any]) -> str:
    if not overrides:
        return "default"
    return ",".join(f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in overrides.items())


def _check_variant(v: Any, where: str) -> str:
    if v not in VARIANTS:
        raise SweepConfigError(f"{where}: unknown variant {v!r}; choose from {list(VARIANTS)}")
    return v


def parse_sweep(doc: Any, *, name: str = "sweep") -> SweepConfig:
    """Validate a sweep document (the loaded YAML/JSON mapping) into a :class:`SweepConfig`."""
    if not isinstance(doc, Mapping):
        raise SweepConfigError(f"a sweep config must be a mapping, got {type(doc).__name__}")
    unknown = [k for k in doc if k not in TOP_LEVEL_KEYS]
    if unknown:
        raise SweepConfigError(
            f"unknown top-level key(s) {unknown}; valid keys: {', '.join(TOP_LEVEL_KEYS)} "
            "(setting keys such as grasp.f_s go under grid: or settings:)"
        )
    if "seeds" not in doc:
        raise SweepConfigError("seeds: missing (a count, a list of seeds or {first, count})")
    seeds = _seeds(doc["seeds"])
    lo, hi = _objects(doc.get("objects", "3-5"))
    if "variant" in doc and "variants" in doc:
        raise SweepConfigError("give either variant: or variants:, not both")
    variants = doc.get("variants", [doc.get("variant", "gdil")])
    if isinstance(variants, str):
        variants = [variants]
    if not isinstance(variants, list) or not variants:
        raise SweepConfigError(f"variants: expected a non-empty list, got {variants!r}")
    variants = [_check_variant(v, "variants") for v in variants]

    grid = doc.get("grid") or {}
    if not isinstance(grid, Mapping):
        raise SweepConfigError(f"grid: expected a mapping KEY: [VALUES], got {grid!r}")
    axes = []
    for k, vals in grid.items():
        vals = vals if isinstance(vals, list) else [vals]
        if not vals:
            raise SweepConfigError(f"grid: {k} has no values")
        axes.append([(k, v) for v in vals])
    points = [dict(p) for p in itertools.product(*axes)] if axes else [{}]

    explicit = doc.get("settings")
    if explicit is None:
        explicit = [{}]
    if not isinstance(explicit, list) or not explicit:
        raise SweepConfigError(f"settings: expected a non-empty list of mappings, got {explicit!r}")

    settings: list[Setting] = []
    for i, entry in enumerate(explicit):
        if not isinstance(entry, Mapping):
            raise SweepConfigError(f"settings[{i}]: expected a mapping, got {entry!r}")
        entry = dict(entry)
        sid = entry.pop("id", None)
        own_variant = entry.pop("variant", None)
        overlap = set(entry) & set(grid)
        if overlap:
            raise SweepConfigError(f"settings[{i}]: {sorted(overlap)} also on the grid")
        vs = [_check_variant(own_variant, f"settings[{i}]")] if own_variant else variants
        for point in points:
            overrides = {**entry, **point}
            base = str(sid) if sid is not None else None
            if base is None:
                sid_full = _auto_id(overrides)
            else:
                sid_full = base if not point else f"{base},{_auto_id(point)}"
            for v in vs:
                apply_settings(v, overrides)  # unknown keys / bad values fail here, up front
                settings.append(Setting(sid_full, overrides, v))
    seen: dict[tuple[str, str], int] = {}
    for s in settings:
        if (s.id, s.variant) in seen:
            raise SweepConfigError(
                f"duplicate setting id {s.id!r} (variant {s.variant}); give each setting its own id"
            )
        seen[(s.id, s.variant)] = 1
    return SweepConfig(str(doc.get("name", name)), tuple(settings), seeds, lo, hi)


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and validate a sweep config (``.yaml``/``.yml`` needs PyYAML; ``.json`` does not).

    Raises :class:`gdil.errors.InputFileError` for a missing, unreadable, empty
    or garbled file (with the line), :class:`SweepConfigError` (prefixed with
    the file's name) for content that cannot be run.
    """
    path = Path(path)
    doc = load_document(path)
    try:
        return parse_sweep(doc, name=path.stem)
    except SweepConfigError as exc:
        raise SweepConfigError(f"{path}: {exc}") from exc


def run_sweep(
    config: SweepConfig | str | Path,
    out_dir: str | Path | None = None,
    *,
    backend: str = "processes",
    processes: int = 2,
    address: str | None = None,
    max_retries: int = 2,
    progress: bool = True,
    summary: bool = True,
    retry_failed: bool = False,
) -> str:
    """Run every trial of a sweep (resuming ``out_dir/results.jsonl``); returns the report.

    ``retry_failed``: rerun the recorded trials that crashed (see
    :func:`gdil.evaluation.run_trials`).
    """
    cfg = config if isinstance(config, SweepConfig) else load_sweep(config)
    out = Path(out_dir) if out_dir is not None else Path("sweep-out") / cfg.name
    out.mkdir(parents=True, exist_ok=True)
    _check_resume(cfg, out / "results.jsonl")
    (out / "sweep.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    results = run_trials(
        cfg.specs(),
        out / "results.jsonl",
        processes=processes,
        progress=progress,
        backend=backend,
        address=address,
        max_retries=max_retries,
        retry_failed=retry_failed,
    )
    order = {s.key: i for i, s in enumerate(cfg.specs())}  # the config's order, not finish order
    results.sort(key=lambda r: order.get(result_key(r), len(order)))
    if summary:
        return write_summary(results, out)
    return report(results, by_setting=True)


def _check_resume(cfg: SweepConfig, path: Path) -> None:
    """Refuse to resume into a results file whose setting ids mean other overrides."""
    known = {(s.id, s.variant): s.overrides for s in cfg.settings}
    for r in load_results(path):
        want = known.get((r.setting, r.variant))
        if want is not None and json.loads(json.dumps(want)) != r.settings:
            raise SweepConfigError(
                f"{path}: setting {r.setting!r} was recorded with {r.settings}, the config "
                f"now says {want}; rename the setting or use another --out"
            )


# ------------------------------------------------------------------ summary
def _mean_std(xs: Sequence[float]) -> tuple[float, float]:
    xs = [x for x in xs if math.isfinite(x)]
    if not xs:
        return float("nan"), 0.0
    m = sum(xs) / len(xs)
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs))


def write_summary(results: Sequence[TrialResult] | str | Path, out_dir: str | Path) -> str:
    """``gdil summary``: the Table-1 report per setting (``summary.md``) and its PNG plots.

    Plots (one bar per setting): object SR with its 95 % Wilson interval
    (``sr.png``), CT per task (``ct.png``), mean manipulability
    (``manipulability.png``) and RMSE (``rmse.png``), the last three with ±1 std.
    """
    skipped: list[tuple[int, str]] = []
    if isinstance(results, (str, Path)):
        results = load_results(Path(results), skipped=skipped)
    results = list(results)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_setting = any(r.setting for r in results)
    labs = group_labels(results, by_setting)
    labels = list(dict.fromkeys(labs))
    groups = {lab: [r for r, lr in zip(results, labs, strict=True) if lr == lab] for lab in labels}
    summaries = [summarize(lab, groups[lab]) for lab in labels]
    lines = [f"# Sweep summary ({len(results)} trials, {len(labels)} settings)", ""]
    if skipped:
        lines += [f"Read {len(results)} rows, {skipped_note(skipped)}.", ""]
    lines.append(report(results, by_setting=by_setting))
    if by_setting:
        lines += ["", "| Report row | Setting | Variant | Overrides |", "|---|---|---|---|"]
        for lab in labels:
            r0 = groups[lab][0]
            ov = ", ".join(f"`{k}={v}`" for k, v in r0.settings.items()) or "—"
            lines.append(f"| {lab} | {r0.setting or 'default'} | {r0.variant} | {ov} |")
    if summaries:
        best = max(summaries, key=lambda s: (s.sr_object, s.sr_task, -s.ct_task_s))
        lo, hi = best.sr_object_ci
        lines += [
            "",
            f"Best object SR: **{best.variant}** ({100 * best.sr_object:.1f} %, "
            f"95 % CI {100 * lo:.0f}–{100 * hi:.0f} %, {best.n_trials} trials).",
        ]
    if results:
        paths = _plots(labels, groups, summaries, out)
        lines += ["", "Plots: " + ", ".join(p.name for p in paths)]
    text = "\n".join(lines)
    (out / "summary.md").write_text(text + "\n")
    return text


def _plots(labels, groups, summaries, out: Path) -> list[Path]:
    plt = _plt()
    x = list(range(len(labels)))
    short = [lab if len(lab) <= 40 else lab[:37] + "…" for lab in labels]
    paths = []

    def bar(name, title, ylabel, values, err):
        fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(labels) + 2), 4.2))
        ax.bar(x, values, yerr=err, capsize=4, color="C0", alpha=0.8)
        ax.set_xticks(x, short, rotation=30, ha="right", fontsize=8)
        ax.set(title=title, ylabel=ylabel)
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)

    sr = [100 * s.sr_object for s in summaries]
    # max(0, ·): at SR = 100 % the Wilson bound equals SR up to rounding (-1e-14),
    # and matplotlib refuses a negative error bar.
    lo = [max(0.0, 100 * (s.sr_object - s.sr_object_ci[0])) for s in summaries]
    hi = [max(0.0, 100 * (s.sr_object_ci[1] - s.sr_object)) for s in summaries]
    bar("sr.png", "Object success rate (95 % Wilson CI)", "SR (%)", sr, [lo, hi])
    for name, title, ylabel, attr, scale in (
        ("ct.png", "Planning time per task (±1 std)", "CT (s)", "ct_s", 1.0),
        ("manipulability.png", "Mean manipulability D (±1 std)", "D", "manipulability", 1.0),
        ("rmse.png", "Tracking RMSE, Eq. 55 (±1 std)", "RMSE (mm)", "rmse_m", 1e3),
    ):
        ms = [
            _mean_std([scale * getattr(r, attr) for r in groups[lab] if not r.error])
            for lab in labels
        ]
        bar(name, title, ylabel, [m for m, _ in ms], [s for _, s in ms])
    return paths
