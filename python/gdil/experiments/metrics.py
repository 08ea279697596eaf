"""Evaluation metrics of spec §6: CT, ET, mean manipulability, RMSE (Eq. 55), SR.

A trial is one multi-object pick-and-place task; its objects succeed or fail
individually (the paper's SR is most plausibly counted per object grasp, spec
§7.4 note 3), and the task succeeds when every object does. The loop records
the task (:class:`gdil.plan.TaskLog`); :func:`trial_result` turns it into
the metrics of one trial, :func:`summarize` aggregates trials.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..geometry import rmse
from ..plan.loop import FAILURE_REASONS, ObjectOutcome, TaskLog
from ..plan.phases import PHASE_LABELS, PHASES, PLANNING_PHASES


@dataclass
class TrialResult:
    """Metrics of one seeded trial (one row of the results file)."""

    seed: int
    variant: str
    n_objects: int
    objects: list[ObjectOutcome] = field(default_factory=list)
    ct_s: float = 0.0  # wall-clock planning time of the whole task (the render excluded)
    et_s: float = 0.0  # simulated execution time of the whole task
    manipulability: float = 0.0  # mean D along the executed path
    rmse_m: float = 0.0  # Eq. 55 over every executed vs planned waypoint
    wall_s: float = 0.0  # total wall time of the trial (planning + simulation)
    error: str = ""  # set when the trial itself crashed
    setting: str = ""  # setting id of a sweep ("" = defaults)
    settings: dict = field(default_factory=dict)  # its dotted config overrides
    host: str = ""  # machine that ran the trial
    phases_s: dict = field(default_factory=dict)  # the task's wall time by phase (plan.phases)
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


#: The fields of a results row that depend on the machine and the moment; a
#: seeded trial repeats every other field bit for bit (objects: their ``ct_s``).
WALL_CLOCK_FIELDS = ("ct_s", "wall_s", "host", "phases_s")


def without_wall_clock(row: dict) -> dict:
    """A results row (:meth:`TrialResult.to_dict`) without its :data:`WALL_CLOCK_FIELDS`."""
    out = {k: v for k, v in row.items() if k not in WALL_CLOCK_FIELDS}
    out["objects"] = [{k: v for k, v in o.items() if k != "ct_s"} for o in row.get("objects", [])]
    return out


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
        phases_s=dict(log.phases_s),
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
    # Mean seconds per task of each phase of gdil.plan.phases.PHASES (over the
    # trials that recorded them; empty when none did).
    phases_s: dict[str, float] = field(default_factory=dict)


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


def _phases(trials: Sequence[TrialResult]) -> dict[str, float]:
    timed = [t.phases_s for t in trials if t.phases_s]
    return {p: _mean([ph.get(p, 0.0) for ph in timed]) for p in PHASES} if timed else {}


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
        phases_s=_phases(ok),
    )


@dataclass(frozen=True)
class Column:
    """One column of a report table: its header, its cell of a :class:`Summary`, its alignment."""

    header: str
    cell: Callable[[Summary], str]
    align: str = "---:"


def _ci(p: float, ci: tuple[float, float]) -> str:
    return f"{100 * p:.1f} [{100 * ci[0]:.0f}–{100 * ci[1]:.0f}]"


def _failures(s: Summary) -> str:
    return ", ".join(f"{k}: {v}" for k, v in sorted(s.failures.items())) or "—"


#: The main table, in the layout of the paper's Table 1 (append a Column to extend it).
RESULT_COLUMNS: list[Column] = [
    Column("Variant", lambda s: s.variant, "---"),
    Column("Trials", lambda s: str(s.n_trials)),
    Column("CT/task (s)", lambda s: f"{s.ct_task_s:.4f}"),
    Column("CT/object (s)", lambda s: f"{s.ct_object_s:.4f}"),
    Column("ET (s)", lambda s: f"{s.et_s:.2f}"),
    Column("Manipulability", lambda s: f"{s.manipulability:.4f}"),
    Column("RMSE (mm)", lambda s: f"{s.rmse_m * 1e3:.3f}"),
    Column("SR object (%) [95% CI]", lambda s: _ci(s.sr_object, s.sr_object_ci)),
    Column("SR task (%) [95% CI]", lambda s: _ci(s.sr_task, s.sr_task_ci)),
    Column("failures", _failures, "---"),
]

#: The planned joint curves: medians per pick of ObjectOutcome's motion measures.
MOTION_COLUMNS: list[Column] = [
    Column("Variant", lambda s: s.variant, "---"),
    Column("peak v ratio", lambda s: f"{s.motion['peak_velocity']:.2f}"),
    Column("peak a ratio", lambda s: f"{s.motion['peak_acceleration']:.2f}"),
    Column("peak j ratio", lambda s: f"{s.motion['peak_jerk']:.2f}"),
    Column("within v, a, j limits (%)", lambda s: f"{100 * s.motion['within_limits']:.0f}"),
    Column(
        "inside position limits (%)",
        lambda s: f"{100 * s.motion.get('inside_position_limits', float('nan')):.0f}",
    ),
    Column("joint path (rad)", lambda s: f"{s.motion['path_length']:.2f}"),
    Column("reversals / 100 wp", lambda s: f"{s.motion['reversals']:.0f}"),
]


def _phase_cell(phase: str) -> Callable[[Summary], str]:
    def cell(s: Summary) -> str:
        v = s.phases_s.get(phase, float("nan"))
        if phase not in PLANNING_PHASES:
            return f"{v:.3f}"
        ct = sum(s.phases_s.get(p, 0.0) for p in PLANNING_PHASES)
        return f"{v:.3f} ({100 * v / ct:.0f} %)" if ct > 0 else f"{v:.3f}"

    return cell


#: Where the time of a task goes (gdil.plan.phases): seconds per task, share of CT.
PHASE_COLUMNS: list[Column] = [
    Column("Variant", lambda s: s.variant, "---"),
    Column("CT/task (s)", lambda s: f"{s.ct_task_s:.3f}"),
    *(Column(PHASE_LABELS[p], _phase_cell(p)) for p in PHASES),
]


def markdown_table(
    columns: Sequence[Column],
    summaries: Sequence[Summary],
    keep: Callable[[Summary], bool] = lambda s: True,
) -> list[str]:
    """The lines of a Markdown table with one row per kept summary."""
    lines = [
        "| " + " | ".join(c.header for c in columns) + " |",
        "|" + "|".join(c.align for c in columns) + "|",
    ]
    lines += ["| " + " | ".join(c.cell(s) for c in columns) + " |" for s in summaries if keep(s)]
    return lines


def table_markdown(summaries: Sequence[Summary]) -> str:
    """A Markdown table in the layout of the paper's Table 1, plus SR detail, the
    planned joint curves and where the planning time goes."""
    lines = markdown_table(RESULT_COLUMNS, summaries)
    lines += [
        "",
        "Planned joint curves, medians per pick (ratios to Franka's limits at 1 kHz):",
        "",
        *markdown_table(MOTION_COLUMNS, summaries, lambda s: bool(s.motion)),
    ]
    if any(s.phases_s for s in summaries):
        lines += [
            "",
            "Where the time goes, mean s per task (share of CT). CT = detection + look posture "
            "+ TS-RIL and pose optimisation + time scaling; sensing (the simulator's render "
            "of the camera images) is not planning and is not in CT:",
            "",
            *markdown_table(PHASE_COLUMNS, summaries, lambda s: bool(s.phases_s)),
        ]
    return "\n".join(lines)


@dataclass
class JudgedPair:
    """One variant judged two ways (issue 24): by the scene's truth and by the blind
    judge, both scored by the truth (:mod:`gdil.experiments.judging`)."""

    variant: str
    truth: Summary
    blind: Summary
    trials: Sequence[TrialResult]  # the blind-judged trials

    def _ok(self) -> list[TrialResult]:
        return [t for t in self.trials if not t.error]

    @property
    def picks_per_object(self) -> float:
        ok = self._ok()
        n = sum(t.n_objects for t in ok)
        return sum(t.picks for t in ok) / n if n else float("nan")

    @property
    def false_picks(self) -> int:
        return sum(t.false_picks for t in self._ok())

    @property
    def judged_placed(self) -> str:
        ok = self._ok()
        return f"{sum(t.blind_placed for t in ok)} / {sum(t.n_success for t in ok)}"


def _sr(s: Summary) -> str:
    return _ci(s.sr_object, s.sr_object_ci) if s.n_trials else "—"


#: The blind judge's SR beside the truth judge's (append a Column to extend it).
BLIND_COLUMNS: list[Column] = [
    Column("Variant", lambda p: p.variant, "---"),
    Column("Trials", lambda p: str(p.blind.n_trials)),
    Column("SR object, truth judge (%) [95% CI]", lambda p: _sr(p.truth)),
    Column("SR object, blind judge (%) [95% CI]", lambda p: _sr(p.blind)),
    Column(
        "SR task truth / blind (%)",
        lambda p: (
            (f"{100 * p.truth.sr_task:.1f}" if p.truth.n_trials else "—")
            + f" / {100 * p.blind.sr_task:.1f}"
        ),
    ),
    Column("picks / object (blind)", lambda p: f"{p.picks_per_object:.2f}"),
    Column("false picks", lambda p: str(p.false_picks)),
    Column("judged placed / placed (blind)", lambda p: p.judged_placed),
    Column("failures (blind)", lambda p: _failures(p.blind), "---"),
]


def blind_markdown(pairs: Sequence[JudgedPair]) -> str:
    """The blind judge's SR beside the truth judge's, one row per :class:`JudgedPair`.

    Both are scored by the truth: the blind judge only drives the loop, so a
    false object costs its picks.
    """
    head = [
        "The loop driven by the blind judge (gdil.plan.BlindJudge: the robot's looks and "
        "gripper readings), scored by the scene's truth, beside the loop judged by the truth:",
        "",
    ]
    return "\n".join(head + markdown_table(BLIND_COLUMNS, pairs))  # type: ignore[arg-type]


__all__ = [
    "BLIND_COLUMNS",
    "FAILURE_REASONS",
    "JudgedPair",
    "MOTION_COLUMNS",
    "PHASE_COLUMNS",
    "RESULT_COLUMNS",
    "Column",
    "ObjectOutcome",
    "Summary",
    "WALL_CLOCK_FIELDS",
    "TrialResult",
    "blind_markdown",
    "markdown_table",
    "summarize",
    "table_markdown",
    "trial_result",
    "wilson_interval",
    "without_wall_clock",
]
