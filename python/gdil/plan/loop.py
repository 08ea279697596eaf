"""The main job: GD-IL multi-object pick-and-place in MuJoCo (spec §5–§7, issue 6).

One trial: look at the table from the look-out pose, detect and rank every
object (manipulability–GMM, descending D_max), then for the best-ranked object
plan the task with TS-RIL (DMP segments generalised to the detected grasp and
a basket drop point, A-PSO poses), execute it with the arm's position servos,
close the gripper at the end of the grasp descent, open it over the basket,
retreat, and look again (objects may have moved), until nothing graspable is
left. Every object ends with an outcome (in the basket, or a failure reason).

Metrics (spec §6): CT = wall-clock planning time (detection + TS-RIL + pose
optimisation); ET = simulated execution time; mean D (Eq. 26) over the
executed waypoints; RMSE (Eq. 55) of the executed TCP positions against the
planned waypoints; SR per object and per task.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import InvalidInputError
from ..experiments.metrics import ObjectOutcome, TrialResult
from ..grasp import GraspDetector
from ..robot.model import Robot
from .trajectory import JointTrajectory
from .tsril import TSRIL

__all__ = ["GDIL", "GDILConfig", "PickLog", "TrialLog"]


@dataclass
class GDILConfig:
    """Settings of the execution loop (the planners have their own configs).

    Attributes:
        n_demos: synthetic demonstrations per segment (spec §4.1: six).
        demo_seed: seed of the synthetic demonstrations (deterministic).
        demo_start: where the nominal demonstrated task starts: ``"look"``
            (the TCP of the look-out pose, where every approach of the loop
            starts; the demonstrations are then made on the first run) or
            ``"home"`` (the robot's home TCP, made at construction).
        nominal_grasp, nominal_place: positions (base frame) of the nominal
            task the demonstrations show; TS-RIL generalises from it. Every
            horizontal segment moves clearly along x, y and z so that the
            DMP's spatial scaling (Eq. 34) is well conditioned on every axis.
        relook: look again after every pick (objects may have moved).
        look_duration: joint-space move to the look-out pose (s).
        match_radius: a detected cluster is attributed to the nearest object
            within this planar distance (m), for bookkeeping only.
        place_clearance: height of the held object's bottom above the basket
            floor at release (m; the wall height, so that a held object is
            not pushed into the objects already in the basket).
        guarded_place: stop the place descent and release as soon as the held
            object touches something (the basket floor or the pile), like a
            guarded move on a contact sensor; its unexecuted waypoints are
            left out of the RMSE.
        pile_margin: the release height is also at least the tallest
            object placed so far (its height from the point cloud) plus
            this margin (m), so that objects are not pressed onto the pile.
        max_attempts: picks tried per object before it is given up.
        release_settle: time after opening for the object to come to rest (s).
        observation_noise: optional depth noise model (``gdil.camera.DepthNoise``).
    """

    n_demos: int = 6
    demo_seed: int = 0
    demo_start: Literal["look", "home"] = "look"
    nominal_grasp: tuple[float, float, float] = (0.62, 0.12, 0.02)
    nominal_place: tuple[float, float, float] = (0.45, -0.46, 0.06)
    relook: bool = True
    look_duration: float = 2.0
    match_radius: float = 0.06
    place_clearance: float = 0.08
    pile_margin: float = 0.02
    guarded_place: bool = True
    max_attempts: int = 2
    release_settle: float = 0.8
    observation_noise: Any = None


@dataclass
class PickLog:
    """Everything recorded for one pick (for plots and the metrics)."""

    object: str
    trajectory: JointTrajectory
    executed_q: np.ndarray  # (n_wp, 7) measured at the waypoint times
    executed_tcp: np.ndarray  # (n_wp, 3)
    executed_d: np.ndarray  # (n_wp,) D at the executed configurations
    dense_t: np.ndarray  # (m,) every control step
    dense_q: np.ndarray  # (m, 7)
    dense_qd: np.ndarray  # (m, 7)
    dense_tcp: np.ndarray  # (m, 3)
    outcome: str
    plan_s: float


@dataclass
class TrialLog:
    """A whole trial: detections and picks."""

    detections: list[Any] = field(default_factory=list)
    picks: list[PickLog] = field(default_factory=list)


def _concat_logs(logs: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, qd, tcp) of several track logs, end to end."""
    logs = [lg for lg in logs if lg is not None and len(lg.t)]
    if not logs:
        return np.zeros(0), np.zeros((0, 7)), np.zeros((0, 7)), np.zeros((0, 3))
    return tuple(
        np.concatenate([getattr(lg, f) for lg in logs]) for f in ("t", "q", "qd", "tcp_pos")
    )


def _sample_at(t: np.ndarray, x: np.ndarray, when: np.ndarray) -> np.ndarray:
    """Rows of ``x`` at the first logged time ≥ each of ``when``."""
    idx = np.clip(np.searchsorted(t, when - 1e-9), 0, len(t) - 1)
    return x[idx]


class GDIL:
    """The integrated GD-IL loop on a MuJoCo scene.

    Args:
        robot: the arm model (:func:`gdil.robots.panda`).
        detector: the manipulability–GMM grasp detector.
        tsril: a TS-RIL planner; if it is not fitted yet, it is fitted on
            the package's synthetic demonstrations of the nominal task (see
            ``GDILConfig.demo_start``) at construction or on the first run.
        config: :class:`GDILConfig`.
    """

    def __init__(
        self,
        robot: Robot,
        detector: GraspDetector,
        tsril: TSRIL,
        config: GDILConfig | None = None,
    ) -> None:
        self.robot = robot
        self.detector = detector
        self.tsril = tsril
        self.config = config or GDILConfig()
        if self.config.demo_start not in ("look", "home"):
            raise InvalidInputError(
                f"demo_start: must be 'look' or 'home', got {self.config.demo_start!r}"
            )
        if getattr(tsril, "dmps_", None) is None and self.config.demo_start == "home":
            tsril.fit(self.demonstrations())

    def _ensure_fitted(self, look_q: np.ndarray) -> None:
        """Fit TS-RIL on the nominal task from the look-out TCP (``demo_start="look"``)."""
        if getattr(self.tsril, "dmps_", None) is None:
            start = np.asarray(self.robot.fk(look_q))[:3, 3]
            self.tsril.fit(self.demonstrations(start))

    def demonstrations(self, start: object = None) -> dict[str, list]:
        """The package's synthetic demonstration set of every segment (deterministic).

        The nominal task starts at the TCP of ``start`` (default: the robot's
        home configuration), grasps at ``config.nominal_grasp`` and places at
        ``config.nominal_place``; the DMPs generalise from it to every detected
        grasp and drop point.
        """
        from ..learn import demos

        cfg, tc = self.config, self.tsril.config
        if start is None:
            start = np.asarray(self.robot.fk(self.robot.q_home))[:3, 3]
        return demos.pick_and_place_demos(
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

    # ------------------------------------------------------------------ helpers
    def _match(self, scene, ex, points: np.ndarray, remaining: list[str]) -> str | None:
        if not len(points) or not remaining:
            return None
        c = np.nanmean(points[:, :2], axis=0)
        best, dist = None, np.inf
        for name in remaining:
            d = float(np.linalg.norm(ex.object_pose(name)[:2, 3] - c))
            if d < dist:
                best, dist = name, d
        return best if dist <= self.config.match_radius else None

    def _detect(self, scene, ex, remaining: list[str]):
        obs = ex.observe(noise=self.config.observation_noise)
        t0 = time.perf_counter()
        det = self.detector.detect(obs.objects, ex.arm_q(), table_z=obs.table_height)
        ct = time.perf_counter() - t0
        names = [self._match(scene, ex, o.points, remaining) for o in det.objects]
        return det, names, ct

    def _place_point(self, scene, k: int, grasp, pile: float) -> np.ndarray:
        """Release point of the k-th placed object; ``pile`` = tallest object placed so far."""
        b, cfg = scene.basket, self.config
        xy = b.drop_points(k + 1)[k]
        above_table = max(0.0, float(grasp.z) - scene.table.height)
        clearance = max(cfg.place_clearance, pile + cfg.pile_margin if pile > 0 else 0.0)
        return np.array([xy[0], xy[1], b.floor_z + above_table + clearance])

    def _execute(self, ex, traj: JointTrajectory, held: str | None = None):
        """Track ``traj``, firing its gripper events.

        With ``config.guarded_place``, the place segment stops as soon as the
        held object ``held`` touches anything (the gripper then opens there);
        its remaining waypoints count as not executed.

        Returns the per-step logs, the simulated time at which each waypoint
        was due (gripper actions take time between slices; NaN = never
        executed), and a failure reason.
        """
        logs, start = [], 0
        due = np.full(len(traj.times), np.nan)
        events = sorted(traj.gripper_events, key=lambda e: e.index)
        place = traj.segments.get("place")
        resume = None  # after a guarded stop, the next slice starts where the arm is
        for ev in [*events, None]:
            stop = len(traj.times) - 1 if ev is None else ev.index
            if stop > start:
                sl = slice(start, stop + 1)
                t_sl = traj.times[sl] - traj.times[start]
                guard = None
                if (
                    self.config.guarded_place
                    and held is not None
                    and place is not None
                    and start < place.start <= stop
                ):
                    guard = (held, float(traj.times[place.start] - traj.times[start]))
                q_sl, qd_sl = traj.q[sl].copy(), traj.qd[sl].copy()
                if resume is not None:
                    q_sl[0], qd_sl[0], resume = resume, 0.0, None
                t0 = ex.time
                lg = ex.track(t_sl, q_sl, qd_sl, place_guard=guard)
                logs.append(lg)
                due[sl] = t0 + t_sl
                if lg.touched:
                    due[sl][t_sl > lg.t[-1] - t0 + 1e-9] = np.nan
                    resume = ex.arm_q()
                elif not lg.completed:
                    return logs, due, ("physics unstable" if lg.unstable else "collision")
            if ev is not None:
                if ev.action == "close":
                    ex.close_gripper(ev.width)
                    ex.settle(0.2)
                else:
                    ex.open_gripper()
                    ex.settle(0.2)
            start = stop
        return logs, due, None

    # ---------------------------------------------------------------------- run
    def run(
        self, scene, *, seed: int = 0, record: bool = False, video: str | Path | None = None
    ) -> tuple[TrialResult, TrialLog]:
        """Run the whole task on ``scene``; returns the metrics and (if ``record``) the log.

        ``video``: write an MP4 of the trial from the scene's ``view`` camera there.
        """
        from ..sim.execution import Executor

        cfg = self.config
        ex = Executor(scene)
        recorder = None
        if video is not None:
            from ..sim.video import Recorder

            recorder = Recorder(scene.model, scene.view_camera)
            ex.frame_hook = recorder
        log = TrialLog()
        names = list(scene.object_names)
        outcomes: dict[str, ObjectOutcome] = {}
        kinds = {o.name: o.kind for o in scene.objects}
        attempts = {n: 0 for n in names}
        ct_total, et0 = 0.0, ex.time
        all_exec, all_plan, all_d = [], [], []
        from ..sim.look import look_pose

        look_q = look_pose(scene, q0=ex.arm_q())  # solved once: every look uses the same view
        self._ensure_fitted(look_q)
        try:
            ex.look(duration=cfg.look_duration, q=look_q)
            placed, pile = 0, 0.0
            while True:
                remaining = [n for n in names if n not in outcomes]
                if not remaining:
                    break
                det, owners, ct_det = self._detect(scene, ex, remaining)
                ct_total += ct_det
                if record:
                    log.detections.append(det)
                pick = next(
                    (
                        (det.objects[i], owners[i])
                        for i in det.order
                        if owners[i] is not None and attempts[owners[i]] < cfg.max_attempts
                    ),
                    None,
                )
                if pick is None:
                    for i, o in enumerate(det.objects):
                        n = owners[i]
                        if n in remaining and not o.graspable:
                            outcomes[n] = ObjectOutcome(n, kinds[n], False, "ungraspable")
                    for n in remaining:
                        if n not in outcomes:
                            reason = "not detected" if attempts[n] == 0 else "slipped"
                            outcomes[n] = ObjectOutcome(n, kinds[n], False, reason)
                    break
                obj, name = pick
                attempts[name] += 1
                grasp = obj.grasp
                ct_obj = ct_det / max(1, len(det.objects))
                t0 = time.perf_counter()
                try:
                    place_at = self._place_point(scene, placed, grasp, pile)
                    traj = self.tsril.plan(ex.tcp_pose(), grasp, place_at, ex.arm_q())
                except Exception as exc:  # noqa: BLE001 - a planning failure is an outcome
                    outcomes[name] = ObjectOutcome(
                        name, kinds[name], False, "planning failed", grasp.d, ct_obj
                    )
                    outcomes[name].reason += f" ({type(exc).__name__})"
                    continue
                plan_s = time.perf_counter() - t0
                ct_total += plan_s
                ct_obj += plan_s
                ex.open_gripper(grasp.approach_opening)  # pre-shape (GraspConfig)
                logs, due, failure = self._execute(ex, traj, name)
                dense_t, dense_q, dense_qd, dense_tcp = _concat_logs(logs)
                reached = np.isfinite(due)  # waypoints executed before any early stop
                if len(dense_t) and reached.any():
                    q_wp = _sample_at(dense_t, dense_q, due[reached])
                    tcp_wp = _sample_at(dense_t, dense_tcp, due[reached])
                    d_wp = np.asarray(
                        self.robot.manipulability(q_wp, traj.directions[reached]), dtype=float
                    )
                    all_exec.append(tcp_wp)
                    all_plan.append(traj.ee_path[reached])
                    all_d.append(d_wp)
                else:
                    q_wp = tcp_wp = d_wp = np.zeros((0,))
                ex.settle(cfg.release_settle)
                where = ex.object_location(name)
                if where == "basket":
                    outcome = ObjectOutcome(name, kinds[name], True, "", grasp.d, ct_obj)
                    placed += 1
                    if len(obj.points):  # its height, seen before the pick
                        top = float(np.nanmax(obj.points[:, 2])) - scene.table.height
                        pile = max(pile, top)
                elif failure is not None:
                    outcome = ObjectOutcome(name, kinds[name], False, failure, grasp.d, ct_obj)
                elif where == "outside":
                    outcome = ObjectOutcome(
                        name, kinds[name], False, "dropped outside", grasp.d, ct_obj
                    )
                else:  # still on the table (or stuck in the fingers): it slipped
                    outcome = ObjectOutcome(name, kinds[name], False, "slipped", grasp.d, ct_obj)
                if outcome.success or attempts[name] >= cfg.max_attempts or where == "outside":
                    outcomes[name] = outcome
                if record:
                    log.picks.append(
                        PickLog(
                            name,
                            traj,
                            q_wp,
                            tcp_wp,
                            d_wp,
                            dense_t,
                            dense_q,
                            dense_qd,
                            dense_tcp,
                            outcome.reason or "basket",
                            plan_s,
                        )
                    )
                if failure == "physics unstable":
                    for n in names:
                        outcomes.setdefault(n, ObjectOutcome(n, kinds[n], False, failure))
                    break
                if where == "gripper":
                    ex.open_gripper()
                if cfg.relook:
                    ex.look(duration=cfg.look_duration, q=look_q)
        finally:
            ex.close()
            if recorder is not None:
                recorder.write(video)
        exec_p = np.concatenate(all_exec) if all_exec else np.zeros((0, 3))
        plan_p = np.concatenate(all_plan) if all_plan else np.zeros((0, 3))
        d = np.concatenate(all_d) if all_d else np.zeros(0)
        rmse = float(np.sqrt(np.mean(np.sum((exec_p - plan_p) ** 2, 1)))) if len(exec_p) else 0.0
        result = TrialResult(
            seed=seed,
            variant="",
            n_objects=len(names),
            objects=[outcomes[n] for n in names],
            ct_s=ct_total,
            et_s=ex.time - et0,
            manipulability=float(np.mean(d)) if len(d) else 0.0,
            rmse_m=rmse,
        )
        return result, log
