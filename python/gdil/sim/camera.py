"""Grasp detection straight from a MuJoCo camera: depth → object points → grasps.

Uses :func:`gdil.perception.observe` (depth rendering, Eq. 27 back-projection,
base-frame transform, table removal, Euclidean clustering), so it works with any
MuJoCo model + data + camera name, not only :mod:`gdil.scene`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .detector import DetectionResult, GraspDetector


def arm_qpos(model: Any, data: Any, joint_names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Read the arm configuration from ``data`` by joint names, shape (n,)."""
    import mujoco

    q = []
    for name in joint_names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            from ..errors import InvalidInputError

            raise InvalidInputError(f"joint {name!r} not found in the MuJoCo model")
        q.append(float(data.qpos[model.jnt_qposadr[jid]]))
    return np.array(q)


def detect_from_camera(
    detector: GraspDetector,
    model: Any,
    data: Any,
    camera: str | int,
    q_current: Any = None,
    *,
    perception: Any = None,
    renderer: Any = None,
    base: str | None = None,
    noise: Any = None,
    joint_names: list[str] | tuple[str, ...] | None = None,
) -> DetectionResult:
    """Render ``camera``'s depth, segment the objects and detect their grasps.

    Args:
        detector: the :class:`GraspDetector`.
        model, data: MuJoCo model and (forward-evaluated) data.
        camera: camera name or id (e.g. the wrist camera ``"wrist"``).
        q_current: arm configuration, shape (n,); ``None`` reads it from ``data``
            through ``joint_names`` (default: the robot's joint names).
        perception: :class:`gdil.perception.PerceptionConfig` (table, workspace, clustering).
        renderer: a reusable ``mujoco.Renderer`` (saves ~0.3 s of set-up per call).
        base: robot base body (default ``panda_link0`` when present).
        noise: optional depth-noise callable (e.g. :class:`gdil.camera.DepthNoise`).

    Returns:
        :class:`DetectionResult`; ``extras["observation"]`` holds the depth image,
        intrinsics, camera pose and segmentation, ``extras["perception_s"]`` its time.
    """
    import time

    from ..perception import observe

    t0 = time.perf_counter()
    obs = observe(model, data, camera, perception, renderer=renderer, base=base, noise=noise)
    t1 = time.perf_counter()
    if q_current is None:
        names = joint_names
        if names is None:
            names = getattr(detector.robot, "joint_names", None)
            names = names() if callable(names) else names
        q_current = arm_qpos(model, data, list(names))
    res = detector.detect(obs.objects, q_current)
    res.extras["observation"] = obs
    res.extras["perception_s"] = t1 - t0
    res.extras["total_s"] = time.perf_counter() - t0
    return res
