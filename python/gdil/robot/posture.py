"""Start postures scored by the tasks that start there (issue 23).

:func:`score_starts` follows each task's waypoint poses from every start
configuration by the damped-least-squares continuation of :meth:`Robot.ik`
(each waypoint warm-started from the previous one: the path the no-optimizer
ablation executes) and scores the start by D (Eq. 26) along the first task.
A start is **refused** at the first waypoint of any task where the IK does
not converge within ``max_iter`` iterations or comes within ``limit_margin``
of a joint limit, or when a task has D = 0 everywhere; its continuation stops
there, so refused starts cost little. One Rust call for every start and task
(``_core.score_starts``, GIL released); the scores are bit for bit those of
the per-waypoint batched :meth:`Robot.ik` and :meth:`Robot.manipulability`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .. import _core
from .._validation import as_float_array
from ..errors import InvalidInputError, ShapeError

__all__ = ["REFUSALS", "StartScores", "score_starts"]

#: Why a start was refused, by the code of :attr:`StartScores.refused` (0 = scored).
REFUSALS = ("", "not converged", "near a joint limit", "no manipulability")


@dataclass(frozen=True)
class StartScores:
    """The scores of :func:`score_starts` for c starts.

    Attributes:
        manipulability: array, shape (c, n₀): D at every waypoint of the
            first task (NaN rows where refused).
        refused: int array, shape (c,): 0 = scored, else the index of the
            reason in :data:`REFUSALS`.
        task, waypoint: int arrays, shape (c,): where a start was refused
            (-1 when scored).
        iterations: int array, shape (c,): DLS iterations spent per start.
        solves: int array, shape (c,): waypoint solves run per start.
    """

    manipulability: np.ndarray
    refused: np.ndarray
    task: np.ndarray
    waypoint: np.ndarray
    iterations: np.ndarray
    solves: np.ndarray

    @property
    def scored(self) -> np.ndarray:
        """Bool mask (c,) of the starts that passed every task."""
        return self.refused == 0

    def mean(self) -> np.ndarray:
        """Mean D along the first task (c,), 0 where refused."""
        return np.where(self.scored, self.manipulability.mean(axis=1), 0.0)

    def reasons(self) -> list[str]:
        """The refusal reason of every start ("" when scored)."""
        return [REFUSALS[int(r)] for r in self.refused]


def score_starts(
    robot: object,
    tasks: Sequence[tuple[object, object]],
    starts: object,
    *,
    ik: Mapping[str, object] | None = None,
    limit_margin: float = 0.05,
    kind: str = "dynamic",
    rcond: float = 1e-6,
) -> StartScores:
    """Score every start by the DLS continuation of every task (module docstring).

    Args:
        robot: a :class:`gdil.Robot`.
        tasks: ``[(poses (n_k, 4, 4), directions (n_k, 3)), ...]``, at least one;
            the first one's D is the score.
        starts: array, shape (c, dof): the start configurations.
        ik: :meth:`gdil.Robot.ik` keyword arguments (e.g.
            ``IkConfig.kwargs()``); ``max_iter`` is the refusal cap.
        limit_margin: rad inside the joint limits every waypoint keeps.
        kind, rcond: the manipulability measure (:meth:`gdil.Robot.manipulability`).
    """
    chain = getattr(robot, "chain", None)
    if not isinstance(chain, _core.Chain):
        raise InvalidInputError(f"robot: must be a gdil.Robot, got {type(robot).__name__}")
    if len(tasks) == 0:
        raise InvalidInputError("tasks: give at least one (poses, directions) task")
    Q = as_float_array("starts", starts, ndim=2)
    if Q.shape[1] != chain.dof:
        raise ShapeError(f"starts must have shape (c, {chain.dof}), got {Q.shape}")
    poses = [np.ascontiguousarray(as_float_array("poses", p, ndim=3)) for p, _ in tasks]
    dirs = [np.ascontiguousarray(as_float_array("directions", d, ndim=2)) for _, d in tasks]
    kw = dict(ik or {})
    if kw.get("rest") is not None:
        kw["rest"] = as_float_array("rest", kw["rest"], shape=(chain.dof,))
    out = _core.score_starts(
        chain,
        poses,
        dirs,
        np.ascontiguousarray(Q),
        limit_margin=float(limit_margin),
        kind=kind,
        rcond=float(rcond),
        **kw,  # type: ignore[arg-type]
    )
    return StartScores(*(np.asarray(a) for a in out))
