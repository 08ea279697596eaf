"""The simulation's judge: object identities and outcomes from the true state (issue 12).

The GD-IL loop never sees the simulator's ground truth. The evaluation hands
it a :class:`SceneJudge`, a :class:`gdil.plan.Judge` that attributes each
detected point set to the nearest true object and tells where an object is
after a pick (the basket, the gripper, the table, or outside), from MuJoCo's
object poses and contacts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import InvalidInputError
from ..plan.environment import Location
from .environment import MujocoEnvironment
from .execution import Executor

__all__ = ["MATCH_RADIUS", "SceneJudge"]

#: Default planar distance (m) within which a detection is attributed to an object.
MATCH_RADIUS = 0.06


class SceneJudge:
    """Judge a task on a simulated scene from its true object state.

    Args:
        env: the :class:`~gdil.sim.environment.MujocoEnvironment` of the
            scene (or its :class:`~gdil.sim.execution.Executor`).
        match_radius: a detected point set is attributed to the nearest
            object whose position is within this planar distance (m) of its
            centroid; farther detections belong to no object.
    """

    def __init__(
        self, env: MujocoEnvironment | Executor, *, match_radius: float = MATCH_RADIUS
    ) -> None:
        ex = env.executor if isinstance(env, MujocoEnvironment) else env
        if not isinstance(ex, Executor):
            raise InvalidInputError(
                f"env: expected a gdil.sim.MujocoEnvironment or Executor, got {type(env).__name__}"
            )
        if not (np.isfinite(match_radius) and match_radius > 0):
            raise InvalidInputError(
                f"match_radius: must be a positive distance, got {match_radius!r}"
            )
        self.executor = ex
        self.match_radius = float(match_radius)

    def objects(self) -> Mapping[str, str]:
        return {o.name: o.kind for o in self.executor.scene.objects}

    def _nearest(self, points: np.ndarray, candidates: Sequence[str]) -> str | None:
        if not len(points) or not candidates:
            return None
        c = np.nanmean(points[:, :2], axis=0)
        best, dist = None, np.inf
        for name in candidates:
            d = float(np.linalg.norm(self.executor.object_pose(name)[:2, 3] - c))
            if d < dist:
                best, dist = name, d
        return best if dist <= self.match_radius else None

    def attribute(
        self, points: Sequence[np.ndarray], candidates: Sequence[str]
    ) -> list[str | None]:
        return [self._nearest(p, candidates) for p in points]

    def locate(self, name: str) -> Location:
        return self.executor.object_location(name)  # type: ignore[return-value]
