"""TS-RIL: two-stage robot imitation learning (spec §4, Eqs. 28–55).

Stage 1 (trajectory learning, §4.1–4.7): every segment of a pick-and-place
task (approach, grasp descent, lift, transport, place, retreat by default) has
its own demonstrations, aligned to a common grid with DTW (:func:`gdil.align`;
linear resampling as an ablation) and learned by its own :class:`gdil.DMP`
(GMR forcing term + LWR weights). At planning time the segment DMPs are rolled
out in order, each one starting where the previous one ended, towards goals
derived from the detected grasp and the place pose.

Stage 2 (pose optimisation, §4.8): each rollout is resampled to ``n_wp``
waypoints evenly spaced in time (keeping the time stamps); target orientations
follow spec §4.8 item 5 (slerp from the start orientation to the grasp
orientation on the approach; the grasp orientation, and so the grasp yaw, held
from then on); the direction p_ee of the manipulability term is the DMP
acceleration direction (fallbacks: velocity direction, segment displacement,
previous direction, +z). :meth:`gdil.PoseOptimizer.solve_path` turns the
waypoints into joint configurations (``use_optimizer=False``: damped
least-squares IK, :meth:`gdil.Robot.ik`, as an ablation). The result is a
timed :class:`JointTrajectory` that stays inside the joint position limits,
whose joint curve respects the velocity, acceleration and jerk limits at
1 kHz (:mod:`gdil.plan.timing`: a segment is slowed down uniformly when a
limit would be exceeded) and carries the end-effector path, D along it, the
per-waypoint pose errors and the gripper events.

Demonstration policy: a TS-RIL segment needs at least ``min_demos`` (2)
demonstrations (it models their variability); a single demonstration raises
:class:`~gdil.errors.InvalidInputError` (use :class:`gdil.DMP` directly to
learn from one).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .. import _core
from .._validation import as_float_array, check_config
from ..errors import InvalidInputError, NotFittedError, NumericalError, ShapeError
from ..geometry import _orthonormalize, slerp_rotations, top_down_rotation
from ..learn.dmp import DMP, DMPConfig
from ..learn.dtw import align
from ..robot.limits import RobotLimits
from ..robot.model import IkConfig
from ..robot.pose_optimizer import PoseOptimizer, PoseOptimizerConfig
from ..robot.posture import score_starts
from ..robot.self_motion import SelfMotionConfig, SelfMotionOptimizer
from .timing import JointCurve, TimingConfig, keep_inside, time_scale
from .trajectory import GripperEvent, JointTrajectory

__all__ = [
    "DEFAULT_SEGMENTS",
    "GraspTarget",
    "GripperEvent",
    "JointTrajectory",
    "Segment",
    "TSRIL",
    "TSRILConfig",
    "Waypoints",
    "default_segments",
    "top_down_rotation",
]

Goal = Literal["pregrasp", "grasp", "lift", "above_place", "place", "retreat"]
_GOALS = ("pregrasp", "grasp", "lift", "above_place", "place", "retreat")


@dataclass(frozen=True)
class Segment:
    """One sub-motion of the task (spec §4.1).

    Attributes:
        name: label (key of ``demos_by_segment``).
        goal: where the segment ends, one of ``"pregrasp"`` (grasp + pre-grasp
            height), ``"grasp"``, ``"lift"`` (grasp + lift height),
            ``"above_place"``, ``"place"``, ``"retreat"`` (place + retreat height).
        orientation: ``"slerp"`` (from the segment's start orientation to the
            grasp orientation) or ``"grasp"`` (the grasp orientation held).
        gripper: ``"close"``/``"open"`` issued when the segment ends, or None.
    """

    name: str
    goal: Goal
    orientation: Literal["slerp", "grasp"] = "grasp"
    gripper: Literal["close", "open"] | None = None

    def __post_init__(self) -> None:
        if self.goal not in _GOALS:
            raise InvalidInputError(f"Segment.goal: must be one of {_GOALS}, got {self.goal!r}")
        if self.orientation not in ("slerp", "grasp"):
            raise InvalidInputError(
                f"Segment.orientation: must be 'slerp' or 'grasp', got {self.orientation!r}"
            )
        if self.gripper not in (None, "close", "open"):
            raise InvalidInputError(
                f"Segment.gripper: must be None, 'close' or 'open', got {self.gripper!r}"
            )


#: The default pick-and-place segments, in execution order (spec §4.1, §4.7).
DEFAULT_SEGMENTS: tuple[Segment, ...] = (
    Segment("approach", "pregrasp", orientation="slerp"),
    Segment("grasp_descent", "grasp", gripper="close"),
    Segment("lift", "lift"),
    Segment("transport", "above_place"),
    Segment("place", "place", gripper="open"),
    Segment("retreat", "retreat"),
)


def default_segments() -> list[Segment]:
    """A fresh list of :data:`DEFAULT_SEGMENTS`."""
    return list(DEFAULT_SEGMENTS)


@dataclass(frozen=True)
class GraspTarget:
    """Minimal grasp protocol: TCP position (3,), hand yaw (rad), jaw opening (m).

    Anything with ``pose`` (4, 4) (e.g. ``gdil.grasp.Grasp``) or with
    ``position``/``yaw`` or ``x, y, z, yaw`` attributes (or such dict keys) is
    accepted by :meth:`TSRIL.plan` as well.
    """

    position: np.ndarray
    yaw: float = 0.0
    opening: float | None = None


@dataclass(frozen=True)
class TSRILConfig:
    """Settings of both stages (spec §4, §10 defaults).

    Attributes:
        n_wp: waypoints per segment, evenly spaced in time (20).
        dt: DMP integration step (2 ms).
        use_dtw: DTW alignment (True) or linear time resampling (ablation).
        dtw_window: optional Sakoe–Chiba radius (samples) of the alignment.
        forcing: ``"gmr"`` (paper) or ``"lwr"`` (ablation) forcing model.
        smoothing: Savitzky–Golay smoothing of the aligned demonstrations
            before differentiation (spec §4.2 item 6; "savgol" = window 11,
            order 3; None = off). On by default: human demonstrations are
            noisy and Eq. 36 differentiates them twice.
        dmp: further :class:`gdil.DMP` arguments, a
            :class:`~gdil.learn.dmp.DMPConfig` (n_basis, alpha_z, integrator,
            normalize_amplitude, ...; a mapping of them is converted).
        tau_scale: temporal scaling of every segment relative to its
            demonstrated duration (1 = demonstrated speed).
        settle: every rollout runs for ``(1 + settle)·τ`` so that the segment
            comes to rest on its goal before the next one starts (after τ the
            forcing term fades out over 0.1·τ; 0 = stop at τ as in spec §4.7).
        min_demos: demonstrations required per segment (2).
        use_optimizer: A-PSO pose optimiser (True) or DLS IK (ablation).
        pose_search: how stage 2's A-PSO resolves the arm's redundancy:
            ``"segment"`` (default; :class:`gdil.robot.self_motion.SelfMotionOptimizer`:
            one swarm per segment over a smooth self-motion glide, so the
            joint path is about as smooth as the DLS continuation) or
            ``"waypoint"`` (the paper's: one swarm per waypoint,
            :class:`gdil.PoseOptimizer`; its joints zigzag along the
            self-motion manifold, issue 13).
        self_motion: the :class:`~gdil.robot.self_motion.SelfMotionConfig` of
            ``pose_search="segment"``.
        grasp_half_turn: when stage 2 leaves a waypoint unreached or closer
            than ``self_motion.limit_margin`` to a joint limit (the wrist,
            typically, when the grasp yaw is a quarter turn from the start),
            plan the same parallel-jaw grasp turned by π about its approach
            axis and keep it if it fits (True; False = the paper's single plan).
        optimizer: the :class:`~gdil.robot.pose_optimizer.PoseOptimizerConfig`
            of ``pose_search="waypoint"`` (None is taken as the defaults).
        posture_retry: posture weights (``PoseOptimizerConfig.posture_weight``)
            to re-solve the whole path with, in order, while A-PSO leaves a
            waypoint unconverged (each attempt but the last stops at its
            first unconverged waypoint, so a failed attempt costs only its
            prefix). The default weight lets the arm slide along its
            self-motion manifold for D, which now and then runs a later
            segment into a joint limit; a stiffer posture keeps the whole
            task reachable at some cost in D. (Re-solving only the tail from
            the segment before the first failure did not help: the drift
            starts in the approach.) ``()`` = no retry.
        ik: the :meth:`gdil.Robot.ik` settings of the ablation, an
            :class:`~gdil.robot.model.IkConfig` (a mapping of them is converted).
        pregrasp_height, lift_height, above_place_height, retreat_height: the
            goal offsets along +z_B (m; spec §4.1: 0.10 m pre-grasp).
        timing: :class:`gdil.plan.timing.TimingConfig`: the joint curve
            through the waypoints (quintic rest to rest) and the margin on
            the limits; a segment whose curve exceeds ``margin × limits`` at
            1 kHz is slowed down uniformly.
        limits: the :class:`gdil.RobotLimits` the plan respects (None = the
            robot's, ``robot.limits``).
        direction_eps: below this norm an acceleration/velocity is "zero"
            for the p_ee fallbacks.
    """

    n_wp: int = 20
    dt: float = 0.002
    use_dtw: bool = True
    dtw_window: int | None = None
    forcing: Literal["gmr", "lwr"] = "gmr"
    smoothing: str | tuple[int, int] | None = "savgol"
    dmp: DMPConfig = field(default_factory=DMPConfig)
    tau_scale: float = 1.0
    settle: float = 0.5
    min_demos: int = 2
    use_optimizer: bool = True
    pose_search: Literal["segment", "waypoint"] = "segment"
    self_motion: SelfMotionConfig = field(default_factory=SelfMotionConfig)
    grasp_half_turn: bool = True
    optimizer: PoseOptimizerConfig = field(default_factory=PoseOptimizerConfig)
    posture_retry: tuple[float, ...] = (3.0, 10.0)
    ik: IkConfig = field(default_factory=IkConfig)
    pregrasp_height: float = 0.10
    lift_height: float = 0.10
    above_place_height: float = 0.15
    retreat_height: float = 0.10
    timing: TimingConfig = field(default_factory=TimingConfig)
    limits: RobotLimits | None = None
    direction_eps: float = 1e-6

    def __post_init__(self) -> None:
        # The nested settings may be given as mappings (or None: the defaults).
        for name, cls in (("dmp", DMPConfig), ("ik", IkConfig), ("self_motion", SelfMotionConfig)):
            v = getattr(self, name)
            if isinstance(v, Mapping):
                object.__setattr__(self, name, cls(**v))
        if self.optimizer is None:
            object.__setattr__(self, "optimizer", PoseOptimizerConfig())
        if isinstance(self.posture_retry, list):
            object.__setattr__(self, "posture_retry", tuple(self.posture_retry))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`~gdil.errors.InvalidInputError` on a bad field (run on construction)."""
        check_config(
            self,
            choices={"forcing": ("gmr", "lwr"), "pose_search": ("segment", "waypoint")},
            positive=("dt", "tau_scale"),
            nonneg=("settle", "direction_eps"),
            finite=("pregrasp_height", "lift_height", "above_place_height", "retreat_height"),
            ints={"n_wp": 2, "min_demos": 1, "dtw_window": 0},
            optional=("dtw_window",),
        )
        if not isinstance(self.timing, TimingConfig):
            raise InvalidInputError("TSRILConfig.timing: must be a gdil.plan.timing.TimingConfig")
        if self.limits is not None and not isinstance(self.limits, RobotLimits):
            raise InvalidInputError("TSRILConfig.limits: must be None or a gdil.RobotLimits")
        for name, cls in (
            ("dmp", DMPConfig),
            ("optimizer", PoseOptimizerConfig),
            ("self_motion", SelfMotionConfig),
            ("ik", IkConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise InvalidInputError(
                    f"TSRILConfig.{name}: must be a {cls.__name__}, "
                    f"got {type(getattr(self, name)).__name__}"
                )
        if not all(np.isfinite(w) and w >= 0 for w in self.posture_retry):
            raise InvalidInputError(
                f"TSRILConfig.posture_retry: must hold weights ≥ 0, got {self.posture_retry!r}"
            )


# ------------------------------------------------------------------ inputs


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _grasp_pose(grasp: Any) -> tuple[np.ndarray, np.ndarray, float | None, float | None]:
    """(position (3,), R_grasp (3, 3), closing width, approach width) of a grasp."""
    if grasp is None:
        raise InvalidInputError("grasp: required (a GraspTarget, gdil.grasp.Grasp or dict)")
    opening = _get(grasp, "opening")
    approach = _get(grasp, "approach_opening")
    pose = _get(grasp, "pose")
    if pose is not None:
        T = as_float_array("grasp.pose", pose, shape=(4, 4))
        return T[:3, 3].copy(), _orthonormalize(T[:3, :3]), opening, approach
    pos = _get(grasp, "position")
    if pos is None and all(_get(grasp, k) is not None for k in ("x", "y", "z")):
        pos = [_get(grasp, "x"), _get(grasp, "y"), _get(grasp, "z")]
    if pos is None:
        raise InvalidInputError(
            "grasp: needs a 'pose' (4, 4), or a 'position' (3,) / x, y, z and a 'yaw'"
        )
    p = as_float_array("grasp.position", pos, shape=(3,))
    yaw = _get(grasp, "yaw", 0.0)
    if yaw is None or not np.isfinite(float(yaw)):
        raise InvalidInputError(f"grasp.yaw: must be a finite angle, got {yaw!r}")
    return p, top_down_rotation(float(yaw)), opening, approach


def _half_turn(grasp: Any) -> dict:
    """The same grasp with the hand turned by π about its approach (tool z) axis."""
    p, R, opening, approach = _grasp_pose(grasp)
    T = np.eye(4)
    T[:3, :3] = R @ np.diag([-1.0, -1.0, 1.0])
    T[:3, 3] = p
    return {"pose": T, "opening": opening, "approach_opening": approach}


def _pose_or_point(name: str, x: object) -> tuple[np.ndarray, np.ndarray | None]:
    a = as_float_array(name, x, ndim=(1, 2))
    if a.shape == (4, 4):
        return a[:3, 3].copy(), _orthonormalize(a[:3, :3])
    if a.shape == (3,):
        return a, None
    raise ShapeError(f"{name} must be a pose (4, 4) or a position (3,), got {a.shape}")


def _demo_arrays(name: str, demos: object) -> list[tuple[np.ndarray, np.ndarray]]:
    """Demonstrations of one segment → [(t (n,), positions (n, 3))]."""
    if demos is None or (isinstance(demos, Sequence) and len(demos) == 0):
        raise InvalidInputError(
            f"segment {name!r}: has no demonstrations; record some (or gdil.demos.synthetic)"
        )
    if not isinstance(demos, Sequence) or isinstance(demos, (str, bytes)):
        demos = [demos]
    out = []
    for k, d in enumerate(demos):
        label = f"segment {name!r}, demonstration {k}"
        if hasattr(d, "times") and hasattr(d, "positions"):
            t, p = d.times, d.positions
        elif isinstance(d, Sequence) and len(d) == 2:
            t, p = d
        else:
            raise InvalidInputError(
                f"{label}: must be a gdil.demos.Demonstration or a (times, positions) pair"
            )
        t = as_float_array(f"{label}: times", t, ndim=1)
        p = as_float_array(f"{label}: positions", p, ndim=2)
        if p.shape[1] != 3:
            raise ShapeError(
                f"{label}: positions must have shape (n, 3) (x, y, z), got {p.shape}; "
                "every demonstration must record the same 3 coordinates"
            )
        if p.shape[0] != t.shape[0]:
            raise ShapeError(f"{label}: {p.shape[0]} positions but {t.shape[0]} time stamps")
        if t.shape[0] < 3:
            raise InvalidInputError(f"{label}: needs at least 3 samples, got {t.shape[0]}")
        dt = np.diff(t)
        if (dt <= 0).any():
            i = int(np.flatnonzero(dt <= 0)[0])
            raise InvalidInputError(
                f"{label}: time stamps must be strictly increasing (t[{i + 1}] = {t[i + 1]!r} "
                f"after t[{i}] = {t[i]!r}); sort the samples or drop duplicates"
            )
        out.append((t, p))
    return out


def _median_index(lengths: Sequence[int]) -> int:
    order = sorted(range(len(lengths)), key=lambda k: (int(lengths[k]), k))
    return order[(len(order) - 1) // 2]


def _direction(
    acc: np.ndarray, vel: np.ndarray, disp: np.ndarray, prev: np.ndarray | None, eps: float
):
    for v in (acc, vel, disp):
        n = float(np.linalg.norm(v))
        if n > eps:
            return v / n
    if prev is not None:
        return prev
    return np.array([0.0, 0.0, 1.0])


# -------------------------------------------------------------------- TSRIL


@dataclass(frozen=True)
class Waypoints:
    """Stage 1's output (:meth:`TSRIL.waypoints`), the input of stage 2.

    Attributes:
        times: array, shape (n,): waypoint times at the demonstrated speed (s).
        poses: array, shape (n, 4, 4): TCP target poses.
        directions: array, shape (n, 3): unit DMP acceleration directions (p of D).
        phase: array, shape (n,): each waypoint's phase in its segment, in [0, 1].
        labels: the segment name of each waypoint.
        segments: ``{segment name: slice of the waypoints}``, in order.
        rollouts: ``{segment name: (t, y, yd, ydd)}`` of the DMP rollouts.
    """

    times: np.ndarray
    poses: np.ndarray
    directions: np.ndarray
    phase: np.ndarray
    labels: tuple[str, ...]
    segments: dict[str, slice]
    rollouts: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


class TSRIL:
    """Two-stage robot imitation learning for a pick-and-place task.

    Args:
        robot: a :class:`gdil.Robot` (e.g. :func:`gdil.robots.panda`).
        segments: the task's segments in execution order: :class:`Segment`
            objects, or names of :data:`DEFAULT_SEGMENTS`; ``None`` = all six
            defaults.
        config: :class:`TSRILConfig`.

    Usage::

        tsril = TSRIL(robot).fit(demos_by_segment)      # {segment: [Demonstration, ...]}
        traj = tsril.plan(start_pose, grasp, place_pose, q_start)
    """

    def __init__(
        self,
        robot: Any,
        segments: Sequence[Segment | str] | None = None,
        config: TSRILConfig | None = None,
    ) -> None:
        self.robot = robot
        self.config = TSRILConfig() if config is None else config
        if not isinstance(self.config, TSRILConfig):
            raise InvalidInputError("config: must be a TSRILConfig")
        by_name = {s.name: s for s in DEFAULT_SEGMENTS}
        segs: list[Segment] = []
        for s in DEFAULT_SEGMENTS if segments is None else segments:
            if isinstance(s, str):
                if s not in by_name:
                    raise InvalidInputError(
                        f"segments: unknown segment name {s!r}; use one of {tuple(by_name)} "
                        "or a Segment(name, goal, ...)"
                    )
                s = by_name[s]
            if not isinstance(s, Segment):
                raise InvalidInputError(
                    f"segments: items must be Segment or str, got {type(s).__name__}"
                )
            segs.append(s)
        if not segs:
            raise InvalidInputError("segments: needs at least one segment")
        names = [s.name for s in segs]
        if len(set(names)) != len(names):
            raise InvalidInputError(f"segments: names must be unique, got {names}")
        self.segments = segs

    # ---------------------------------------------------------------- Stage 1
    def _align(self, arrays: list[tuple[np.ndarray, np.ndarray]]):
        ref = _median_index([len(t) for t, _ in arrays])
        t_ref = arrays[ref][0]
        duration = float(t_ref[-1] - t_ref[0])
        n = len(t_ref)
        if self.config.use_dtw:
            Y = align([p for _, p in arrays], ref, window=self.config.dtw_window)
        else:
            u = np.linspace(0.0, 1.0, n)
            Y = np.stack(
                [
                    np.stack(
                        [np.interp(u, (t - t[0]) / (t[-1] - t[0]), p[:, j]) for j in range(3)], 1
                    )
                    for t, p in arrays
                ]
            )
        return np.linspace(0.0, duration, Y.shape[1]), Y

    def fit(self, demos_by_segment: Mapping[str, object]) -> TSRIL:
        """Learn one DMP per segment from its demonstrations (Stage 1).

        demos_by_segment : mapping ``{segment name: demonstrations}``; each value
            a list of :class:`gdil.demos.Demonstration` or ``(times (n,),
            positions (n, 3))`` pairs, of any lengths and speeds, at least
            ``config.min_demos`` of them. The inputs are never modified.
        """
        if not isinstance(demos_by_segment, Mapping):
            raise InvalidInputError(
                "demos_by_segment: must be a mapping {segment name: list of demonstrations}"
            )
        cfg = self.config
        dmps: dict[str, DMP] = {}
        aligned: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for seg in self.segments:
            arrays = _demo_arrays(seg.name, demos_by_segment.get(seg.name))
            if len(arrays) < cfg.min_demos:
                raise InvalidInputError(
                    f"segment {seg.name!r}: has {len(arrays)} demonstration(s) but TS-RIL needs "
                    f"at least {cfg.min_demos} (config.min_demos) to model their variability; "
                    "record more, or learn a single one with gdil.DMP"
                )
            t, Y = self._align(arrays)
            kw = {"forcing": cfg.forcing, "dt": cfg.dt, "smoothing": cfg.smoothing}
            kw.update(cfg.dmp.kwargs())
            dmps[seg.name] = DMP(n_dims=3, **kw).imitate(t, Y)
            aligned[seg.name] = (t, Y)
        unknown = set(demos_by_segment) - {s.name for s in self.segments}
        if unknown:
            raise InvalidInputError(
                f"demos_by_segment: unknown segment(s) {sorted(unknown)}; the segments are "
                f"{[s.name for s in self.segments]}"
            )
        self.dmps_ = dmps
        self.aligned_ = aligned
        return self

    # ---------------------------------------------------------------- Stage 2
    def _goals(self, p_grasp: np.ndarray, p_place: np.ndarray) -> dict[str, np.ndarray]:
        c = self.config
        up = np.array([0.0, 0.0, 1.0])
        return {
            "pregrasp": p_grasp + c.pregrasp_height * up,
            "grasp": p_grasp,
            "lift": p_grasp + c.lift_height * up,
            "above_place": p_place + c.above_place_height * up,
            "place": p_place,
            "retreat": p_place + c.retreat_height * up,
        }

    def _optimise(self, poses: np.ndarray, dirs: np.ndarray, q0: np.ndarray, times: np.ndarray):
        """A-PSO over the path with the optimiser's posture weight, then with
        each ``posture_retry`` weight while a waypoint stays unconverged.
        Every attempt but the last stops at its first unconverged waypoint;
        the last one is solved in full."""
        base = self.config.optimizer
        weights = [base.posture_weight, *map(float, self.config.posture_retry)]
        for i, w in enumerate(weights):
            last = i == len(weights) - 1
            cfg = dataclasses.replace(base, posture_weight=w, stop_at_unconverged=not last)
            sol = PoseOptimizer(self.robot, cfg).solve_path(poses, dirs, q0, times=times)
            if len(sol) == len(poses) and (last or sol.all_converged):
                return sol
        return sol

    def _ik_path(self, poses: np.ndarray, q0: np.ndarray):
        """Warm-started DLS IK at every waypoint (the no-optimizer path), from
        each start in ``q0`` (c, dof) at once: q (c, n, dof) and the
        (position error, orientation error, converged) arrays, each (c, n)."""
        c = len(q0)
        qs, pe, oe, conv = [], [], [], []
        q = q0
        for T in poses:
            r = self.robot.ik(np.broadcast_to(T, (c, 4, 4)), q, **self.config.ik.kwargs())
            q = np.asarray(r.q)
            qs.append(q)
            pe.append(np.asarray(r.position_error))
            oe.append(np.asarray(r.orientation_error))
            conv.append(np.asarray(r.converged, dtype=bool))
        return np.stack(qs, axis=1), (np.stack(pe, 1), np.stack(oe, 1), np.stack(conv, 1))

    def _solve(
        self,
        poses: np.ndarray,
        dirs: np.ndarray,
        q0: np.ndarray,
        times: np.ndarray,
        phase: np.ndarray,
        starts: list[int],
    ):
        """(q, D, position error, orientation error, pose error, converged)."""
        robot = self.robot
        if self.config.use_optimizer:
            if self.config.pose_search == "segment":
                opt = SelfMotionOptimizer(robot, self.config.self_motion)
                sol = opt.solve_path(poses, dirs, q0, phase, starts)
            else:
                sol = self._optimise(poses, dirs, q0, times)
            return (
                np.asarray(sol.q),
                np.asarray(sol.manipulability),
                np.asarray(sol.position_error),
                np.asarray(sol.orientation_error),
                np.asarray(sol.pose_error),
                np.asarray(sol.converged, dtype=bool),
            )
        Qs, errors = self._ik_path(poses, q0[None])
        Q, (pe, oe, conv) = Qs[0], (e[0] for e in errors)
        D = np.asarray(robot.manipulability(Q, dirs), dtype=float)
        f2 = _core.pose_errors(robot.chain, Q, poses)[0]  # F2 (Eq. 52c), as the A-PSO scores it
        return Q, D, pe, oe, f2, conv

    def waypoints(self, start_pose: object, grasp: Any, place_pose: object) -> Waypoints:
        """Stage 1 alone: the chained segment rollouts and their waypoints.

        Args:
            start_pose: array, shape (4, 4): the end-effector pose the task starts from.
            grasp, place_pose: as for :meth:`plan`.
        """
        dmps = getattr(self, "dmps_", None)
        if dmps is None:
            raise NotFittedError("TSRIL is not fitted yet: call fit(demos_by_segment) first")
        cfg = self.config
        T0 = as_float_array("start_pose", start_pose, shape=(4, 4))
        p_start, R_start = T0[:3, 3].copy(), _orthonormalize(T0[:3, :3])
        p_grasp, R_grasp, _, _ = _grasp_pose(grasp)
        p_place, _ = _pose_or_point("place_pose", place_pose)
        goals = self._goals(p_grasp, p_place)
        seg_t, seg_u, seg_p, seg_R, seg_dir, labels = [], [], [], [], [], []
        rollouts = {}
        y0 = p_start
        R_seg_start = R_start
        prev_dir = None
        t_offset = 0.0
        for k, seg in enumerate(self.segments):
            dmp = dmps[seg.name]
            goal = goals[seg.goal]
            tau = dmp.tau_ * cfg.tau_scale
            t, Y, Yd, Ydd = dmp.rollout(
                y0, goal, tau=tau, dt=cfg.dt, duration=(1.0 + cfg.settle) * tau
            )
            rollouts[seg.name] = (t, Y, Yd, Ydd)
            tw = np.linspace(0.0, t[-1], cfg.n_wp)
            idx = np.clip(np.searchsorted(t, tw - 1e-12), 0, len(t) - 1)
            if k > 0:  # the first waypoint repeats the previous segment's last one
                tw, idx = tw[1:], idx[1:]
            disp = goal - y0
            for i in idx:
                d = _direction(Ydd[i], Yd[i], disp, prev_dir, cfg.direction_eps)
                seg_dir.append(d)
                prev_dir = d
            seg_p.append(Y[idx])
            u = tw / t[-1]
            seg_u.append(u)
            if seg.orientation == "slerp":
                seg_R.append(slerp_rotations(R_seg_start, R_grasp, u))
            else:
                seg_R.append(np.repeat(R_grasp[None], len(tw), axis=0))
            seg_t.append(t_offset + tw)
            labels += [seg.name] * len(tw)
            t_offset += float(t[-1])
            y0 = Y[-1].copy()
            R_seg_start = seg_R[-1][-1]

        times = np.concatenate(seg_t)
        P = np.concatenate(seg_p)
        R = np.concatenate(seg_R)
        dirs = np.stack(seg_dir)
        n = len(times)
        poses = np.zeros((n, 4, 4))
        poses[:, :3, :3] = R
        poses[:, :3, 3] = P
        poses[:, 3, 3] = 1.0

        slices: dict[str, slice] = {}
        start = 0
        for seg, ts in zip(self.segments, seg_t, strict=True):
            slices[seg.name] = slice(start, start + len(ts))
            start += len(ts)
        return Waypoints(times, poses, dirs, np.concatenate(seg_u), tuple(labels), slices, rollouts)

    def nominal_manipulability(self, waypoints: Waypoints, q_start: object) -> np.ndarray:
        """Mean D of the DLS IK continuation (the no-optimizer path) through
        ``waypoints`` from each start configuration, 0 where a waypoint is not
        reached or comes closer than ``self_motion.limit_margin`` to a joint
        limit. Scores start postures (:class:`gdil.plan.GDILConfig.look_posture`).

        q_start: array, shape (c, dof) (or (dof,): a 0-d result).
        Returns: array, shape (c,).
        """
        dof = int(self.robot.dof)
        q0 = as_float_array("q_start", q_start, ndim=(1, 2))
        single = q0.ndim == 1
        Q = np.atleast_2d(q0)
        if Q.shape[1] != dof:
            raise ShapeError(f"q_start must have shape (c, {dof}) or ({dof},), got {q0.shape}")
        out = score_starts(
            self.robot,
            [(waypoints.poses, waypoints.directions)],
            Q,
            ik=self.config.ik.kwargs(),
            limit_margin=self.config.self_motion.limit_margin,
        ).mean()
        return out[0] if single else out

    def _stages(self, start_pose: object, grasp: Any, place_pose: object, q0: np.ndarray):
        """Stage 1 then stage 2: (waypoints, (q, D, pe, oe, F2, converged))."""
        wp = self.waypoints(start_pose, grasp, place_pose)
        starts = [sl.start for sl in wp.segments.values()]
        return wp, self._solve(wp.poses, wp.directions, q0, wp.times, wp.phase, starts)

    def _clean(self, Q: np.ndarray, converged: np.ndarray) -> bool:
        """Every waypoint reached and ``self_motion.limit_margin`` inside the joint limits."""
        m = self.config.self_motion.limit_margin
        lo, hi = np.asarray(self.robot.lower), np.asarray(self.robot.upper)
        return bool(np.all(converged) and np.all(Q >= lo + m - 1e-9) and np.all(Q <= hi - m + 1e-9))

    def plan(
        self,
        start_pose: object,
        grasp: Any,
        place_pose: object,
        q_start: object | None = None,
    ) -> JointTrajectory:
        """Plan the whole task (Stage 1 rollouts + Stage 2 poses).

        Args:
            start_pose: array, shape (4, 4) (or None: FK of ``q_start``): the
                current end-effector pose.
            grasp: the detected grasp: a ``gdil.grasp.Grasp`` (its ``pose``,
                ``opening``), a :class:`GraspTarget` (position, yaw, opening)
                or a dict with those keys.
            place_pose: array, shape (4, 4) or (3,): where the object is put
                down (its position is used; the held object keeps the grasp
                orientation).
            q_start: array, shape (dof,): the current joint configuration
                (default ``robot.q_home``); warm start of the first waypoint.

        Returns:
            :class:`JointTrajectory`.
        """
        t_start = time.perf_counter()
        cfg = self.config
        robot = self.robot
        dof = int(robot.dof)
        q0 = (
            np.asarray(robot.q_home, dtype=float)
            if q_start is None
            else as_float_array("q_start", q_start, shape=(dof,))
        )
        if start_pose is None:
            start_pose = np.asarray(robot.fk(q0))
        _, _, opening, approach_opening = _grasp_pose(grasp)
        wp, (Q, D, pe, oe, f2, conv) = self._stages(start_pose, grasp, place_pose, q0)
        if cfg.grasp_half_turn and not self._clean(Q, conv):
            # A parallel-jaw grasp is the same grasp after a half turn about
            # its approach axis; the other wrist direction may have room.
            turned = self._stages(start_pose, _half_turn(grasp), place_pose, q0)
            if self._clean(turned[1][0], turned[1][5]):
                wp, (Q, D, pe, oe, f2, conv) = turned
        times, poses, dirs, slices = wp.times, wp.poses, wp.directions, wp.segments
        Q = np.clip(Q, robot.lower, robot.upper)

        # Gripper events at the end of a segment: the arm is at rest there.
        pending: list[tuple[str, float | None, str, int]] = []
        for seg in self.segments:
            if seg.gripper is None:
                continue
            last = slices[seg.name].stop - 1
            width = opening if seg.gripper == "close" else approach_opening
            if width is None and seg.gripper == "open":
                width = getattr(robot, "gripper_max_opening", None)
            pending.append((seg.gripper, None if width is None else float(width), seg.name, last))
        rests = tuple(sorted({e[3] for e in pending}))

        # Time parameterisation: stretch a segment uniformly until the joint
        # curve fits margin × limits at 1 kHz (gdil.plan.timing).
        limits = cfg.limits if cfg.limits is not None else robot.limits
        t_scale = time.perf_counter()
        planned, held = times, Q
        times, scale = time_scale(planned, Q, slices, limits, rests, cfg.timing)
        # the curve between waypoints held at a limit overshoots it: pull them in (and
        # time the curve again, which changes its shape a little) until it stays inside
        for _ in range(4):
            Q2, pulled = keep_inside(times, Q, limits, rests, cfg.timing)
            if not pulled:
                break
            Q = Q2
            times, scale = time_scale(planned, Q, slices, limits, rests, cfg.timing)
        else:
            raise NumericalError("the joint curve did not settle inside the position limits")
        if Q is not held:  # what the moved waypoints reach now
            D = np.asarray(robot.manipulability(Q, dirs), dtype=float)
            f2, pe, oe = _core.pose_errors(robot.chain, Q, poses)
        curve = JointCurve(times, Q, rests, cfg.timing.curve)
        qd = curve.evaluate(times, order=1)[1]
        scaling_s = time.perf_counter() - t_scale
        dq = np.abs(np.diff(Q, axis=0))
        events = [
            GripperEvent(float(times[last]), action, width, name, int(last))  # type: ignore[arg-type]
            for action, width, name, last in pending
        ]

        fk = np.asarray(robot.fk(Q))
        return JointTrajectory(
            times=times,
            q=Q,
            qd=qd,
            labels=list(wp.labels),
            segments=dict(slices),
            target_poses=poses,
            ee_path=poses[:, :3, 3].copy(),
            ee_actual=fk[:, :3, 3].copy(),
            directions=dirs,
            manipulability=np.asarray(D, dtype=float),
            position_error=np.asarray(pe, dtype=float),
            orientation_error=np.asarray(oe, dtype=float),
            pose_error=np.asarray(f2, dtype=float),
            converged=np.asarray(conv, dtype=bool),
            gripper_events=events,
            time_scale=scale,
            rollouts=wp.rollouts,
            max_joint_step=float(dq.max()) if len(dq) else 0.0,
            rests=rests,
            curve=cfg.timing.curve,
            planning_s={
                "tsril": time.perf_counter() - t_start - scaling_s,
                "time_scaling": scaling_s,
            },
        )

    def __repr__(self) -> str:
        names = ", ".join(s.name for s in self.segments)
        fitted = "fitted" if hasattr(self, "dmps_") else "not fitted"
        return f"TSRIL([{names}], {fitted})"


def replace_config(config: TSRILConfig, **changes: object) -> TSRILConfig:
    """A copy of ``config`` with ``changes`` (ablations: use_dtw, forcing, use_optimizer)."""
    return dataclasses.replace(config, **changes)
