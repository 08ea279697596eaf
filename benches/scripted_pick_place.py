"""Scripted pick-and-place from the TRUE object poses (no perception, no learning).

Checks that the scene and the execution primitives support reliable picking: for
each object, a top-down grasp at a collision-free part (composites: L first arm,
T stem, U base), min-jerk Cartesian segments solved by the DLS site IK, transport
to the basket, release, and the outcome from :meth:`Executor.object_location`.

Usage: ``python benches/scripted_pick_place.py [--n 20] [--dz 0.01]``
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from gdil.sim import Executor, SiteIK, cartesian_segment, random_scene, top_down

_PART = {"L": 0, "T": 1, "U": 0}


def truth_grasp(obj, pose, dz):
    """(x, y, z, yaw, width) of a top-down grasp of ``obj`` from its true pose."""
    part = obj.parts()[_PART.get(obj.kind, 0)]
    # true current pose (objects may have been nudged): transform the part centre
    g = obj.geoms[_PART.get(obj.kind, 0)]
    c = pose[:3, :3] @ np.asarray(g.pos) + pose[:3, 3]
    yaw_obj = math.atan2(pose[1, 0], pose[0, 0])
    major = yaw_obj if g.size[0] >= g.size[1] else yaw_obj + math.pi / 2
    yaw = (major + math.pi / 2) % math.pi - math.pi / 2  # tool x along the part's long side
    top = c[2] + g.size[2] / 2
    if g.type == "sphere":
        z = c[2]
    else:
        z = max(top - dz, 0.012)
    return c[0], c[1], z, yaw, part.width


def run_scene(seed, n_objects, dz=0.01, preshape=0.025):
    s = random_scene(n_objects, seed)
    ex = Executor(s)
    ik = SiteIK(s.model, s.tcp_site, s.arm_joints, q_rest=s.home)
    q, T = ex.arm_q(), ex.tcp_pose()
    drops = s.basket.drop_points(len(s.objects))
    results = {}

    def go(Tt, dur, hold=0.1):
        nonlocal q, T
        ts, qs = cartesian_segment(ik, T, Tt, dur, q, dt=0.02)
        log = ex.track(ts, qs, hold=hold)
        q, T = qs[-1], Tt
        return log

    for obj, (bx, by) in zip(s.objects, drops, strict=True):
        x, y, z, yaw, w = truth_grasp(obj, ex.object_pose(obj.name), dz)
        hit = [go(top_down(x, y, z + 0.1, yaw), 1.5).collision]
        if preshape is not None:  # open only to the part width + margin: neighbours stay clear
            ex.open_gripper(min(w + preshape, 0.08))
        hit.append(go(top_down(x, y, z, yaw), 1.0).collision)
        ex.close_gripper(w)
        held = ex.holding(obj.name)
        for Tt, dur in (
            (top_down(x, y, z + 0.2, yaw), 1.0),
            (top_down(bx, by, 0.25, yaw), 2.0),
            (top_down(bx, by, 0.14, yaw), 0.8),
        ):
            hit.append(go(Tt, dur).collision)
        ex.open_gripper(None if preshape is None else min(w + preshape, 0.08))
        go(top_down(bx, by, 0.3, 0.0), 0.8, hold=0.5)
        where = ex.object_location(obj.name)
        results[obj.name] = (where, held, [h for h in hit if h])
    return results, ex.time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--dz", type=float, default=0.01)
    ap.add_argument("--full-open", action="store_true", help="approach fully open (no preshape)")
    args = ap.parse_args()
    ok = total = tasks = 0
    t0 = time.perf_counter()
    for seed in range(args.n):
        res, _ = run_scene(1000 + seed, 3 + seed % 3, args.dz, None if args.full_open else 0.025)
        good = [v[0] == "basket" for v in res.values()]
        ok += sum(good)
        total += len(good)
        tasks += all(good)
        for name, (where, held, hits) in res.items():
            if where != "basket" or hits:
                print(f"seed {1000 + seed} {name}: {where}, held={held}, contacts={hits[:2]}")
    print(
        f"objects {ok}/{total} in the basket ({100 * ok / total:.1f} %), tasks {tasks}/{args.n}; "
        f"wall {time.perf_counter() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
