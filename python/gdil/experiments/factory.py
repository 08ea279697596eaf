"""Building the GD-IL loop of a named variant, and running one seeded trial."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from ..grasp import GraspConfig, GraspDetector
from ..plan.loop import GDIL, GDILConfig, TrialLog
from ..plan.tsril import TSRIL, TSRILConfig, default_segments
from ..robot.franka import panda
from ..sim import random_scene
from .metrics import TrialResult, summarize, table_markdown
from .plots import write_trial_plots

__all__ = ["VARIANTS", "demo", "make_gdil", "run_trial"]

#: The full method and the ablations of issue 6, by name.
VARIANTS = ("gdil", "no-optimizer", "no-gmm-criteria", "no-dtw", "lwr-only")


def _variant_configs(variant: str) -> tuple[GraspConfig, TSRILConfig]:
    gc, tc = GraspConfig(), TSRILConfig()
    if variant == "gdil":
        pass
    elif variant == "no-optimizer":
        tc = dataclasses.replace(tc, use_optimizer=False)
    elif variant == "no-gmm-criteria":
        gc = dataclasses.replace(gc, use_criteria=False)
    elif variant == "no-dtw":
        tc = dataclasses.replace(tc, use_dtw=False)
    elif variant == "lwr-only":
        tc = dataclasses.replace(tc, forcing="lwr")
    else:
        raise ValueError(f"variant: unknown {variant!r}; choose from {list(VARIANTS)}")
    return gc, tc


def make_gdil(
    variant: str = "gdil",
    config: GDILConfig | None = None,
    *,
    grasp_config: GraspConfig | None = None,
    tsril_config: TSRILConfig | None = None,
) -> GDIL:
    """The GD-IL loop on the Panda with the settings of ``variant`` (or the
    given grasp / TS-RIL configs instead of the variant's)."""
    robot = panda()
    gc, tc = _variant_configs(variant)
    gc, tc = grasp_config or gc, tsril_config or tc
    return GDIL(robot, GraspDetector(robot, gc), TSRIL(robot, default_segments(), tc), config)


def run_trial(
    seed: int,
    *,
    variant: str = "gdil",
    n_objects: int | tuple[int, int] = (3, 5),
    record: bool = False,
    gdil: GDIL | None = None,
    video: str | Path | None = None,
) -> TrialResult | tuple[TrialResult, TrialLog]:
    """One seeded trial: the scene, the number of objects and the planners all follow ``seed``."""
    lo, hi = (n_objects, n_objects) if isinstance(n_objects, int) else n_objects
    n = int(np.random.default_rng(seed).integers(lo, hi + 1))
    scene = random_scene(n, seed)
    g = gdil or make_gdil(variant)
    result, log = g.run(scene, seed=seed, record=record, video=video)
    result.variant = variant
    return (result, log) if record else result


def demo(
    seed: int = 0,
    n_objects: tuple[int, int] = (4, 4),
    out_dir: Path = Path("gdil-out"),
    *,
    plots: bool = True,
    video: bool = False,
) -> str:
    """``gdil demo``: one trial of the default scene; returns the printed report."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    g = make_gdil("gdil")
    video_path = out_dir / "trial.mp4" if video else None
    result, log = run_trial(seed, n_objects=n_objects, record=True, gdil=g, video=video_path)
    wall = time.perf_counter() - t0
    lines = [
        f"GD-IL demo: seed {seed}, {result.n_objects} objects, {wall:.1f} s wall time",
        "",
        table_markdown([summarize("gdil", [result])]),
        "",
        "| object | kind | outcome | D_max | CT (s) |",
        "|---|---|---|---:|---:|",
    ]
    for o in result.objects:
        lines.append(
            f"| {o.name} | {o.kind} | {'basket' if o.success else o.reason} "
            f"| {o.d_max:.4f} | {o.ct_s:.4f} |"
        )
    if plots:
        paths = write_trial_plots(log, out_dir, g.robot)
        lines += ["", "plots:"] + [f"  {p}" for p in paths]
    if video_path is not None:
        lines.append(f"video: {video_path}")
    text = "\n".join(lines)
    (out_dir / "report.md").write_text(text + "\n")
    return text
