"""Perception accuracy over seeded scenes: today's tabletop and the clutter generator.

Today's scenes (issue 5 target: >= 98 % of 200): for each seed
``random_scene(1 + seed % 6, seed)``, the arm at the look-out pose, one wrist
depth image, :func:`gdil.perception.segment_depth`, scored against the
simulator's segmentation render (ground truth, evaluation only). A scene
succeeds when every object is found and no cluster mixes two objects.

Clutter (``--clutter``, issue 24 targets: >= 95 % of the objects segmented
individually, <= 2 % merged, 0 fixtures reported as objects): for each seed
:func:`gdil.sim.clutter.clutter_scene` (4-8 objects, at least half touching
a neighbour, bins, walls, mounts), the RealSense-like noise
(:meth:`gdil.perception.DepthNoise.realsense`), each method (``--methods``,
Euclidean and organized, with and without the colour image), scored per
object by :func:`gdil.perception.scoring.score_instances` (IoU >= 0.7 with
one segment; merged; over-segmented; mean IoU; fixtures reported).
Segmentation times are CPU times (``time.process_time``: the machine is
shared) of the same frames in the
same run, as medians and as a ratio to Euclidean clustering; ``--sizes``
renders the same scenes at other resolutions for the timing.

Usage::

    python benches/perception_eval.py [--n 200] [--noise] [--ransac]
    python benches/perception_eval.py --clutter [--n 200] [--sizes 640x480,1280x720]
        [--methods euclidean,organized,organized+rgb] [--clean] [--cache DIR]

A method ``+numpy`` (e.g. ``organized+numpy``, ``organized+rgb+numpy``) runs the
organised segmentation without its Rust kernels (the numpy reference they match
bit for bit), for timing them side by side in one run.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (headless)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gdil.perception import DepthNoise, Intrinsics, _kernels  # noqa: E402
from gdil.perception.scoring import score_instances  # noqa: E402
from gdil.perception.segmentation import (  # noqa: E402
    PerceptionConfig,
    score_segmentation,
    segment_depth,
)
from gdil.sim import clutter_scene, random_scene  # noqa: E402
from gdil.sim.camera import (  # noqa: E402
    camera_pose,
    intrinsics,
    make_renderer,
    render_depth,
    render_segmentation,
)
from gdil.sim.look import look_frame, look_pose  # noqa: E402


def evaluate(
    n_scenes: int,
    *,
    noise: bool = False,
    ransac: bool = False,
    start: int = 0,
    verbose=False,
    method: str = "euclidean",
):
    """Today's scenes: a dict of figures over seeds ``start .. start + n_scenes - 1``."""
    cfg = PerceptionConfig(plane="ransac" if ransac else "known", method=method)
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


# ------------------------------------------------------------------ clutter


def clutter_frame(seed: int, size: tuple[int, int] = (640, 480), cache: Path | None = None):
    """The clean wrist frame of clutter scene ``seed`` at the look-out pose: a dict of
    depth, rgb, body ids (ground truth), the robot's pixels, K, ^B T_C, object and
    fixture ids (the table is body 0 with the floor). Cached as ``.npz`` in ``cache``."""
    path = None if cache is None else cache / f"{seed}_{size[0]}x{size[1]}.npz"
    if path is not None and path.exists():
        f = np.load(path)
        out = {k: f[k] for k in f.files}
    else:
        scene = clutter_scene(seed)
        m = scene.model
        f = look_frame(scene, size)  # the arm at its look-out pose, one renderer
        K = f.intrinsics
        out = {
            "depth": f.depth,
            "rgb": f.rgb,
            "body": f.body,
            "robot": f.robot,
            "T": f.T_base_cam,
            "K": np.array([K.fx, K.fy, K.cx, K.cy, K.width, K.height]),
            "obj_ids": np.array([m.body(n).id for n in scene.object_names]),
            "obj_names": np.array(scene.object_names),
            "fx_ids": np.array([0] + [m.body(n).id for n in scene.fixture_names]),
            "fx_names": np.array(("table", *scene.fixture_names)),
        }
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(path, **out)
    k = out["K"]
    out["intrinsics"] = Intrinsics(k[0], k[1], k[2], k[3], int(k[4]), int(k[5]))
    return out


def _method(name: str) -> tuple[PerceptionConfig, bool, bool]:
    """``method[+rgb][+numpy]``: the config, whether the colour image is given, and
    whether the Rust kernels run (``+numpy``: the numpy reference, for timing them)."""
    base, *extra = name.split("+")
    return PerceptionConfig(method=base), "rgb" in extra, "numpy" not in extra


def evaluate_clutter(
    n_scenes: int,
    *,
    start: int = 0,
    methods=("euclidean", "organized", "organized+rgb"),
    sizes=((640, 480),),
    noise: bool = True,
    cache: Path | None = None,
    verbose: bool = False,
) -> dict:
    """Clutter scenes: per method, the object figures (first size) and the CPU times per size."""
    res: dict = {
        m: {
            "objects": 0,
            "individual": 0,
            "merged": 0,
            "split": 0,
            "iou_sum": 0.0,
            "fixtures": 0,
            "hidden": 0,
            "partial": 0,
            "extra": 0,
            "times": {s: [] for s in sizes},
        }
        for m in methods
    }
    for seed in range(start, start + n_scenes):
        for si, size in enumerate(sizes):
            f = clutter_frame(seed, size, cache)
            K = f["intrinsics"]
            depth = DepthNoise.realsense(seed=seed)(f["depth"], K) if noise else f["depth"]
            objects = dict(zip(f["obj_ids"].tolist(), f["obj_names"].tolist(), strict=True))
            fixtures = dict(zip(f["fx_ids"].tolist(), f["fx_names"].tolist(), strict=True))
            for name in methods:
                cfg, use_rgb, _kernels.ENABLED = _method(name)
                rgb = f["rgb"] if use_rgb else None
                t0 = time.process_time()
                seg = segment_depth(depth, K, f["T"], cfg, exclude=f["robot"], rgb=rgb)
                res[name]["times"][size].append(time.process_time() - t0)
                _kernels.ENABLED = True
                if si:
                    continue
                sc = score_instances(
                    seg, f["body"], objects, fixtures=fixtures, valid=(depth > 0) & ~f["robot"]
                )
                r = res[name]
                r["objects"] += len(sc.iou)
                r["individual"] += len(sc.individual())
                r["merged"] += len(sc.merged)
                r["split"] += len(sc.split)
                r["iou_sum"] += sum(sc.iou.values())
                r["fixtures"] += len(sc.fixtures)
                r["extra"] += len(sc.extra)
                r["hidden"] += len(sc.hidden)
                r["partial"] += sum(sc.partial.values())
                if verbose and (len(sc.individual()) < len(sc.iou) or sc.fixtures or sc.merged):
                    low = {k: round(v, 2) for k, v in sc.iou.items() if v < 0.7}
                    print(
                        f"{name} seed {seed}: IoU<0.7 {low} merged {sc.merged} "
                        f"fixtures {len(sc.fixtures)}"
                    )
    return res


def _clutter_report(res: dict, sizes, n: int, noise: bool) -> str:
    base = next(iter(res))
    lines = [
        f"{n} clutter scenes, {'RealSense-like noise' if noise else 'clean depth'}:",
        "",
        "| method | objects | IoU >= 0.7 (%) | merged (%) | over-segmented (%) | mean IoU | "
        "fixtures reported | " + " | ".join(f"CPU ms {w}x{h} (x {base})" for w, h in sizes) + " |",
        "|---|---:|---:|---:|---:|---:|---:|" + "---:|" * len(sizes),
    ]
    for name, r in res.items():
        cells = []
        for s in sizes:
            t = 1000 * float(np.median(r["times"][s]))
            ratio = float(np.median(r["times"][s])) / float(np.median(res[base]["times"][s]))
            cells.append(f"{t:.0f} ({ratio:.2f})")
        obj = max(r["objects"], 1)
        lines.append(
            f"| {name} | {r['objects']} | {100 * r['individual'] / obj:.1f} | "
            f"{100 * r['merged'] / obj:.1f} | {100 * r['split'] / obj:.1f} | "
            f"{r['iou_sum'] / obj:.3f} | {r['fixtures']} | " + " | ".join(cells) + " |"
        )
    hidden = next(iter(res.values()))["hidden"]
    lines += ["", f"({hidden} objects with fewer than 100 visible pixels left out)"]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--noise", action="store_true", help="today's scenes: apply DepthNoise")
    ap.add_argument("--ransac", action="store_true", help="today's scenes: RANSAC table plane")
    ap.add_argument("--clutter", action="store_true", help="the clutter generator (issue 24)")
    ap.add_argument(
        "--methods",
        default=None,
        help="clutter: the methods compared (default euclidean,organized,organized+rgb); "
        "today's scenes: the first one (default euclidean)",
    )
    ap.add_argument(
        "--sizes", default="640x480", help="clutter: resolutions, e.g. 640x480,1280x720"
    )
    ap.add_argument("--clean", action="store_true", help="clutter: no depth noise")
    ap.add_argument("--cache", type=Path, help="clutter: keep the rendered frames here")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    args.method_set = args.methods is not None
    if args.methods is None:
        args.methods = "euclidean,organized,organized+rgb"
    if args.clutter:
        sizes = tuple(tuple(int(v) for v in s.split("x")) for s in args.sizes.split(","))
        methods = tuple(args.methods.split(","))
        res = evaluate_clutter(
            args.n,
            start=args.start,
            methods=methods,
            sizes=sizes,
            noise=not args.clean,
            cache=args.cache,
            verbose=args.verbose,
        )
        print(_clutter_report(res, sizes, args.n, not args.clean))
        return
    res = evaluate(
        args.n,
        noise=args.noise,
        ransac=args.ransac,
        start=args.start,
        verbose=True,
        method=args.methods.split(",")[0] if args.method_set else "euclidean",
    )
    print(
        f"{res['success']}/{res['scenes']} scenes ok ({100 * res['rate']:.1f} %), "
        f"{res['extra_clusters']} extra clusters; depth render {res['render_depth_ms']:.1f} ms, "
        f"segmentation {res['segment_ms']:.1f} ms (medians); extra clusters in seeds "
        f"{res['extra_seeds']}"
    )


if __name__ == "__main__":
    main()
