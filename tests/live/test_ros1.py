"""The live loop on ROS 1: `gdil ros sim` + `gdil ros node` on one roscore (issue 21).

One simulator and one node serve the whole module, in order: the generated
messages, the fault cases (each switched on through the simulator's
``~inject`` / ``~limit_scale`` parameters, each ending in its named outcome
within its timeout), the whole task on a two-object scene (every object in
the basket by the simulator's truth, every goal accepted: within the limits),
RViz's view of it, and last a Ctrl-C that cancels the active goal. The
session's teardown checks that no process is left behind.
"""

from __future__ import annotations

import json
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from _procs import group_alive, stop_group

#: The node's timeouts in these tests (wall s): short, so a fault ends fast.
TIMEOUTS = {"camera_timeout": 2.0, "tf_timeout": 1.0, "joint_timeout": 1.0, "stall_timeout": 3.0}
SEED, OBJECTS = 0, 2

SHOT: dict[str, Path] = {}  # the RViz screenshot the live-loop test took


def test_generated_messages_have_upstreams_md5sums(ros):
    import gdil.live.ros1  # noqa: F401
    from control_msgs.msg import (
        FollowJointTrajectoryActionGoal,
        FollowJointTrajectoryActionResult,
        FollowJointTrajectoryFeedback,
        FollowJointTrajectoryGoal,
        FollowJointTrajectoryResult,
    )
    from franka_gripper.msg import GraspActionGoal, GraspGoal, MoveActionGoal, MoveGoal

    # control_msgs 1.5 (Noetic) and franka_ros 0.10, as their generated code states them
    assert FollowJointTrajectoryGoal._md5sum == "69636787b6ecbde4d61d711979bc7ecb"
    assert FollowJointTrajectoryActionGoal._md5sum == "cff5c1d533bf2f82dd0138d57f4304bb"
    assert FollowJointTrajectoryResult._md5sum == "493383b18409bfb604b4e26c676401d2"
    assert FollowJointTrajectoryActionResult._md5sum == "c4fb3b000dc9da4fd99699380efcc5d9"
    assert FollowJointTrajectoryFeedback._md5sum == "10817c60c2486ef6b33e97dcd87f4474"
    assert GraspGoal._md5sum == "627a0f0b10ad0c919fbd62b0b3427e63"
    assert GraspActionGoal._md5sum == "7bd1a6e7f94ef15bb6dd05cb170e7909"
    assert MoveGoal._md5sum == "d16050a0fe85f1c2cb8347c99678362e"
    assert MoveActionGoal._md5sum == "f8907a1e7bb902f2e4c7db8e1cf3d24f"


def test_rospy_comes_after_the_environments_own_packages(ros):
    import sys

    import numpy
    import rospy

    ros_dir = str(Path(rospy.__file__).parents[1])
    assert sys.path.index(ros_dir) > sys.path.index(str(Path(numpy.__file__).parents[1]))
    assert numpy.__version__.startswith("2") or "dist-packages" not in numpy.__file__


# ------------------------------------------------------------ the processes
def _wait_for(fn, timeout: float, what: str):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        out = fn()
        if out:
            return out
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Live:
    """The module's simulator and node, and the test process's view of them."""

    def __init__(self, ros, client) -> None:
        from std_msgs.msg import String

        self.ros, self.rospy = ros, client
        self.sim = ros.start(
            "ros", "sim", "--seed", str(SEED), "--objects", str(OBJECTS), "--speed", "0", name="sim"
        )
        self.status: dict = {}
        self.truth: dict = {}
        client.Subscriber(
            "/gdil/status", String, lambda m: setattr(self, "status", json.loads(m.data))
        )
        client.Subscriber(
            "/gdil_sim/objects", String, lambda m: setattr(self, "truth", json.loads(m.data))
        )
        _wait_for(lambda: self.truth, 120, "the simulator (/gdil_sim/objects)\n" + ros.log("sim"))
        params = [f"_{k}:={v}" for k, v in TIMEOUTS.items()]
        self.node = ros.start("ros", "node", *params, name="node")
        _wait_for(
            lambda: self.status.get("message") == "ready",
            180,
            "the node to be ready\n" + ros.log("node"),
        )

    def call(self, service: str, timeout: float = 300.0):
        from std_srvs.srv import Trigger

        self.rospy.wait_for_service(f"/gdil/{service}", timeout=30)
        proxy = self.rospy.ServiceProxy(f"/gdil/{service}", Trigger)
        t0 = time.monotonic()
        res = proxy()
        return res, time.monotonic() - t0

    def inject(self, *faults: str) -> None:
        self.rospy.set_param("/gdil_sim/inject", list(faults))
        time.sleep(0.6)  # the simulator reads its parameters every 0.25 s

    def goals(self) -> dict:
        time.sleep(0.6)  # the truth is published every 0.5 s
        return dict(self.truth["goals"])


@pytest.fixture(scope="module")
def live(ros, client):
    lv = Live(ros, client)
    yield lv
    for p in (lv.node, lv.sim):
        took = stop_group(p)
        assert took < 15, f"{p.log_name} did not stop on SIGINT\n{ros.log(p.log_name)}"  # type: ignore[attr-defined]


# ------------------------------------------------------------ faults
def _fault(live, expect: str, budget: float):
    res, took = live.call("pick_all")
    assert not res.success
    assert f"stopped: {expect}" in res.message, res.message
    assert took < budget, f"{expect} took {took:.1f} s"
    print(f"\n{expect}: the task ended {took:.1f} s after ~pick_all was called")
    _wait_for(lambda: live.status.get("state") == "stopped", 5, "the status (published after)")
    assert group_alive(live.node.pid) and group_alive(live.sim.pid)
    return res.message


def test_a_goal_beyond_the_limits_is_rejected_like_libfranka(live):
    before = live.goals()
    live.rospy.set_param("/gdil_sim/limit_scale", 0.02)  # a robot 50 times slower
    try:
        time.sleep(0.6)
        msg = _fault(live, "rejected", budget=30)
    finally:
        live.rospy.set_param("/gdil_sim/limit_scale", 1.0)
    assert "joint_motion_generator_velocity_limits_violation" in msg
    after = live.goals()
    assert after["rejected"] == before["rejected"] + 1 and after["accepted"] == before["accepted"]


@pytest.mark.parametrize(
    "fault, outcome, timeout, says",
    [
        ("abort", "aborted", 0.0, "PATH_TOLERANCE_VIOLATED"),  # the controller gives up
        ("camera", "stale camera frame", TIMEOUTS["camera_timeout"], "within 2.0 s"),
        ("tf", "tf missing", TIMEOUTS["tf_timeout"], "camera_depth_optical_frame"),
        ("joint_states", "joint states missing", TIMEOUTS["joint_timeout"], "joint states"),
    ],
)
def test_a_fault_ends_the_task_in_its_named_outcome(live, fault, outcome, timeout, says):
    live.inject(fault)
    try:
        msg = _fault(live, outcome, budget=30 + timeout)
    finally:
        live.inject()
    assert says in msg


# ------------------------------------------------------------ the task
def _rviz(live, tmp_path_factory):
    """RViz under Xvfb on the shipped config, or None where it is not installed."""
    if not all(shutil.which(x) for x in ("rviz", "Xvfb", "import")):
        return None
    from gdil.live.cli import RVIZ_CONFIG

    display = f":{90 + live.node.pid % 9}"
    env = dict(live.ros.env, DISPLAY=display, LIBGL_ALWAYS_SOFTWARE="1")
    import subprocess

    out = tmp_path_factory.mktemp("rviz")
    xvfb = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    live.ros.procs.append(xvfb)
    time.sleep(1.0)
    rviz = subprocess.Popen(
        ["rviz", "-d", str(RVIZ_CONFIG)],
        env=env,
        start_new_session=True,
        stdout=open(out / "rviz.log", "w"),  # noqa: SIM115
        stderr=subprocess.STDOUT,
    )
    live.ros.procs.append(rviz)
    return env, out, xvfb, rviz


def _screenshot(env, path: Path) -> None:
    import subprocess

    subprocess.run(["import", "-window", "root", str(path)], env=env, check=True, timeout=30)


def test_the_live_loop_places_every_object_with_accepted_goals(live, tmp_path_factory):
    before = live.goals()
    view = _rviz(live, tmp_path_factory)
    result: dict = {}
    worker = threading.Thread(target=lambda: result.update(res=live.call("pick_all")))
    worker.start()
    if view is not None:
        # the shot: the second object's boxes and plan, the first one's executed path
        env, out, _, _ = view
        _wait_for(
            lambda: (
                len(live.status.get("outcomes", {})) == 1
                and live.status.get("state") == "executing"
            ),
            300,
            "the second pick",
        )
        # RViz draws at a few frames per second in software; much later the hand covers
        # the object's boxes (it reaches it about 3 s into the pick)
        time.sleep(1.5)
        _screenshot(env, out / "live.png")
        SHOT["live"] = out / "live.png"
    worker.join(400)
    res, took = result["res"]
    assert res.success, res.message + "\n" + live.ros.log("node")
    truth = live.truth
    assert [o["location"] for o in truth["objects"]] == ["basket"] * OBJECTS, truth
    after = live.goals()
    assert after["rejected"] == before["rejected"], live.truth  # every goal within the limits
    assert after["aborted"] == before["aborted"]
    d = {k: after[k] - before[k] for k in after}
    assert d["accepted"] >= 1 + 3 * OBJECTS  # the look-out move, then 3 parts per pick
    # every accepted goal ran to its end, but the guarded places: cancelled on contact
    assert d["succeeded"] + d["cancelled"] == d["accepted"] and d["cancelled"] <= OBJECTS
    _wait_for(lambda: live.status.get("state") == "done", 5, "the final status")
    st = live.status
    assert list(st["outcomes"].values()) == ["basket"] * OBJECTS
    assert len(st["latency_ms"]) == OBJECTS and np.all(np.isfinite(st["latency_ms"]))


def test_rviz_shows_robot_cloud_boxes_and_paths(live):
    if "live" not in SHOT:
        pytest.skip(
            "RViz, Xvfb or ImageMagick is not installed (apt-get install rviz xvfb imagemagick)"
        )
    from PIL import Image

    img = np.asarray(Image.open(SHOT["live"]).convert("RGB")).astype(int)
    assert img.shape[:2] == (800, 1280)

    def share(rgb, tol=40) -> float:
        return float(np.mean(np.all(np.abs(img - np.array(rgb)) < tol, axis=-1)))

    from gdil.viz import GRASP, PALETTE, PASS, PLANNED

    assert share((200, 200, 200), 30) > 0.002  # the robot's light grey links
    assert share(PALETTE[1]) > 1e-4 or share(PALETTE[0]) > 1e-4  # an object's cloud
    assert share(PASS) > 2e-5 or share(GRASP) > 2e-5  # boxes that pass / the chosen grasp
    assert share(PLANNED) > 2e-5  # a planned TCP path


def test_ctrl_c_cancels_the_active_goal_and_the_node_exits(live):
    before = live.goals()
    live.rospy.set_param("/gdil_sim/speed", 1.0)  # real time: the look-out move lasts 2 s
    try:
        time.sleep(0.6)
        worker = threading.Thread(target=lambda: _call_quietly(live))
        worker.start()
        _wait_for(lambda: live.status.get("state") == "taking stock", 30, "a task")
        time.sleep(0.8)  # the move to the look-out configuration is under way
        took = stop_group(live.node, signal.SIGINT, timeout=10)
        worker.join(10)
    finally:
        live.rospy.set_param("/gdil_sim/speed", 0.0)
    assert took < 5, f"the node took {took:.1f} s to stop\n{live.ros.log('node')}"
    assert live.node.returncode == 130
    assert live.status["state"] == "stopped" and "cancelled" in live.status["message"]
    after = live.goals()
    assert after["cancelled"] == before["cancelled"] + 1, (before, after)


def _call_quietly(live) -> None:
    try:
        live.call("pick_all")
    except Exception:  # noqa: BLE001 - the node goes away mid-call
        pass
