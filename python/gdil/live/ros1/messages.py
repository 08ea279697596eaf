"""The ROS 1 messages Debian does not package, generated at run time.

``control_msgs`` (the FollowJointTrajectory action of every ros_control arm,
franka_ros's ``position_joint_trajectory_controller`` included) and
``franka_gripper`` (the Franka Hand's Move, Grasp, Homing and Stop actions)
are not in Debian 12. When they cannot be imported, :func:`ensure_messages`
expands their upstream ``.action`` definitions (``interfaces/``, shipped with
gdil) into the seven messages of each action, as catkin's ``genaction``
does, generates the Python modules with genpy against the installed
std_msgs, actionlib_msgs and trajectory_msgs, and puts them on ``sys.path``
(after everything else, so a real install of those packages wins). The
md5sums equal upstream's, so real controllers and grippers accept the goals.

The generated packages are cached in ``$GDIL_CACHE_DIR/ros1-msgs/<hash>``
(default ``~/.cache/gdil/ros1-msgs``), keyed by the definitions and genpy's
version, and written atomically (a temporary directory renamed into place).
"""

from __future__ import annotations

import glob
import hashlib
import importlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import genmsg
import genmsg.msg_loader
import genpy
import genpy.generate_initpy
import genpy.generator

from ..ros_install import RosUnavailableError

__all__ = ["INTERFACES", "PACKAGES", "action_messages", "ensure_messages"]

#: The shipped definitions: ``interfaces/<package>/{action,msg}/``.
INTERFACES = Path(__file__).parent / "interfaces"
#: The generated packages and a type each must provide (a partial install is regenerated).
PACKAGES = {
    "control_msgs": "FollowJointTrajectoryAction",
    "franka_gripper": "GraspAction",
}
#: Message packages the definitions use (their ``.msg`` files are read for the md5sums).
DEPENDENCIES = ("std_msgs", "actionlib_msgs", "trajectory_msgs", "geometry_msgs")


def action_messages(name: str, text: str) -> dict[str, str]:
    """The seven messages of action ``name`` from its ``.action`` text (catkin's genaction).

    Returns ``{message name: definition}``: ``<name>Goal``, ``Result``,
    ``Feedback``, their ``ActionGoal``/``ActionResult``/``ActionFeedback``
    envelopes and the ``<name>Action`` that holds the three.
    """
    parts: list[list[str]] = [[]]
    for line in text.splitlines():
        if line.startswith("---"):
            parts.append([])
        else:
            parts[-1].append(line)
    if len(parts) != 3:
        raise RosUnavailableError(
            f"{name}.action: needs goal, result and feedback parts (two '---'), has {len(parts)}"
        )
    goal, result, feedback = ("\n".join(p) + "\n" for p in parts)
    return {
        f"{name}Goal": goal,
        f"{name}Result": result,
        f"{name}Feedback": feedback,
        f"{name}ActionGoal": f"Header header\nactionlib_msgs/GoalID goal_id\n{name}Goal goal\n",
        f"{name}ActionResult": (
            f"Header header\nactionlib_msgs/GoalStatus status\n{name}Result result\n"
        ),
        f"{name}ActionFeedback": (
            f"Header header\nactionlib_msgs/GoalStatus status\n{name}Feedback feedback\n"
        ),
        f"{name}Action": (
            f"{name}ActionGoal action_goal\n{name}ActionResult action_result\n"
            f"{name}ActionFeedback action_feedback\n"
        ),
    }


def _definitions(package: str) -> dict[str, str]:
    """Every message of ``package``: its ``.msg`` files and its actions' seven each."""
    root = INTERFACES / package
    out = {p.stem: p.read_text() for p in sorted((root / "msg").glob("*.msg"))}
    for p in sorted((root / "action").glob("*.action")):
        out.update(action_messages(p.stem, p.read_text()))
    return out


def _share_dir(package: str) -> Path:
    """The directory of an installed message package's ``.msg`` files."""
    roots = [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(":") if p]
    roots += sorted(glob.glob("/opt/ros/*/share")) + ["/usr/share"]
    for r in roots:
        d = Path(r) / package / "msg"
        if d.is_dir():
            return d
    raise RosUnavailableError(
        f"{package}: its .msg definitions are not installed (looked in {roots}); "
        f"install ros-{package.replace('_', '-')}"
    )


def _cache_root() -> Path:
    env = os.environ.get("GDIL_CACHE_DIR")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return (base if env else base / "gdil") / "ros1-msgs"


def _generate(package: str, defs: dict[str, str], dest: Path) -> None:
    """Write the Python package ``dest/<package>/msg`` for ``defs`` (atomically)."""
    dest.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{package}.", dir=dest))
    try:
        src = tmp / "src"
        src.mkdir()
        search = {package: [str(src)]} | {d: [str(_share_dir(d))] for d in DEPENDENCIES}
        out = tmp / package / "msg"
        out.mkdir(parents=True)
        ctx = genmsg.MsgContext.create_default()
        for name, text in defs.items():
            (src / f"{name}.msg").write_text(text)
        for name in defs:
            spec = genmsg.msg_loader.load_msg_from_file(
                ctx, str(src / f"{name}.msg"), f"{package}/{name}"
            )
            lines = genpy.generator.msg_generator(ctx, spec, search)
            (out / f"_{name}.py").write_text("\n".join(lines) + "\n")
        genpy.generate_initpy.write_modules(str(out))
        (tmp / package / "__init__.py").write_text("")
        try:
            os.replace(tmp / package, dest / package)
        except OSError:  # another process got there first: keep its copy
            if not (dest / package / "msg" / "__init__.py").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _importable(package: str) -> bool:
    try:
        return hasattr(importlib.import_module(f"{package}.msg"), PACKAGES[package])
    except ImportError:
        return False


def ensure_messages() -> Path | None:
    """Make ``control_msgs.msg`` and ``franka_gripper.msg`` importable.

    Returns the cache directory appended to ``sys.path``, or None when both
    were importable already (a ROS install that has them).
    """
    missing = [p for p in PACKAGES if not _importable(p)]
    if not missing:
        return None
    defs = {p: _definitions(p) for p in missing}
    key = hashlib.sha256(repr((sorted(defs.items()), genpy.__file__)).encode()).hexdigest()[:16]
    root = _cache_root() / key
    for p in missing:
        if not (root / p / "msg" / "__init__.py").is_file():
            _generate(p, defs[p], root)
    if str(root) not in sys.path:
        sys.path.append(str(root))
    for p in missing:  # a failed import before left its package out of sys.modules
        sys.modules.pop(p, None)
        sys.modules.pop(f"{p}.msg", None)
        if not _importable(p):
            raise RosUnavailableError(f"{p}: generated in {root} but it does not import")
    return root
