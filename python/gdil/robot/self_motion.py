"""Stage 2 over whole segments: smooth self-motion chosen by the A-PSO (issue 13).

The paper's stage 2 (spec §4.8, Eqs. 51–54; :class:`gdil.PoseOptimizer`)
solves every waypoint on its own: each swarm picks its own point of the arm's
self-motion manifold, so the joints zigzag between waypoints. Here the
redundancy is resolved once per TS-RIL segment instead, and each particle is
a smooth path:

1. the **nominal path** is the damped-least-squares IK continuation through
   the segment's target poses (what the no-optimizer ablation executes);
2. at every waypoint the one-dimensional **self-motion manifold** of the
   7-joint arm (the configurations with the same TCP pose) is traced from
   the nominal configuration in both directions, ``steps`` steps of ``step``
   rad along the Jacobian's null vector, each projected back onto the target
   pose; a point is usable when it keeps ``limit_margin`` inside the joint
   limits; D = 1/‖M J⁺ p‖ (Eq. 26, with the waypoint's DMP acceleration
   direction p) is evaluated at every point;
3. the self-motion offset along the segment is a polynomial in the
   segment's phase u, ``s(u) = Σₖ cₖ Bₖ(u)`` (Bernstein basis, k = 1..K, so
   that s(0) = 0: a segment starts where the previous one ended);
4. the A-PSO of the paper (80 particles, ω 0.3 → 0.1, c₁ = c₂ = 1.5, the
   stall rule) searches the K coefficients for
   ``F = −(D̄(c)/D̄_nom − 1) + w_path·(L(c)/L_nom − 1) + w_E·(E(c)/E_nom − 1)``:
   the mean D along the segment (F1 of Eq. 52b, normalised by the nominal
   path's) against its joint path length L = Σ‖Δq‖ and energy E = Σ‖Δq‖²
   (continuity terms: a glide spread over the segment barely changes E, a
   jump between two waypoints, a change of branch near a wrist singularity,
   multiplies it); a particle that leaves the usable part of a manifold is
   infeasible. F2 (the pose error, Eq. 52c) needs no weight: every
   candidate lies on the target poses;
5. the chosen path is projected exactly onto the targets.

Because s(u) is a low-order polynomial, the joint path is as smooth as the
nominal one plus one slow, monotone or single-turn glide along the
manifold. The kernel is Rust (``_core.self_motion_path``, GIL released).

:func:`self_motion_grid` exposes step 2 for one pose: the loop uses it to
choose the look-out posture (:class:`gdil.plan.GDILConfig.look_posture`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .. import _core
from .._validation import as_float_array, check_config
from ..errors import InvalidInputError, ShapeError
from .pose_optimizer import ORIENTATION_TOL, POSITION_TOL, PathSolution, chain_of, path_directions
from .swarm import SwarmConfig, check_swarm, core_config

__all__ = ["SelfMotionConfig", "SelfMotionGrid", "SelfMotionOptimizer", "self_motion_grid"]


@dataclass(frozen=True)
class SelfMotionConfig:
    """Settings of :class:`SelfMotionOptimizer` (all named options of issue 13).

    Manifold trace: ``step`` (rad of joint-space arc length per step, 0.1),
    ``steps`` per direction (12, so ±1.2 rad around the nominal path),
    ``limit_margin`` (rad inside the joint position limits that a usable
    point keeps, 0.05: the time-parameterised curve must not overshoot a
    limit between waypoints), ``project_iters`` / ``project_position_tol``
    / ``project_orientation_tol`` (the projection of each step back onto
    the pose).

    Objective: ``basis`` K (3 Bernstein polynomials per segment),
    ``coefficient_bound`` (|cₖ| ≤ 1.5 rad), ``path_weight`` w_path (0.3),
    ``energy_weight`` w_E (0.3), ``path_floor`` (rad added to the nominal
    path length, and its square to the nominal energy, so that a segment
    where the hand hardly moves does not make every glide look infinitely
    long), ``manipulability`` (``"dynamic"``, Eq. 26; ``"chiacchio"``,
    ``"yoshikawa"``) and ``rcond``.

    A-PSO: ``swarm``, a :class:`gdil.robot.swarm.SwarmConfig` (the paper's,
    spec §10: 80 particles, ω 0.3 → 0.1, c1 = c2 = 1.5, the stall rule;
    segment j uses ``swarm.seed + j``).

    Nominal path: ``ik_*``, the :meth:`gdil.Robot.ik` settings of the DLS
    continuation (its defaults: the no-optimizer ablation's path).
    Result: ``final_*_tol`` of the last projection; ``converged`` means
    position error < ``position_tol`` (1 mm) and orientation error <
    ``orientation_tol`` (0.01 rad), as for :class:`gdil.PoseOptimizer`.
    """

    step: float = 0.1
    steps: int = 12
    limit_margin: float = 0.05
    basis: int = 3
    coefficient_bound: float = 1.5
    path_weight: float = 0.3
    path_floor: float = 0.1
    energy_weight: float = 0.3
    manipulability: Literal["dynamic", "chiacchio", "yoshikawa"] = "dynamic"
    rcond: float = 1e-6
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    ik_damping: float = 0.05
    ik_max_iter: int = 300
    ik_pos_tol: float = 1e-4
    ik_rot_tol: float = 1e-3
    ik_max_step: float = 0.2
    ik_rotation_weight: float = 1.0
    project_iters: int = 20
    project_position_tol: float = 1e-6
    project_orientation_tol: float = 1e-5
    final_position_tol: float = 1e-7
    final_orientation_tol: float = 1e-7
    position_tol: float = POSITION_TOL
    orientation_tol: float = ORIENTATION_TOL

    def __post_init__(self) -> None:
        check_swarm(self)
        check_config(
            self,
            choices={"manipulability": ("dynamic", "chiacchio", "yoshikawa")},
            positive=(
                "step",
                "path_floor",
                "coefficient_bound",
                "ik_pos_tol",
                "ik_rot_tol",
                "ik_max_step",
                "project_position_tol",
                "project_orientation_tol",
                "final_position_tol",
                "final_orientation_tol",
                "position_tol",
                "orientation_tol",
            ),
            nonneg=(
                "limit_margin",
                "path_weight",
                "energy_weight",
                "rcond",
                "ik_damping",
                "ik_rotation_weight",
            ),
            ints={
                "steps": 1,
                "basis": 1,
                "ik_max_iter": 0,
                "project_iters": 1,
            },
        )

    def _as_dict(self) -> dict:
        return core_config(self)


@dataclass(frozen=True)
class SelfMotionGrid:
    """The traced self-motion manifolds of :func:`self_motion_grid`.

    Attributes:
        q: array, shape (n, 2·steps + 1, dof): configurations; index
            ``steps`` is the given one, ``steps ± j`` are j steps along
            ± the null vector.
        manipulability: array, shape (n, 2·steps + 1): D at each.
        valid: bool array, shape (n, 2·steps + 1): on the pose and at least
            ``limit_margin`` inside the joint limits.
        offsets: array, shape (2·steps + 1,): the arc length s of each column (rad).
    """

    q: np.ndarray
    manipulability: np.ndarray
    valid: np.ndarray
    offsets: np.ndarray


def _poses_and_directions(targets: object, directions: object) -> tuple[np.ndarray, np.ndarray]:
    T = as_float_array("targets", targets, ndim=(2, 3))
    if T.ndim == 2:
        T = T[None]
    if T.shape[1:] != (4, 4):
        raise ShapeError(f"targets must have shape (n, 4, 4) or (4, 4), got {T.shape}")
    return np.ascontiguousarray(T), path_directions(directions, T.shape[0])


def self_motion_grid(
    robot: object,
    targets: object,
    q: object,
    directions: object = (0.0, 0.0, 1.0),
    config: SelfMotionConfig | None = None,
) -> SelfMotionGrid:
    """Trace the self-motion manifold through each configuration of ``q``.

    Args:
        robot: a :class:`gdil.Robot` with 7 joints (one redundant degree of freedom).
        targets: array, shape (n, 4, 4) or (4, 4): the TCP poses held.
        q: array, shape (n, dof) or (dof,): a configuration on each pose.
        directions: array, shape (n, 3) or (3,): p of D (Eq. 26).
        config: the trace settings (``step``, ``steps``, ``limit_margin``, ...).
    """
    cfg = SelfMotionConfig() if config is None else config
    if not isinstance(cfg, SelfMotionConfig):
        raise InvalidInputError("config: must be a SelfMotionConfig")
    chain = chain_of(robot)
    T, p = _poses_and_directions(targets, directions)
    Q = as_float_array("q", q, ndim=(1, 2))
    Q = np.ascontiguousarray(np.atleast_2d(Q))
    if Q.shape != (T.shape[0], chain.dof):
        raise ShapeError(f"q must have shape ({T.shape[0]}, {chain.dof}), got {Q.shape}")
    G, D, V = _core.self_motion_grid(chain, T, p, Q, cfg._as_dict())
    offsets = cfg.step * np.arange(-cfg.steps, cfg.steps + 1, dtype=float)
    return SelfMotionGrid(np.asarray(G), np.asarray(D), np.asarray(V, dtype=bool), offsets)


class SelfMotionOptimizer:
    """Stage 2 per segment: the A-PSO over smooth self-motion (module docstring).

    Args:
        robot: a :class:`gdil.Robot` with 7 joints.
        config: :class:`SelfMotionConfig`.

    Usage::

        sol = SelfMotionOptimizer(robot).solve_path(poses, dirs, q0, phase, starts)
    """

    def __init__(self, robot: object, config: SelfMotionConfig | None = None) -> None:
        self.robot = robot
        self.config = SelfMotionConfig() if config is None else config
        if not isinstance(self.config, SelfMotionConfig):
            raise InvalidInputError("config: must be a SelfMotionConfig")
        self._chain = chain_of(robot)
        if self._chain.dof != 7:
            raise InvalidInputError(
                f"SelfMotionOptimizer: needs an arm with exactly one redundant degree of "
                f"freedom (7 joints), got {self._chain.dof}; use the per-waypoint A-PSO "
                "(TSRILConfig(pose_search='waypoint')) for other arms"
            )
        self._cfg = self.config._as_dict()

    def solve_path(
        self,
        target_poses: object,
        directions: object,
        q0: object,
        phase: object,
        segment_starts: object = (0,),
    ) -> PathSolution:
        """Solve a path of segments in order, each starting where the previous ended.

        Args:
            target_poses: array, shape (n, 4, 4).
            directions: array, shape (n, 3) or (3,): p of D per waypoint.
            q0: array, shape (dof,): the configuration the path starts from.
            phase: array, shape (n,): each waypoint's phase u ∈ [0, 1] within
                its segment (0 = the segment's start configuration).
            segment_starts: ints, ascending from 0: the first waypoint of each segment.

        Returns:
            :class:`gdil.robot.pose_optimizer.PathSolution` (``iterations`` and
            ``evaluations`` are 0: the swarm runs per segment). The nominal
            path and the coefficients are kept as :attr:`nominal_` and
            :attr:`coefficients_`.
        """
        T, p = _poses_and_directions(target_poses, directions)
        n = T.shape[0]
        q = as_float_array("q0", q0, shape=(self._chain.dof,))
        u = as_float_array("phase", phase, shape=(n,))
        starts = np.asarray(segment_starts)
        if starts.ndim != 1 or not np.issubdtype(starts.dtype, np.integer):
            raise InvalidInputError("segment_starts: must be a 1-D sequence of ints")
        out = _core.self_motion_path(self._chain, T, p, q, u, [int(s) for s in starts], self._cfg)
        Q, D, pe, oe, conv, nominal, coefs = out
        self.nominal_ = np.asarray(nominal)
        self.coefficients_ = np.asarray(coefs)
        f2 = _core.pose_errors(self._chain, Q, T)[0]
        zeros = np.zeros(n, dtype=np.int64)
        return PathSolution(
            q=np.asarray(Q),
            manipulability=np.asarray(D),
            pose_error=np.asarray(f2),
            position_error=np.asarray(pe),
            orientation_error=np.asarray(oe),
            iterations=zeros,
            evaluations=zeros.copy(),
            converged=np.asarray(conv, dtype=bool),
            stalled=np.zeros(n, dtype=bool),
        )

    def __repr__(self) -> str:
        return f"SelfMotionOptimizer(config={self.config!r})"
