"""The ROS 1 (Noetic) adapter of :mod:`gdil.live`.

Importing it makes ROS 1 usable from this Python: rospy and its companions
are found (:func:`gdil.live.ros_install.find_rospy`: Debian's or a ROS
install's ``dist-packages`` appended to ``sys.path``), and the messages
Debian does not package (control_msgs, franka_gripper) are generated
(:mod:`gdil.live.ros1.messages`). Without ROS it raises
:class:`~gdil.live.ros_install.RosUnavailableError`, naming the install line.
"""

from __future__ import annotations

from ..ros_install import find_rospy

find_rospy()

from .messages import ensure_messages  # noqa: E402

ensure_messages()
