"""The variants of the evaluation: the full method and its ablations, in one registry (issue 6).

A variant is a name, a one-line description and the dotted config overrides
that make it (the keys of :mod:`gdil.experiments.settings`, the same a sweep
setting uses). Adding a variant is one entry of :data:`DEFINITIONS`; ``gdil
bench``, ``gdil sweep`` and the factory read it from here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ..errors import InvalidInputError

__all__ = ["DEFINITIONS", "JUDGES", "SCENES", "VARIANTS", "Variant", "variant"]


@dataclass(frozen=True)
class Variant:
    """A named configuration of the method.

    Attributes:
        name: the name used on the command line and in the results.
        description: what it changes, for reports and ``--help``.
        overrides: dotted config overrides (``{"tsril.use_dtw": False}``),
            applied before a sweep setting's own.
    """

    name: str
    description: str
    overrides: Mapping[str, Any] = field(default_factory=dict)


#: The full method and the ablations of issue 6: every variant's definition, by name,
#: in report order. Adding a variant is adding an entry here.
DEFINITIONS: Mapping[str, Variant] = MappingProxyType(
    {
        v.name: v
        for v in (
            Variant("gdil", "the full method"),
            Variant(
                "no-optimizer",
                "damped least-squares IK instead of the A-PSO pose optimiser "
                "(and the environment's IK look-out posture)",
                {"tsril.use_optimizer": False, "gdil.look_posture": "ik"},
            ),
            Variant(
                "no-gmm-criteria",
                "one GMM component per object (no Criteria 1 and 2)",
                {"grasp.use_criteria": False},
            ),
            Variant("no-dtw", "linear time resampling instead of DTW", {"tsril.use_dtw": False}),
            Variant("lwr-only", "LWR forcing term instead of GMR", {"tsril.forcing": "lwr"}),
            Variant(
                "per-waypoint",
                "the paper's per-waypoint A-PSO from the environment's IK look-out posture "
                "(the stage 2 before issue 13's segment glide)",
                {"tsril.pose_search": "waypoint", "gdil.look_posture": "ik"},
            ),
        )
    }
)


#: The variant names (``gdil bench`` runs them all by default).
VARIANTS: tuple[str, ...] = tuple(DEFINITIONS)

#: Who keeps a trial's books (``gdil bench --judge``): the scene's truth
#: (:class:`gdil.sim.SceneJudge`) or the robot's own observations
#: (:class:`gdil.plan.BlindJudge`, scored by the truth; :mod:`gdil.experiments.judging`).
JUDGES: tuple[str, ...] = ("truth", "blind")

#: The scenes of a trial (``gdil bench --scenes``): objects standing apart on the
#: tabletop, or clutter (touching and leaning objects, fixtures, RealSense-like depth).
SCENES: tuple[str, ...] = ("tabletop", "clutter")


def variant(name: str) -> Variant:
    """The registered variant ``name``; an unknown name raises
    :class:`~gdil.errors.InvalidInputError` naming the valid ones."""
    try:
        return DEFINITIONS[name]
    except (KeyError, TypeError):
        raise InvalidInputError(
            f"variant: unknown {name!r}; choose from {list(VARIANTS)}"
        ) from None
