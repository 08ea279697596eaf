"""``gdil ros sim``: gdil's MuJoCo scene behind the topics of a franka_ros Panda.

Serves, from a :class:`gdil.live.simrobot.SimRobot` (the same scene and
executor as ``gdil bench``):

- ``/position_joint_trajectory_controller/follow_joint_trajectory``
  (``control_msgs/FollowJointTrajectory``): a goal that breaks the arm's limits
  is rejected with libfranka's error name (INVALID_GOAL), one that the
  simulation cannot finish is aborted;
- ``/franka_gripper/move``, ``/franka_gripper/grasp`` (``franka_gripper``);
- ``/joint_states`` (arm and fingers), ``/tf`` (every link), ``/tf_static``
  (the wrist camera's mount), ``/clock`` (simulated time; ``/use_sim_time``
  is set so that RViz and the ROS tools follow it);
- the wrist camera: ``/camera/depth/image_rect_raw`` (32FC1 m, or 16UC1 mm
  like a RealSense) and ``/camera/depth/camera_info``;
- ``/robot_description`` (the URDF, meshes as ``file://`` paths) and
  ``/gdil_sim/scene`` (``visualization_msgs/MarkerArray``: the table and the basket);
- ``/gdil_sim/held_contact`` (``std_msgs/Bool``: the held object touches
  something, as a hand's force threshold would tell) and, for evaluations
  only, ``/gdil_sim/objects`` (``std_msgs/String``: JSON of where every
  object truly is).

``--speed`` (and the ROS parameter ``~speed``, read while it runs) sets how
many simulated seconds pass per wall second (0: as fast as it goes).
``~limit_scale`` (ROS parameter, default 1) scales the velocity, acceleration
and jerk limits goals are checked against; ``~inject`` (a list of
``"camera"``, ``"tf"``, ``"joint_states"``, ``"abort"``) stops that stream or
aborts every goal half-way: fault injection for tests.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from collections import deque
from typing import Any

import actionlib
import rosgraph
import rospy
from control_msgs.msg import (
    FollowJointTrajectoryAction,
    FollowJointTrajectoryFeedback,
    FollowJointTrajectoryResult,
)
from franka_gripper.msg import (
    GraspAction,
    GraspResult,
    HomingAction,
    HomingResult,
    MoveAction,
    MoveResult,
    StopAction,
    StopResult,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Bool, Header, String
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from ...experiments.trial import trial_scene
from ...robot.assets import example_robot_data_dir, panda_urdf_path
from ...robot.franka import panda
from ..simrobot import SimRobot
from . import convert

__all__ = ["Ros1Sim", "main", "robot_description"]

INJECTABLE = ("camera", "tf", "joint_states", "abort")


def robot_description() -> str:
    """The Panda's URDF with its meshes as ``file://`` URIs (RViz needs no ROS package)."""
    root = example_robot_data_dir()
    return (
        panda_urdf_path()
        .read_text()
        .replace("package://example-robot-data/robots/", f"file://{root}/")
    )


class Ros1Sim:
    """The ROS 1 server of a :class:`SimRobot` (see the module docstring).

    Args:
        robot: the simulated robot.
        speed: multiple of real time (0 = as fast as possible).
        camera_rate: depth frames per simulated second.
        max_render_rate: and at most this many per wall second (rendering costs CPU).
        encoding: ``"32FC1"`` or ``"16UC1"``.
        state_rate: joint states, tf and clock per simulated second.
    """

    def __init__(
        self,
        robot: SimRobot,
        *,
        speed: float = 1.0,
        camera_rate: float = 5.0,
        max_render_rate: float = 10.0,
        encoding: str = "32FC1",
        state_rate: float = 100.0,
    ) -> None:
        self.robot = robot
        self.speed = float(speed)
        self.camera_period = 1.0 / camera_rate
        self.render_period = 1.0 / max_render_rate
        self.state_period = 1.0 / state_rate
        self.encoding = encoding
        self.base_limits = robot.limits
        #: (kind, goal handle, what the check found for a goal to start) for the loop
        self.requests: deque[tuple[str, Any, Any]] = deque()
        #: per trajectory goal, wall s: its conversion, the limit check and the acceptance
        self.timing: dict[str, list[float]] = {"convert": [], "check": [], "accept": []}
        #: (robot clock, arm q) after the loop's last step: what a goal is checked from
        self.state = (robot.time, robot.ex.arm_q().copy())
        self._cancels: set[str] = set()  # goals cancelled before they started
        self._lock = threading.Lock()
        self.active = None  # the ServerGoalHandle being tracked
        self.inject: set[str] = set()
        self.limit_scale = 1.0
        self._anchor: tuple[float, float] | None = None  # (wall, simulated) time of the pacing
        #: what became of the trajectory goals (the evaluation reads it on /gdil_sim/objects)
        self.goals = {"accepted": 0, "rejected": 0, "succeeded": 0, "aborted": 0, "cancelled": 0}
        self.rejections: list[str] = []
        self.stop = threading.Event()
        self.clock = rospy.Publisher("/clock", Clock, queue_size=10)
        self.joints = rospy.Publisher("/joint_states", JointState, queue_size=50)
        self.tf = rospy.Publisher("/tf", TFMessage, queue_size=50)
        self.tf_static = rospy.Publisher("/tf_static", TFMessage, queue_size=1, latch=True)
        self.depth = rospy.Publisher("/camera/depth/image_rect_raw", Image, queue_size=2)
        self.info = rospy.Publisher("/camera/depth/camera_info", CameraInfo, queue_size=2)
        self.contact = rospy.Publisher("/gdil_sim/held_contact", Bool, queue_size=20)
        self.objects = rospy.Publisher("/gdil_sim/objects", String, queue_size=2, latch=True)
        self.scene = rospy.Publisher("/gdil_sim/scene", MarkerArray, queue_size=1, latch=True)
        self.scene.publish(convert.marker_array(robot.furniture(), 0.0))
        rospy.set_param("/robot_description", robot_description())
        ns = "/position_joint_trajectory_controller/follow_joint_trajectory"
        self.servers = [
            actionlib.ActionServer(
                ns, FollowJointTrajectoryAction, self._on_goal, self._on_cancel, False
            ),
            actionlib.ActionServer(
                "/franka_gripper/move", MoveAction, self._gripper("move"), auto_start=False
            ),
            actionlib.ActionServer(
                "/franka_gripper/grasp", GraspAction, self._gripper("grasp"), auto_start=False
            ),
            actionlib.ActionServer(
                "/franka_gripper/homing", HomingAction, self._gripper("homing"), auto_start=False
            ),
            actionlib.ActionServer(
                "/franka_gripper/stop", StopAction, self._gripper("stop"), auto_start=False
            ),
        ]
        for s in self.servers:
            s.start()
        parent, child, T = robot.camera_mount()
        self.tf_static.publish(TFMessage([convert.transform_msg(0.0, parent, child, T)]))

    # ---------------------------------------------------- callbacks (rospy threads)
    def _on_goal(self, gh) -> None:
        """A trajectory goal: converted, checked and accepted or rejected here, at once.

        As a robot's controller does: its check needs the arm's state, not the
        simulation's loop, so the goal never waits for a step or a render
        (the loop starts tracking it on its next step). The state is the
        loop's last (:attr:`state`, one step old at most: the arm is at rest
        between the goals of a pick).
        """
        R = FollowJointTrajectoryResult
        t0 = time.monotonic()
        t_robot, q_now = self.state
        try:
            goal = convert.goal_of(gh.get_goal(), t_robot)
        except (ValueError, AttributeError) as exc:
            why = f"invalid_goal: {exc}"
            gh.set_rejected(R(error_code=R.INVALID_GOAL, error_string=why), why)
            self._count("rejected", why)
            return
        t1 = time.monotonic()
        why, checked = self.robot.examine(goal, q_now)
        t2 = time.monotonic()
        self.timing["convert"].append(t1 - t0)
        self.timing["check"].append(t2 - t1)
        if why is not None or checked is None:
            why = why or "invalid_goal"
            code = R.INVALID_JOINTS if why.startswith("invalid_joints") else R.INVALID_GOAL
            gh.set_rejected(R(error_code=code, error_string=why), why)
            self._count("rejected", why)
            return
        gh.set_accepted()
        self.timing["accept"].append(time.monotonic() - t2)
        self._count("accepted")
        self.requests.append(("start", gh, checked))

    def _on_cancel(self, gh) -> None:
        self.requests.append(("cancel", gh, None))

    def _gripper(self, kind: str):
        def on_goal(gh) -> None:
            self.requests.append((kind, gh, None))

        return on_goal

    # ---------------------------------------------------- the loop (main thread)
    def _handle(self, kind: str, gh, checked: Any) -> None:
        r = self.robot
        if kind == "start":  # an accepted goal (_on_goal): track it from now
            R = FollowJointTrajectoryResult
            gid = gh.get_goal_id().id
            if gid in self._cancels:
                self._cancels.discard(gid)
                gh.set_canceled(R(), "cancelled")
                self._count("cancelled")
                return
            if self.active is not None:  # a new goal preempts the active one
                self.active.set_canceled(R(error_string="preempted by a new goal"), "preempted")
                self._count("cancelled")
            r.accept(checked.goal, checked)
            self.active = gh
        elif kind == "cancel":
            if self.active is not None and gh.get_goal_id().id == self.active.get_goal_id().id:
                r.cancel()
                self.active.set_canceled(FollowJointTrajectoryResult(), "cancelled")
                self._count("cancelled")
                self.active = None
            else:  # accepted and not started yet (or over: then it is never looked up)
                self._cancels.add(gh.get_goal_id().id)
        else:
            gh.set_accepted()
            g = gh.get_goal()
            if kind == "move":
                ok, _, msg = r.gripper_move(g.width)
                gh.set_succeeded(MoveResult(success=ok, error=msg))
            elif kind == "grasp":
                ok, _, msg = r.gripper_grasp(g.width, g.epsilon.inner, g.epsilon.outer)
                gh.set_succeeded(GraspResult(success=ok, error=msg))
            elif kind == "homing":
                ok, _, msg = r.gripper_move(0.08)
                gh.set_succeeded(HomingResult(success=ok, error=msg))
            else:
                gh.set_succeeded(StopResult(success=True, error=""))

    def _count(self, what: str, why: str = "") -> None:
        with self._lock:  # (the goal callbacks count too)
            self.goals[what] += 1
            if why:
                self.rejections.append(why)

    def _params(self) -> None:
        inject = rospy.get_param("~inject", [])
        self.inject = {str(x) for x in (inject if isinstance(inject, list) else [inject])}
        self.robot.abort_fraction = 0.5 if "abort" in self.inject else None
        speed = float(rospy.get_param("~speed", self.speed))
        if speed != self.speed and speed >= 0:
            self.speed, self._anchor = speed, None  # re-anchor the pacing
        scale = float(rospy.get_param("~limit_scale", 1.0))
        if scale != self.limit_scale and scale > 0:
            self.limit_scale = scale
            self.robot.limits = self.base_limits.scaled(scale) if scale != 1.0 else self.base_limits

    def _publish_state(self, t: float) -> None:
        stamp = convert.stamp(t)
        self.clock.publish(Clock(clock=stamp))
        if "joint_states" not in self.inject:
            names, q, qd = self.robot.joint_state()
            self.joints.publish(convert.joint_state_msg(t, names, q, qd))
        if "tf" not in self.inject:
            tfs = [convert.transform_msg(t, p, c, T) for p, c, T in self.robot.link_transforms()]
            self.tf.publish(TFMessage(tfs))
        self.contact.publish(Bool(data=self.robot.held_contact()))

    def _feedback(self, t: float) -> None:
        """FollowJointTrajectory feedback: the desired point (its time from the start) and
        the actual one, stamped now, so a client knows when tracking began."""
        fb = self.robot.feedback()
        if fb is None:
            return
        _, t_ref, q_ref, q = fb
        names = list(self.robot.joint_names)
        self.active.publish_feedback(
            FollowJointTrajectoryFeedback(
                header=Header(stamp=convert.stamp(t)),
                joint_names=names,
                desired=JointTrajectoryPoint(
                    positions=list(q_ref), time_from_start=rospy.Duration.from_sec(t_ref)
                ),
                actual=JointTrajectoryPoint(
                    positions=list(q), time_from_start=rospy.Duration.from_sec(t_ref)
                ),
                error=JointTrajectoryPoint(
                    positions=list(q - q_ref), time_from_start=rospy.Duration.from_sec(t_ref)
                ),
            )
        )

    def _publish_camera(self, t: float) -> None:
        frame = self.robot.camera_mount()[1]
        depth = self.robot.render_depth()
        self.info.publish(convert.camera_info_msg(t, frame, self.robot.camera_intrinsics))
        self.depth.publish(convert.depth_msg(t, frame, depth, self.encoding))

    def run(self) -> None:
        r = self.robot
        self._anchor = None
        next_state = next_camera = next_feedback = r.time
        last_render = next_params = next_truth = 0.0
        while not self.stop.is_set() and not rospy.is_shutdown():
            wall = time.monotonic()
            if wall >= next_params:
                self._params()
                next_params = wall + 0.25
            while self.requests:
                self._handle(*self.requests.popleft())
            ended = r.step()
            self.state = (r.time, r.ex.arm_q().copy())
            if ended is not None and self.active is not None:
                state, msg = ended
                R = FollowJointTrajectoryResult
                self._count(state)
                if state == "succeeded":
                    self.active.set_succeeded(R(error_code=R.SUCCESSFUL))
                else:
                    code = (
                        R.GOAL_TOLERANCE_VIOLATED
                        if "GOAL_TOL" in msg
                        else R.PATH_TOLERANCE_VIOLATED
                    )
                    self.active.set_aborted(R(error_code=code, error_string=msg), msg)
                self.active = None
            t = r.time
            if t >= next_state:
                self._publish_state(t)
                next_state = t + self.state_period
            if self.active is not None and t >= next_feedback:
                self._feedback(t)
                next_feedback = t + 0.1
            if (
                t >= next_camera
                and wall - last_render >= self.render_period
                and "camera" not in self.inject
                and self.depth.get_num_connections() > 0
            ):
                self._publish_camera(t)
                next_camera, last_render = t + self.camera_period, wall
            if wall >= next_truth:
                self.objects.publish(String(data=json.dumps(self.truth())))
                next_truth = wall + 0.5
            if self.speed > 0:  # keep simulated time at speed x wall time
                if self._anchor is None:
                    self._anchor = (time.monotonic(), t)
                ahead = (t - self._anchor[1]) / self.speed - (time.monotonic() - self._anchor[0])
                if ahead > 0:
                    time.sleep(min(ahead, 0.05))

    def truth(self) -> dict[str, Any]:
        """Where every object is and what became of the goals (evaluation only)."""
        return {
            "time": self.robot.time,
            "objects": self.robot.objects(),
            "goals": dict(self.goals),
            "rejections": self.rejections[-5:],
            "accept_ms": {k: [round(1e3 * x, 3) for x in v] for k, v in self.timing.items()},
        }

    def close(self) -> None:
        if self.active is not None:
            self.active.set_aborted(
                FollowJointTrajectoryResult(error_string="the simulator stopped")
            )
            self.active = None
        self.robot.close()


def main(
    argv: list[str] | None = None,
    *,
    seed: int = 0,
    n_objects: int | tuple[int, int] = (3, 5),
    speed: float = 1.0,
    camera_rate: float = 5.0,
    encoding: str = "32FC1",
    limits: str = "franka",
) -> int:
    """Run the simulator (``gdil ros sim``) until SIGINT/SIGTERM; returns the exit status."""
    master = rosgraph.Master("/gdil_sim")
    try:  # before any node starts: they then follow /clock (RViz, rostopic)
        master.setParam("/use_sim_time", True)
    except Exception as exc:  # noqa: BLE001 - rosgraph raises socket errors of many kinds
        print(
            f"gdil ros sim: error: no ROS master at {rosgraph.get_master_uri()} ({exc}); "
            "start roscore",
            file=sys.stderr,
        )
        return 2
    rospy.init_node("gdil_sim", argv=sys.argv if argv is None else argv, disable_signals=True)
    sys.setswitchinterval(0.001)  # rospy's callback threads answer within ~1 ms, not 5
    scene = trial_scene(seed, n_objects)
    robot = SimRobot(scene, robot=panda(limits=limits))
    sim = Ros1Sim(robot, speed=speed, camera_rate=camera_rate, encoding=encoding)

    def on_signal(signum: int, _frame: Any) -> None:
        sim.stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    names = ", ".join(f"{o.name} ({o.kind})" for o in scene.objects)
    print(
        f"gdil ros sim: seed {seed}, {len(scene.objects)} objects: {names}",
        file=sys.stderr,
        flush=True,
    )
    try:
        sim.run()
        print(json.dumps(sim.truth()), flush=True)  # the final truth, for evaluations
    finally:
        sim.close()
        rospy.signal_shutdown("done")
    return 0
