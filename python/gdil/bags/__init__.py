"""ROS 1 / ROS 2 bags: open, list, iterate, write; generic message decoding; tf.

The stage every reader of recorded robot data stands on (:mod:`gdil.learn.recording`
for teaching recordings, :mod:`gdil.io` for camera frames and trajectories); it
imports only the foundation (``errors``, ``geometry``) and ``rosbags`` (lazily).

* :mod:`gdil.bags.bag`: :func:`open_bag` (a :class:`Bag` of stamped
  :class:`Message` objects), :class:`BagWriter`, :class:`BagError`.
* :mod:`gdil.bags.messages`: :func:`joint_positions`, :func:`transform_matrix`,
  :func:`quaternion_matrix`.
* :mod:`gdil.bags.tf`: :class:`TfTree`, the tf tree of a bag.
"""

from __future__ import annotations

from .bag import STORAGES, Bag, BagError, BagWriter, Message, Topic, open_bag, stamp_ns
from .messages import joint_positions, quaternion_matrix, transform_matrix
from .tf import TF_MESSAGE, TfTree

__all__ = [
    "STORAGES",
    "TF_MESSAGE",
    "Bag",
    "BagError",
    "BagWriter",
    "Message",
    "TfTree",
    "Topic",
    "joint_positions",
    "open_bag",
    "quaternion_matrix",
    "stamp_ns",
    "transform_matrix",
]
