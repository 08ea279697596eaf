"""Grasp-detection speed: one object from its points, a 6-object scene from depth.

Targets (issue 5): one object < 5 ms, a full 6-object scene from the depth image
to ranked grasps < 100 ms. No peer implementation exists (peer "—").

Run alone: ``python benches/compare_grasp.py [--quick]``.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from compare import Row, median_time  # noqa: E402


def _robot():
    try:
        from gdil.robot import franka as robots

        return robots.panda(), "gdil.Robot"
    except (ImportError, AttributeError):
        sys.path.insert(0, str(HERE.parent / "tests" / "grasp"))
        from _pin_robot import PinPanda

        return PinPanda(), "pinocchio stand-in"


def _box(rng, center, size, yaw, spacing=0.002):
    lx, ly, lz = size
    u, v = np.meshgrid(
        np.arange(-lx / 2, lx / 2, spacing), np.arange(-ly / 2, ly / 2, spacing), indexing="ij"
    )
    c, s = math.cos(yaw), math.sin(yaw)
    x = center[0] + c * u - s * v
    y = center[1] + s * u + c * v
    return np.column_stack([x.ravel(), y.ravel(), np.full(u.size, lz)])


def cpu_time(fn, n: int = 20) -> float:
    """CPU time per call (process_time): robust to other load on a shared machine."""
    import time

    fn()
    t0 = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - t0) / n


def run(quick: bool = False) -> list[Row]:
    import mujoco
    from gdil.grasp import GraspConfig, GraspDetector
    from gdil.perception.segmentation import segment_depth
    from gdil.robot.franka import PANDA_Q_HOME
    from gdil.sim import random_scene
    from gdil.sim.camera import camera_pose, intrinsics, make_renderer, render_depth
    from gdil.sim.look import look_pose

    robot, rname = _robot()
    fitter = None
    try:
        from gdil.learn.gmm import GaussianMixture  # noqa: F401
    except ImportError:
        sys.path.insert(0, str(HERE.parent / "tests" / "grasp"))
        from _grasp_shapes import em_shim

        fitter = em_shim()
        rname += ", NumPy EM shim"
    det = GraspDetector(robot, GraspConfig(), fitter=fitter)
    q = PANDA_Q_HOME.copy()
    rng = np.random.default_rng(0)
    rows = []
    repeat = 3 if quick else 7
    cases = {
        "box 5x3 cm (K=1)": _box(rng, (0.5, 0.05), (0.05, 0.03, 0.04), 0.4),
        "bar 16x3 cm (K>=2)": _box(rng, (0.5, 0.05), (0.16, 0.03, 0.03), 0.4),
    }
    for name, pts in cases.items():
        o = det.detect_object(pts, q)
        t = median_time(lambda pts=pts: det.detect_object(pts, q), repeat=repeat)
        c = cpu_time(lambda pts=pts: det.detect_object(pts, q))
        rows.append(
            Row(
                f"grasp: one object, {name}, {len(pts)} pts",
                t,
                "—",
                None,
                f"K={o.K}; CPU {c * 1e3:.2f} ms; {rname}",
            )
        )
    # full scene from the depth image
    scene = random_scene(6, 0)
    qs = look_pose(scene)
    scene.data.qpos[scene.arm_qpos_adr] = qs
    mujoco.mj_forward(scene.model, scene.data)
    K = intrinsics(scene.model, scene.camera)
    renderer = make_renderer(scene.model, K)
    depth = render_depth(scene.model, scene.data, scene.camera, renderer)
    T = camera_pose(scene.model, scene.data, scene.camera)

    def pipeline():
        seg = segment_depth(depth, K, T)
        return det.detect(seg.objects, qs)

    res = pipeline()
    t_seg = median_time(lambda: segment_depth(depth, K, T), repeat=repeat)
    objs = segment_depth(depth, K, T).objects
    t_det = median_time(lambda: det.detect(objs, qs), repeat=repeat)
    t_all = median_time(pipeline, repeat=repeat)
    c_all = cpu_time(pipeline, 5)
    c_seg = cpu_time(lambda: segment_depth(depth, K, T), 5)
    c_det = cpu_time(lambda: det.detect(objs, qs), 5)
    ks = ",".join(str(o.K) for o in res.objects)
    rows.append(
        Row(
            "grasp: 6-object scene, depth → ranked grasps",
            t_all,
            "—",
            None,
            f"K={ks}; CPU {c_all * 1e3:.1f} ms; {rname}",
        )
    )
    rows.append(
        Row(
            "grasp: 6-object scene, perception only",
            t_seg,
            "—",
            None,
            f"segment_depth; CPU {c_seg * 1e3:.1f} ms",
        )
    )
    rows.append(
        Row("grasp: 6-object scene, detection only", t_det, "—", None, f"CPU {c_det * 1e3:.1f} ms")
    )
    return rows


if __name__ == "__main__":
    for r in run("--quick" in sys.argv):
        print(f"{r.case:55s} {r.gdil_s * 1e3:9.2f} ms   {r.note}")
