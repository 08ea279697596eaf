"""One seeded trial of the GD-IL loop on the MuJoCo scene (the runner of every backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..perception.camera import DepthNoise
from ..perception.segmentation import PerceptionConfig
from ..plan.blind import BlindJudge
from ..plan.loop import GDIL, TaskLog
from ..sim import MujocoEnvironment, SceneJudge, random_scene
from ..sim.builder import Scene
from ..sim.clutter import ClutterConfig, clutter_scene
from .factory import build_gdil
from .judging import Witness, false_picks, truth_outcomes
from .metrics import TrialResult, trial_result
from .variants import JUDGES, SCENES

__all__ = ["run_on_scene", "run_trial", "trial_noise", "trial_perception", "trial_scene"]


def trial_scene(
    seed: int, n_objects: int | tuple[int, int] = (3, 5), scenes: str = "tabletop"
) -> Scene:
    """The scene of trial ``seed``: its object count (within ``n_objects``) follows the seed.

    ``scenes``: ``"tabletop"`` (objects standing apart, :func:`gdil.sim.random_scene`) or
    ``"clutter"`` (touching and leaning objects, fixtures: :func:`gdil.sim.clutter_scene`).
    """
    lo, hi = (n_objects, n_objects) if isinstance(n_objects, int) else n_objects
    if scenes == "clutter":
        return clutter_scene(seed, ClutterConfig(n_objects=(lo, hi)))
    if scenes != "tabletop":
        raise InvalidInputError(f"scenes: must be one of {list(SCENES)}, got {scenes!r}")
    n = int(np.random.default_rng(seed).integers(lo, hi + 1))
    return random_scene(n, seed)


def trial_noise(seed: int, scenes: str = "tabletop") -> DepthNoise | None:
    """The depth noise of trial ``seed``: none on the tabletop, a RealSense D435's in clutter."""
    return DepthNoise.realsense(seed) if scenes == "clutter" else None


def trial_perception(scenes: str = "tabletop") -> PerceptionConfig | None:
    """The segmentation of a trial: the default on the tabletop; in clutter the
    image-space one (``method="organized"``: touching objects apart, fixtures removed)."""
    return PerceptionConfig(method="organized") if scenes == "clutter" else None


def run_on_scene(
    gdil: GDIL,
    scene: Scene,
    *,
    seed: int = 0,
    variant: str = "",
    video: str | Path | None = None,
    judge: str = "truth",
    noise: DepthNoise | None = None,
    perception: PerceptionConfig | None = None,
) -> tuple[TrialResult, TaskLog]:
    """Run ``gdil`` on ``scene`` (a :class:`~gdil.sim.MujocoEnvironment`, its looks
    corrupted by ``noise`` and segmented with ``perception``); returns the metrics and
    the task log.

    ``judge``: ``"truth"`` (a :class:`~gdil.sim.SceneJudge` keeps the books) or
    ``"blind"`` (a :class:`gdil.plan.BlindJudge` drives the loop from the robot's
    own observations; the truth scores the outcome, :mod:`gdil.experiments.judging`).
    ``video``: also write an MP4 of the trial from the scene's ``view`` camera there.
    """
    if judge not in JUDGES:
        raise InvalidInputError(f"judge: must be one of {list(JUDGES)}, got {judge!r}")
    with MujocoEnvironment(
        scene, robot=gdil.robot, video=video, noise=noise, perception=perception
    ) as env:
        truth = SceneJudge(env)
        if judge == "truth":
            log = gdil.run(env, truth)
            result = trial_result(log, seed=seed, variant=variant)
            result.picks = len(log.picks)
            return result, log
        witness = Witness(BlindJudge(env), truth)
        log = gdil.run(env, witness)
        result = trial_result(log, seed=seed, variant=variant)
        result.objects = truth_outcomes(log, witness)
        result.n_objects = len(result.objects)
        result.judge = "blind"
        result.false_picks = false_picks(log, witness)
        result.blind_objects = len(log.outcomes)
        result.blind_placed = sum(o.success for o in log.outcomes)
        result.picks = len(log.picks)
    return result, log


def run_trial(
    seed: int,
    *,
    variant: str = "gdil",
    n_objects: int | tuple[int, int] = (3, 5),
    record: bool = False,
    gdil: GDIL | None = None,
    video: str | Path | None = None,
    judge: str = "truth",
    scenes: str = "tabletop",
) -> TrialResult | tuple[TrialResult, TaskLog]:
    """One seeded trial: the scene, the number of objects and the planners all follow ``seed``.

    ``gdil``: the loop to run (default: :func:`~gdil.experiments.factory.build_gdil`
    of ``variant``). ``record``: also return the task log. ``judge``: see
    :func:`run_on_scene`; ``scenes``: :func:`trial_scene` (and :func:`trial_noise`).
    """
    scene = trial_scene(seed, n_objects, scenes)
    g = build_gdil(variant) if gdil is None else gdil
    result, log = run_on_scene(
        g,
        scene,
        seed=seed,
        variant=variant,
        video=video,
        judge=judge,
        noise=trial_noise(seed, scenes),
        perception=trial_perception(scenes),
    )
    result.scenes = scenes
    return (result, log) if record else result
