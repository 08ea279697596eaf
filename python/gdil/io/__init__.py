"""Recorded robot data in, trajectories out: ROS 1 / ROS 2 bags, JSON, libfranka CSV.

* :mod:`gdil.io.bag`: open a bag of either ROS version, list topics, iterate messages.
"""

from __future__ import annotations

from .bag import Bag, BagError, BagWriter, Message, Topic, open_bag

__all__ = ["Bag", "BagError", "BagWriter", "Message", "Topic", "open_bag"]
