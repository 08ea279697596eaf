"""Recorded robot data in, trajectories out: ROS 1 / ROS 2 bags, JSON, libfranka CSV.

* :mod:`gdil.io.bag`: open a bag of either ROS version, list topics, iterate
  stamped messages; :class:`BagWriter` writes ROS 1 / ROS 2 bags atomically
  (re-exported from :mod:`gdil.bags`, the stage below ``learn``).
* :mod:`gdil.io.frames`: :func:`read_frames` — depth, CameraInfo, joint states
  and the camera pose (tf or hand–eye) of recorded frames, chosen by time stamp.
* :mod:`gdil.io.images`: :func:`read_image_frame` — a depth image (16-bit PNG,
  float TIFF, ``.npy``) with its intrinsics (CameraInfo YAML, JSON, 3 × 3 text),
  colour, mask and camera pose, or the table frame fitted to it.
* :mod:`gdil.io.recorded`: :class:`RecordedEnvironment`, a recorded frame behind
  the loop's :class:`gdil.plan.Environment` protocol; detection and TS-RIL
  planning on it (no simulator).
* :mod:`gdil.io.trajectory`: :func:`write_trajectory` — JointTrajectory bags
  (ROS 2 MCAP / ROS 1), JSON, 1 kHz CSV for libfranka.
"""

from __future__ import annotations

from .bag import Bag, BagError, BagWriter, Message, Topic, open_bag
from .frames import RecordedFrame, load_hand_eye, load_transform, read_frame, read_frames
from .images import read_color, read_depth, read_image_frame, read_intrinsics, read_mask
from .messages import camera_model, depth_image
from .recorded import RecordedEnvironment, detect_frame, grasps_json, plan_frame
from .trajectory import read_trajectory, sample_trajectory, write_trajectory

__all__ = [
    "Bag",
    "BagError",
    "BagWriter",
    "Message",
    "RecordedEnvironment",
    "RecordedFrame",
    "Topic",
    "camera_model",
    "depth_image",
    "detect_frame",
    "grasps_json",
    "load_hand_eye",
    "load_transform",
    "open_bag",
    "plan_frame",
    "read_frame",
    "read_color",
    "read_depth",
    "read_frames",
    "read_image_frame",
    "read_intrinsics",
    "read_mask",
    "read_trajectory",
    "sample_trajectory",
    "write_trajectory",
]
