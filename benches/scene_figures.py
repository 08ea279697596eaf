"""Scene, camera and execution figures: render times, step rate, scripted-grasp slip.

Usage: ``python benches/scene_figures.py``
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (headless)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gdil.perception.segmentation import segment_depth  # noqa: E402
from gdil.sim import (
    Executor,
    SiteIK,
    bar,
    box,
    build_scene,
    cartesian_segment,
    cylinder,
    look_pose,
    random_scene,
    top_down,
)
from gdil.sim.camera import (
    camera_pose,
    intrinsics,
    make_renderer,
    render_depth,
    render_rgb,
    render_segmentation,
)


def _median(fn, n=10):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000 * float(np.median(ts))


def render_figures():
    s = random_scene(6, 0)
    m, d = s.model, s.data
    d.qpos[s.arm_qpos_adr] = look_pose(s)
    mujoco.mj_forward(m, d)
    K = intrinsics(m, s.camera)
    t0 = time.perf_counter()
    r = make_renderer(m, K)
    t_ctx = 1000 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    render_depth(m, d, s.camera, r)
    t_first = 1000 * (time.perf_counter() - t0)
    depth = render_depth(m, d, s.camera, r)
    T = camera_pose(m, d, s.camera)
    out = {
        "renderer_create_ms": t_ctx,
        "first_depth_ms": t_first,
        "depth_ms": _median(lambda: render_depth(m, d, s.camera, r)),
        "rgb_ms": _median(lambda: render_rgb(m, d, s.camera, r)),
        "segmentation_render_ms": _median(lambda: render_segmentation(m, d, s.camera, r)),
        "segment_depth_ms (6 objects)": _median(lambda: segment_depth(depth, K, T)),
        "look_pose_ms": _median(lambda: look_pose(s)),
        "build_scene_ms (6 objects)": _median(lambda: random_scene(6, 1), 5),
    }
    r.close()
    ex = Executor(s)
    t0 = time.perf_counter()
    ex.settle(2.0)
    out["idle_steps_per_s"] = 1000 / (time.perf_counter() - t0)
    return out


def pick_slip(obj, width, lift=0.2, hold=2.0):
    """Scripted top-down pick; slip = COM motion in the TCP frame after the close (m)."""
    s = build_scene([obj])
    ex = Executor(s)
    ik = SiteIK(s.model, s.tcp_site, s.arm_joints, q_rest=s.home)
    c = s.object_pose(obj.name)[:3, 3]
    zg = max(c[2] + obj.height / 2 - 0.015, 0.012)
    poses = [top_down(c[0], c[1], zg + 0.1, obj.yaw), top_down(c[0], c[1], zg, obj.yaw)]
    q, T = s.home, ik.fk(s.home)
    for Tt, dur in zip(poses, (1.5, 1.0), strict=True):
        ts, qs = cartesian_segment(ik, T, Tt, dur, q)
        ex.track(ts, qs, hold=0.2)
        q, T = qs[-1], Tt
    ex.close_gripper(width)
    rel0 = np.linalg.inv(ex.tcp_pose()) @ ex.object_pose(obj.name)
    ts, qs = cartesian_segment(ik, T, top_down(c[0], c[1], zg + lift, obj.yaw), 1.0, q)
    t0 = time.perf_counter()
    log = ex.track(ts, qs, hold=hold)
    rate = len(log.t) / (time.perf_counter() - t0)
    rel1 = np.linalg.inv(ex.tcp_pose()) @ ex.object_pose(obj.name)
    return 1000 * np.linalg.norm(rel1[:3, 3] - rel0[:3, 3]), log.max_error, rate


def main() -> None:
    for k, v in render_figures().items():
        print(f"{k:32s} {v:10.1f}")
    for obj, w in (
        (box("o", (0.04, 0.04, 0.04), x=0.5, y=0.1, yaw=0.3, mass=0.2), 0.04),
        (cylinder("o", 0.02, 0.07, x=0.45, y=-0.1, mass=0.1), 0.04),
        (bar("o", 0.16, 0.03, 0.03, x=0.55, y=0.05, yaw=0.5, mass=0.15), 0.03),
    ):
        slip, err, rate = pick_slip(obj, w)
        print(
            f"{obj.kind:8s} slip after lift 0.2 m + 2 s hold {slip:6.3f} mm, "
            f"max tracking error {err:.4f} rad, {rate:,.0f} control steps/s (grasped)"
        )


if __name__ == "__main__":
    main()
