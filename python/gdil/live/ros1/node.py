"""``gdil ros node``: the GD-IL loop live on a ROS 1 robot (franka_ros's conventions).

Subscribes to the depth image and its CameraInfo, ``/joint_states`` and tf;
sends each part of a planned pick as a ``control_msgs/FollowJointTrajectory``
goal to ``~trajectory_action`` (franka_ros:
``/position_joint_trajectory_controller/follow_joint_trajectory``) and drives
the Franka Hand through ``franka_gripper``'s ``move`` and ``grasp`` actions.
Serves ``~pick_all``, ``~detect`` and ``~cancel`` (``std_srvs/Trigger``);
publishes ``~markers`` and ``~paths`` (``visualization_msgs/MarkerArray``: the
latest detection; the task's planned and executed TCP paths), ``~cloud``
(``sensor_msgs/PointCloud2``), ``~planned_trajectory``
(``trajectory_msgs/JointTrajectory``) and ``~status`` (``std_msgs/String``,
JSON of :class:`gdil.live.task.Status`). Every setting is a private ROS
parameter (:data:`PARAMETERS`; on the command line ``_name:=value``).

The robot's clock is the stamp of its latest joint state: the node keeps
time with the robot (simulated time behind ``gdil ros sim``, wall time on a
robot) whatever ``/use_sim_time`` says, and its timeouts run on wall time.
Ctrl-C (SIGINT or SIGTERM) cancels the active goal and ends the task
(outcome ``"cancelled"``); a second one exits at once.
"""

from __future__ import annotations

import json
import queue
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import fields
from typing import Any

import actionlib
import numpy as np
import rospy
import tf2_ros
from actionlib_msgs.msg import GoalStatus as RosGoalStatus
from control_msgs.msg import FollowJointTrajectoryAction
from franka_gripper.msg import GraspAction, GraspEpsilon, GraspGoal, MoveAction, MoveGoal
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger, TriggerResponse
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from ...errors import GdilError, InvalidInputError
from ...experiments.factory import build_gdil
from ...experiments.metrics import trial_result
from ..environment import LiveConfig, LiveEnvironment, kind_places, places_from
from ..link import Cloud, DepthSample, GoalStatus, JointSample, TrajectoryGoal
from ..task import BusyError, LiveTask, Status, summary
from . import convert

__all__ = ["PARAMETERS", "Ros1Link", "main"]

#: The node's private parameters besides :class:`gdil.live.environment.LiveConfig`'s fields.
PARAMETERS = {
    "variant": "gdil",
    "settings": {},
    "depth_topic": "/camera/depth/image_rect_raw",
    "camera_info_topic": "/camera/depth/camera_info",
    "depth_scale": 0.001,
    "joint_states_topic": "/joint_states",
    "trajectory_action": "/position_joint_trajectory_controller/follow_joint_trajectory",
    "gripper_ns": "/franka_gripper",
    "contact_topic": "/gdil_sim/held_contact",
    "wait": 20.0,
}

_STATES = {
    RosGoalStatus.PENDING: "pending",
    RosGoalStatus.ACTIVE: "active",
    RosGoalStatus.PREEMPTING: "cancelling",
    RosGoalStatus.RECALLING: "cancelling",
    RosGoalStatus.SUCCEEDED: "succeeded",
    RosGoalStatus.ABORTED: "aborted",
    RosGoalStatus.REJECTED: "rejected",
    RosGoalStatus.PREEMPTED: "cancelled",
    RosGoalStatus.RECALLED: "cancelled",
    RosGoalStatus.LOST: "lost",
}


def server_up(client: actionlib.SimpleActionClient) -> bool:
    """The action server answers (actionlib's own test, without waiting).

    ``wait_for_server(timeout)`` measures its timeout on ROS time: on simulated time
    with a clock that stopped (a simulator that died) it never returns.
    """
    ac = getattr(client, "action_client", None)
    try:
        status = ac.last_status_msg
        if not status:
            return False
        server = status._connection_header["callerid"]
        return bool(
            ac.pub_goal.impl.has_connection(server)
            and ac.pub_cancel.impl.has_connection(server)
            and any(c.callerid_pub == server for c in ac.result_sub.impl.connections)
            and any(c.callerid_pub == server for c in ac.feedback_sub.impl.connections)
        )
    except (AttributeError, KeyError):  # another actionlib: its own test (wall-clock ROS only)
        return bool(client.wait_for_server(rospy.Duration(0.001)))


class _Goal:
    """A goal of a SimpleActionClient (one at a time per client) as a GoalHandle."""

    def __init__(self, client: actionlib.SimpleActionClient, goal: Any, server: str) -> None:
        self.client, self.server = client, server
        self.accepted_at: float | None = None
        #: when the goal left (monotonic s): its message was built and handed to rospy
        self.sent_at: float | None = None
        #: when the controller began tracking (robot clock), from its first feedback
        self.started: float | None = None
        self.sent = False
        if server_up(client):
            client.send_goal(goal, active_cb=self._active, feedback_cb=self._feedback)
            self.sent_at = time.monotonic()
            self.sent = True

    def _active(self) -> None:
        self.accepted_at = time.monotonic()

    def _feedback(self, fb: Any) -> None:
        desired = getattr(fb, "desired", None)
        if self.started is None and desired is not None:
            self.started = fb.header.stamp.to_sec() - desired.time_from_start.to_sec()

    def status(self) -> GoalStatus:
        if not self.sent:
            return GoalStatus("lost", f"no action server at {self.server}")
        state = _STATES.get(self.client.get_state(), "lost")
        if state not in ("succeeded", "aborted", "rejected", "cancelled"):
            return GoalStatus(state)
        res = self.client.get_result()
        text = self.client.get_goal_status_text()
        detail = (getattr(res, "error_string", "") or getattr(res, "error", "")) if res else ""
        msg = "; ".join(x for x in (text, detail) if x)
        return GoalStatus(state, msg, getattr(res, "success", None) if res else None)

    def cancel(self) -> None:
        if self.sent:
            self.client.cancel_goal()


class Ros1Link:
    """The :class:`gdil.live.link.RobotLink` of a ROS 1 robot (see the module docstring)."""

    def __init__(self, params: dict[str, Any]) -> None:
        self.params = params
        self._lock = threading.Lock()
        self._joints: JointSample | None = None
        self._log: deque[JointSample] = deque(maxlen=200_000)
        self._info: CameraInfo | None = None
        self._depth: DepthSample | None = None
        self._depth_error = ""
        self._contact: tuple[bool, float] | None = None
        self.tf = tf2_ros.Buffer(cache_time=rospy.Duration(60.0))
        self._tf_listener = tf2_ros.TransformListener(self.tf)
        self._subs = [
            rospy.Subscriber(
                params["joint_states_topic"], JointState, self._on_joints, queue_size=200
            ),
            rospy.Subscriber(params["camera_info_topic"], CameraInfo, self._on_info, queue_size=2),
            rospy.Subscriber(
                params["depth_topic"], Image, self._on_depth, queue_size=2, buff_size=2**24
            ),
        ]
        if params["contact_topic"]:
            self._subs.append(
                rospy.Subscriber(params["contact_topic"], Bool, self._on_contact, queue_size=20)
            )
        ns = params["gripper_ns"].rstrip("/")
        self.arm = actionlib.SimpleActionClient(
            params["trajectory_action"], FollowJointTrajectoryAction
        )
        self.move = actionlib.SimpleActionClient(f"{ns}/move", MoveAction)
        self.grasp = actionlib.SimpleActionClient(f"{ns}/grasp", GraspAction)
        self._pubs = {
            "markers": rospy.Publisher("~markers", MarkerArray, queue_size=10, latch=True),
            "paths": rospy.Publisher("~paths", MarkerArray, queue_size=10, latch=True),
            "cloud": rospy.Publisher("~cloud", PointCloud2, queue_size=2, latch=True),
            "plan": rospy.Publisher(
                "~planned_trajectory", JointTrajectory, queue_size=2, latch=True
            ),
            "status": rospy.Publisher("~status", String, queue_size=20, latch=True),
        }
        # Publishing (message building) runs on its own thread: the loop never waits on it.
        self._out: queue.Queue[tuple[str, object] | None] = queue.Queue(maxsize=100)
        self._worker = threading.Thread(target=self._publish_loop, name="gdil-publish", daemon=True)
        self._worker.start()

    # callbacks (rospy threads)
    def _on_joints(self, msg: JointState) -> None:
        s = convert.joint_sample(msg)
        with self._lock:
            self._joints = s
            self._log.append(s)

    def _on_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def _on_depth(self, msg: Image) -> None:
        info = self._info
        if info is None:
            return
        try:
            d = convert.depth_sample(msg, info, float(self.params["depth_scale"]))
        except GdilError as exc:  # a malformed frame: kept as the reason, never raised here
            self._depth_error = str(exc)
            return
        self._depth = d

    def _on_contact(self, msg: Bool) -> None:
        self._contact = (bool(msg.data), time.monotonic())

    # RobotLink
    def now(self) -> float:
        s = self._joints
        return s.stamp if s is not None else 0.0

    def joints(self) -> JointSample | None:
        return self._joints

    def drain_joints(self) -> list[JointSample]:
        with self._lock:
            out = list(self._log)
            self._log.clear()
        return out

    def depth(self) -> DepthSample | None:
        return self._depth

    def transform(self, target: str, source: str, stamp: float) -> np.ndarray | None:
        try:
            tf = self.tf.lookup_transform(target, source, convert.stamp(stamp))
        except (
            tf2_ros.LookupException,
            tf2_ros.ConnectivityException,
            tf2_ros.ExtrapolationException,
        ):
            return None
        return convert.matrix_of(tf.transform)

    def send_trajectory(self, goal: TrajectoryGoal) -> _Goal:
        return _Goal(self.arm, convert.goal_msg(goal), self.params["trajectory_action"])

    def gripper_move(self, width: float, speed: float) -> _Goal:
        return _Goal(self.move, MoveGoal(width=width, speed=speed), self.move.action_client.ns)

    def gripper_grasp(
        self, width: float, inner: float, outer: float, speed: float, force: float
    ) -> _Goal:
        goal = GraspGoal(
            width=width, epsilon=GraspEpsilon(inner=inner, outer=outer), speed=speed, force=force
        )
        return _Goal(self.grasp, goal, self.grasp.action_client.ns)

    def contact(self) -> bool | None:
        c = self._contact
        if c is None or time.monotonic() - c[1] > 1.0:
            return None
        return c[0]

    def publish(self, what: str, data: object) -> None:
        try:
            self._out.put_nowait((what, data))
        except queue.Full:  # a slow subscriber never stalls the loop
            pass

    def _publish_loop(self) -> None:
        while True:
            item = self._out.get()
            if item is None:
                return
            what, data = item
            try:
                self._publish_now(what, data)
            except Exception as exc:  # noqa: BLE001 - the view must never stop the robot
                rospy.logwarn(f"gdil: could not publish {what}: {exc}")

    def _publish_now(self, what: str, data: Any) -> None:
        pub = self._pubs[what]
        if what in ("markers", "paths"):
            pub.publish(convert.marker_array(list(data), self.now()))
        elif what == "cloud" and isinstance(data, Cloud):
            pub.publish(convert.cloud_msg(data))
        elif what == "plan" and isinstance(data, TrajectoryGoal):
            pub.publish(convert.trajectory_msg(data))
        elif what == "status" and isinstance(data, Status):
            pub.publish(String(data=data.to_json()))

    def close(self) -> None:
        self._out.put(None)
        self._worker.join(timeout=2.0)

    def wait_ready(self, timeout: float) -> list[str]:
        """Wait (wall s) for joint states, a depth frame and the action servers; what is missing."""
        t0 = time.monotonic()
        servers = {
            "trajectory controller": self.arm,
            "gripper move": self.move,
            "gripper grasp": self.grasp,
        }
        while True:
            missing = []
            if self._joints is None:
                missing.append(f"joint states on {self.params['joint_states_topic']}")
            if self._depth is None:
                reason = f" ({self._depth_error})" if self._depth_error else ""
                missing.append(f"depth on {self.params['depth_topic']}{reason}")
            missing += [name for name, c in servers.items() if not server_up(c)]
            if not missing or time.monotonic() - t0 > timeout or rospy.is_shutdown():
                return missing
            time.sleep(0.05)


def _params() -> tuple[dict[str, Any], LiveConfig]:
    """The node's private parameters (defaults :data:`PARAMETERS` and LiveConfig's)."""
    params = {k: rospy.get_param(f"~{k}", v) for k, v in PARAMETERS.items()}
    kw: dict[str, Any] = {}
    for f in fields(LiveConfig):
        if f.name in ("perception", "places", "places_by_kind"):
            continue
        if rospy.has_param(f"~{f.name}"):
            v = rospy.get_param(f"~{f.name}")
            kw[f.name] = tuple(v) if isinstance(v, list) else v
    if rospy.has_param("~places"):
        kw["places"] = places_from(rospy.get_param("~places"))
    if rospy.has_param("~places_by_kind"):
        kw["places_by_kind"] = kind_places(rospy.get_param("~places_by_kind"))
    return params, LiveConfig(**kw)


def _trigger(fn):
    def handle(_req) -> TriggerResponse:
        try:
            ok, message = fn()
        except (BusyError, GdilError) as exc:  # a fault, or a look-out pose it cannot reach
            return TriggerResponse(success=False, message=str(exc))
        return TriggerResponse(success=ok, message=message)

    return handle


def main(argv: list[str] | None = None, *, pick_all: bool = False) -> int:
    """Run the node (``gdil ros node``); with ``pick_all`` run one task and exit.

    Returns the exit status: 0, or 1 when a ``pick_all`` task stopped on a fault.
    """
    rospy.init_node("gdil", argv=sys.argv if argv is None else argv, disable_signals=True)
    sys.setswitchinterval(0.001)  # rospy's callback threads answer within ~1 ms, not 5
    try:
        params, config = _params()
        if not isinstance(params["settings"], dict):
            raise InvalidInputError(
                f"~settings: must be a dict of dotted keys, got {params['settings']!r}"
            )
        loop = build_gdil(str(params["variant"]), params["settings"])
    except GdilError as exc:
        rospy.logerr(f"gdil: {exc}")
        print(f"gdil ros node: error: {exc}", file=sys.stderr)
        rospy.signal_shutdown("bad parameters")
        return 2
    link = Ros1Link(params)
    env = LiveEnvironment(link, loop.robot, config)
    task = LiveTask(loop, env)
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        if stop.is_set():  # the second Ctrl-C: out now
            rospy.signal_shutdown("interrupted twice")
            raise SystemExit(130)
        stop.set()
        task.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    def run_pick_all() -> tuple[bool, str]:
        log = task.pick_all()
        return not log.stopped and all(o.success for o in log.outcomes), summary(log)

    def run_detect() -> tuple[bool, str]:
        det = task.detect()
        return True, task.status.message or f"{len(det.objects)} objects"

    def run_cancel() -> tuple[bool, str]:
        task.stop()
        return True, "cancelling" if task.running else "no task is running"

    services = [
        rospy.Service("~pick_all", Trigger, _trigger(run_pick_all)),
        rospy.Service("~detect", Trigger, _trigger(run_detect)),
        rospy.Service("~cancel", Trigger, _trigger(run_cancel)),
    ]
    missing = link.wait_ready(float(params["wait"]))
    if missing:
        rospy.logwarn(f"gdil: still waiting for {', '.join(missing)}")
    task.set_status(
        state="idle", message="ready" if not missing else f"waiting for {', '.join(missing)}"
    )
    status = 0
    try:
        if pick_all:
            log = task.pick_all()
            print(json.dumps(_report(task, log)), flush=True)
            print(f"gdil ros node: {summary(log)}", file=sys.stderr)
            status = 130 if stop.is_set() else (1 if log.stopped else 0)
        else:
            while not stop.is_set() and not rospy.is_shutdown():
                stop.wait(0.1)
            while task.running:  # a service call still running: its cancel is set
                time.sleep(0.05)
            status = 130
    finally:
        for s in services:
            s.shutdown()
        task.view_worker.close()
        link.close()
        rospy.signal_shutdown("done")
    return status


def _report(task: LiveTask, log) -> dict[str, Any]:
    """The machine-readable result of ``--pick-all`` (one JSON line on stdout)."""
    lat = task.env.latency
    metrics = trial_result(log) if log.outcomes else None
    return {
        "outcomes": {o.name: o.reason or "basket" for o in log.outcomes},
        "placed": sum(o.success for o in log.outcomes),
        "objects": len(log.outcomes),
        "stopped": log.stopped,
        "ct_s": log.ct_s,
        "et_s": log.et_s,
        "picks": len(log.picks),
        "latency_ms": task.status.latency_ms,
        "frame_wait_ms": [round(1e3 * x, 3) for x in lat.frame_wait],
        "self_filter_ms": [round(1e3 * x, 3) for x in lat.self_filter],
        "segmentation_ms": [round(1e3 * x, 3) for x in lat.segmentation],
        "dispatch_ms": [round(1e3 * x, 3) for x in lat.dispatch],
        "send_ms": [round(1e3 * x, 3) for x in lat.send],
        "part_goal_ms": [round(1e3 * x, 3) for x in lat.part_goal],
        "view_detection_ms": [round(1e3 * x, 3) for x in task.view["detection"]],
        "view_plan_ms": [round(1e3 * x, 3) for x in task.view["plan"]],
        "within_limits": [o.within_limits for o in log.outcomes],
        "manipulability": metrics.manipulability if metrics else float("nan"),
        "rmse_mm": 1e3 * metrics.rmse_m if metrics else float("nan"),
    }
