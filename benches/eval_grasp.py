"""Grasp-detection accuracy over seeded random scenes (issue 5 acceptance figures).

For each seed: build :func:`gdil.scene.random_scene` (1–6 objects, or ``--objects``),
move the wrist camera over the table, render depth, segment, detect, and score
against the true object poses (:func:`gdil.grasp.evaluate.score_detection`).
Besides the pass rates the table reports, per kind, the median lever of gravity
about the jaw axis (true centre of mass to the jaw closing line) and how many
grasps sit across a joint of a composite part.

Usage: ``python benches/eval_grasp.py [--scenes 200] [--start 1000] [--seeds 1017,1034]
[--objects N] [--noise] [--out bench-out/eval_grasp.md] [--config key=value ...]``
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--start", type=int, default=1000)
    ap.add_argument(
        "--seeds", default=None, help="comma-separated scene seeds (overrides --scenes/--start)"
    )
    ap.add_argument("--objects", type=int, default=None)
    ap.add_argument("--noise", action="store_true", help="D435-like depth noise (DepthNoise)")
    ap.add_argument("--out", default="bench-out/eval_grasp.md")
    ap.add_argument("--config", nargs="*", default=[], help="GraspConfig overrides k=v")
    ap.add_argument("--sklearn", action="store_true", help="EM by scikit-learn (reference)")
    args = ap.parse_args(argv)

    from gdil.experiments.grasp_eval import evaluate_random_scenes
    from gdil.grasp import GraspConfig, GraspDetector

    try:
        from gdil.robot import franka as robots

        robot = robots.panda()
    except (ImportError, AttributeError):
        sys.path.insert(0, str(HERE.parent / "tests"))
        from _pin_robot import PinPanda

        robot = PinPanda()
    kw = {}
    for item in args.config:
        k, v = item.split("=", 1)
        kw[k] = eval(v, {}, {})  # noqa: S307 - local benchmark script
    fitter = None
    if args.sklearn:
        from sklearn.mixture import GaussianMixture

        def fitter(x, k):
            g = GaussianMixture(
                k,
                tol=1e-4,
                max_iter=200,
                reg_covar=1e-6,
                n_init=3,
                random_state=0,
                init_params=os.environ.get("GRASP_SK_INIT", "kmeans"),
            ).fit(x)
            return g.weights_, g.means_, g.covariances_

    det = GraspDetector(robot, GraspConfig(**kw), fitter=fitter)
    if args.seeds:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    else:
        seeds = list(range(args.start, args.start + args.scenes))
    noise = None
    if args.noise:
        from gdil.perception.camera import DepthNoise

        def noise(seed: int) -> DepthNoise:
            return DepthNoise(seed=seed)

    summ = evaluate_random_scenes(det, seeds, n_objects=args.objects, noise=noise)
    text = summ.table()
    if kw:
        text += f"\n\nGraspConfig overrides: {kw}"
    bad = [s for s in summ.scores if not s.ok]
    text += f"\n\nfailures ({len(bad)}):\n" + "\n".join(f"- {s}" for s in bad[:40])
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
