"""Perception accuracy over seeded random scenes (issue 5 target: >= 98 % of 200).

For each seed: ``random_scene(1 + seed % 6, seed)``, the arm at the look-out
pose, one wrist depth image, :func:`gdil.perception.segment_depth`, scored
against the simulator's segmentation render (ground truth, evaluation only).
A scene succeeds when every object is found and no cluster mixes two objects.

Usage: ``python benches/perception_eval.py [--n 200] [--noise] [--ransac]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (headless)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gdil.perception.camera import DepthNoise
from gdil.perception.segmentation import PerceptionConfig, score_segmentation, segment_depth  # noqa: E402
from gdil.sim import random_scene  # noqa: E402
from gdil.sim.camera import (
    camera_pose,
    intrinsics,
    make_renderer,
    render_depth,
    render_segmentation,
)
from gdil.sim.look import look_pose  # noqa: E402


def evaluate(
    n_scenes: int, *, noise: bool = False, ransac: bool = False, start: int = 0, verbose=False
):
    """Return a dict of figures over seeds ``start .. start + n_scenes - 1``."""
    cfg = PerceptionConfig(plane="ransac" if ransac else "known")
    ok = 0
    t_render, t_seg, extras, failures, extra_seeds = [], [], 0, [], []
    for seed in range(start, start + n_scenes):
        scene = random_scene(1 + seed % 6, seed)
        m, d = scene.model, scene.data
        d.qpos[scene.arm_qpos_adr] = look_pose(scene)
        mujoco.mj_forward(m, d)
        K = intrinsics(m, scene.camera)
        r = make_renderer(m, K)
        render_depth(m, d, scene.camera, r)  # first frame is slow (GL warm-up)
        t0 = time.perf_counter()
        depth = render_depth(m, d, scene.camera, r)
        t_render.append(time.perf_counter() - t0)
        if noise:
            depth = DepthNoise(seed=seed)(depth)
        T = camera_pose(m, d, scene.camera)
        t0 = time.perf_counter()
        seg = segment_depth(depth, K, T, cfg)
        t_seg.append(time.perf_counter() - t0)
        gt = render_segmentation(m, d, scene.camera, r)
        r.close()
        ids = {m.body(n).id: n for n in scene.object_names}
        score = score_segmentation(seg, gt, ids)
        extras += len(score.extra)
        if score.extra:
            extra_seeds.append(seed)
        if score.ok:
            ok += 1
        else:
            failures.append((seed, score.missed, score.mixed))
            if verbose:
                print(f"seed {seed}: missed {score.missed}, mixed clusters {score.mixed}")
    return {
        "scenes": n_scenes,
        "success": ok,
        "rate": ok / n_scenes,
        "extra_clusters": extras,
        "render_depth_ms": 1000 * float(np.median(t_render)),
        "segment_ms": 1000 * float(np.median(t_seg)),
        "failures": failures,
        "extra_seeds": extra_seeds,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--noise", action="store_true", help="apply DepthNoise")
    ap.add_argument("--ransac", action="store_true", help="RANSAC table plane")
    args = ap.parse_args()
    res = evaluate(args.n, noise=args.noise, ransac=args.ransac, start=args.start, verbose=True)
    print(
        f"{res['success']}/{res['scenes']} scenes ok ({100 * res['rate']:.1f} %), "
        f"{res['extra_clusters']} extra clusters; depth render {res['render_depth_ms']:.1f} ms, "
        f"segmentation {res['segment_ms']:.1f} ms (medians); extra clusters in seeds "
        f"{res['extra_seeds']}"
    )


if __name__ == "__main__":
    main()
