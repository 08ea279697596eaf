"""Finding the robot arm in a user's MuJoCo model: its joints, base body and bodies.

A scene brought by a user names the arm its own way (``robot0_joint1``,
``left/panda_joint1``, ...). :func:`find_arm` matches the robot model's joint
names by suffix (``joint1`` ... ``joint7`` of the Panda after the prefix the
model adds) and, when no name matches, by kinematic structure (a serial chain of
as many hinge joints as the robot has, each on a descendant body of the previous
one). The base is the parent body of the first arm joint's body (``panda_link0``
in :mod:`gdil.scene`); the robot's bodies are the subtree of the base, used to
remove the robot's own pixels from depth images. More than one match raises an
error that lists the candidates; an explicit ``joint_names``/``base`` wins.

:func:`unwrap` accepts simulator wrappers that hold a ``MjModel`` and ``MjData``
(``.model``/``.data``, ``._model``/``._data``, dm_control's ``.ptr``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..errors import InvalidInputError

#: The Panda's arm joint names (gdil's robot model and :mod:`gdil.scene`).
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


class ArmNotFoundError(InvalidInputError):
    """The arm's joints or base cannot be told from the MuJoCo model."""


@dataclass(frozen=True)
class Arm:
    """The robot arm found in a MuJoCo model.

    Attributes:
        joints: arm joint names, base to tip, shape (n,).
        qpos_adr: their ``qpos`` addresses, shape (n,).
        base: name of the base body (parent of the first joint's body).
        base_id: its body id.
        bodies: ids of every body of the robot (the base's subtree), sorted.
    """

    joints: tuple[str, ...]
    qpos_adr: np.ndarray
    base: str
    base_id: int
    bodies: np.ndarray

    def qpos(self, data: mujoco.MjData) -> np.ndarray:
        """The arm configuration in ``data``, shape (n,)."""
        return np.array(data.qpos[self.qpos_adr], dtype=float)

    def geom_mask(self, model: mujoco.MjModel) -> np.ndarray:
        """Boolean mask (ngeom,) of the robot's geoms."""
        return np.isin(model.geom_bodyid, self.bodies)


def unwrap(model: Any, data: Any = None) -> tuple[mujoco.MjModel, Any]:
    """``(MjModel, MjData)`` from raw MuJoCo objects or a simulator wrapper.

    Accepts objects with ``.model``/``.data`` or ``._model``/``._data``
    attributes, and dm_control-style wrappers whose ``.ptr`` is the raw struct.
    ``data`` may be omitted when ``model`` is a wrapper holding both.
    """

    def raw(obj: Any, cls: type, names: tuple[str, ...]) -> Any:
        for _ in range(4):  # wrappers of wrappers
            if isinstance(obj, cls):
                return obj
            ptr = getattr(obj, "ptr", None)
            if isinstance(ptr, cls):
                return ptr
            nxt = next((getattr(obj, n) for n in names if hasattr(obj, n)), None)
            if nxt is None:
                break
            obj = nxt
        return None

    m = raw(model, mujoco.MjModel, ("model", "_model"))
    d = raw(model if data is None else data, mujoco.MjData, ("data", "_data"))
    if m is None:
        raise InvalidInputError(
            f"model: expected a mujoco.MjModel or a wrapper holding one as .model/._model, "
            f"got {type(model).__name__}; pass wrapper.model (the raw MjModel)"
        )
    if d is None and data is not None:
        raise InvalidInputError(
            f"data: expected a mujoco.MjData or a wrapper holding one as .data/._data, "
            f"got {type(data).__name__}; pass wrapper.data (the raw MjData)"
        )
    return m, d


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or ""


def _subtree(model: mujoco.MjModel, root: int) -> np.ndarray:
    parent = model.body_parentid
    inside = np.zeros(model.nbody, bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):  # MuJoCo orders bodies parent-first
        inside[b] = inside[parent[b]]
    return np.flatnonzero(inside)


def _is_ancestor(model: mujoco.MjModel, a: int, b: int) -> bool:
    """Body ``a`` is a strict ancestor of body ``b``."""
    while b > 0:
        b = int(model.body_parentid[b])
        if b == a:
            return True
    return False


def _by_suffix(model: mujoco.MjModel, names: Sequence[str]) -> list[tuple[str, ...]]:
    """Joint-name tuples ``prefix + core_i`` present in the model, one per prefix."""
    common = os.path.commonprefix(list(names))
    cut = common.rfind("_") + 1  # keep "joint1" of "panda_joint1"
    cores = [n[cut:] for n in names]
    hinge = {
        _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    }
    out = []
    for j in sorted(hinge):
        for sep in ("", "_", "/", ":"):
            if not j.endswith(sep + cores[0]):
                continue
            prefix = j[: len(j) - len(cores[0])]
            if prefix and sep and not prefix.endswith(sep):
                continue
            cand = tuple(prefix + c for c in cores)
            if all(c in hinge for c in cand) and cand not in out:
                out.append(cand)
    return out


def _by_structure(model: mujoco.MjModel, n: int) -> list[tuple[str, ...]]:
    """Serial chains of ``n`` hinge joints (one per body, each body below the last)."""
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    body_of = {j: int(model.jnt_bodyid[j]) for j in hinges}
    chains = []
    for start in hinges:
        chain = [start]
        while len(chain) < n:
            b = body_of[chain[-1]]
            # the next joint of the chain: the nearest hinge below on a child body
            kids = [j for j in hinges if model.body_parentid[body_of[j]] == b]
            if len(kids) != 1:
                break
            chain.append(kids[0])
        if len(chain) == n:
            # a chain's first joint has no arm hinge directly above it
            parent = int(model.body_parentid[body_of[start]])
            if not any(body_of[j] == parent for j in hinges):
                chains.append(tuple(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in chain))
    return chains


def find_arm(
    model: mujoco.MjModel,
    joint_names: Sequence[str] | None = None,
    *,
    base: str | None = None,
    robot_joints: Sequence[str] = PANDA_JOINTS,
) -> Arm:
    """Find the arm in ``model`` (see the module doc).

    Args:
        model: the MuJoCo model (or a wrapper, see :func:`unwrap`).
        joint_names: the arm's joints in the model, base to tip; ``None`` finds them.
        base: the robot base body; ``None`` takes the parent of the first joint's body.
        robot_joints: the robot model's own joint names (matched by suffix).

    Raises:
        ArmNotFoundError: no or several candidate arms (the message lists them),
            or a named joint/body is missing.
    """
    model, _ = unwrap(model)
    if joint_names is None:
        cands = _by_suffix(model, robot_joints)
        how = f"by the suffixes of {list(robot_joints)}"
        if not cands:
            cands = _by_structure(model, len(robot_joints))
            how = f"as serial chains of {len(robot_joints)} hinge joints"
        if not cands:
            raise ArmNotFoundError(
                f"no arm found {how} in the MuJoCo model; pass joint_names=[...] "
                "(the arm's joints, base to tip)"
            )
        if len(cands) > 1:
            listed = "; ".join(f"{list(c)}" for c in cands)
            raise ArmNotFoundError(
                f"{len(cands)} candidate arms found {how}: {listed}. "
                "Pass joint_names=[...] to choose one"
            )
        joint_names = cands[0]
    ids = []
    for name in joint_names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, str(name))
        if jid < 0:
            raise ArmNotFoundError(f"joint_names: no joint {name!r} in the MuJoCo model")
        ids.append(jid)
    if base is None:
        bid = int(model.body_parentid[model.jnt_bodyid[ids[0]]])
    else:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(base))
        if bid < 0:
            raise ArmNotFoundError(f"base: no body named {base!r} in the MuJoCo model")
        if not _is_ancestor(model, bid, int(model.jnt_bodyid[ids[0]])):
            raise ArmNotFoundError(
                f"base: body {base!r} is not above the arm's first joint {joint_names[0]!r}"
            )
    return Arm(
        tuple(str(n) for n in joint_names),
        np.array([model.jnt_qposadr[j] for j in ids], dtype=np.int64),
        _name(model, mujoco.mjtObj.mjOBJ_BODY, bid) or "world",
        bid,
        _subtree(model, bid if bid > 0 else int(model.jnt_bodyid[ids[0]])),
    )


__all__ = ["PANDA_JOINTS", "Arm", "ArmNotFoundError", "find_arm", "unwrap"]
