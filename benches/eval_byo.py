"""Grasp detection on a foreign MuJoCo scene with gdil's defaults (issue 14).

Each seeded layout is built by ``tests/sim/_foreign_scene.py`` (a prefixed Panda on a
pedestal, the table 0.112 m below its base, a camera without resolution,
negative-alpha marker sites): near-square boxes (sides 40–44 mm) at random yaw,
a pair of boxes 5 mm apart and a thin-walled open carton, seen from the wrist
camera. ``gdil.detect_from_camera(detector, model, data, camera)`` runs with
nothing else given. Reported: objects found separately / present, grasp centre
error (to the true footprint centre) and yaw error modulo 90° (a rectangle's
faces).

``--loop`` runs the whole GD-IL loop (a fresh :func:`gdil.experiments.build_gdil` per
layout, as the bench's trials do) on each layout through the environment seam
(``_foreign_scene.ForeignEnvironment``: the camera is real, the motions kinematic) and
reports each task's planning CT, split into the look-posture search and the rest, with
the search's IK solves (issue 23). ``--no-cache`` forgets the look posture before each
layout (every task pays the search).

    python benches/eval_byo.py [--layouts 10] [--noise] [--loop [--no-cache] [--objects N]]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sim"))

import _foreign_scene as fs  # noqa: E402
import gdil  # noqa: E402
from gdil.perception import DepthNoise, score_segmentation  # noqa: E402
from gdil.sim import camera as cam  # noqa: E402


def _layout(rng: np.random.Generator) -> list[fs.ForeignObject]:
    objs: list[fs.ForeignObject] = []

    def free(c, r):
        return all(math.hypot(c[0] - o.center[0], c[1] - o.center[1]) > r + 0.045 for o in objs)

    yaw = float(rng.uniform(-math.pi, math.pi))
    cx, cy = float(rng.uniform(0.47, 0.6)), float(rng.uniform(-0.08, 0.08))
    off = 0.5 * (0.042 + 0.005)
    for s, tag in ((-1, "a"), (1, "b")):
        c = (cx + s * off * math.cos(yaw), cy + s * off * math.sin(yaw))
        objs.append(fs.ForeignObject(f"pair_{tag}", "box", c, (0.042, 0.041, 0.04), yaw))
    kinds = ["carton"] + ["box"] * 4
    for i, kind in enumerate(kinds):
        for _ in range(200):
            c = (float(rng.uniform(0.38, 0.7)), float(rng.uniform(-0.17, 0.17)))
            if free(c, 0.035):
                break
        else:
            continue
        if kind == "carton":
            size = (0.041, 0.06, 0.07)
        else:
            a = 0.04
            size = (a * float(rng.uniform(1.0, 1.1)), a, float(rng.uniform(0.035, 0.05)))
        objs.append(
            fs.ForeignObject(f"{kind}{i}", kind, c, size, float(rng.uniform(-math.pi, math.pi)))
        )
    return objs


def run_loops(layouts: int, seed: int, cache: bool = True, objects: int | None = None) -> None:
    """The GD-IL loop on ``layouts`` foreign layouts: per-task CT and the look posture's share."""
    from gdil.experiments.factory import build_gdil
    from gdil.plan.look_posture import clear_look_posture_cache

    rows = []
    for k in range(layouts):
        if not cache:
            clear_look_posture_cache()
        objs = _layout(np.random.default_rng(seed + k))[:objects]
        s = fs.build_foreign_scene(objs, look_at=(0.54, 0.0))
        loop = build_gdil("gdil")
        spent: list[float] = []
        search = loop.look_posture

        def timed(q, search=search, spent=spent):
            t0 = time.perf_counter()
            out = search(q)
            spent.append(time.perf_counter() - t0)
            return out

        loop.look_posture = timed  # type: ignore[method-assign]
        env = fs.ForeignEnvironment(s, loop.robot)
        try:
            log = loop.run(env, fs.ForeignJudge(env), record=False)
        finally:
            env.close()
        lp = loop.look_posture_
        solves = int(lp.starts.solves.sum()) if lp is not None else 0
        plans = sum(p.plan_s for p in log.picks)
        placed = sum(o.success for o in log.outcomes)
        rows.append((log.ct_s, sum(spent), plans, len(log.picks)))
        print(
            f"  layout {k}: CT {log.ct_s:.3f} s (look posture {sum(spent):.3f} s, "
            f"{solves} IK solves; {len(log.picks)} plans {plans:.3f} s), "
            f"{placed}/{len(log.outcomes)} placed"
        )
    ct = np.array([r[0] for r in rows])
    look = np.array([r[1] for r in rows])
    print(f"{layouts} layouts, look posture {'cached' if cache else 'searched every task'}:")
    per_pick = (ct - look) / np.maximum(1, [r[3] for r in rows])
    print(f"  per-task CT mean {ct.mean():.3f} s, worst {ct.max():.3f} s")
    print(f"  per-pick CT without the look posture mean {per_pick.mean():.3f} s")
    print(f"  look posture {look.sum():.3f} s = {100 * look.sum() / ct.sum():.1f} % of CT")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", action="store_true", help="D435-like depth noise")
    ap.add_argument("--loop", action="store_true", help="run the GD-IL loop (per-task CT)")
    ap.add_argument("--no-cache", action="store_true", help="with --loop: search every task")
    ap.add_argument("--objects", type=int, default=None, help="with --loop: first N objects")
    args = ap.parse_args()
    if args.loop:
        run_loops(args.layouts, args.seed, cache=not args.no_cache, objects=args.objects)
        return
    det = gdil.GraspDetector(gdil.robots.panda())
    found = present = 0
    centre, yaw_box, yaw_carton, table = [], [], [], []
    for k in range(args.layouts):
        rng = np.random.default_rng(args.seed + k)
        s = fs.build_foreign_scene(_layout(rng), look_at=(0.54, 0.0))
        noise = DepthNoise(seed=k) if args.noise else None
        res = gdil.detect_from_camera(det, s.model, s.data, s.camera, noise=noise)
        obs = res.extras["observation"]
        table.append(abs(obs.table_height - s.table_z_base))
        K = obs.intrinsics
        gt = cam.render_segmentation(s.model, s.data, s.camera, width=K.width, height=K.height)
        ids = {s.model.body(o.name).id: o.name for o in s.objects}
        score = score_segmentation(obs.segmentation, gt, ids)
        present += len(s.objects)
        found += len(score.found) - len(score.mixed)
        for o in s.objects:
            g = min(res.grasps, key=lambda g: math.hypot(g.x - o.center[0], g.y - o.center[1]))
            centre.append(1e3 * math.hypot(g.x - o.center[0], g.y - o.center[1]))
            if centre[-1] > 5:
                print(f"  layout {k}: {o.name} grasp {centre[-1]:.1f} mm off (K={g.K})")
            err = math.degrees(fs.yaw_error_mod90(g.theta, o.yaw))
            (yaw_box if o.kind == "box" else yaw_carton).append(err)
    c, yb, yc = np.array(centre), np.array(yaw_box), np.array(yaw_carton)
    print(f"{args.layouts} layouts{' with DepthNoise' if args.noise else ''}:")
    print(f"  found separately {found}/{present} ({100 * found / present:.1f} %)")
    print(f"  table height error max {1e3 * max(table):.2f} mm")
    print(f"  centre error median {np.median(c):.2f} mm, max {c.max():.2f} mm")
    print(f"  box yaw error (mod 90°) median {np.median(yb):.2f}°, max {yb.max():.2f}°")
    print(f"  carton yaw error median {np.median(yc):.2f}°, max {yc.max():.2f}°")


if __name__ == "__main__":
    main()
