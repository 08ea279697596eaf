"""Evaluation metrics of spec §6: CT, ET, mean manipulability, RMSE (Eq. 55), SR.

A trial is one multi-object pick-and-place task; its objects succeed or fail
individually (the paper's SR is most plausibly counted per object grasp, spec
§7.4 note 3), and the task succeeds when every object does. The loop records
the task (:class:`gdil.plan.TaskLog`); :func:`trial_result` turns it into
the metrics of one trial, :func:`summarize` aggregates trials.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..geometry import rmse
from ..plan.loop import FAILURE_REASONS, ObjectOutcome, TaskLog


@dataclass
class TrialResult:
    """Metrics of one seeded trial (one row of the results file)."""

    seed: int
    variant: str
    n_objects: int
    objects: list[ObjectOutcome] = field(default_factory=list)
    ct_s: float = 0.0  # wall-clock planning time of the whole task
    et_s: float = 0.0  # simulated execution time of the whole task
    manipulability: float = 0.0  # mean D along the executed path
    rmse_m: float = 0.0  # Eq. 55 over every executed vs planned waypoint
    wall_s: float = 0.0  # total wall time of the trial (planning + simulation)
    error: str = ""  # set when the trial itself crashed
    setting: str = ""  # setting id of a sweep ("" = defaults)
    settings: dict = field(default_factory=dict)  # its dotted config overrides
    host: str = ""  # machine that ran the trial
    # The loop's judge (issue 24): "truth" (the scene's) or "blind" (gdil.plan.BlindJudge,
    # scored by the truth: objects are the scene's real ones).
    judge: str = "truth"
    false_picks: int = 0  # blind: picks of detections that were no real object
    blind_objects: int = 0  # blind: objects the blind judge named
    blind_placed: int = 0  # blind: of those, judged to be in the basket
    picks: int = 0  # picks executed in the task
    scenes: str = "tabletop"  # "tabletop" or "clutter" (gdil.experiments.trial.trial_scene)

    @property
    def failure(self) -> str:
        """Why the trial failed: its error's first line, else its objects' failure reasons."""
        if self.error:
            return self.error.splitlines()[0] if self.error.strip() else "error"
        reasons = dict.fromkeys(o.reason or "error" for o in self.objects if not o.success)
        return ", ".join(reasons)

    @property
    def n_success(self) -> int:
        return sum(o.success for o in self.objects)

    @property
    def success(self) -> bool:
        return not self.error and self.n_objects > 0 and self.n_success == self.n_objects

    def to_dict(self) -> dict:
        d = asdict(self)
        d["n_success"] = self.n_success
        d["success"] = self.success
        d["failure"] = self.failure
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrialResult:
        objs = [ObjectOutcome(**o) for o in d.get("objects", [])]
        keep = {k: d[k] for k in cls.__dataclass_fields__ if k in d and k != "objects"}
        return cls(objects=objs, **keep)


def trial_result(log: TaskLog, *, seed: int = 0, variant: str = "") -> TrialResult:
    """The metrics of one task: CT and ET as recorded, mean D (Eq. 26) over the
    executed waypoints of every pick, RMSE (Eq. 55) of their TCP positions
    against the planned ones."""
    done = [p for p in log.picks if len(p.executed_tcp)]
    d = np.concatenate([p.executed_d for p in done]) if done else np.zeros(0)
    err = (
        rmse(
            np.concatenate([p.executed_tcp for p in done]),
            np.concatenate([p.planned_tcp for p in done]),
            finite=False,
        )
        if done
        else 0.0
    )
    return TrialResult(
        seed=seed,
        variant=variant,
        n_objects=len(log.outcomes),
        objects=list(log.outcomes),
        ct_s=log.ct_s,
        et_s=log.et_s,
        manipulability=float(np.mean(d)) if len(d) else 0.0,
        rmse_m=err,
    )


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success proportion k/n."""
    if n == 0:
        return (0.0, 0.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class Summary:
    """Aggregates of several trials of one variant (one Table-1 row)."""

    variant: str
    n_trials: int
    n_objects: int
    ct_task_s: float
    ct_object_s: float
    et_s: float
    manipulability: float
    rmse_m: float
    sr_object: float
    sr_task: float
    sr_object_ci: tuple[float, float]
    sr_task_ci: tuple[float, float]
    failures: dict[str, int]
    # Medians over planned picks of ObjectOutcome's motion measures, and the
    # share of picks within the limits.
    motion: dict[str, float] = field(default_factory=dict)


MOTION_MEASURES = (
    "peak_velocity",
    "peak_acceleration",
    "peak_jerk",
    "path_length",
    "reversals",
    "position_margin",
)


def _motion(objects: Sequence[ObjectOutcome]) -> dict[str, float]:
    planned = [o for o in objects if np.isfinite(o.path_length)]
    out = {
        k: float(np.median([getattr(o, k) for o in planned])) if planned else float("nan")
        for k in MOTION_MEASURES
    }
    out["within_limits"] = (
        float(np.mean([o.within_limits for o in planned])) if planned else float("nan")
    )
    # Position limits apart: a curve may respect v, a, j and still leave a limit.
    out["inside_position_limits"] = (
        float(np.mean([o.position_margin >= 0.0 for o in planned])) if planned else float("nan")
    )
    return out


def _mean(xs: Sequence[float]) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def summarize(variant: str, trials: Iterable[TrialResult]) -> Summary:
    """Average the metrics of ``trials`` (crashed trials count as failures)."""
    ts = list(trials)
    ok = [t for t in ts if not t.error]
    n_obj = sum(t.n_objects for t in ts)
    n_obj_ok = sum(t.n_success for t in ts)
    n_task_ok = sum(t.success for t in ts)
    per_obj_ct = [o.ct_s for t in ok for o in t.objects]
    failures: dict[str, int] = {}
    for t in ts:
        if t.error:
            failures["error"] = failures.get("error", 0) + max(t.n_objects, 1)
        for o in t.objects:
            if not o.success:
                failures[o.reason or "error"] = failures.get(o.reason or "error", 0) + 1
    return Summary(
        variant=variant,
        n_trials=len(ts),
        n_objects=n_obj,
        ct_task_s=_mean([t.ct_s for t in ok]),
        ct_object_s=_mean(per_obj_ct),
        et_s=_mean([t.et_s for t in ok]),
        manipulability=_mean([t.manipulability for t in ok]),
        rmse_m=_mean([t.rmse_m for t in ok]),
        sr_object=n_obj_ok / n_obj if n_obj else 0.0,
        sr_task=n_task_ok / len(ts) if ts else 0.0,
        sr_object_ci=wilson_interval(n_obj_ok, n_obj),
        sr_task_ci=wilson_interval(n_task_ok, len(ts)),
        failures=failures,
        motion=_motion([o for t in ok for o in t.objects]),
    )


def table_markdown(summaries: Sequence[Summary]) -> str:
    """A Markdown table in the layout of the paper's Table 1, plus SR detail."""
    lines = [
        "| Variant | Trials | CT/task (s) | CT/object (s) | ET (s) | Manipulability "
        "| RMSE (mm) | SR object (%) [95% CI] | SR task (%) [95% CI] | failures |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in summaries:
        fails = ", ".join(f"{k}: {v}" for k, v in sorted(s.failures.items())) or "—"
        lo, hi = s.sr_object_ci
        tlo, thi = s.sr_task_ci
        lines.append(
            f"| {s.variant} | {s.n_trials} | {s.ct_task_s:.4f} | {s.ct_object_s:.4f} "
            f"| {s.et_s:.2f} | {s.manipulability:.4f} | {s.rmse_m * 1e3:.3f} "
            f"| {100 * s.sr_object:.1f} [{100 * lo:.0f}–{100 * hi:.0f}] "
            f"| {100 * s.sr_task:.1f} [{100 * tlo:.0f}–{100 * thi:.0f}] | {fails} |"
        )
    lines += [
        "",
        "Planned joint curves, medians per pick (ratios to Franka's limits at 1 kHz):",
        "",
        "| Variant | peak v ratio | peak a ratio | peak j ratio | within v, a, j limits (%) "
        "| inside position limits (%) | joint path (rad) | reversals / 100 wp |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in summaries:
        m = s.motion
        if not m:
            continue
        lines.append(
            f"| {s.variant} | {m['peak_velocity']:.2f} | {m['peak_acceleration']:.2f} "
            f"| {m['peak_jerk']:.2f} | {100 * m['within_limits']:.0f} "
            f"| {100 * m.get('inside_position_limits', float('nan')):.0f} "
            f"| {m['path_length']:.2f} | {m['reversals']:.0f} |"
        )
    return "\n".join(lines)


def blind_markdown(pairs: Sequence[tuple[Summary, Summary, Sequence[TrialResult]]]) -> str:
    """The blind judge's SR beside the truth judge's, per variant (issue 24).

    ``pairs``: per variant, (summary of the truth-judged trials, summary of the
    blind-judged ones, the blind-judged trials). Both are scored by the truth:
    the blind judge only drives the loop, so a false object costs its picks.
    """
    lines = [
        "The loop driven by the blind judge (gdil.plan.BlindJudge: the robot's looks and "
        "gripper readings), scored by the scene's truth, beside the loop judged by the truth:",
        "",
        "| Variant | Trials | SR object, truth judge (%) [95% CI] | SR object, blind judge (%) "
        "[95% CI] | SR task truth / blind (%) | picks / object (blind) | false picks "
        "| judged placed / placed (blind) | failures (blind) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for truth, blind, trials in pairs:
        ok = [t for t in trials if not t.error]
        n_obj = sum(t.n_objects for t in ok)
        picks = sum(t.picks for t in ok)
        fails = ", ".join(f"{k}: {v}" for k, v in sorted(blind.failures.items())) or "—"

        def sr(s: Summary) -> str:
            if not s.n_trials:
                return "—"
            lo, hi = s.sr_object_ci
            return f"{100 * s.sr_object:.1f} [{100 * lo:.0f}–{100 * hi:.0f}]"

        task = (
            f"{100 * truth.sr_task:.1f} / {100 * blind.sr_task:.1f}"
            if truth.n_trials
            else f"— / {100 * blind.sr_task:.1f}"
        )
        lines.append(
            f"| {blind.variant} | {blind.n_trials} | {sr(truth)} | {sr(blind)} | {task} "
            f"| {picks / n_obj if n_obj else float('nan'):.2f} "
            f"| {sum(t.false_picks for t in ok)} "
            f"| {sum(t.blind_placed for t in ok)} / {sum(t.n_success for t in ok)} | {fails} |"
        )
    return "\n".join(lines)


__all__ = [
    "FAILURE_REASONS",
    "blind_markdown",
    "ObjectOutcome",
    "Summary",
    "TrialResult",
    "summarize",
    "table_markdown",
    "trial_result",
    "wilson_interval",
]
