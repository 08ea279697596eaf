"""``gdil demo``: one trial of the default scene, its metrics table and its plots."""

from __future__ import annotations

import time
from pathlib import Path

from ..viz import log_trial
from .factory import build_gdil
from .metrics import summarize, table_markdown
from .plots import write_trial_plots
from .trial import run_on_scene, trial_scene

__all__ = ["demo"]


def demo(
    seed: int = 0,
    n_objects: tuple[int, int] = (4, 4),
    out_dir: Path = Path("gdil-out"),
    *,
    plots: bool = True,
    video: bool = False,
    rerun: str | Path | None = None,
) -> str:
    """Run one trial of the full method; returns the printed report (also ``out_dir/report.md``).

    ``rerun``: also record the trial's 3-D view there (:func:`gdil.viz.log_trial`).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    g = build_gdil("gdil")
    video_path = out_dir / "trial.mp4" if video else None
    scene = trial_scene(seed, n_objects)
    result, log = run_on_scene(g, scene, seed=seed, variant="gdil", video=video_path)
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
    if rerun is not None:
        log_trial(rerun, log)
        lines.append(f"3-D view: {rerun} (open with: rerun {rerun})")
    text = "\n".join(lines)
    (out_dir / "report.md").write_text(text + "\n")
    return text
