"""The one factory of the GD-IL loop: a variant and overrides in, a :class:`~gdil.GDIL` out."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..grasp import GraspConfig, GraspDetector
from ..plan.loop import GDIL, GDILConfig
from ..plan.tsril import TSRIL, TSRILConfig, default_segments
from ..robot.franka import panda
from ..robot.model import Robot
from .settings import Configs, apply_settings

__all__ = ["assemble", "build_gdil", "make_gdil"]


def assemble(
    configs: Configs,
    robot: Robot | None = None,
    demonstrations: Mapping[str, Sequence[Any]] | None = None,
) -> GDIL:
    """The GD-IL loop on ``robot`` (default: the Panda) with ``configs``, learning
    from ``demonstrations`` (or ``gdil.demos``) when given, else synthetic ones."""
    robot = panda() if robot is None else robot
    gdil_cfg, grasp_cfg, tsril_cfg = configs
    detector = GraspDetector(robot, grasp_cfg)
    tsril = TSRIL(robot, default_segments(), tsril_cfg)
    return GDIL(robot, detector, tsril, gdil_cfg, demonstrations=demonstrations)


def build_gdil(variant: str = "gdil", settings: Mapping[str, Any] | None = None) -> GDIL:
    """The GD-IL loop of ``variant`` (:data:`~gdil.experiments.variants.VARIANTS`) with
    the dotted ``settings`` overrides (:mod:`gdil.experiments.settings`) applied."""
    return assemble(apply_settings(variant, settings))


def make_gdil(
    variant: str = "gdil",
    config: GDILConfig | None = None,
    *,
    grasp_config: GraspConfig | None = None,
    tsril_config: TSRILConfig | None = None,
    demonstrations: Mapping[str, Sequence[Any]] | None = None,
) -> GDIL:
    """The GD-IL loop of ``variant``, with the given configs instead of the variant's
    (and ``demonstrations`` to learn from, see :func:`assemble`)."""
    base = apply_settings(variant)
    return assemble(
        Configs(config or base.gdil, grasp_config or base.grasp, tsril_config or base.tsril),
        demonstrations=demonstrations,
    )
