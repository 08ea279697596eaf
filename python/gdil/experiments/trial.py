"""One seeded trial of the GD-IL loop on the MuJoCo scene (the runner of every backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plan.loop import GDIL, TaskLog
from ..sim import MujocoEnvironment, SceneJudge, random_scene
from ..sim.builder import Scene
from .factory import build_gdil
from .metrics import TrialResult, trial_result

__all__ = ["run_on_scene", "run_trial", "trial_scene"]


def trial_scene(seed: int, n_objects: int | tuple[int, int] = (3, 5)) -> Scene:
    """The scene of trial ``seed``: its object count (within ``n_objects``) follows the seed."""
    lo, hi = (n_objects, n_objects) if isinstance(n_objects, int) else n_objects
    n = int(np.random.default_rng(seed).integers(lo, hi + 1))
    return random_scene(n, seed)


def run_on_scene(
    gdil: GDIL,
    scene: Scene,
    *,
    seed: int = 0,
    variant: str = "",
    video: str | Path | None = None,
) -> tuple[TrialResult, TaskLog]:
    """Run ``gdil`` on ``scene`` (a :class:`~gdil.sim.MujocoEnvironment` judged by a
    :class:`~gdil.sim.SceneJudge`); returns the metrics and the task log.

    ``video``: also write an MP4 of the trial from the scene's ``view`` camera there.
    """
    with MujocoEnvironment(scene, robot=gdil.robot, video=video) as env:
        log = gdil.run(env, SceneJudge(env))
    return trial_result(log, seed=seed, variant=variant), log


def run_trial(
    seed: int,
    *,
    variant: str = "gdil",
    n_objects: int | tuple[int, int] = (3, 5),
    record: bool = False,
    gdil: GDIL | None = None,
    video: str | Path | None = None,
) -> TrialResult | tuple[TrialResult, TaskLog]:
    """One seeded trial: the scene, the number of objects and the planners all follow ``seed``.

    ``gdil``: the loop to run (default: :func:`~gdil.experiments.factory.build_gdil`
    of ``variant``). ``record``: also return the task log.
    """
    scene = trial_scene(seed, n_objects)
    g = build_gdil(variant) if gdil is None else gdil
    result, log = run_on_scene(g, scene, seed=seed, variant=variant, video=video)
    return (result, log) if record else result
