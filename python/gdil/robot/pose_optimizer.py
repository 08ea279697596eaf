"""Adaptive PSO and the Stage-2 waypoint pose optimiser (spec §4.8, Eqs. 51–54).

TS-RIL's default stage 2 is no longer this per-waypoint form but the A-PSO
over smooth self-motion per segment (:mod:`gdil.robot.self_motion`,
``TSRILConfig.pose_search="segment"``); this module is its
``pose_search="waypoint"`` form, the paper's.

Two entry points:

- :func:`minimize`: the generic box-constrained A-PSO for a Python callable
  that evaluates the whole swarm at once (``fn(X (n_particles, d)) -> (n_particles,)``).
- :class:`PoseOptimizer`: the pose optimiser of the paper, entirely in Rust
  (FK, Jacobian, CRBA mass matrix and D per particle, swarm in parallel).
  For each waypoint it minimises ``F = w1·F̄1 + w2·F̄2`` (Eq. 52a) with
  ``F1 = D`` (Eq. 52b), ``F2`` the combined position / rotation-matrix error
  (Eq. 52c), running per-waypoint min–max normalisation with re-scoring of
  the stored bests (A25), ``F̄1`` of Eq. 53 and ``F̄2`` of Eq. 54 with the
  corrected sign (A24), over the box ``joint limits ∩ [q_prev − Δ, q_prev + Δ]``
  (Δ = 0.3 rad) with particle 1 = ``q_prev``.

The A-PSO (A28): ``v ← ω(t)v + c1 r1⊙(pbest − x) + c2 r2⊙(gbest − x)``,
``|v| ≤ 0.2·box width``, positions clipped to the box (clipped velocity
components zeroed), ω linear 0.3 → 0.1 over ``T_max = 100`` (or fitness-adaptive),
stop when gbest improves by less than δ = 1e-3 over 10 iterations. Seeded
ChaCha8 streams, one per particle: results are bit-for-bit repeatable and do
not depend on the number of threads.

**Accuracy: a documented deviation from the paper.** With w1 = w2 = 0.5 and
min–max normalisation the paper's objective trades pose accuracy for
manipulability (spec §4.8 item 7): on the Panda its gbest lies a median
~16 cm from random reachable targets (0 % within 1 mm / 0.01 rad), with a
mean D about 3× that of a DLS IK solution. The default configuration
therefore adds, as named options:

- ``pose_guard`` (ε_pose, F2 units ≈ m) with ``pose_guard_mode="constraint"``:
  during the search a particle with F2 > ε_pose ranks below every particle
  within ε_pose (feasibility rule), so the swarm maximises D among
  near-accurate poses. The default ε_pose, :data:`DEFAULT_POSE_GUARD` = 5 cm, is
  wider than the spec's "5 mm if enabled", which keeps the swarm at the warm
  start; ``"fallback"`` is spec item 7 as written;
- ``project_warm_start``: the warm start projected onto the target by the
  refinement is added as a second seed particle (feasible from the start);
- ``refine_steps`` Levenberg–Marquardt steps from gbest (active set at the
  search-box bounds, 0.2 rad trust region), which remove the remaining error,
  and ``refine_fallback`` (refine the lowest-F2 particle and the projected warm
  start too when gbest cannot be refined to the tolerances);
- ``null_space_steps`` ascent steps on D along the self-motion manifold
  (∇D by forward differences projected onto the Jacobian's null space, each
  followed by the refinement), kept only while accurate and improving.
  Default 3: with 10, the climb drifted whole TS-RIL paths along the
  self-motion manifold into regions where later waypoints were out of reach
  of the ±0.3 rad search box (converged waypoints on six recorded task plans:
  59–100 % with 10 steps, 91–100 % with 3; mean D 0.344 vs 0.336);
- ``posture_weight`` / ``posture``: F1 is scored as
  ``D·exp(−w·Σᵢ((qᵢ − q_restᵢ)/rangeᵢ)²)`` (the reported manipulability stays
  D). Without it the swarm and the ascent slide the arm along its
  self-motion manifold as fast as the search box allows (joint 1 moving
  0.24 rad per waypoint while the hand stood still), and later segments of
  the task (the transport to the basket) ran into joint limits. ``posture``
  is ``"home"`` (the robot's ``q_home``, default), ``"mid"`` (middle of the
  joint range) or an array of shape (dof,).

Measured on the Panda (``tests/robot/test_pose_optimizer.py``): 100 % of 200 random reachable
targets within 1 mm / 0.01 rad (also 1,200+ targets over further seeds); mean
D about 8–9 % above DLS IK per waypoint (2 % without the null-space steps);
along a 50-waypoint approach path mean D ≈ 0.53 against ≈ 0.25 for
warm-started DLS IK, because each waypoint can move along the self-motion
manifold within its ±0.3 rad box.

``PoseOptimizerConfig.paper_literal()`` switches all three off (the spec's
algorithm as reconstructed, with the corrected Eq. 54 sign); add
``paper_literal_norm=True`` for the printed sign (ablation only: it
maximises the pose error).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .. import _core
from .._validation import as_float_array, check_config
from ..errors import InvalidInputError, ShapeError, UnreachedTargetWarning
from .swarm import SwarmConfig, check_swarm, core_config

__all__ = [
    "DEFAULT_POSE_GUARD",
    "MinimizeResult",
    "PathSolution",
    "PoseOptimizer",
    "PoseOptimizerConfig",
    "Solution",
    "minimize",
]

#: Default ε_pose (m) of the constraint guard (the spec suggests 5 mm "if
#: enabled"; a wider tube lets the swarm explore the self-motion manifold,
#: and the DLS refinement removes the residual error).
DEFAULT_POSE_GUARD = 0.05
#: Default weight of the posture factor on F1 (see the module docstring).
DEFAULT_POSTURE_WEIGHT = 1.0

#: ``converged`` tolerances: position error (m) and orientation error (rad).
POSITION_TOL = 1e-3
ORIENTATION_TOL = 1e-2


# --------------------------------------------------------------------------
# generic A-PSO
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class MinimizeResult:
    """Outcome of :func:`minimize`.

    Attributes:
        x: array, shape (d,): best position found.
        fun: its cost.
        nit: number of update iterations (0 = only the initial swarm).
        nfev: number of function evaluations (particles × (nit + 1)).
        converged: True when the stall criterion (improvement < ``delta`` over
            ``n_stall`` iterations) stopped the run before ``max_iter``.
    """

    x: np.ndarray
    fun: float
    nit: int
    nfev: int
    converged: bool


def _bounds(bounds: object) -> tuple[np.ndarray, np.ndarray]:
    lb = getattr(bounds, "lb", None)
    ub = getattr(bounds, "ub", None)
    if lb is not None and ub is not None:  # scipy.optimize.Bounds-like
        lo = as_float_array("bounds.lb", lb, ndim=1)
        hi = as_float_array("bounds.ub", ub, shape=lo.shape)
    else:
        b = as_float_array("bounds", bounds, ndim=2)
        if b.shape[1] != 2:
            raise ShapeError(
                f"bounds must have shape (d, 2) (one (low, high) pair per dimension), got {b.shape}"
            )
        lo, hi = np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1])
    if lo.size == 0:
        raise InvalidInputError("bounds: needs at least one dimension")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        j = int(bad[0])
        raise InvalidInputError(f"bounds: low > high in dimension {j} ({lo[j]} > {hi[j]})")
    return lo, hi


def minimize(
    fn: Callable[[np.ndarray], object],
    bounds: object,
    *,
    n_particles: int = 80,
    max_iter: int = 100,
    seed: int = 0,
    x0: object | None = None,
    omega_max: float = 0.3,
    omega_min: float = 0.1,
    inertia: Literal["linear", "adaptive"] = "linear",
    c1: float = 1.5,
    c2: float = 1.5,
    coefficients: Literal["constant", "time_varying"] = "constant",
    c1_final: float = 0.5,
    c2_final: float = 2.5,
    v_max_frac: float = 0.2,
    v_init_frac: float = 0.1,
    delta: float = 1e-3,
    n_stall: int = 10,
    vectorized: bool = True,
) -> MinimizeResult:
    """Minimise ``fn`` over a box with the A-PSO of spec §4.8.

    Args:
        fn: cost function. With ``vectorized=True`` (default) it receives the
            whole swarm ``X`` of shape (n_particles, d) and returns a vector of
            n_particles costs; otherwise it is called once per row (d,) and
            returns a float. NaN costs rank last.
        bounds: array, shape (d, 2) of (low, high) pairs, or an object with
            ``lb``/``ub`` arrays (e.g. ``scipy.optimize.Bounds``).
        n_particles, max_iter, seed: swarm size, T_max and RNG seed.
        x0: array, shape (d,) or (k, d): warm-start particle(s), clipped into
            the box.
        omega_max, omega_min, inertia: inertia weights and schedule
            (linear decrease or the fitness-adaptive rule).
        c1, c2, coefficients, c1_final, c2_final: learning factors, constant or
            linear from (c1, c2) to (c1_final, c2_final).
        v_max_frac, v_init_frac: velocity clamp (fraction of the box width)
            and initial velocity range (fraction of v_max).
        delta, n_stall: stop when the best cost improves by less than
            ``delta`` over ``n_stall`` iterations (``n_stall=0`` disables it).
        vectorized: see ``fn``.

    Returns:
        MinimizeResult. Exceptions raised by ``fn`` propagate unchanged.
    """
    if not callable(fn):
        raise InvalidInputError("fn: must be callable")
    lo, hi = _bounds(bounds)
    d = lo.size
    warm = None
    if x0 is not None:
        warm = as_float_array("x0", x0, ndim=(1, 2))
        if warm.shape[-1] != d:
            raise ShapeError(f"x0 must have shape ({d},) or (k, {d}), got {warm.shape}")
    SwarmConfig(  # the one validation of a swarm
        n_particles=n_particles,
        omega_max=omega_max,
        omega_min=omega_min,
        c1=c1,
        c2=c2,
        delta=delta,
        n_stall=n_stall,
        max_iter=max_iter,
        v_max_frac=v_max_frac,
        v_init_frac=v_init_frac,
        inertia=inertia,
        coefficients=coefficients,
        c1_final=c1_final,
        c2_final=c2_final,
        seed=seed,
    )

    def batch(X: np.ndarray) -> np.ndarray:
        if vectorized:
            costs = np.asarray(fn(X), dtype=np.float64).reshape(-1)
        else:
            costs = np.array([float(fn(row)) for row in X], dtype=np.float64)
        if costs.shape != (X.shape[0],):
            raise ShapeError(
                f"fn(X) must return {X.shape[0]} costs (one per particle), got shape {costs.shape}"
            )
        return np.ascontiguousarray(costs)

    config = {
        "n_particles": int(n_particles),
        "max_iter": int(max_iter),
        "seed": int(seed) & 0xFFFF_FFFF_FFFF_FFFF,
        "omega_max": float(omega_max),
        "omega_min": float(omega_min),
        "inertia": inertia,
        "c1": float(c1),
        "c2": float(c2),
        "coefficients": coefficients,
        "c1_final": float(c1_final),
        "c2_final": float(c2_final),
        "v_max_frac": float(v_max_frac),
        "v_init_frac": float(v_init_frac),
        "delta": float(delta),
        "n_stall": int(n_stall),
        # Python objectives are evaluated in one call per iteration.
        "parallel_threshold": 1 << 62,
    }
    x, fun, nit, nfev, stalled = _core.pso_minimize(batch, lo, hi, warm, config)
    return MinimizeResult(
        x=x, fun=float(fun), nit=int(nit), nfev=int(nfev), converged=bool(stalled)
    )


# --------------------------------------------------------------------------
# waypoint pose optimiser
# --------------------------------------------------------------------------


def path_directions(directions: object, n: int) -> np.ndarray:
    """Directions p of D for ``n`` waypoints: (n, 3), or one (3,) for every waypoint."""
    p = as_float_array("directions", directions, ndim=(1, 2))
    if p.ndim == 1:
        if p.shape != (3,):
            raise ShapeError(f"directions must have shape ({n}, 3) or (3,), got {p.shape}")
        return np.ascontiguousarray(np.broadcast_to(p, (n, 3)))
    if p.shape != (n, 3):
        raise ShapeError(f"directions must have shape ({n}, 3), got {p.shape}")
    return p


@dataclass(frozen=True)
class PoseOptimizerConfig:
    """Configuration of :class:`PoseOptimizer` (spec §4.8 and §10).

    A-PSO: ``swarm``, a :class:`gdil.robot.swarm.SwarmConfig` (the paper's
    80 particles, ω 0.3 → 0.1, c1 = c2 = 1.5, the stall rule, ``seed``).

    Objective: ``w_manipulability=w_pose=0.5`` (PAPER), ``rotation_weight=1``
    (A26), ``normalisation="running"`` (A25; ``"fixed"`` uses F_min = 0 and
    maxima of ``fixed_samples`` Monte-Carlo samples of the box),
    ``paper_literal_norm=False`` (A24), ``manipulability="dynamic"`` (D of
    Eq. 26; ``"chiacchio"``/``"yoshikawa"`` options), ``rcond=1e-6``,
    ``search_halfwidth=0.3`` rad (ASSUMED).

    Accuracy additions (not in the paper; see the module docstring):
    ``pose_guard`` (ε_pose in F2 units ≈ m, ``None`` = off) with
    ``pose_guard_mode`` ``"constraint"`` (default) or ``"fallback"`` (spec item 7),
    ``project_warm_start``, ``lazy_manipulability`` (with the constraint guard,
    D only for particles within ε_pose; F1 bounds then over those only; off),
    ``refine_steps`` DLS steps (Levenberg–Marquardt damping starting at
    ``refine_damping``, active set at the box bounds, stopping below
    ``refine_position_tol`` / ``refine_orientation_tol``), ``refine_fallback``
    (if gbest does not reach the tolerances, also refine the lowest-F2 particle
    and the projected warm start; keep the best), ``null_space_steps`` /
    ``null_space_step`` (D ascent in the Jacobian null space after the
    refinement, largest joint change per step in rad; 0 = off),
    ``posture_weight`` / ``posture`` (posture factor on F1; 0 = off).
    ``converged`` means position error <
    ``position_tol`` (1 mm) and orientation error < ``orientation_tol`` (0.01 rad).
    ``seed_per_waypoint``: waypoint k of a path uses ``seed + k``.
    ``stop_at_unconverged``: :meth:`PoseOptimizer.solve_path` stops after the
    first unconverged waypoint (a shorter result; for callers that retry).
    ``hold_position`` (m) / ``hold_orientation`` (rad): in a path, a waypoint
    whose target moved less than both from the previous one (after a
    converged waypoint) is solved by the refinement and the null-space ascent
    from the previous configuration alone, without the swarm (0 = always the
    swarm). With the defaults (1 cm, 0.1 rad) the swarm runs on about 40 % of a
    pick-and-place plan's waypoints, where the hand moves fast; the DMP's slow
    starts and settling tails are held (six seeded trials: CT −25 %, mean D
    0.346 → 0.345, none unconverged).

    Smooth joint paths (issue 13; active when :meth:`PoseOptimizer.solve_path`
    gets the waypoint ``times``): the paper's box ``q_prev ± 0.3 rad`` lets each
    waypoint's swarm pick its own point of the self-motion manifold, so the
    joints zigzag by 0.1–0.3 rad between waypoints. ``search_box="dynamic"``
    (default; ``"fixed"`` = the paper's) centres the box on
    ``search_box_centre`` — ``"extrapolation"`` (default), the constant-velocity
    extrapolation of the two previous waypoints, or ``"projection"``, the DLS
    continuation of ``q_prev`` — with a half-width per joint of
    ``search_box_margin · a_max · Δt²`` (at least ``search_box_min_halfwidth``,
    at most ``search_halfwidth``), within ``q_prev ± v_max·Δt``, from
    ``robot.limits``; a waypoint that does not converge in it is re-solved in
    the fixed box. ``continuity_weight`` (w3, default 1; 0 = the paper's F)
    adds ``w3·F̄3`` to F, with ``F3 = ‖(q − q_pred) ⊘ h‖`` min–max normalised
    like F1 and F2. ``extrapolation_damping`` β scales the extrapolated
    velocity (1 = constant velocity; 0.8 shortened the joint path by 18 % at
    the same D on the plans below, with 8 % more reversals). Measured on 14
    recorded task plans (seeds 0–2): joint path length 27.7 → 17.8 rad per
    plan, reversals per 100 waypoints 317 → 106 (DLS IK: 5.6 rad, 52), mean
    D 0.364 → 0.342 (DLS 0.283); without the null-space ascent the path is
    8.4 rad with 44 reversals but D only 0.296. ``limit_margin`` (default
    0.05 rad; 0 in :meth:`paper_literal`) keeps every waypoint that far inside
    the joint position limits: the swarm likes waypoints on a limit, and the
    time-parameterised curve through them overshot it by up to 0.024 rad
    between waypoints in 42 % of picks (libfranka refuses such a command).
    With 0.03 rad, 2.2 % of picks still overshot (by up to 2 mrad) over 20
    seeds; with 0.05 rad none did, at the same D (0.3328 vs 0.3331).
    ``paper_literal()`` uses the fixed box without the continuity term.
    """

    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    search_halfwidth: float = 0.3
    w_manipulability: float = 0.5
    w_pose: float = 0.5
    rotation_weight: float = 1.0
    normalisation: Literal["running", "fixed"] = "running"
    fixed_samples: int = 256
    paper_literal_norm: bool = False
    manipulability: Literal["dynamic", "chiacchio", "yoshikawa"] = "dynamic"
    rcond: float = 1e-6
    pose_guard: float | None = DEFAULT_POSE_GUARD
    pose_guard_mode: Literal["constraint", "fallback"] = "constraint"
    project_warm_start: bool = True
    lazy_manipulability: bool = False
    refine_steps: int = 30
    refine_fallback: bool = True
    null_space_steps: int = 3
    null_space_step: float = 0.05
    posture_weight: float = DEFAULT_POSTURE_WEIGHT
    posture: Literal["home", "mid"] | np.ndarray = "home"
    refine_damping: float = 0.05
    refine_position_tol: float = 1e-7
    refine_orientation_tol: float = 1e-7
    position_tol: float = POSITION_TOL
    orientation_tol: float = ORIENTATION_TOL
    seed_per_waypoint: bool = True
    stop_at_unconverged: bool = False
    hold_position: float = 1e-2
    hold_orientation: float = 0.1
    search_box: Literal["fixed", "dynamic"] = "dynamic"
    search_box_margin: float = 0.5
    search_box_min_halfwidth: float = 0.01
    search_box_centre: Literal["extrapolation", "projection"] = "extrapolation"
    continuity_weight: float = 1.0
    limit_margin: float = 0.05
    extrapolation_damping: float = 1.0
    parallel_threshold: int = 16

    @classmethod
    def paper_literal(cls, **overrides: object) -> PoseOptimizerConfig:
        """The spec's A-PSO without this package's accuracy additions (no guard,
        no warm-start projection, no refinement)."""
        base = {
            "pose_guard": None,
            "project_warm_start": False,
            "refine_steps": 0,
            "refine_fallback": False,
            "null_space_steps": 0,
            "posture_weight": 0.0,
            "hold_position": 0.0,
            "hold_orientation": 0.0,
            "search_box": "fixed",
            "continuity_weight": 0.0,
            "limit_margin": 0.0,
        }
        base.update(overrides)
        return cls(**base)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        # The same rules as the core's (pso.rs, pso/pose.rs), so that a bad
        # config fails where it is made rather than at the first solve.
        check_swarm(self)
        check_config(
            self,
            choices={
                "normalisation": ("running", "fixed"),
                "manipulability": ("dynamic", "chiacchio", "yoshikawa"),
                "pose_guard_mode": ("constraint", "fallback"),
                "search_box": ("fixed", "dynamic"),
                "search_box_centre": ("extrapolation", "projection"),
            },
            positive=(
                "search_halfwidth",
                "search_box_margin",
                "search_box_min_halfwidth",
            ),
            nonneg=(
                "w_manipulability",
                "w_pose",
                "rotation_weight",
                "rcond",
                "refine_damping",
                "null_space_step",
                "posture_weight",
                "hold_position",
                "hold_orientation",
                "continuity_weight",
                "limit_margin",
                "refine_position_tol",
                "refine_orientation_tol",
                "position_tol",
                "orientation_tol",
                "pose_guard",
            ),
            ints={
                "fixed_samples": 1,
                "refine_steps": 0,
                "null_space_steps": 0,
                "parallel_threshold": 0,
            },
            optional=("pose_guard",),
        )
        if not 0.0 <= self.extrapolation_damping <= 1.0:
            raise InvalidInputError(
                "PoseOptimizerConfig.extrapolation_damping: must be in [0, 1], "
                f"got {self.extrapolation_damping!r}"
            )

    def _as_dict(self) -> dict:
        return core_config(self)


@dataclass(frozen=True)
class Solution:
    """One waypoint.

    Attributes:
        q: array, shape (dof,): joint configuration (within the joint limits).
        manipulability: F1 = D at ``q`` (Eq. 26).
        pose_error: F2 at ``q`` (Eq. 52c).
        position_error: ‖p − p*‖ (m).
        orientation_error: angle of R*ᵀR (rad).
        iterations: A-PSO update iterations.
        converged: position error < ``position_tol`` and orientation error <
            ``orientation_tol``.
        evaluations: objective evaluations (swarm and refinement).
        stalled: the stall criterion stopped the swarm.
    """

    q: np.ndarray
    manipulability: float
    pose_error: float
    position_error: float
    orientation_error: float
    iterations: int
    converged: bool
    evaluations: int = 0
    stalled: bool = False


@dataclass(frozen=True)
class PathSolution:
    """A solved trajectory: stacked per-waypoint arrays.

    Attributes:
        q: array, shape (n, dof).
        manipulability, pose_error, position_error, orientation_error: arrays, shape (n,).
        iterations, evaluations: int arrays, shape (n,).
        converged, stalled: bool arrays, shape (n,).
    """

    q: np.ndarray
    manipulability: np.ndarray
    pose_error: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    evaluations: np.ndarray
    converged: np.ndarray
    stalled: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def __getitem__(self, i: int) -> Solution:
        return Solution(
            q=self.q[i].copy(),
            manipulability=float(self.manipulability[i]),
            pose_error=float(self.pose_error[i]),
            position_error=float(self.position_error[i]),
            orientation_error=float(self.orientation_error[i]),
            iterations=int(self.iterations[i]),
            converged=bool(self.converged[i]),
            evaluations=int(self.evaluations[i]),
            stalled=bool(self.stalled[i]),
        )

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


def chain_of(robot: object) -> _core.Chain:
    """The Rust chain of a :class:`gdil.Robot` (or a bare ``gdil._core.Chain``)."""
    for attr in ("chain", "_chain"):
        c = getattr(robot, attr, None)
        if isinstance(c, _core.Chain):
            return c
    if isinstance(robot, _core.Chain):
        return robot
    raise InvalidInputError(
        f"robot: must be a gdil.Robot (or a gdil._core.Chain), got {type(robot).__name__}"
    )


class PoseOptimizer:
    """Stage-2 A-PSO pose optimiser of spec §4.8 on a :class:`gdil.Robot`.

    Args:
        robot: a ``gdil.Robot`` (its Rust chain is used; the objective runs
            entirely in Rust) or a ``gdil._core.Chain``.
        config: :class:`PoseOptimizerConfig` (defaults: spec §10 plus the
            documented accuracy additions).

    Unreachable targets never raise: the best configuration found is returned
    with ``converged=False``. Bad input (wrong joint count, NaN, a zero
    direction, a non-rigid target pose) raises a ``ValueError`` subclass of
    :mod:`gdil.errors`.
    """

    def __init__(self, robot: object, config: PoseOptimizerConfig | None = None) -> None:
        self.robot = robot
        self.config = PoseOptimizerConfig() if config is None else config
        if not isinstance(self.config, PoseOptimizerConfig):
            raise InvalidInputError("config: must be a PoseOptimizerConfig")
        self._chain = chain_of(robot)
        self.dof = int(self._chain.dof)
        # The core validates every field on each call (named InvalidInputError).
        self._cfg = self.config._as_dict()
        self._cfg["posture"] = self._posture(self.config.posture)
        limits = getattr(robot, "limits", None)
        if limits is not None and np.isfinite(limits.acceleration).all():
            self._cfg["velocity_limits"] = [float(v) for v in limits.velocity]
            self._cfg["acceleration_limits"] = [float(v) for v in limits.acceleration]
        elif self.config.search_box == "dynamic":
            raise InvalidInputError(
                "search_box: 'dynamic' needs a robot with finite acceleration limits "
                "(robot.limits, e.g. gdil.robot.panda())"
            )

    def _posture(self, p: object) -> list[float] | None:
        if isinstance(p, str):
            if p == "mid":
                return None
            if p == "home":
                home = getattr(self.robot, "q_home", None)
                return None if home is None else [float(v) for v in np.asarray(home)]
            raise InvalidInputError(f"posture: must be 'home', 'mid' or an array, got {p!r}")
        return [float(v) for v in as_float_array("posture", p, shape=(self.dof,))]

    def _q(self, name: str, q: object) -> np.ndarray:
        return as_float_array(name, q, shape=(self.dof,))

    @staticmethod
    def _directions(name: str, d: np.ndarray) -> None:
        norms = np.linalg.norm(d.reshape(-1, 3), axis=1)
        bad = np.flatnonzero(norms < 1e-12)
        if bad.size:
            where = "" if d.ndim == 1 else f" (row {int(bad[0])})"
            raise InvalidInputError(
                f"{name}: must be a non-zero vector{where} (the acceleration direction p_ee)"
            )

    def solve(
        self, target_pose: object, direction: object, q_prev: object, *, start: str = "previous"
    ) -> Solution:
        """Solve one waypoint.

        The search is local: the swarm explores ``q_prev ± search_halfwidth``
        (0.3 rad per joint) within the joint limits, as befits consecutive
        waypoints of a path. A target far from ``q_prev`` (e.g. a grasp seen
        from the look-out pose) is usually out of that box: the result is the
        best configuration in the box with ``converged=False``, and a
        :class:`gdil.errors.UnreachedTargetWarning` says by how much it missed.
        ``start="ik"`` first solves the target by DLS IK (``robot.ik``, seeded at
        ``q_prev``, then at ``robot.q_home`` and 8 seeded random configurations
        until one converges) and centres the search there.

        Args:
            target_pose: array, shape (4, 4): homogeneous target pose (base frame).
            direction: array, shape (3,): acceleration direction p_ee (normalised here).
            q_prev: array, shape (dof,): previous configuration (warm start and
                centre of the search box; clipped into the joint limits).
            start: ``"previous"`` (default: centre the search at ``q_prev``) or
                ``"ik"`` (a global start for a single far target; needs a
                :class:`gdil.Robot`).
        """
        T = as_float_array("target_pose", target_pose, shape=(4, 4))
        p = as_float_array("direction", direction, shape=(3,))
        self._directions("direction", p)
        q = self._q("q_prev", q_prev)
        if start == "ik":
            q = self._ik_start(T, q)
        elif start != "previous":
            raise InvalidInputError(f"start: must be 'previous' or 'ik', got {start!r}")
        sol = self._run(T[None], p[None], q)[0]
        if not sol.converged:
            hint = "" if start == "ik" else "; for a target far from q_prev pass start='ik'"
            warnings.warn(
                UnreachedTargetWarning(
                    f"PoseOptimizer.solve: target not reached (position error "
                    f"{sol.position_error * 1e3:.1f} mm, orientation error "
                    f"{sol.orientation_error:.3f} rad); the search is local, q_prev ± "
                    f"{self.config.search_halfwidth} rad{hint}"
                ),
                stacklevel=2,
            )
        return sol

    def _ik_start(self, T: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """A configuration reaching ``T`` by DLS IK from a few seeds (``q_prev`` if none)."""
        ik = getattr(self.robot, "ik", None)
        if ik is None:
            raise InvalidInputError(
                "start='ik' needs a gdil.Robot (with .ik); this optimiser was built on a bare chain"
            )
        seeds = [q_prev]
        home = getattr(self.robot, "q_home", None)
        if home is not None:
            seeds.append(np.asarray(home, float))
        seeds += list(self.robot.random_configurations(8, seed=self.config.swarm.seed))
        best, best_err = q_prev, np.inf
        for q0 in seeds:
            res = ik(T, q0, max_iter=500)
            if res.converged:
                return np.asarray(res.q, float)
            err = float(res.position_error)
            if err < best_err:
                best, best_err = np.asarray(res.q, float), err
        return best

    def solve_path(
        self,
        target_poses: object,
        directions: object,
        q0: object,
        times: object | None = None,
    ) -> PathSolution:
        """Solve a discretised trajectory in one Rust call, waypoint after
        waypoint, each warm-started from the previous solution.

        Args:
            target_poses: array, shape (n, 4, 4).
            directions: array, shape (n, 3) (or (3,) for one direction everywhere).
            q0: array, shape (dof,): configuration before the first waypoint
                (the arm is at rest there).
            times: array, shape (n,), strictly increasing (s): the waypoint
                times. They size ``search_box="dynamic"`` and give the
                extrapolation of ``continuity_weight``; without them every
                waypoint uses the fixed box and F3 is measured from the
                previous waypoint.
        """
        T = as_float_array("target_poses", target_poses, ndim=3)
        if T.shape[1:] != (4, 4):
            raise ShapeError(f"target_poses must have shape (n, 4, 4), got {T.shape}")
        n = T.shape[0]
        p = path_directions(directions, n)
        self._directions("directions", p)
        q = self._q("q0", q0)
        t = None
        if times is not None:
            t = as_float_array("times", times, shape=(n,))
            if n > 1 and np.any(np.diff(t) <= 0):
                raise InvalidInputError("times: must be strictly increasing")
        return self._run(T, p, q, t)

    def _run(
        self, T: np.ndarray, p: np.ndarray, q: np.ndarray, times: np.ndarray | None = None
    ) -> PathSolution:
        out = _core.pose_solve_path(self._chain, T, p, q, self._cfg, times)
        qs, d, f2, pe, oe, it, ev, stalled, conv = out
        return PathSolution(
            q=qs,
            manipulability=d,
            pose_error=f2,
            position_error=pe,
            orientation_error=oe,
            iterations=it,
            evaluations=ev,
            converged=conv,
            stalled=stalled,
        )

    def __repr__(self) -> str:
        return f"PoseOptimizer(dof={self.dof}, config={self.config!r})"
