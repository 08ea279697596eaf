"""ROS 1 messages to and from :mod:`gdil.live`'s plain data (both sides of the topics).

Depth images are decoded by :mod:`gdil.io`'s readers (the same as for bags:
16UC1 / mono16 in depth units, 32FC1 in metres, compressedDepth PNG; a
CameraInfo with a pinhole K and zero or Brown–Conrady distortion).
"""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

import numpy as np
import rospy
from control_msgs.msg import FollowJointTrajectoryGoal, JointTolerance
from geometry_msgs.msg import Point, Quaternion, TransformStamped
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker as RosMarker
from visualization_msgs.msg import MarkerArray

from ...geometry import _matrix_from_quat, _quat_from_matrix
from ...io import camera_model, depth_image
from ...perception.camera import Intrinsics
from ..link import Cloud, DepthSample, JointSample, TrajectoryGoal
from ..markers import Marker

__all__ = [
    "camera_info_msg",
    "cloud_msg",
    "depth_msg",
    "depth_sample",
    "goal_msg",
    "goal_of",
    "joint_sample",
    "joint_state_msg",
    "marker_array",
    "matrix_of",
    "stamp",
    "trajectory_msg",
    "transform_msg",
]


def stamp(t: float) -> rospy.Time:
    """A ``rospy.Time`` of ``t`` seconds (the robot's clock)."""
    return rospy.Time.from_sec(max(0.0, float(t)))


def _duration(t: float) -> rospy.Duration:
    return rospy.Duration.from_sec(float(t))


# ------------------------------------------------------------ joint states
def joint_sample(msg: JointState) -> JointSample:
    return JointSample(
        msg.header.stamp.to_sec(),
        tuple(msg.name),
        np.asarray(msg.position, dtype=float),
        np.asarray(msg.velocity, dtype=float),
        time.monotonic(),
    )


def joint_state_msg(t: float, names, q, qd) -> JointState:
    return JointState(
        header=Header(stamp=stamp(t)), name=list(names), position=list(q), velocity=list(qd)
    )


# ------------------------------------------------------------ depth
def _numpy_view(msg: Any) -> SimpleNamespace:
    """A rospy image with its ``data`` (bytes) as a uint8 array, as gdil.io reads them."""
    fields = {k: getattr(msg, k) for k in msg.__slots__}
    fields["data"] = np.frombuffer(msg.data, dtype=np.uint8)
    return SimpleNamespace(**fields)


def depth_sample(img: Image, info: CameraInfo, depth_scale: float = 0.001) -> DepthSample:
    """Decode a depth image with its CameraInfo (raises gdil.io's BagError when malformed)."""
    cam = camera_model(info, "camera_info")
    depth = depth_image(_numpy_view(img), "depth", depth_scale=depth_scale, camera=cam)
    return DepthSample(
        img.header.stamp.to_sec(), img.header.frame_id, depth, cam.intrinsics, time.monotonic()
    )


def depth_msg(t: float, frame: str, depth: np.ndarray, encoding: str = "32FC1") -> Image:
    """A depth image: ``32FC1`` in metres, or ``16UC1`` in millimetres (RealSense's)."""
    h, w = depth.shape
    if encoding == "16UC1":
        data = np.clip(np.rint(depth * 1000.0), 0, 65535).astype("<u2")
    else:
        data = np.asarray(depth, dtype="<f4")
    return Image(
        header=Header(stamp=stamp(t), frame_id=frame),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=w * data.itemsize,
        data=data.tobytes(),
    )


def camera_info_msg(t: float, frame: str, K: Intrinsics) -> CameraInfo:
    k = [K.fx, 0.0, K.cx, 0.0, K.fy, K.cy, 0.0, 0.0, 1.0]
    return CameraInfo(
        header=Header(stamp=stamp(t), frame_id=frame),
        height=K.height,
        width=K.width,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=k,
        R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        P=[K.fx, 0.0, K.cx, 0.0, 0.0, K.fy, K.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


# ------------------------------------------------------------ tf
def matrix_of(tf: Any) -> np.ndarray:
    """^parent T_child (4, 4) of a ``geometry_msgs/Transform``."""
    t, r = tf.translation, tf.rotation
    T = np.eye(4)
    T[:3, :3] = _matrix_from_quat(np.array([r.w, r.x, r.y, r.z]))
    T[:3, 3] = (t.x, t.y, t.z)
    return T


def transform_msg(t: float, parent: str, child: str, T: np.ndarray) -> TransformStamped:
    w, x, y, z = _quat_from_matrix(np.asarray(T[:3, :3], dtype=float))
    msg = TransformStamped()
    msg.header = Header(stamp=stamp(t), frame_id=parent)
    msg.child_frame_id = child
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
        float(v) for v in T[:3, 3]
    )
    msg.transform.rotation = Quaternion(float(x), float(y), float(z), float(w))
    return msg


# ------------------------------------------------------------ trajectories
def trajectory_msg(goal: TrajectoryGoal, frame: str = "panda_link0") -> JointTrajectory:
    """``trajectory_msgs/JointTrajectory``: positions, velocities, accelerations per point."""
    as_rows = (np.asarray(a, dtype=float).tolist() for a in (goal.q, goal.qd, goal.qdd))
    q, qd, qdd = as_rows  # (tolist: one C pass, not a float() per number)
    t = np.asarray(goal.t, dtype=float)
    secs = np.floor(t).astype(np.int64)
    nsecs = np.rint((t - secs) * 1e9).astype(np.int64)
    carry = nsecs >= 1_000_000_000
    secs, nsecs = (secs + carry).tolist(), np.where(carry, nsecs - 1_000_000_000, nsecs).tolist()
    points = [
        JointTrajectoryPoint(
            positions=q[i],
            velocities=qd[i],
            accelerations=qdd[i],
            time_from_start=rospy.Duration(secs[i], nsecs[i]),
        )
        for i in range(len(t))
    ]
    return JointTrajectory(
        header=Header(stamp=stamp(goal.start), frame_id=frame),
        joint_names=list(goal.joint_names),
        points=points,
    )


def goal_msg(goal: TrajectoryGoal) -> FollowJointTrajectoryGoal:
    """The ``control_msgs/FollowJointTrajectory`` goal of ``goal`` (stamped at its start)."""

    def tol(value: float) -> list:
        return [JointTolerance(name=n, position=value) for n in goal.joint_names] if value else []

    return FollowJointTrajectoryGoal(
        trajectory=trajectory_msg(goal),
        path_tolerance=tol(goal.path_tolerance),
        goal_tolerance=tol(goal.goal_tolerance),
        goal_time_tolerance=_duration(goal.goal_time_tolerance),
    )


def goal_of(msg: FollowJointTrajectoryGoal, now: float) -> TrajectoryGoal:
    """A received goal as plain data; stamp 0 means "now" (ros_control's rule)."""
    tr = msg.trajectory
    pts = tr.points
    n = len(tr.joint_names)

    def col(attr: str) -> np.ndarray:
        rows = [getattr(p, attr) for p in pts]
        if all(len(r) == n for r in rows):
            return np.asarray(rows, dtype=float).reshape(len(pts), n)
        if all(len(r) == 0 for r in rows) and attr != "positions":
            return np.zeros((len(pts), n))
        raise ValueError(f"every point needs {n} {attr} (or none)")

    t0 = tr.header.stamp.to_sec()
    goal_tol = [tl.position for tl in msg.goal_tolerance if tl.position > 0]
    path_tol = [tl.position for tl in msg.path_tolerance if tl.position > 0]
    return TrajectoryGoal(
        tuple(tr.joint_names),
        np.array([p.time_from_start.to_sec() for p in pts]),
        col("positions"),
        col("velocities"),
        col("accelerations"),
        now if t0 == 0.0 else t0,
        path_tolerance=min(path_tol) if path_tol else 0.0,
        goal_tolerance=min(goal_tol) if goal_tol else 0.0,
        goal_time_tolerance=msg.goal_time_tolerance.to_sec() or 0.5,
    )


# ------------------------------------------------------------ what the node shows
_KINDS = {
    "points": RosMarker.POINTS,
    "line_strip": RosMarker.LINE_STRIP,
    "line_list": RosMarker.LINE_LIST,
    "cube": RosMarker.CUBE,
    "text": RosMarker.TEXT_VIEW_FACING,
}
#: points per marker at most (the cloud topic carries them all)
MAX_MARKER_POINTS = 800


def _rgba(c) -> ColorRGBA:
    return ColorRGBA(float(c[0]), float(c[1]), float(c[2]), float(c[3]))


def marker_array(markers: list[Marker], t: float) -> MarkerArray:
    out = MarkerArray()
    for m in markers:
        msg = RosMarker(header=Header(stamp=stamp(t), frame_id=m.frame), ns=m.ns, id=m.id)
        if m.kind == "clear":
            msg.action = RosMarker.DELETEALL
            out.markers.append(msg)
            continue
        msg.type, msg.action = _KINDS[m.kind], RosMarker.ADD
        msg.pose.position = Point(*map(float, m.position))
        msg.pose.orientation = Quaternion(
            0.0, 0.0, float(np.sin(m.yaw / 2)), float(np.cos(m.yaw / 2))
        )
        msg.scale.x, msg.scale.y, msg.scale.z = (float(v) for v in m.scale)
        msg.color = _rgba(m.color)
        msg.text = m.text
        if m.points is not None:
            pts = np.asarray(m.points, dtype=float)
            keep = np.arange(len(pts))
            if m.kind == "points" and len(pts) > MAX_MARKER_POINTS:
                keep = np.linspace(0, len(pts) - 1, MAX_MARKER_POINTS).astype(int)
            msg.points = [Point(*map(float, p)) for p in pts[keep]]
            if m.colors is not None:
                msg.colors = [_rgba(m.colors[i]) for i in keep]
        out.markers.append(msg)
    return out


def cloud_msg(cloud: Cloud) -> PointCloud2:
    """``sensor_msgs/PointCloud2`` (x, y, z float32 and packed rgb) of a :class:`Cloud`."""
    n = len(cloud.points)
    arr = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
    p = np.asarray(cloud.points, dtype=np.float32).reshape(n, 3)
    arr["x"], arr["y"], arr["z"] = p[:, 0], p[:, 1], p[:, 2]
    c = np.asarray(cloud.colors, dtype=np.uint32).reshape(n, 3)
    arr["rgb"] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    fields = [
        PointField("x", 0, PointField.FLOAT32, 1),
        PointField("y", 4, PointField.FLOAT32, 1),
        PointField("z", 8, PointField.FLOAT32, 1),
        PointField("rgb", 12, PointField.FLOAT32, 1),  # RViz's packed colour convention
    ]
    return PointCloud2(
        header=Header(stamp=stamp(cloud.stamp), frame_id=cloud.frame),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * n,
        data=arr.tobytes(),
        is_dense=True,
    )
