"""The look-out posture: which configuration of the look-out pose the arm takes (issue 23).

The wrist camera sees the same from every point of the look-out pose's
self-motion manifold, but the picks start there, and stage 2 need not glide
far to find manipulability when they start well. :func:`choose_look_posture`

1. traces the manifold through the environment's look-out configuration
   (:func:`gdil.robot.self_motion.self_motion_grid`, ``search_range`` rad of
   arc length either side) and takes a candidate every ``spacing`` rad, the
   environment's own configuration first;
2. rolls out the nominal demonstrated task from the look-out pose (TS-RIL
   stage 1 towards ``nominal_grasp`` and ``nominal_place``), once with the
   look-out hand yaw and once with the grasp turned by ± ``yaw_turn``;
3. follows the three tasks from every candidate by the DLS continuation of
   the no-optimizer path, all in one Rust call
   (:func:`gdil.robot.posture.score_starts`): a candidate is **refused** at
   the first waypoint where the IK does not converge within ``max_iter``
   iterations (it is diverging into a limit or a singularity; a
   :class:`~gdil.errors.LookPostureWarning` says how many when they are half
   of the candidates or more, or when no candidate passes), comes within
   the self-motion ``limit_margin`` of a joint limit, or where a task has
   no manipulability;
4. returns the candidate with the largest mean D (Eq. 26) along the
   untouched nominal task among those that pass all three (a tie keeps the
   environment's own, candidate 0; none passes: the environment's own).

The result depends only on the look configuration, the nominal task (the
fitted segment DMPs and the TS-RIL settings), the robot and the search
settings, so it is **cached** by them (in memory, per process): every task
that starts from the same look configuration reuses it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pickle
import warnings
import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import LookPostureWarning
from ..geometry import hand_yaw
from ..robot.posture import StartScores, score_starts
from ..robot.self_motion import self_motion_grid
from .tsril import TSRIL, GraspTarget

__all__ = ["LookPosture", "choose_look_posture", "clear_look_posture_cache"]

#: Entries kept by the cache (one per look configuration and nominal task).
CACHE_SIZE = 32


@dataclass(frozen=True)
class LookPosture:
    """The outcome of :func:`choose_look_posture`.

    Attributes:
        q: array, shape (dof,): the chosen configuration.
        index: its row in ``candidates`` (0 = the environment's own).
        candidates: array, shape (c, dof): the candidates, the environment's first.
        scores: array, shape (c,): mean D along the nominal task (0 where refused).
        feasible: bool array, shape (c,): passed all three tasks.
        starts: the :class:`~gdil.robot.posture.StartScores` of the candidates
            (where and why each was refused, IK iterations and solves).
        max_iter: the refusal cap of the DLS iterations per waypoint.
    """

    q: np.ndarray
    index: int
    candidates: np.ndarray
    scores: np.ndarray
    feasible: np.ndarray
    starts: StartScores
    max_iter: int

    @property
    def n_not_converged(self) -> int:
        """Candidates refused because a waypoint's IK did not converge within ``max_iter``."""
        return int(np.sum(self.starts.refused == 1))


_CACHE: OrderedDict[str, LookPosture] = OrderedDict()
_ROBOT_KEYS: weakref.WeakKeyDictionary[object, bytes] = weakref.WeakKeyDictionary()
_TASK_KEYS: weakref.WeakKeyDictionary[TSRIL, tuple] = weakref.WeakKeyDictionary()


def clear_look_posture_cache() -> None:
    """Forget every cached look posture."""
    _CACHE.clear()


def _robot_key(robot) -> bytes:
    """The robot's kinematics and dynamics, as bytes (its limits, and the pose,
    Jacobian and mass matrix at two configurations)."""
    try:
        return _ROBOT_KEYS[robot]
    except (KeyError, TypeError):
        pass
    q0 = np.asarray(robot.q_home, dtype=float)
    q1 = 0.5 * (np.asarray(robot.lower) + np.asarray(robot.upper)) + 0.1
    st = robot.evaluate(np.stack([q0, q1]), kind=None)
    parts = (robot.lower, robot.upper, st.pose, st.jacobian, st.mass)
    key = b"".join(np.ascontiguousarray(p, dtype=float).tobytes() for p in parts)
    try:
        _ROBOT_KEYS[robot] = key
    except TypeError:  # not weak-referenceable: recomputed each time
        pass
    return key


def _task_key(tsril: TSRIL) -> bytes:
    """The nominal task's source: the TS-RIL settings, segments and fitted DMPs
    (pickled in full; remembered while ``tsril`` keeps the same fit and config)."""
    memo = _TASK_KEYS.get(tsril)
    if memo is not None and memo[0] is tsril.dmps_ and memo[1] is tsril.config:
        return memo[2]
    h = hashlib.sha256(repr((tsril.config, tsril.segments)).encode())
    for name in sorted(tsril.dmps_):
        h.update(name.encode())
        h.update(pickle.dumps(tsril.dmps_[name]))
    key = h.digest()
    _TASK_KEYS[tsril] = (tsril.dmps_, tsril.config, key)
    return key


def _cache_key(robot, tsril: TSRIL, look_q: np.ndarray, settings: tuple) -> str:
    h = hashlib.sha256(_robot_key(robot))
    h.update(_task_key(tsril))
    h.update(np.ascontiguousarray(look_q, dtype=float).tobytes())
    h.update(repr(settings).encode())
    return h.hexdigest()


def _candidates(robot, T: np.ndarray, q: np.ndarray, sm, search_range: float, spacing: float):
    steps = max(1, int(np.ceil(search_range / sm.step)))
    grid = self_motion_grid(robot, T, q, config=dataclasses.replace(sm, steps=steps))
    every = max(1, int(round(spacing / sm.step)))
    cols = [j for j in range(0, 2 * steps + 1) if (j - steps) % every == 0]
    return np.stack([q] + [grid.q[0, j] for j in cols if grid.valid[0, j] and j != steps])


def choose_look_posture(
    robot,
    tsril: TSRIL,
    look_q: object,
    nominal_grasp: object,
    nominal_place: object,
    *,
    search_range: float = 3.0,
    spacing: float = 0.2,
    yaw_turn: float = float(np.pi / 2),
    max_iter: int = 30,
    cache: bool = True,
) -> LookPosture:
    """The look-out posture of ``look_q`` (module docstring; :class:`GDILConfig`'s
    ``look_range``, ``look_spacing``, ``look_yaw_turn``, ``look_ik_iters``).

    Args:
        robot: a :class:`gdil.Robot` with one redundant joint (7).
        tsril: a fitted :class:`~gdil.plan.tsril.TSRIL` (the nominal task).
        look_q: array, shape (dof,): the environment's look-out configuration.
        nominal_grasp, nominal_place: (3,) positions of the nominal task.
        search_range, spacing: arc length searched either side, candidate spacing (rad).
        yaw_turn: the turned-grasp tasks turn the hand by ± this (rad).
        max_iter: DLS iterations per waypoint before a candidate is refused.
        cache: reuse (and keep) the result of an identical earlier search.
    """
    q = np.asarray(look_q, dtype=float)
    settings = (
        [float(v) for v in np.asarray(nominal_grasp, dtype=float)],
        [float(v) for v in np.asarray(nominal_place, dtype=float)],
        float(search_range),
        float(spacing),
        float(yaw_turn),
        int(max_iter),
    )
    key = _cache_key(robot, tsril, q, settings) if cache else ""
    if cache and key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    T = np.asarray(robot.fk(q))
    candidates = _candidates(robot, T, q, tsril.config.self_motion, search_range, spacing)
    yaw = hand_yaw(T[:3, :3])
    grasp = np.asarray(nominal_grasp, dtype=float)
    tasks = [
        tsril.waypoints(T, GraspTarget(grasp, yaw + turn), nominal_place)
        for turn in (0.0, yaw_turn, -yaw_turn)
    ]
    ik = {**tsril.config.ik.kwargs(), "max_iter": int(max_iter)}
    st = score_starts(
        robot,
        [(w.poses, w.directions) for w in tasks],
        candidates,
        ik=ik,
        limit_margin=tsril.config.self_motion.limit_margin,
    )
    scores = st.mean()
    feasible = st.scored & (scores > 0.0)
    index = int(np.argmax(np.where(feasible, scores, -np.inf))) if feasible.any() else 0
    result = LookPosture(
        np.array(candidates[index]), index, candidates, scores, feasible, st, int(max_iter)
    )
    _warn_refused(result, len(tasks[0].poses))
    if cache:
        _CACHE[key] = result
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return result


def _warn_refused(lp: LookPosture, n_waypoints: int) -> None:
    """Warn when the refusals are more than the fringe of the manifold that runs
    into the joint limits (a few on the built-in scene): at least half of the
    candidates, or every candidate that would have passed otherwise."""
    k = lp.n_not_converged
    if k == 0 or (2 * k < len(lp.candidates) and lp.feasible.any()):
        return
    names = ("the nominal task", "the grasp turned +yaw_turn", "the grasp turned -yaw_turn")
    bad = lp.starts.refused == 1
    first = int(np.flatnonzero(bad)[0])
    task, wp = int(lp.starts.task[first]), int(lp.starts.waypoint[first])
    chosen = (
        f"chose candidate {lp.index}"
        if lp.feasible.any()
        else "no candidate passed, the environment's own configuration is kept"
    )
    warnings.warn(
        f"look posture: {k} of {len(lp.candidates)} candidates refused: the DLS IK of the "
        f"nominal task from them did not converge within {lp.max_iter} iterations at a "
        f"waypoint (e.g. candidate {first}: {names[task]}, waypoint {wp} of {n_waypoints}); "
        f"{chosen}. Raise GDILConfig.look_ik_iters to try them longer",
        LookPostureWarning,
        stacklevel=3,
    )
