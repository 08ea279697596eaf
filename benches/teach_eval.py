"""Learning from teaching recordings (issue 17): generalisation and the main job.

A stand-in for a person (``tests/learn/_teaching.py``) teaches five pick-and-place takes at
one place on the table (pauses, a hesitation, overshoots, sensor noise), written as
ROS 1 / ROS 2 bags and CSV; ``gdil teach`` segments them into demonstrations.

``--generalise`` (quick): TS-RIL stage 1 from the taught set and from the synthetic
set, rolled out to grasps on a grid over the table and drop points in the basket; per
segment the goal error, the undershoot below the grasp/release height (the descent
going into the table), the overshoot past the goal, speed dips inside a segment
(a hesitation learned into the motion) and the dimensions under the DMP amplitude
guard. Also the same taught set with the pauses left inside the segments (boundaries
at the middle of every pause), to show what trimming them buys.

``--trials N`` (long): the main job on N seeded scenes learning from the taught set
and from the synthetic one (``gdil bench`` with and without ``--demos``); prints both
SR rows and their difference.

``--variants`` (issue 22): the segmentation of the stand-in's quirky takes (overshoots,
blends, slow gripper, drift, hesitations, 30 Hz / 1 kHz, a jerk), one row each: the
worst boundary error against the script and the worst distance of a segment end point
from its via point. ``--random N``: the same over N takes mixing every quirk at random
(``_teaching.random_script``), and how many are within 0.1 s and 1 cm.

Usage: ``python benches/teach_eval.py --generalise [--trials 20 --processes 2] [--out DIR]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "learn"))

from _teaching import (  # noqa: E402
    five_scripts,
    perform,
    random_script,
    variant_scripts,
    write_csv,
    write_ros1,
    write_ros2,
)
from gdil.experiments.trials import bench, load_results  # noqa: E402
from gdil.learn.demos import SEGMENTS  # noqa: E402
from gdil.learn.recording import Recording  # noqa: E402
from gdil.learn.teaching import load_demonstration_set, teach  # noqa: E402
from gdil.plan.loop import GDIL, GDILConfig  # noqa: E402
from gdil.plan.tsril import TSRIL  # noqa: E402
from gdil.robot.franka import panda  # noqa: E402
from gdil.sim import PLACEMENT_REGION, build_scene, look_pose  # noqa: E402

WRITERS = [
    (write_ros1, "take0.bag", {}),
    (write_ros2, "take1", {}),
    (write_csv, "take2.csv", {}),
    (write_ros1, "take3.bag", {"gripper": "topic", "tf": True}),
    (write_ros2, "take4", {"gripper": "width", "tf": True, "storage": "mcap"}),
]


def record_and_teach(out: Path, robot) -> tuple[Path, list]:
    rec_dir = out / "recordings"
    rec_dir.mkdir(parents=True, exist_ok=True)
    takes = [perform(s) for s in five_scripts()]
    paths = []
    for (writer, name, opts), tk in zip(WRITERS, takes, strict=True):
        p = rec_dir / name
        if not p.exists():
            writer(p, tk, **opts)
        paths.append(p)
    res = teach(paths, out / "demos", robot=robot)
    print(res.report(), "\n")
    return out / "demos", takes


def _pause_inclusive(takes, robot) -> dict:
    """The takes cut at the middle of every pause: the pauses stay in the segments."""
    from gdil.learn.segmentation import segment
    from gdil.learn.teaching import demonstrations_from

    out: dict[str, list] = {s: [] for s in SEGMENTS}
    for k, tk in enumerate(takes):
        tr = [tk.truth[s] for s in SEGMENTS]
        edges = [tr[0][0]] + [0.5 * (a[1] + b[0]) for a, b in zip(tr, tr[1:], strict=False)]
        edges.append(tr[-1][1])
        rec = Recording(tk.t, tk.q, tk.width, name=f"take{k}")
        demos = demonstrations_from(rec, segment(rec, robot=robot, marks=edges), robot)
        for s, d in demos.items():
            out[s].append(d)
    return out


def _speed_dips(Yd: np.ndarray) -> int:
    """Speed minima below 20 % of the peak between the motion's first and last
    sample above 20 % (a stop, e.g. a learned hesitation, inside the motion)."""
    v = np.linalg.norm(Yd, axis=1)
    fast = np.flatnonzero(v >= 0.2 * v.max()) if v.max() > 0 else np.zeros(0, int)
    if len(fast) < 2:
        return 0
    body = v[fast[0] : fast[-1] + 1]
    lo = np.flatnonzero((body[1:-1] < body[:-2]) & (body[1:-1] <= body[2:])) + 1
    return int(np.sum(body[lo] < 0.2 * v.max()))


def generalise(sets: dict[str, dict], robot, start: np.ndarray) -> str:
    rng = np.random.default_rng(0)
    (x0, x1), (y0, y1) = PLACEMENT_REGION
    grasps = np.column_stack(
        [rng.uniform(x0, x1, 40), rng.uniform(y0, y1, 40), rng.uniform(0.01, 0.05, 40)]
    )
    places = np.column_stack(
        [rng.uniform(0.37, 0.53, 40), rng.uniform(-0.52, -0.40, 40), rng.uniform(0.08, 0.14, 40)]
    )
    rows = []
    for label, demos in sets.items():
        ts = TSRIL(robot).fit(demos)
        cfg = ts.config
        stats: dict[str, list] = {s: [] for s in SEGMENTS}
        for g, p in zip(grasps, places, strict=True):
            goals = ts._goals(g, p)
            y = start
            for seg in ts.segments:
                dmp = ts.dmps_[seg.name]
                goal = goals[seg.goal]
                tau = dmp.tau_ * cfg.tau_scale
                _, Y, Yd, _ = dmp.rollout(y, goal, tau=tau, duration=(1 + cfg.settle) * tau)
                d = goal - y
                along = (Y - goal) @ (d / (np.linalg.norm(d) + 1e-12))
                under = max(0.0, float(goal[2] - Y[:, 2].min())) if d[2] < 0 else 0.0
                stats[seg.name].append(
                    (
                        float(np.linalg.norm(Y[-1] - goal)),
                        under,
                        float(max(0.0, along.max())),
                        _speed_dips(Yd),
                    )
                )
                y = Y[-1]
        for s in SEGMENTS:
            a = np.asarray(stats[s])
            guard = "".join("xyz"[i] for i, g in enumerate(ts.dmps_[s].degenerate_) if g) or "-"
            rows.append(
                f"| {label} | {s} | {1e3 * a[:, 0].max():.1f} | {1e3 * a[:, 1].max():.1f} | "
                f"{1e3 * a[:, 2].max():.1f} | {int((a[:, 3] > 0).sum())}/{len(a)} | {guard} | "
                f"{ts.dmps_[s].tau_:.2f} |"
            )
    head = [
        "| demonstrations | segment | goal error max (mm) | undershoot max (mm) | "
        "overshoot max (mm) | rollouts with a stop inside | amplitude guard | τ (s) |",
        "|---|---|---:|---:|---:|---:|---|---:|",
    ]
    return "\n".join(head + rows)


def segmentation_errors(takes: dict[str, object], robot) -> tuple[str, int]:
    """Per take: the worst boundary error (s) and end-point error (mm), or the refusal."""
    from gdil.learn.segmentation import SegmentationError, segment

    rows, good = [], 0
    for name, tk in takes.items():
        rec = Recording(tk.t, tk.q, tk.width, name=name)
        try:
            seg = segment(rec, robot=robot)
        except SegmentationError as exc:
            rows.append(f"| {name} | {tk.script.rate_hz:g} | refused: {exc.reason} | | |")
            continue
        P = rec.tcp_poses(robot)[:, :3, 3]
        dt, dp, where = 0.0, 0.0, ""
        for s, (a, b) in tk.truth.items():
            got = seg.boundaries[s]
            e = max(abs(got[0] - a), abs(got[1] - b))
            dt, where = (e, s) if e > dt else (dt, where)
            for t_, v in zip(got, tk.via[s], strict=True):
                k = min(int(np.searchsorted(rec.t, t_)), len(P) - 1)
                dp = max(dp, float(np.linalg.norm(P[k] - v)))
        good += dt < 0.1 and dp < 0.01
        rows.append(f"| {name} | {tk.script.rate_hz:g} | {dt:.3f} ({where}) | {1e3 * dp:.1f} | |")
    head = [
        "| take | rate (Hz) | worst boundary error (s) | worst end-point error (mm) | |",
        "|---|---:|---|---:|---|",
    ]
    return "\n".join(head + rows), good


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="teach-eval-out")
    ap.add_argument("--generalise", action="store_true")
    ap.add_argument("--trials", type=int, default=0)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--variants", action="store_true")
    ap.add_argument("--random", type=int, default=0, metavar="N")
    args = ap.parse_args()
    out = Path(args.out)
    robot = panda()
    if args.variants or args.random:
        takes = {n: perform(s) for n, s in variant_scripts().items()} if args.variants else {}
        takes |= {f"random{k}": perform(random_script(k)) for k in range(100, 100 + args.random)}
        table, good = segmentation_errors(takes, robot)
        print(table, f"\n\n{good} of {len(takes)} takes within 0.1 s and 1 cm")
        if not (args.generalise or args.trials):
            return
    demos_dir, takes = record_and_teach(out, robot)
    if args.generalise:
        scene = build_scene([])
        start = np.asarray(robot.fk(look_pose(scene, q0=scene.home)))[:3, 3]
        synthetic = GDIL(robot, None, TSRIL(robot), GDILConfig()).demonstrations(start)
        sets = {
            "taught": load_demonstration_set(demos_dir),
            "taught, pauses kept": _pause_inclusive(takes, robot),
            "synthetic": synthetic,
        }
        print(generalise(sets, robot, start), "\n")
    if args.trials:
        rows = {}
        for label, demos in (("taught", demos_dir), ("synthetic", None)):
            bench(
                args.trials,
                variants=["gdil"],
                processes=args.processes,
                out_dir=out / f"bench-{label}",
                progress=False,
                demos=demos,
            )
            res = load_results(out / f"bench-{label}" / "results.jsonl")
            ok = [o.success for r in res for o in r.objects]
            tasks = [r.success for r in res]
            rows[label] = (100 * np.mean(ok), 100 * np.mean(tasks), len(res))
            print(
                f"{label:>9}: SR object {rows[label][0]:.1f} %, SR task {rows[label][1]:.1f} % "
                f"over {len(res)} trials"
            )
        d = rows["taught"][0] - rows["synthetic"][0]
        print(f"SR object difference (taught - synthetic): {d:+.1f} points")


if __name__ == "__main__":
    main()
