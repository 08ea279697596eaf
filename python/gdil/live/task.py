"""The live task: the GD-IL loop on a robot, with its status and what it shows.

:class:`LiveTask` is what ``gdil ros node`` serves: :meth:`LiveTask.pick_all`
(the ``~pick_all`` service) takes stock with a :class:`~gdil.live.judge.LiveJudge`
and runs :meth:`gdil.plan.GDIL.run` on a :class:`~gdil.live.environment.LiveEnvironment`;
:meth:`LiveTask.detect` (``~detect``) looks and detects only. While it runs it
publishes, through the link, the markers of the latest detection, the TCP
paths of the task's picks, the object cloud, the planned trajectory and a
:class:`Status`; :meth:`LiveTask.stop`
(a Ctrl-C, ``~cancel``) cancels the active goal and ends the task with the
outcome ``"cancelled"``. One task at a time.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import asdict, dataclass, field

from ..errors import GdilError, NumericalError
from ..grasp.detector import DetectionResult
from ..plan.environment import EnvironmentFault
from ..plan.loop import GDIL, PickLog, TaskLog
from ..plan.trajectory import JointTrajectory
from .environment import LiveEnvironment
from .judge import LiveJudge
from .link import TrajectoryGoal
from .markers import Marker, clear, detection_markers, path_markers
from .view import ViewWorker

__all__ = ["BusyError", "LiveTask", "Status", "summary"]


class BusyError(RuntimeError):
    """A task is already running."""


@dataclass
class Status:
    """What the node is doing, as plain data (the ``~status`` topic carries its JSON).

    Attributes:
        state: ``idle``, ``taking stock``, ``looking``, ``planning``,
            ``executing``, ``done`` (every object has an outcome) or
            ``stopped`` (a fault or a cancel ended the task; ``message`` says why).
        task: how many tasks were started.
        outcomes: ``{object: "basket" or the failure reason}`` so far.
        message: a one-line summary or the fault.
        ct_s, et_s: planning wall time and execution time (robot clock) of the task.
        latency_ms: per pick, the wall time the live loop added on top of CT
            (which holds the look's perception: tf, the self filter, the
            segmentation), ms: the live view's share of the loop's thread (the
            hand-over to :class:`~gdil.live.view.ViewWorker`), the first goal's
            points from where the arm is, and its dispatch (sent → accepted
            by the controller).
        stamp: the robot's clock at this status (s).
    """

    state: str = "idle"
    task: int = 0
    outcomes: dict[str, str] = field(default_factory=dict)
    message: str = ""
    ct_s: float = 0.0
    et_s: float = 0.0
    latency_ms: list[float] = field(default_factory=list)
    stamp: float = 0.0

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)


def summary(log: TaskLog) -> str:
    """One line: how many objects were placed, each outcome, CT, ET, and why it stopped."""
    placed = sum(o.success for o in log.outcomes)
    each = ", ".join(f"{o.name}: {o.reason or 'basket'}" for o in log.outcomes)
    text = f"placed {placed} of {len(log.outcomes)} objects ({each}); "
    text += f"CT {log.ct_s:.2f} s, ET {log.et_s:.1f} s"
    return text + (f"; stopped: {log.stopped}" if log.stopped else "")


class LiveTask:
    """Run the loop on a live environment, one task at a time (module docstring).

    Args:
        loop: the GD-IL loop (:func:`gdil.experiments.build_gdil`).
        env: the :class:`LiveEnvironment`; its link publishes what the task shows.
    """

    def __init__(self, loop: GDIL, env: LiveEnvironment) -> None:
        self.loop, self.env, self.link = loop, env, env.link
        #: builds and publishes the markers and the planned trajectory off the loop's thread
        self.view_worker = ViewWorker(self.link)
        env.on_goal_active = self.view_worker.release  # (the robot moves: time for the view)
        self.status = Status()
        self.cancel = threading.Event()
        self._busy = threading.Lock()
        self._pick = 0
        self._paths: list[Marker] = []  # the task's TCP paths (the view worker's)
        self._pending: dict[str, float] = {}
        #: wall time (s) of the live view on the loop's thread, per look and per plan
        self.view: dict[str, list[float]] = {"detection": [], "plan": []}
        self.log: TaskLog | None = None

    # ------------------------------------------------------------ status
    def set_status(self, **changes: object) -> None:
        """Change fields of :attr:`status` and publish it."""
        for k, v in changes.items():
            setattr(self.status, k, v)
        try:
            self.status.stamp = float(self.link.now())
        except Exception:  # noqa: BLE001 - a status must never fail the task
            pass
        self.link.publish("status", Status(**asdict(self.status)))

    def stop(self) -> None:
        """Cancel the running task (its active goal first)."""
        self.cancel.set()

    @property
    def running(self) -> bool:
        return self._busy.locked()

    # ------------------------------------------------------------ tasks
    def pick_all(self) -> TaskLog:
        """Take stock, then pick and place every object; returns the task's log.

        Raises:
            BusyError: a task is already running.
        """
        if not self._busy.acquire(blocking=False):
            raise BusyError("a task is running; call ~cancel first")
        try:
            self.cancel.clear()
            self.env.cancel = self.cancel
            self.set_status(state="taking stock", task=self.status.task + 1, outcomes={})
            self.set_status(message="", latency_ms=[], ct_s=0.0, et_s=0.0)
            self._pick = 0
            self.view = {"detection": [], "plan": []}
            self.view_worker.submit("paths", self._reset_paths)
            judge = LiveJudge(self.env)
            t0 = self.env.time
            try:
                judge.take_stock(self.loop.move_duration)
            except (EnvironmentFault, NumericalError) as fault:  # no look at all
                log = TaskLog(stopped=str(fault), et_s=self.env.time - t0)
            else:
                self.set_status(state="looking")
                log = self.loop.run(self.env, judge, cancel=self.cancel, observer=self._observe)
            self.view_worker.flush()
            self.log = log
            self.set_status(
                state="stopped" if log.stopped else "done",
                outcomes={o.name: o.reason or "basket" for o in log.outcomes},
                message=summary(log),
                ct_s=log.ct_s,
                et_s=log.et_s,
            )
            return log
        finally:
            self.view_worker.release()
            self.env.cancel = None
            self._busy.release()

    def detect(self) -> DetectionResult:
        """Move to the look-out configuration, look and detect; publishes the markers.

        Raises:
            BusyError: a task is running. EnvironmentFault: the look failed.
        """
        if not self._busy.acquire(blocking=False):
            raise BusyError("a task is running; call ~cancel first")
        try:
            self.cancel.clear()
            self.env.cancel = self.cancel
            env, loop = self.env, self.loop
            q = env.look_configuration()
            self.set_status(state="looking")
            env.move_to(q, loop.move_duration(env.arm_q(), q))
            det, ct = loop.detect(env)
            self._observe("detection", det, ct)
            self.view_worker.flush()
            n = len(det.order)
            self.set_status(
                state="idle", message=f"{len(det.objects)} objects, {n} graspable; CT {ct:.3f} s"
            )
            return det
        except GdilError as fault:
            self.set_status(state="idle", message=str(fault))
            raise
        finally:
            self.view_worker.release()
            self.env.cancel = None
            self._busy.release()

    # ------------------------------------------------------------ the live view
    def _reset_paths(self) -> list[Marker]:
        self._paths = []  # (the view worker's thread alone touches the paths)
        return [clear()]

    def _add_paths(self, key: int, **paths: object) -> list[Marker]:
        self._paths += path_markers(key, **paths)  # type: ignore[arg-type]
        return [clear(), *self._paths]  # (latched: all of them)

    def _observe(self, kind: str, item: object, seconds: float) -> None:
        """The loop's observer: hand each step to the view; note the latency each pick adds.

        On the loop's thread only the hand-over: the view worker builds the
        markers and the planned trajectory's points (and the link's thread their
        messages) once the pick's first goal is under way, not while the loop
        plans or dispatches (:meth:`ViewWorker.hold` from a detection on).
        """
        t0 = time.perf_counter()
        lat, view = self.env.latency, self.view_worker
        if kind == "detection" and isinstance(item, DetectionResult):
            view.submit("markers", lambda det=item: detection_markers(det))
            self._pending = {"publish": 0.0}
            self.set_status(state="planning")
            view.hold()  # the planning comes next
        elif kind == "plan" and isinstance(item, JointTrajectory):
            self._pick += 1
            self._pending["goal"] = len(lat.dispatch)  # this pick's first goal comes next
            key, start, names = self._pick, self.env.time, self.env.joint_names
            view.submit("paths", lambda: self._add_paths(key, planned=item.ee_path))
            # (the first goal starts about now)
            view.submit("plan", lambda: TrajectoryGoal(names, *item.points(), start))
            self.set_status(state="executing")
        elif kind == "pick" and isinstance(item, PickLog):
            view.release()  # (a pick whose goal never got under way)
            key = self._pick
            view.submit("paths", lambda: self._add_paths(key, executed=item.execution.tcp))
            first = int(self._pending.get("goal", len(lat.dispatch)))
            # on top of CT (which holds the look's perception): the live view on the loop's
            # thread, and the first goal's points from where the arm is and way to the
            # controller (sent → accepted)
            added = self._pending.get("publish", 0.0)
            if first < len(lat.dispatch):
                added += lat.dispatch[first] + lat.part_goal[first]
            outcomes = {**self.status.outcomes, item.object: item.outcome}
            self.set_status(
                state="looking",
                outcomes=outcomes,
                latency_ms=[*self.status.latency_ms, round(1e3 * added, 3)],
            )
            return
        took = time.perf_counter() - t0
        self._pending["publish"] = self._pending.get("publish", 0.0) + took
        if kind in self.view:
            self.view[kind].append(took)
