"""A live robot behind the loop's seam: :class:`LiveEnvironment` over a :class:`RobotLink`.

Transport-neutral: the adapter (:mod:`gdil.live.ros1`) only moves data; this
module decides when data is fresh, how long to wait, and what a failure is
called. Every wait ends: in time, on a cancel, or in a named outcome
(:data:`gdil.plan.FAULTS`):

- **joint states missing**: none received within ``joint_timeout`` (wall s),
  or the arm's joints are not in them;
- **stale camera frame**: no depth frame *taken after the arm came to rest*
  (its stamp) arrives within ``camera_timeout``;
- **tf missing**: no transform from the base to the image's frame at the
  image's stamp within ``tf_timeout``;
- **rejected** / **aborted**: the trajectory controller refused the goal or
  gave it up (its error string is kept);
- **timeout**: the execution took longer than the loop allows (robot clock),
  or the robot's clock or the goal's state stopped changing for
  ``stall_timeout`` wall seconds;
- **cancelled**: the task's cancel was set (a Ctrl-C); the active goal is cancelled;
- **gripper failed**: the gripper's action did not finish or was refused.

A look (:meth:`LiveEnvironment.observe`) segments the frame with the same
perception as the simulator (:class:`gdil.perception.Observation`), minus the
robot's own pixels (the capsule model of :mod:`gdil.perception.self_filter`).
The look-out configuration is taught (``look_configuration``) or solved
like the simulator's: the hand camera straight above ``look_center``,
``look_height`` above the table, by the robot model's IK from the arm's
configuration, with the camera's mount read from tf.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import check_config
from ..errors import InvalidInputError, NumericalError
from ..perception.camera import looking_down
from ..perception.segmentation import Observation, PerceptionConfig
from ..perception.self_filter import robot_pixels, skeleton
from ..plan.environment import Cancel, EnvironmentFault, ExecutionLog, PlaceGuard
from ..plan.timing import JointCurve, TimingConfig, time_scale
from ..plan.trajectory import JointTrajectory
from ..robot.franka import panda
from ..robot.model import Robot
from ..sim.builder import Basket
from ..sim.look import LOOK_HEIGHT
from ..viz import PALETTE
from .goals import min_jerk_goal
from .link import (
    Cloud,
    DepthSample,
    GoalHandle,
    GoalStatus,
    JointSample,
    RobotLink,
    TrajectoryGoal,
)

__all__ = ["DEFAULT_PLACES", "LiveConfig", "LiveEnvironment"]

#: Default place surfaces (x, y, z): the drop points of gdil's scene's basket (its floor).
DEFAULT_PLACES: tuple[tuple[float, float, float], ...] = tuple(
    (float(x), float(y), Basket().floor_z) for x, y in Basket().drop_points(6)
)


@dataclass(frozen=True)
class LiveConfig:
    """Settings of a :class:`LiveEnvironment` (the node's ROS parameters, by name).

    Attributes:
        base_frame: the robot's base frame (franka_ros: ``panda_link0``).
        tcp_frame: the robot model's TCP frame in tf (the look-out solve reads
            the camera's mount relative to it).
        joint_timeout: joint states older than this (wall s) are missing.
        camera_timeout: wait this long (wall s) for a depth frame taken after
            the arm came to rest.
        tf_timeout: wait this long (wall s) for the camera's transform.
        stall_timeout: a robot clock or goal that does not change for this
            long (wall s) is a ``timeout``.
        settle: hold the arm this long (robot s) after a move before a look.
        goal_lead: a goal starts this long (robot s) after it is sent.
        goal_time_tolerance: how late (s) a trajectory may reach its end.
        gripper_timeout: the most a gripper action may take (wall s).
        gripper_settle: wait this long (robot s) after each gripper action
            of a trajectory (the simulator's ``GRIPPER_SETTLE``).
        gripper_speed: jaw speed (m/s). grasp_force: grasp force (N).
        grasp_outer: a grasp succeeds up to this much wider than commanded (m).
            The default is the hand's full opening, so that any gap above
            ``min_held_width`` counts as held: the grasp box's width is the
            GMM's estimate, and round objects measure up to 2.3 cm wider than
            their boxes (a sphere boxed at 34.6 mm closed at 57.1 mm, and with
            0.02 the node judged it slipped although it went to the basket).
        min_held_width: a grasp that ends narrower than this holds nothing (m).
        look_configuration: a taught look-out configuration (rad), or None: solve it.
        look_center: (x, y) the camera looks down at (base frame, m).
        look_height: camera height above the table for the look (m).
        table_height: z of the table top in the base frame (m).
        places: the place surfaces (x, y, z), the k-th object at ``places[k % n]``.
        places_by_kind: ``((kind, (x, y, z)), ...)``: a kind's own place (sorting).
        self_filter: drop the robot's own pixels (capsules along its skeleton).
        perception: segmentation settings (None: the simulator's defaults).
        poll: how often waits look at the link (wall s).
    """

    base_frame: str = "panda_link0"
    tcp_frame: str = "panda_hand_tcp"
    joint_timeout: float = 2.0
    camera_timeout: float = 3.0
    tf_timeout: float = 1.0
    stall_timeout: float = 5.0
    settle: float = 0.3
    goal_lead: float = 0.05
    goal_time_tolerance: float = 0.5
    gripper_timeout: float = 10.0
    gripper_settle: float = 0.2
    gripper_speed: float = 0.1
    grasp_force: float = 20.0
    grasp_outer: float = 0.08
    min_held_width: float = 0.003
    look_configuration: tuple[float, ...] | None = None
    look_center: tuple[float, float] = (0.55, 0.0)
    look_height: float = LOOK_HEIGHT
    table_height: float = 0.0
    places: tuple[tuple[float, float, float], ...] = DEFAULT_PLACES
    places_by_kind: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    self_filter: bool = True
    perception: PerceptionConfig | None = None
    poll: float = 0.005

    def __post_init__(self) -> None:
        check_config(
            self,
            choices={"self_filter": (True, False)},
            positive=(
                "joint_timeout",
                "camera_timeout",
                "tf_timeout",
                "stall_timeout",
                "gripper_timeout",
                "gripper_speed",
                "grasp_force",
                "look_height",
                "poll",
            ),
            nonneg=(
                "settle",
                "goal_lead",
                "goal_time_tolerance",
                "gripper_settle",
                "grasp_outer",
                "min_held_width",
            ),
            finite=("table_height",),
        )
        if not self.places or any(len(p) != 3 for p in self.places):
            raise InvalidInputError("LiveConfig.places: needs at least one (x, y, z) surface")
        if self.look_configuration is not None and not np.all(np.isfinite(self.look_configuration)):
            raise InvalidInputError("LiveConfig.look_configuration: must be finite radians")


@dataclass
class Latency:
    """Wall time (s) the live environment spent, one entry per look or goal.

    Attributes:
        frame_wait: from a look's request to a depth frame taken after it.
        self_filter: the camera pose from tf and the robot's own pixels of that frame.
        segmentation: the objects' points (the simulator's looks segment too).
        dispatch: from sending a goal to the controller's accepting it.
        send: of which, building the goal's message and handing it to the
            transport (when the link tells when the goal left, ``sent_at``).
        part_goal: before it, the goal's points from where the arm is (one
            entry per entry of ``dispatch``).
    """

    frame_wait: list[float] = field(default_factory=list)
    self_filter: list[float] = field(default_factory=list)
    segmentation: list[float] = field(default_factory=list)
    dispatch: list[float] = field(default_factory=list)
    send: list[float] = field(default_factory=list)
    part_goal: list[float] = field(default_factory=list)


class LiveEnvironment:
    """The :class:`gdil.plan.Environment` of a live robot (see the module docstring).

    Args:
        link: the robot's :class:`~gdil.live.link.RobotLink` (e.g. the ROS 1 node's).
        robot: the arm model (default the Panda); its joint names are looked
            up in the joint states, its limits bound the look-out moves.
        config: :class:`LiveConfig`.
    """

    def __init__(
        self, link: RobotLink, robot: Robot | None = None, config: LiveConfig | None = None
    ) -> None:
        self.link = link
        self.robot = panda() if robot is None else robot
        self.config = LiveConfig() if config is None else config
        if not isinstance(self.config, LiveConfig):
            raise InvalidInputError(
                f"config: must be a LiveConfig, got {type(self.config).__name__}"
            )
        self.joint_names = tuple(self.robot.joint_names)
        self._look_q: np.ndarray | None = None
        #: the task's cancel, polled by every wait (set by the task that runs the loop)
        self.cancel: Cancel | None = None
        #: the last grasp's result (None: no grasp yet in the current pick) and
        #: whether the jaws opened after it: what a blind judge knows
        self.grasp: GoalStatus | None = None
        self.released = False
        self.latency = Latency()
        #: called (on the loop's thread) once a trajectory goal is under way: the
        #: controller accepted it, and the loop only waits on the robot now
        self.on_goal_active: Callable[[], None] | None = None

    # ------------------------------------------------------------ waiting
    def _cancelled(self, cancel: Cancel | None = None) -> bool:
        return any(c is not None and c.is_set() for c in (cancel, self.cancel))

    def _sleep(self) -> None:
        time.sleep(self.config.poll)

    def _poll(self, get, timeout: float, fault) -> Any:
        """``get()`` until it is not None, for ``timeout`` wall s; then ``raise fault()``.

        A cancel of the task ends the wait as ``"cancelled"``.
        """
        t0 = time.monotonic()
        while True:
            value = get()
            if value is not None:
                return value
            if time.monotonic() - t0 > timeout:
                raise fault()
            if self._cancelled():
                raise EnvironmentFault("cancelled", "the task was cancelled")
            self._sleep()

    def _joints(self) -> JointSample:
        cfg = self.config

        def fresh() -> JointSample | None:
            s = self.link.joints()
            return (
                s if s is not None and time.monotonic() - s.received <= cfg.joint_timeout else None
            )

        def missing() -> EnvironmentFault:
            s = self.link.joints()
            age = (
                "none received"
                if s is None
                else f"the last is {time.monotonic() - s.received:.1f} s old"
            )
            return EnvironmentFault(
                "joint states missing",
                f"no joint state of the arm within {cfg.joint_timeout} s ({age}); is the "
                "robot's joint_states topic published?",
            )

        return self._poll(fresh, cfg.joint_timeout, missing)

    def _q_of(self, s: JointSample) -> np.ndarray:
        index = {n: i for i, n in enumerate(s.names)}
        missing = [n for n in self.joint_names if n not in index]
        if missing:
            raise EnvironmentFault(
                "joint states missing",
                f"the joint states name {list(s.names)}, not the arm's {', '.join(missing)}",
            )
        return np.asarray(s.position, dtype=float)[[index[n] for n in self.joint_names]]

    def _wait_until(self, t_robot: float, cancel: Cancel | None = None) -> None:
        """Wait until the robot's clock reads ``t_robot``; a clock that stops is a timeout."""
        cfg = self.config
        last, since = self.link.now(), time.monotonic()
        while True:
            now = self.link.now()
            if now >= t_robot:
                return
            if self._cancelled(cancel):
                raise EnvironmentFault("cancelled", "the task was cancelled")
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > cfg.stall_timeout:
                raise EnvironmentFault(*self._stalled())
            self._sleep()

    def _await(
        self,
        handle: GoalHandle,
        *,
        deadline: float | None = None,
        wall_limit: float | None = None,
        cancel: Cancel | None = None,
        guard=None,
        log: list[JointSample] | None = None,
        on_active: Callable[[], None] | None = None,
    ) -> GoalStatus:
        """Wait for ``handle`` to finish; a cancel, the ``deadline`` (robot clock), a wall
        limit, a stalled goal or the ``guard`` (a callable: True = stop) cancel it first.
        ``on_active``: called once, when the goal is no longer pending."""
        cfg = self.config
        last_clock, since = self.link.now(), time.monotonic()
        t_wall = time.monotonic()
        stop: GoalStatus | None = None
        t_stop = t_wall
        while True:
            st = handle.status()
            if on_active is not None and st.state != "pending":
                on_active()
                on_active = None
            if log is not None:
                log.extend(self._drain())
            if st.done:
                return st if stop is None else GoalStatus(stop.state, stop.message, st.success)
            if stop is None:
                now = self.link.now()
                if now != last_clock:
                    last_clock, since = now, time.monotonic()
                if self._cancelled(cancel):
                    stop = GoalStatus("cancelled", "the task was cancelled")
                elif deadline is not None and now > deadline:
                    stop = GoalStatus("timeout", f"not finished by {deadline:.2f} s (robot clock)")
                elif wall_limit is not None and time.monotonic() - t_wall > wall_limit:
                    stop = GoalStatus("timeout", f"not finished within {wall_limit:.1f} s")
                elif time.monotonic() - since > cfg.stall_timeout:
                    stop = GoalStatus(*self._stalled())
                elif guard is not None and guard():
                    stop = GoalStatus("guarded", "the held object touched something")
                if stop is not None:
                    handle.cancel()
                    t_stop = time.monotonic()
            elif time.monotonic() - t_stop > cfg.stall_timeout:
                return GoalStatus(stop.state, stop.message + "; the cancel went unanswered")
            self._sleep()

    def _stalled(self) -> tuple[str, str]:
        """(outcome, message) of a robot clock that stopped: its joint states did, or it did."""
        s, cfg = self.link.joints(), self.config
        if s is None or time.monotonic() - s.received > cfg.joint_timeout:
            age = "none" if s is None else f"none for {time.monotonic() - s.received:.1f} s"
            return "joint states missing", f"the robot's joint states stopped ({age})"
        return "timeout", f"the robot's clock stopped for {cfg.stall_timeout} s"

    def _drain(self) -> list[JointSample]:
        drain = getattr(self.link, "drain_joints", None)
        return list(drain()) if drain is not None else []

    # ------------------------------------------------------------ sensing
    @property
    def time(self) -> float:
        return float(self.link.now())

    @property
    def table_height(self) -> float:
        return float(self.config.table_height)

    def arm_q(self) -> np.ndarray:
        return self._q_of(self._joints())

    def tcp_pose(self) -> np.ndarray:
        return np.asarray(self.robot.fk(self.arm_q()))

    def _transform(self, target: str, source: str, stamp: float) -> np.ndarray:
        cfg = self.config
        return np.asarray(
            self._poll(
                lambda: self.link.transform(target, source, stamp),
                cfg.tf_timeout,
                lambda: EnvironmentFault(
                    "tf missing",
                    f"no transform from {target!r} to {source!r} at {stamp:.3f} s within "
                    f"{cfg.tf_timeout} s; is the camera's mount (hand-eye) and the arm's tf "
                    "published?",
                ),
            ),
            dtype=float,
        )

    def _fresh_depth(self, after: float) -> DepthSample:
        cfg = self.config

        def fresh() -> DepthSample | None:
            d = self.link.depth()
            return d if d is not None and d.stamp >= after else None

        def stale() -> EnvironmentFault:
            d = self.link.depth()
            newest = (
                "none arrived"
                if d is None
                else f"the newest was taken {after - d.stamp:.2f} s earlier"
            )
            return EnvironmentFault(
                "stale camera frame",
                f"no depth frame taken after {after:.3f} s (the arm at rest) within "
                f"{cfg.camera_timeout} s ({newest}); is the camera streaming?",
            )

        return self._poll(fresh, cfg.camera_timeout, stale)

    def look_configuration(self) -> np.ndarray:
        """The taught configuration, or the one that puts the camera above the table (cached)."""
        cfg = self.config
        if cfg.look_configuration is not None:
            return np.asarray(cfg.look_configuration, dtype=float)
        if self._look_q is None:
            q0 = self.arm_q()
            d = self._fresh_depth(-np.inf)
            T_tcp_cam = self._transform(cfg.tcp_frame, d.frame_id, d.stamp)
            target = looking_down(*cfg.look_center, cfg.table_height + cfg.look_height)
            sol = self.robot.ik(target @ np.linalg.inv(T_tcp_cam), q0)
            if not sol.converged:
                raise NumericalError(
                    f"look_configuration: no IK solution for the look-out pose above "
                    f"{cfg.look_center} ({float(sol.position_error) * 1e3:.1f} mm off); teach "
                    "one (the look_configuration parameter) or move look_center"
                )
            self._look_q = np.asarray(sol.q, dtype=float)
        return self._look_q.copy()

    def observe(self) -> Observation:
        """A frame taken now (the arm at rest), its camera pose, segmented (spec §2.2)."""
        cfg = self.config
        t_call = time.monotonic()
        q = self.arm_q()
        d = self._fresh_depth(self.link.now() - cfg.poll)
        t_frame = time.monotonic()
        T = self._transform(cfg.base_frame, d.frame_id, d.stamp)
        exclude = None
        if cfg.self_filter:
            exclude = robot_pixels(
                d.depth, d.intrinsics, T, skeleton(self.robot, q), region=self._workspace()
            )
        t_seg = time.monotonic()
        # the capture is the camera's (sensing); tf, the self filter and the segmentation
        # are perception, in CT as the simulator's segmentation is (gdil.plan.phases)
        obs = Observation.from_depth(
            d.depth, d.intrinsics, T, cfg.perception, exclude=exclude, sensing_s=t_frame - t_call
        )
        lat = self.latency
        lat.frame_wait.append(t_frame - t_call)
        lat.self_filter.append(t_seg - t_frame)
        lat.segmentation.append(time.monotonic() - t_seg)
        self._publish_cloud(obs, d.stamp)
        return obs

    def _workspace(self, margin: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """The segmentation's workspace box in the base frame, ``margin`` (m) wider."""
        pc = self.config.perception or PerceptionConfig()
        z = self.config.table_height if pc.table_height is None else pc.table_height
        lo = np.asarray(pc.workspace_min, dtype=float) + (0.0, 0.0, z) - margin
        hi = np.asarray(pc.workspace_max, dtype=float) + (0.0, 0.0, z) + margin
        return lo, hi

    def _publish_cloud(self, obs: Observation, stamp: float) -> None:
        pts = [np.asarray(p, dtype=np.float32) for p in obs.objects]
        if pts:
            colors = np.vstack(
                [
                    np.tile(np.array(PALETTE[i % len(PALETTE)], np.uint8), (len(p), 1))
                    for i, p in enumerate(pts)
                ]
            )
            cloud = Cloud(self.config.base_frame, np.vstack(pts), colors, stamp)
        else:
            cloud = Cloud(
                self.config.base_frame,
                np.zeros((0, 3), np.float32),
                np.zeros((0, 3), np.uint8),
                stamp,
            )
        self.link.publish("cloud", cloud)

    def place_point(self, k: int, name: str | None = None, kind: str | None = None) -> np.ndarray:
        """``places_by_kind[kind]`` if given, else the k-th of ``places`` (cycling)."""
        for k_, p in self.config.places_by_kind:
            if kind is not None and k_ == kind:
                return np.asarray(p, dtype=float)
        places = self.config.places
        return np.asarray(places[int(k) % len(places)], dtype=float)

    # ------------------------------------------------------------- acting
    def _goal_failed(self, st: GoalStatus, what: str) -> EnvironmentFault:
        named = ("rejected", "aborted", "cancelled", "joint states missing")
        outcome = st.state if st.state in named else "timeout"
        return EnvironmentFault(outcome, f"{what}: {st.state}: {st.message}")

    def move_to(self, q: np.ndarray, duration: float) -> None:
        """A min-jerk joint move to ``q`` in ``duration`` s, then ``settle`` s at rest."""
        cfg = self.config
        goal = min_jerk_goal(
            self.joint_names, self.arm_q(), q, duration, self.link.now() + cfg.goal_lead
        )
        st = self._await(
            self.link.send_trajectory(goal),
            deadline=goal.start + duration + cfg.goal_time_tolerance + cfg.stall_timeout,
        )
        if st.state != "succeeded":
            raise self._goal_failed(st, "the move to the look-out configuration")
        self._wait_until(self.link.now() + cfg.settle)

    def _gripper(self, handle: GoalHandle, what: str, cancel: Cancel | None = None) -> GoalStatus:
        st = self._await(handle, wall_limit=self.config.gripper_timeout, cancel=cancel)
        if st.state == "cancelled":
            raise EnvironmentFault("cancelled", "the task was cancelled")
        if st.state != "succeeded":
            raise EnvironmentFault("gripper failed", f"{what}: {st.state}: {st.message}")
        return st

    def open_gripper(self, width: float | None = None) -> None:
        w = self.robot.gripper_max_opening if width is None else float(width)
        self._gripper(self.link.gripper_move(w, self.config.gripper_speed), f"open to {w:.3f} m")
        if self.grasp is not None:
            self.released = True

    def close_gripper(self, width: float | None = None) -> None:
        cfg = self.config
        w = 0.0 if width is None else float(width)
        inner = max(0.0, w - cfg.min_held_width)
        self.grasp = self._gripper(
            self.link.gripper_grasp(w, inner, cfg.grasp_outer, cfg.gripper_speed, cfg.grasp_force),
            f"grasp at {w:.3f} m",
        )
        self.released = False

    def wait(self, duration: float) -> None:
        self._wait_until(self.link.now() + float(duration))

    def _part_goal(
        self, traj: JointTrajectory, start: int, stop: int, q_now: np.ndarray
    ) -> TrajectoryGoal:
        """The goal of waypoints ``start..stop`` (two rests), from where the arm is.

        The arm stands a little off the planned start (a gripper action pushed
        it, a guarded place stopped it early): the part's curve is rebuilt
        through the measured start with the same times, as the simulator's
        executor does, so the points stay one smooth curve (a replaced first
        point alone would be a jump in acceleration the controller refuses),
        and stretched where the new first step needs it, as the planner times
        its plans (:func:`gdil.plan.timing.time_scale`, 0.9 × the limits).
        """
        t_part = traj.times[start : stop + 1] - traj.times[start]
        q_part = traj.q[start : stop + 1].copy()
        if np.abs(q_now - q_part[0]).max() > 1e-4:
            q_part[0] = q_now
            # the new first step may need more time: stretched as the planner times its plans
            cfg = TimingConfig(curve=traj.curve)
            t_part, _ = time_scale(
                t_part, q_part, {"part": slice(0, len(t_part))}, self.robot.limits, (), cfg
            )
        _, qd, qdd = JointCurve(t_part, q_part, (), traj.curve).evaluate(t_part, order=2)
        return TrajectoryGoal(
            self.joint_names,
            t_part,
            q_part,
            qd,
            qdd,
            self.link.now() + self.config.goal_lead,
            goal_time_tolerance=self.config.goal_time_tolerance,
        )

    def execute(
        self,
        trajectory: JointTrajectory,
        guard: PlaceGuard | None = None,
        *,
        timeout: float | None = None,
        cancel: Cancel | None = None,
    ) -> ExecutionLog:
        """Send the trajectory part by part between its gripper events (one goal each).

        With ``guard`` and a contact signal from the link, the part that holds
        the first waypoint of ``guard.segment`` is cancelled from that
        waypoint's time on as soon as the held object touches something; the
        release then fires there. Joint states received meanwhile are the log.
        """
        cfg, traj = self.config, trajectory
        self.grasp, self.released = None, False
        t_begin = self.link.now()
        deadline = None if timeout is None else t_begin + float(timeout)
        due = np.full(len(traj.times), np.nan)
        samples: list[JointSample] = []
        self._drain()
        events = sorted(traj.gripper_events, key=lambda e: e.index)
        guarded = None if guard is None else traj.segments.get(guard.segment)
        failure, message, start = None, "", 0
        for ev in [*events, None]:
            stop = len(traj.times) - 1 if ev is None else ev.index
            if self._cancelled(cancel):
                failure, message = "cancelled", "the task was cancelled"
                break
            if stop > start:
                t_part = time.monotonic()
                goal = self._part_goal(traj, start, stop, self.arm_q())
                part_s = time.monotonic() - t_part
                guard_fn = None
                if guarded is not None and start < guarded.start <= stop:
                    t_from = goal.start + float(traj.times[guarded.start] - traj.times[start])
                    guard_fn = self._contact_after(t_from)
                t_sent = time.monotonic()
                handle = self.link.send_trajectory(goal)
                st = self._await(
                    handle,
                    deadline=deadline,
                    cancel=cancel,
                    guard=guard_fn,
                    log=samples,
                    on_active=self.on_goal_active,
                )
                self._note_dispatch(t_sent, handle, part_s)
                # the controller's time base: when it says it began (a late goal starts late)
                started = getattr(handle, "started", None)
                t_due = (goal.start if started is None else float(started)) + goal.t
                due[start : stop + 1] = t_due
                if st.state == "guarded":
                    t_stop = samples[-1].stamp if samples else self.link.now()
                    due[start : stop + 1][t_due > t_stop + 1e-9] = np.nan
                elif st.state != "succeeded":
                    due[start : stop + 1][t_due > self.link.now()] = np.nan
                    named = ("rejected", "aborted", "cancelled", "timeout", "joint states missing")
                    failure = st.state if st.state in named else "timeout"
                    message = st.message
                    break
            if ev is not None:
                try:
                    if ev.action == "close":
                        self.close_gripper(ev.width)
                    else:
                        self.open_gripper()
                    self._wait_until(self.link.now() + cfg.gripper_settle, cancel)
                except EnvironmentFault as fault:
                    if fault.outcome != "cancelled":
                        raise
                    failure, message = "cancelled", "the task was cancelled"
                    break
            start = stop
        samples.extend(self._drain())
        return self._log(samples, due, failure, message)

    def _contact_after(self, t_from: float):
        def touched() -> bool:
            return self.link.now() >= t_from and bool(self.link.contact())

        return touched if self.link.contact() is not None else None

    def _note_dispatch(self, t_sent: float, handle: GoalHandle, part_s: float) -> None:
        accepted = getattr(handle, "accepted_at", None)  # (monotonic s, if the link tells)
        if accepted is not None:
            self.latency.dispatch.append(accepted - t_sent)
            self.latency.part_goal.append(part_s)
            sent = getattr(handle, "sent_at", None)
            if sent is not None:
                self.latency.send.append(sent - t_sent)

    def _log(self, samples: list[JointSample], due: np.ndarray, failure, message) -> ExecutionLog:
        dof = len(self.joint_names)
        if samples:
            samples = sorted({s.stamp: s for s in samples}.values(), key=lambda s: s.stamp)
            t = np.array([s.stamp for s in samples])
            q = np.stack([self._q_of(s) for s in samples])
            index = {n: i for i, n in enumerate(samples[0].names)}
            cols = [index[n] for n in self.joint_names]
            qd = np.stack(
                [
                    np.asarray(s.velocity)[cols] if len(s.velocity) else np.zeros(dof)
                    for s in samples
                ]
            )
            # the states at the waypoints' due times, between the received ones (a robot
            # publishes joint states at 30-1000 Hz: the metrics read the log there)
            at = due[np.isfinite(due) & (due > t[0]) & (due < t[-1])]
            at = at[~np.isin(at, t)]
            if len(at):
                q = np.vstack([q, np.stack([np.interp(at, t, q[:, j]) for j in range(dof)], 1)])
                qd = np.vstack([qd, np.stack([np.interp(at, t, qd[:, j]) for j in range(dof)], 1)])
                t = np.concatenate([t, at])
                order = np.argsort(t, kind="stable")
                t, q, qd = t[order], q[order], qd[order]
            tcp = np.asarray(self.robot.fk(q))[:, :3, 3]
        else:
            t, q, qd, tcp = np.zeros(0), np.zeros((0, dof)), np.zeros((0, dof)), np.zeros((0, 3))
        return ExecutionLog(t, q, qd, tcp, due, failure, message)


def places_from(values: Sequence[Sequence[float]] | None) -> tuple[tuple[float, float, float], ...]:
    """``places`` of a :class:`LiveConfig` from a list of (x, y, z) (None: the defaults)."""
    if values is None:
        return DEFAULT_PLACES
    out = []
    for v in values:
        p = [float(x) for x in v]
        if len(p) != 3 or not np.all(np.isfinite(p)):
            raise InvalidInputError(f"places: each must be a finite (x, y, z), got {list(v)}")
        out.append((p[0], p[1], p[2]))
    return tuple(out)


def kind_places(
    values: Mapping[str, Sequence[float]] | None,
) -> tuple[tuple[str, tuple[float, float, float]], ...]:
    """``places_by_kind`` of a :class:`LiveConfig` from ``{kind: (x, y, z)}``."""
    return tuple((str(k), places_from([v])[0]) for k, v in (values or {}).items())
