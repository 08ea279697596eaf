"""The GD-IL task loop: multi-object pick-and-place behind an environment seam (spec §5–§7).

One task: move to the look-out configuration, look at the workspace, detect
and rank every object (manipulability–GMM, descending D_max), plan the task
of the best-ranked object with TS-RIL (DMP segments generalised to the
detected grasp and a drop point, A-PSO poses), execute it with its gripper
events, and look again (objects may have moved) until every object has an
outcome: in the basket, or a failure reason (:data:`FAILURE_REASONS`).

The loop knows the world only through the protocols of
:mod:`gdil.plan.environment`: an :class:`~gdil.plan.environment.Environment`
(the clock, the arm, looks, motion, the gripper, drop points) and a
:class:`~gdil.plan.environment.Judge` (which detection is which object, and
where an object ended up). It never imports a simulator; the MuJoCo scene
and its judge live in :mod:`gdil.sim`, the metrics of a trial (spec §6) in
:mod:`gdil.experiments.metrics`.

It records what the metrics need: the wall-clock planning time CT
(detection + look posture + TS-RIL and pose optimisation + time scaling; the
camera's capture or render is timed apart, :mod:`gdil.plan.phases`), the
environment-clock execution time ET, and per pick the executed
configurations and TCP positions at the due times of the planned waypoints
(for D, Eq. 26, and RMSE, Eq. 55).
"""

from __future__ import annotations

import dataclasses
import inspect
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._validation import check_config, check_vector
from ..errors import InvalidInputError
from ..grasp import GraspDetector
from ..grasp.detector import DetectionResult, Grasp, ObjectDetection
from ..learn.demos import Demonstration, pick_and_place_demos
from ..learn.fit_cache import fit_cached
from ..learn.teaching import load_demonstration_set
from ..robot.model import Robot
from .environment import (
    FAULTS,
    Cancel,
    Environment,
    EnvironmentFault,
    ExecutionLog,
    Judge,
    PlaceGuard,
)
from .look_posture import LookPosture, choose_look_posture
from .phases import PhaseTimer
from .timing import rest_to_rest_duration
from .trajectory import JointTrajectory
from .tsril import TSRIL

__all__ = [
    "FAILURE_REASONS",
    "GDIL",
    "Observer",
    "GDILConfig",
    "ObjectOutcome",
    "PickLog",
    "TaskLog",
]

#: Failure reasons recorded per object ("planning failed" carries the exception type);
#: the last ones are a live environment's :data:`~gdil.plan.environment.FAULTS`.
FAILURE_REASONS = (
    "not detected",
    "ungraspable",
    "planning failed",
    "slipped",
    "collision",
    "dropped outside",
    "physics unstable",
    "error",
    *FAULTS,
)
#: Execution failures after which the task ends (the arm's state is unknown, or the
#: user asked to stop): every object without an outcome gets the failure.
ENDS_TASK = ("physics unstable", "aborted", "timeout", "cancelled")


@dataclass
class ObjectOutcome:
    """What happened to one object of a task."""

    name: str
    kind: str
    success: bool
    reason: str = ""  # one of FAILURE_REASONS when not successful
    d_max: float = 0.0  # D of the chosen grasp (Eq. 26)
    ct_s: float = 0.0  # planning wall time for this object (detection share + its plans)
    # The planned joint curve (JointTrajectory.measures; NaN = not planned):
    peak_velocity: float = float("nan")  # peak |q̇| / limit at 1 kHz
    peak_acceleration: float = float("nan")  # peak |q̈| / limit
    peak_jerk: float = float("nan")  # peak |q⃛| / limit
    within_limits: float = float("nan")  # 1.0 when the v, a and j ratios are all ≤ 1
    position_margin: float = float("nan")  # smallest distance to a position limit (rad)
    path_length: float = float("nan")  # Σ‖Δq‖ over the waypoints (rad)
    reversals: float = float("nan")  # joint direction reversals per 100 waypoints


@dataclass(frozen=True)
class GDILConfig:
    """Settings of the task loop (the planners have their own configs).

    Attributes:
        n_demos: synthetic demonstrations per segment (spec §4.1: six).
        demo_seed: seed of the synthetic demonstrations (deterministic).
        demo_start: where the nominal demonstrated task starts: ``"look"``
            (the TCP of the look-out configuration, where every approach of
            the loop starts; the demonstrations are then made on the first
            run) or ``"home"`` (the robot's home TCP, made at construction).
        nominal_grasp, nominal_place: positions (base frame) of the nominal
            task the demonstrations show; TS-RIL generalises from it. Every
            horizontal segment moves clearly along x, y and z so that the
            DMP's spatial scaling (Eq. 34) is well conditioned on every axis.
        relook: look again after every pick (objects may have moved).
        look_duration: joint-space move to the look-out configuration (s;
            longer when the robot's velocity or acceleration limits need it).
        look_posture: which configuration of the look-out pose the arm takes
            (the camera sees the same either way): ``"manipulability"``
            (default: the point of the look pose's self-motion manifold from
            which the nominal demonstrated task, followed by DLS IK, has the
            largest mean D; every pick starts there, so stage 2 need not
            glide far to find manipulability) or ``"ik"`` (the
            environment's own IK solution; the no-optimizer ablation's).
        look_range, look_spacing: the arc length (rad) searched either side
            of the environment's solution, and the spacing of the candidates.
        look_ik_iters: a candidate whose DLS IK along the nominal task needs
            more than this many iterations at a waypoint is refused (a
            continuation converges in 2-5; one that does not is running into a
            limit or a singularity), with a
            :class:`~gdil.errors.LookPostureWarning` when half of the
            candidates or more are, or when none passes. The search runs once
            per look configuration and nominal task (:mod:`gdil.plan.look_posture`).
        look_yaw_turn: the chosen posture must also carry out the nominal
            task with the grasp turned by ± this yaw (rad) inside the limits
            (π/2: a top-down grasp turns the hand by up to a quarter turn
            either way from the look-out yaw, and the wrist must have room).
        place_clearance: height of the held object's bottom above the place
            surface at release (m; the basket's wall height, so that a held
            object is not pushed into the objects already in the basket).
        guarded_place: stop the place descent and release as soon as the held
            object touches something (the basket floor or the pile), like a
            guarded move on a contact sensor (:class:`PlaceGuard`); its
            unexecuted waypoints are left out of the RMSE.
        pile_margin: the release height is also at least the tallest
            object placed so far (its height from the point cloud) plus
            this margin (m), so that objects are not pressed onto the pile.
        max_attempts: picks tried per object before it is given up.
        release_settle: time after the trajectory for a released object to
            come to rest before the judge looks (s).
        execute_timeout: an execution may take the trajectory's duration
            plus this long (s of the environment's clock, gripper actions
            included) before it is stopped as ``"timeout"``.
        demos: a directory of taught demonstrations (``DIR/<segment>/*.npz``, as
            ``gdil teach`` writes them) to fit TS-RIL on instead of the synthetic
            ones (None). Fitted at construction, once per content (``demo_cache``).
        demo_cache: the cache directory of fitted DMPs (None = $GDIL_CACHE_DIR or
            ~/.cache/gdil/tsril; see :mod:`gdil.learn.fit_cache`).
    """

    n_demos: int = 6
    demo_seed: int = 0
    demo_start: Literal["look", "home"] = "look"
    nominal_grasp: tuple[float, float, float] = (0.62, 0.12, 0.02)
    nominal_place: tuple[float, float, float] = (0.45, -0.46, 0.06)
    relook: bool = True
    look_duration: float = 2.0
    look_posture: Literal["manipulability", "ik"] = "manipulability"
    look_range: float = 3.0
    look_spacing: float = 0.2
    look_ik_iters: int = 30
    look_yaw_turn: float = float(np.pi / 2)
    place_clearance: float = 0.08
    pile_margin: float = 0.02
    guarded_place: bool = True
    max_attempts: int = 2
    release_settle: float = 0.8
    execute_timeout: float = 10.0
    demos: str | None = None
    demo_cache: str | None = None

    def __post_init__(self) -> None:
        check_config(
            self,
            choices={
                "demo_start": ("look", "home"),
                "relook": (True, False),
                "guarded_place": (True, False),
                "look_posture": ("manipulability", "ik"),
            },
            positive=("look_duration", "look_spacing"),
            nonneg=(
                "place_clearance",
                "pile_margin",
                "release_settle",
                "execute_timeout",
                "look_range",
                "look_yaw_turn",
            ),
            ints={"n_demos": 1, "demo_seed": 0, "max_attempts": 1, "look_ik_iters": 1},
        )
        check_vector(self, "nominal_grasp", 3)
        check_vector(self, "nominal_place", 3)


@dataclass
class PickLog:
    """One executed pick: the plan, what the environment did, and the outcome.

    Attributes:
        object: the judge's name of the object.
        trajectory: the planned :class:`JointTrajectory`.
        execution: the :class:`ExecutionLog` of executing it.
        executed_q: array, shape (k, dof): measured at the due times of the
            k reached waypoints.
        executed_tcp: array, shape (k, 3): TCP positions there.
        executed_d: array, shape (k,): D (Eq. 26) at ``executed_q`` along
            the planned directions.
        outcome: ``"basket"`` or a failure reason.
        plan_s: TS-RIL planning wall time (s).
    """

    object: str
    trajectory: JointTrajectory
    execution: ExecutionLog
    executed_q: np.ndarray
    executed_tcp: np.ndarray
    executed_d: np.ndarray
    outcome: str
    plan_s: float

    @property
    def planned_tcp(self) -> np.ndarray:
        """The planned TCP positions (k, 3) of the reached waypoints (Eq. 55's targets)."""
        return self.trajectory.ee_path[self.execution.reached]

    # The dense execution log, under the names the trial plots use.
    @property
    def dense_t(self) -> np.ndarray:
        return self.execution.t

    @property
    def dense_q(self) -> np.ndarray:
        return self.execution.q

    @property
    def dense_qd(self) -> np.ndarray:
        return self.execution.qd

    @property
    def dense_tcp(self) -> np.ndarray:
        return self.execution.tcp


@dataclass
class TaskLog:
    """A whole task: every object's outcome, the looks, the picks, CT and ET.

    Attributes:
        outcomes: one :class:`ObjectOutcome` per object of the judge, in its order.
        detections: the :class:`~gdil.grasp.detector.DetectionResult` of every look.
        picks: one :class:`PickLog` per executed pick.
        ct_s: wall-clock planning time of the task, the sum of the planning
            phases of ``phases_s`` (the environment's motions and the
            camera's capture or render excluded).
        et_s: execution time on the environment's clock, from the start of
            the task to its end.
        stopped: why the task ended before every object had its own outcome
            (an :class:`~gdil.plan.environment.EnvironmentFault`'s message, or
            an :data:`ENDS_TASK` failure of an execution), or "".
        phases_s: the task's wall time by phase, ``{phase: s}`` over
            :data:`gdil.plan.phases.PHASES` (sensing, detection, look posture,
            TS-RIL + pose optimisation, time scaling).
    """

    outcomes: list[ObjectOutcome] = field(default_factory=list)
    detections: list[DetectionResult] = field(default_factory=list)
    picks: list[PickLog] = field(default_factory=list)
    ct_s: float = 0.0
    et_s: float = 0.0
    stopped: str = ""
    phases_s: dict[str, float] = field(default_factory=dict)


#: A live view of :meth:`GDIL.run`: called with ``("detection", DetectionResult, CT s)``
#: after every look, ``("plan", JointTrajectory, s)`` after every plan and
#: ``("pick", PickLog, 0.0)`` after every execution.
Observer = Callable[[str, object, float], None]


def _ignore(kind: str, item: object, seconds: float) -> None:
    """The default :data:`Observer`."""


def _fitted(tsril: TSRIL) -> bool:
    return getattr(tsril, "dmps_", None) is not None


def _grasp_of(obj: ObjectDetection) -> Grasp:
    if obj.grasp is None:
        raise InvalidInputError(f"obj: object {obj.key!r} is not graspable ({obj.reason})")
    return obj.grasp


def _accepts(method: Callable[..., object], *names: str) -> bool:
    """``method`` takes every keyword of ``names`` (or ``**kwargs``): environments written
    before a protocol method grew an argument keep working."""
    try:
        params = inspect.signature(method).parameters.values()
    except (TypeError, ValueError):  # a builtin without a signature: assume the protocol's
        return True
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return True
    have = {p.name for p in params}
    return all(n in have for n in names)


def _place_surface(env: Environment, k: int, name: str | None, kind: str | None) -> np.ndarray:
    """``env.place_point(k, name, kind)``, or ``env.place_point(k)`` of an older environment."""
    if name is None and kind is None or not _accepts(env.place_point, "name", "kind"):
        return np.asarray(env.place_point(k), dtype=float)
    return np.asarray(env.place_point(k, name=name, kind=kind), dtype=float)


def _next_pick(
    det: DetectionResult, owners: list[str | None], attempts: dict[str, int], max_attempts: int
) -> tuple[ObjectDetection, Grasp, str] | None:
    """The best-ranked detection that is an object of the task with attempts left."""
    for i in det.order:
        name, grasp = owners[i], det.objects[i].grasp
        if name is not None and grasp is not None and attempts[name] < max_attempts:
            return det.objects[i], grasp, name
    return None


class GDIL:
    """The integrated GD-IL loop (spec §5) on any :class:`Environment`.

    Args:
        robot: the arm model (:func:`gdil.robot.franka.panda`).
        detector: the manipulability–GMM grasp detector.
        tsril: a TS-RIL planner; if it is not fitted yet, it is fitted on
            the package's synthetic demonstrations of the nominal task (see
            ``GDILConfig.demo_start``) at construction or on the first run.
        config: :class:`GDILConfig`.
        demonstrations: a demonstration set ``{segment: [Demonstration, ...]}``
            (e.g. :func:`gdil.learn.teaching.teach`'s) to fit ``tsril`` on instead
            of the synthetic one; it overrides ``config.demos``. Taught sets are
            fitted at construction, cached by content (:mod:`gdil.learn.fit_cache`).

    Usage::

        log = GDIL(robot, detector, tsril).run(env, judge)   # the whole task
        det = gdil.detect(env)                               # or one step at a time
        traj = gdil.plan_pick(env, det.objects[det.order[0]])
    """

    def __init__(
        self,
        robot: Robot,
        detector: GraspDetector,
        tsril: TSRIL,
        config: GDILConfig | None = None,
        *,
        demonstrations: Mapping[str, Sequence[Demonstration]] | None = None,
    ) -> None:
        self.robot = robot
        self.detector = detector
        self.tsril = tsril
        self.config = GDILConfig() if config is None else config
        if not isinstance(self.config, GDILConfig):
            raise InvalidInputError(
                f"config: must be a GDILConfig, got {type(self.config).__name__}"
            )
        #: True when the taught set's DMPs came from the cache (None: not taught).
        self.fit_from_cache_: bool | None = None
        #: The last look-posture search (:meth:`look_posture`; None: none ran).
        self.look_posture_: LookPosture | None = None
        if demonstrations is None and self.config.demos is not None:
            demonstrations = load_demonstration_set(self.config.demos)
        if not _fitted(self.tsril):
            if demonstrations is not None:
                self.fit_from_cache_ = fit_cached(tsril, demonstrations, self.config.demo_cache)
            elif self.config.demo_start == "home":
                tsril.fit(self.demonstrations())

    def demonstrations(self, start: object = None) -> dict[str, list[Demonstration]]:
        """The package's synthetic demonstration set of every segment (deterministic).

        The nominal task starts at the TCP of ``start`` (default: the robot's
        home configuration), grasps at ``config.nominal_grasp`` and places at
        ``config.nominal_place``; the DMPs generalise from it to every detected
        grasp and drop point.
        """
        cfg, tc = self.config, self.tsril.config
        if start is None:
            start = np.asarray(self.robot.fk(self.robot.q_home))[:3, 3]
        return pick_and_place_demos(
            start,
            cfg.nominal_grasp,
            cfg.nominal_place,
            cfg.n_demos,
            pregrasp_height=tc.pregrasp_height,
            lift_height=tc.lift_height,
            above_place_height=tc.above_place_height,
            retreat_height=tc.retreat_height,
            seed=cfg.demo_seed,
        )

    def _ensure_fitted(self, look_q: np.ndarray) -> None:
        """Fit TS-RIL on the nominal task from the look-out TCP (``demo_start="look"``)."""
        if not _fitted(self.tsril):
            start = np.asarray(self.robot.fk(look_q))[:3, 3]
            self.tsril.fit(self.demonstrations(start))

    def look_posture(self, look_q: np.ndarray) -> np.ndarray:
        """The configuration of the look-out pose of ``look_q`` (dof,) that
        :attr:`GDILConfig.look_posture` asks for (:mod:`gdil.plan.look_posture`;
        ``look_q`` itself when no candidate scores higher). The search is kept
        as :attr:`look_posture_` (None for ``"ik"``)."""
        cfg = self.config
        q = np.asarray(look_q, dtype=float)
        self.look_posture_ = None
        if cfg.look_posture == "ik" or cfg.look_range == 0.0 or not isinstance(self.tsril, TSRIL):
            return q
        self.look_posture_ = choose_look_posture(
            self.robot,
            self.tsril,
            q,
            cfg.nominal_grasp,
            cfg.nominal_place,
            search_range=cfg.look_range,
            spacing=cfg.look_spacing,
            yaw_turn=cfg.look_yaw_turn,
            max_iter=cfg.look_ik_iters,
        )
        return np.array(self.look_posture_.q)

    def move_duration(self, q_from: np.ndarray, q_to: np.ndarray) -> float:
        """Duration (s) of a joint move: ``look_duration``, or longer if the
        min-jerk profile would exceed 0.9 × the robot's velocity,
        acceleration or jerk limits."""
        need = rest_to_rest_duration(q_from, q_to, self.robot.limits)
        return max(self.config.look_duration, need)

    # ------------------------------------------------------------ the steps
    def detect(
        self, env: Environment, timer: PhaseTimer | None = None
    ) -> tuple[DetectionResult, float]:
        """Look from the current configuration and detect; returns (result, CT in s).

        The CT is the detection's: the frame's perception (the part of
        ``env.observe()`` the frame does not report as its capture,
        ``sensing_s``, :mod:`gdil.plan.phases`) and the grasp detector.
        ``timer``: also add the sensing and the detection time to it.
        """
        t0 = time.perf_counter()
        frame = env.observe()
        observed = time.perf_counter() - t0
        sensing = min(observed, max(0.0, float(getattr(frame, "sensing_s", 0.0))))
        t1 = time.perf_counter()
        # the perception's table estimate, when the frame has one (gdil.perception's Observation)
        table_z = getattr(frame, "table_height", None)
        kw: dict = {} if table_z is None else {"table_z": table_z}
        # what the segmentation removed as fixtures: the hand must not come down on it
        fixtures = getattr(frame, "fixture_points", None)
        if callable(fixtures) and _accepts(self.detector.detect, "fixtures"):
            pts = fixtures()
            if len(pts):
                kw["fixtures"] = pts
        det = self.detector.detect(frame.objects, env.arm_q(), **kw)
        ct = observed - sensing + time.perf_counter() - t1
        if timer is not None:
            timer.add("sensing", sensing)
            timer.add("detection", ct)
        return det, ct

    def place_point(
        self,
        env: Environment,
        obj: ObjectDetection,
        placed: int = 0,
        pile: float = 0.0,
        name: str | None = None,
        kind: str | None = None,
    ) -> np.ndarray:
        """Release point (3,) of the ``placed``-th object; ``pile`` = tallest object placed so far.

        The place surface is the environment's for that object (``name``,
        ``kind``: the judge's, when known). The TCP is released as high above
        it as the grasp is above the table, plus ``place_clearance`` (or the
        pile plus ``pile_margin``, whichever is higher).
        """
        cfg = self.config
        p = _place_surface(env, placed, name, kind).copy()
        above_table = max(0.0, float(_grasp_of(obj).z) - env.table_height)
        clearance = max(cfg.place_clearance, pile + cfg.pile_margin if pile > 0 else 0.0)
        p[2] = p[2] + above_table + clearance
        return p

    def plan_pick(
        self,
        env: Environment,
        obj: ObjectDetection,
        placed: int = 0,
        pile: float = 0.0,
        name: str | None = None,
        kind: str | None = None,
    ) -> JointTrajectory:
        """The TS-RIL plan of picking ``obj`` from the current configuration and placing it
        at :meth:`place_point` (raises what the planners raise)."""
        self._ensure_fitted(env.arm_q())
        place_at = self.place_point(env, obj, placed, pile, name, kind)
        return self.tsril.plan(env.tcp_pose(), _grasp_of(obj), place_at, env.arm_q())

    def execute(
        self,
        env: Environment,
        traj: JointTrajectory,
        guard: PlaceGuard | None = None,
        cancel: Cancel | None = None,
    ) -> ExecutionLog:
        """``env.execute`` with the timeout of :attr:`GDILConfig.execute_timeout` and
        ``cancel``; an environment whose ``execute`` takes neither is called
        without them, and a cancel set meanwhile is reported after it returns."""
        timeout = float(traj.times[-1] - traj.times[0]) + self.config.execute_timeout
        if _accepts(env.execute, "timeout", "cancel"):
            return env.execute(traj, guard, timeout=timeout, cancel=cancel)
        ex = env.execute(traj, guard)
        if cancel is not None and cancel.is_set() and ex.failure is None:
            ex.failure = "cancelled"
        return ex

    def _executed(self, traj: JointTrajectory, log: ExecutionLog):
        """(q, tcp, D) at the reached waypoints (empty when none was reached)."""
        if not (len(log.t) and log.reached.any()):
            empty = np.zeros((0,))
            return empty, empty, empty
        q_wp, tcp_wp = log.at_waypoints()
        d_wp = np.asarray(
            self.robot.manipulability(q_wp, traj.directions[log.reached]), dtype=float
        )
        return q_wp, tcp_wp, d_wp

    # ------------------------------------------------------------------ run
    def run(
        self,
        env: Environment,
        judge: Judge,
        *,
        record: bool = True,
        cancel: Cancel | None = None,
        observer: Observer | None = None,
    ) -> TaskLog:
        """Run the whole task on ``env``, with ``judge`` keeping the books.

        ``record``: keep every look's detection result in the log (the
        picks are always kept: the metrics need them). ``cancel`` (a
        :class:`threading.Event`): when set, the active execution is stopped
        and the task ends, every object without an outcome ``"cancelled"``.
        An :class:`~gdil.plan.environment.EnvironmentFault` (a camera that
        stopped, tf or joint states missing, ...) also ends the task, with the
        fault's outcome; :attr:`TaskLog.stopped` says why. ``observer``
        is told every step as it happens (:data:`Observer`: a live view).
        """
        if not isinstance(env, Environment) or not isinstance(judge, Judge):
            raise InvalidInputError(
                f"run(env, judge): needs a gdil.plan.Environment and a gdil.plan.Judge, got "
                f"{type(env).__name__} and {type(judge).__name__}; a MuJoCo scene runs with "
                "gdil.experiments.run_on_scene(loop, scene) (or gdil.sim.MujocoEnvironment "
                "and gdil.sim.SceneJudge)"
            )
        log = TaskLog()
        kinds = dict(judge.objects())
        outcomes: dict[str, ObjectOutcome] = {}
        timer = PhaseTimer()
        et0 = env.time
        try:
            self._run(env, judge, log, kinds, outcomes, record, cancel, timer, observer or _ignore)
        except EnvironmentFault as fault:
            log.stopped = str(fault)
            for n in kinds:
                outcomes.setdefault(n, ObjectOutcome(n, kinds[n], False, fault.outcome))
        # (kinds holds the objects an open-world judge named on the way too)
        log.outcomes = [outcomes[n] for n in kinds]
        log.et_s = env.time - et0
        log.phases_s = dict(timer.seconds)
        log.ct_s = timer.planning
        return log

    def _run(
        self,
        env: Environment,
        judge: Judge,
        log: TaskLog,
        kinds: dict[str, str],
        outcomes: dict[str, ObjectOutcome],
        record: bool,
        cancel: Cancel | None,
        timer: PhaseTimer,
        observer: Observer,
    ) -> None:
        """The task's looks and picks; fills ``log`` and ``outcomes``."""
        cfg = self.config
        names = list(kinds)
        attempts = {n: 0 for n in names}
        look_q = env.look_configuration()  # solved once: every look uses the same view
        self._ensure_fitted(look_q)
        with timer.phase("look_posture"):
            look_q = self.look_posture(look_q)
        env.move_to(look_q, self.move_duration(env.arm_q(), look_q))
        placed, pile = 0, 0.0
        discovers = bool(getattr(judge, "discovers", False))  # BlindJudge: names what it sees
        while True:
            remaining = [n for n in names if n not in outcomes]
            if not remaining and not discovers:
                break
            if cancel is not None and cancel.is_set():
                for n in remaining:
                    outcomes[n] = ObjectOutcome(n, kinds[n], False, "cancelled")
                log.stopped = "cancelled"
                break
            det, ct_det = self.detect(env, timer)
            owners = judge.attribute([o.points for o in det.objects], remaining)
            for n, k in judge.objects().items():  # objects an open-world judge first saw now
                if n not in kinds:
                    kinds[n], attempts[n] = k, 0
                    names.append(n)
            remaining = [n for n in names if n not in outcomes]
            observer("detection", det, ct_det)
            if record:
                log.detections.append(det)
            pick = _next_pick(det, owners, attempts, cfg.max_attempts)
            if pick is None:
                for n, o in zip(owners, det.objects, strict=True):
                    if n is not None and n in remaining and not o.graspable:
                        outcomes[n] = ObjectOutcome(n, kinds[n], False, "ungraspable")
                for n in remaining:
                    if n not in outcomes:
                        reason = "not detected" if attempts[n] == 0 else "slipped"
                        outcomes[n] = ObjectOutcome(n, kinds[n], False, reason)
                break
            obj, grasp, name = pick
            attempts[name] += 1
            ct_obj = ct_det / max(1, len(det.objects))
            t0 = time.perf_counter()
            try:
                traj = self.plan_pick(env, obj, placed, pile, name, kinds[name])
            except EnvironmentFault:
                raise
            except Exception as exc:  # noqa: BLE001 - a planning failure is an outcome
                failed_s = time.perf_counter() - t0
                timer.add("tsril", failed_s)
                reason = f"planning failed ({type(exc).__name__})"
                outcomes[name] = ObjectOutcome(
                    name, kinds[name], False, reason, grasp.d, ct_obj + failed_s
                )
                continue
            plan_s = time.perf_counter() - t0
            observer("plan", traj, plan_s)
            # TS-RIL's own split (test doubles' plans have none: all TS-RIL)
            scaling = min(plan_s, getattr(traj, "planning_s", {}).get("time_scaling", 0.0))
            timer.add("time_scaling", scaling)
            timer.add("tsril", plan_s - scaling)
            ct_obj += plan_s
            env.open_gripper(grasp.approach_opening)  # pre-shape (GraspConfig)
            guard = PlaceGuard(name) if cfg.guarded_place else None
            ex = self.execute(env, traj, guard, cancel)
            q_wp, tcp_wp, d_wp = self._executed(traj, ex)
            if ex.failure not in FAULTS:  # (a live stop: do not wait on a robot in trouble)
                env.wait(cfg.release_settle)
            watch = getattr(judge, "record_pick", None)  # a judge that watches picks (blind)
            if callable(watch):
                watch(name, obj, traj, ex)
            where = judge.locate(name)
            if where == "basket":
                reason = ""
                placed += 1
                if len(obj.points):  # its height, seen before the pick
                    top = float(np.nanmax(obj.points[:, 2])) - env.table_height
                    pile = max(pile, top)
            elif ex.failure is not None:
                reason = ex.failure
            elif where == "outside":
                reason = "dropped outside"
            else:  # still on the table (or stuck in the fingers): it slipped
                reason = "slipped"
            outcome = ObjectOutcome(name, kinds[name], not reason, reason, grasp.d, ct_obj)
            if isinstance(traj, JointTrajectory):  # (test doubles plan bare waypoints)
                outcome = dataclasses.replace(outcome, **traj.measures(self.robot.limits))
            if outcome.success or attempts[name] >= cfg.max_attempts or where == "outside":
                outcomes[name] = outcome
            log.picks.append(
                PickLog(name, traj, ex, q_wp, tcp_wp, d_wp, reason or "basket", plan_s)
            )
            observer("pick", log.picks[-1], 0.0)
            if ex.failure in ENDS_TASK:
                for n in list(names):
                    outcomes.setdefault(n, ObjectOutcome(n, kinds[n], False, ex.failure))
                log.stopped = f"{ex.failure}: {ex.message}" if ex.message else ex.failure
                break
            if where == "gripper":
                env.open_gripper()
            if cfg.relook:
                env.move_to(look_q, self.move_duration(env.arm_q(), look_q))


#: The name of :class:`TaskLog` before the environment seam (issue 12).
TrialLog = TaskLog
