"""The books of a live task, kept from what a robot can know (no simulator truth).

:class:`LiveJudge` takes stock with one look from the look-out configuration
(every object the camera segments is an object of the task), follows each
by its last seen position, and tells where a picked object went from the
gripper: a grasp that closed on nothing (the Franka Hand's grasp result) left
it on the table; one that held it until the jaws opened at the place put it
in the basket; one that held it without a release still has it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..errors import InvalidInputError
from ..plan.environment import Location
from ..plan.timing import rest_to_rest_duration
from .environment import LiveEnvironment

__all__ = ["LiveJudge"]


class LiveJudge:
    """A :class:`gdil.plan.Judge` from the live environment's own observations.

    Args:
        env: the :class:`LiveEnvironment` the task runs on.
        match_radius: a detection is the object last seen within this planar
            distance (m) of its centroid.
        kind: the kind every object is given (the camera cannot tell).
    """

    def __init__(
        self, env: LiveEnvironment, *, match_radius: float = 0.06, kind: str = "object"
    ) -> None:
        if not (np.isfinite(match_radius) and match_radius > 0):
            raise InvalidInputError(f"match_radius: must be > 0, got {match_radius!r}")
        self.env = env
        self.match_radius = float(match_radius)
        self.kind = kind
        self._seen: dict[str, np.ndarray] | None = None

    def take_stock(
        self, move_duration: Callable[[np.ndarray, np.ndarray], float] | None = None
    ) -> dict[str, np.ndarray]:
        """Move to the look-out configuration, look once, name every object seen there.

        ``move_duration(q_from, q_to)``: the move's duration (the loop's
        :meth:`gdil.plan.GDIL.move_duration`; default 2 s or what the limits need).
        """
        env = self.env
        q = env.look_configuration()
        q_now = env.arm_q()
        if move_duration is None:
            duration = max(2.0, rest_to_rest_duration(q_now, q, env.robot.limits))
        else:
            duration = move_duration(q_now, q)
        env.move_to(q, duration)
        frame = env.observe()
        self._seen = {
            f"object{i + 1}": np.nanmean(np.asarray(p)[:, :2], axis=0)
            for i, p in enumerate(frame.objects)
            if len(p)
        }
        return dict(self._seen)

    def objects(self) -> Mapping[str, str]:
        if self._seen is None:
            self.take_stock()
        return {n: self.kind for n in self._seen or {}}

    def attribute(
        self, points: Sequence[np.ndarray], candidates: Sequence[str]
    ) -> list[str | None]:
        seen = self._seen or {}
        centroids = [np.nanmean(np.asarray(p)[:, :2], axis=0) if len(p) else None for p in points]
        pairs = sorted(
            (float(np.linalg.norm(c - seen[n])), i, n)
            for i, c in enumerate(centroids)
            if c is not None
            for n in candidates
            if n in seen
        )
        out: list[str | None] = [None] * len(points)
        taken: set[str] = set()
        for dist, i, n in pairs:  # nearest pairs first, one detection per object
            if dist > self.match_radius or out[i] is not None or n in taken:
                continue
            out[i] = n
            taken.add(n)
            seen[n] = centroids[i]
        return out

    def locate(self, name: str) -> Location:
        grasp = self.env.grasp
        if grasp is None or grasp.success is False:
            return "table"
        return "basket" if self.env.released else "gripper"
