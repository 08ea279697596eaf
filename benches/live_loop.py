"""The live loop (``gdil ros sim`` + ``gdil ros node``) against ``gdil bench`` on the same seeds.

For every seed: one ``gdil ros sim --seed S`` (the scene of ``gdil bench``'s
trial S, 3–5 objects) and one ``gdil ros node --pick-all`` on a private
roscore; the simulator's truth at the end says which objects are in the
basket. Then the same seed's offline trial (``gdil.experiments.run_trial``,
what ``gdil bench`` runs). Reports the success rates side by side (per object
and per task, with the node's own blind judgement beside the truth), CT and
ET, and the latency the live loop adds to each pick on top of CT (the live
view's share of the loop's thread, the first goal's points from where the arm
is and its dispatch, sent → accepted by the controller) with where it goes
(the node's and the simulator's own timings); beside it the look's
perception, which CT holds (tf, self filter, segmentation), and the wait for
a fresh camera frame (sensing).

Usage: ``python benches/live_loop.py [--seeds 20] [--first-seed 0] [--speed 0]
[--out bench-out/live]`` (needs ROS 1: see README "On a robot (ROS 1)").
Rows go to ``OUT/results.jsonl`` as they finish (a rerun skips done seeds).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(p: subprocess.Popen, timeout: float = 20.0) -> None:
    try:
        os.killpg(p.pid, signal.SIGINT)
        p.wait(timeout)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(5)


#: the processes started here, stopped on the way out whatever happens (a Ctrl-C too)
RUNNING: list[subprocess.Popen] = []


def _gdil(args: list[str], env: dict, log: Path, out=subprocess.PIPE) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-m", "gdil", *args],
        env=env,
        stdout=out,
        stderr=open(log, "w"),  # noqa: SIM115 - closed with the process
        text=True,
        start_new_session=True,
    )
    RUNNING.append(p)
    return p


def live_trial(seed: int, env: dict, out: Path, speed: float) -> dict:
    """One seed on the live loop: the node's report and the simulator's truth."""
    sim = _gdil(
        ["ros", "sim", "--seed", str(seed), "--speed", str(speed)], env, out / f"sim{seed}.err"
    )
    t0 = time.monotonic()
    node = _gdil(["ros", "node", "--pick-all", "_wait:=120"], env, out / f"node{seed}.err")
    try:
        report_line, _ = node.communicate(timeout=1800)
    except subprocess.TimeoutExpired:
        _stop(node)
        report_line = ""
    wall = time.monotonic() - t0
    _stop(sim)
    truth_line = sim.stdout.read() if sim.stdout else ""
    report = json.loads(report_line.strip().splitlines()[-1]) if report_line.strip() else {}
    truth = json.loads(truth_line.strip().splitlines()[-1]) if truth_line.strip() else {}
    return {
        "seed": seed,
        "node": report,
        "truth": truth,
        "wall_s": wall,
        "node_status": node.returncode,
    }


def bench_trial(seed: int) -> dict:
    """The same seed offline (gdil bench's trial)."""
    from gdil.experiments.trial import run_trial

    r = run_trial(seed)
    return {
        "outcomes": {o.name: o.reason or "basket" for o in r.objects},
        "ct_s": r.ct_s,
        "et_s": r.et_s,
        "manipulability": r.manipulability,
        "rmse_mm": 1e3 * r.rmse_m,
    }


def report(rows: list[dict]) -> str:
    def sr(placed: list[int], total: list[int]) -> tuple[float, float]:
        p, t = np.asarray(placed), np.asarray(total)
        return 100 * p.sum() / max(1, t.sum()), 100 * float(np.mean(p == t)) if len(t) else 0.0

    n_obj = [len(r["truth"].get("objects", [])) for r in rows]
    live_true = [
        sum(o["location"] == "basket" for o in r["truth"].get("objects", [])) for r in rows
    ]
    live_own = [r["node"].get("placed", 0) for r in rows]
    bench = [sum(v == "basket" for v in r["bench"]["outcomes"].values()) for r in rows]
    bench_n = [len(r["bench"]["outcomes"]) for r in rows]
    (lo, lt), (oo, ot), (bo, bt) = sr(live_true, n_obj), sr(live_own, n_obj), sr(bench, bench_n)
    lat = np.concatenate([r["node"].get("latency_ms", []) for r in rows] or [[]])
    selff = np.concatenate([r["node"].get("self_filter_ms", []) for r in rows] or [[]])
    seg = np.concatenate([r["node"].get("segmentation_ms", []) for r in rows] or [[]])
    wait = np.concatenate([r["node"].get("frame_wait_ms", []) for r in rows] or [[]])
    disp = np.concatenate([r["node"].get("dispatch_ms", []) for r in rows] or [[]])

    def cat(side: str, key: str, sub: str | None = None) -> np.ndarray:
        vals = [
            (r[side].get(key, {}) if sub is None else r[side].get(key, {}).get(sub, []))
            for r in rows
        ]
        return np.concatenate([np.asarray(v, dtype=float) for v in vals] or [np.zeros(0)])

    def med(x: np.ndarray) -> str:
        return f"{np.median(x):.1f}" if len(x) else "–"

    loop_wait = cat("truth", "accept_ms", "wait")  # (a simulator that checked goals in its loop)
    breakdown = (
        "Where it goes (medians, ms): the live view on the loop's thread per look "
        f"{med(cat('node', 'view_detection_ms'))}, per plan {med(cat('node', 'view_plan_ms'))}; "
        f"the goal's message built and handed to rospy {med(cat('node', 'send_ms'))}; in the "
        + (
            f"simulator, the goal waiting for its loop {med(loop_wait)}, "
            if len(loop_wait)
            else "simulator, "
        )
        + f"its conversion {med(cat('truth', 'accept_ms', 'convert'))}, the limit check "
        f"{med(cat('truth', 'accept_ms', 'check'))}, the acceptance "
        f"{med(cat('truth', 'accept_ms', 'accept'))}; the rest of the dispatch is the way there "
        "and back (rospy's threads, TCP, actionlib's status). Before the send, each goal's "
        f"points from where the arm is {med(cat('node', 'part_goal_ms'))} (the first goal's "
        "count)."
    )

    def ct_obj(key: str) -> float:
        ct = [r[key]["ct_s"] for r in rows if key in r and r[key]]
        n = [max(1, n) for n in (n_obj if key == "node" else bench_n)]
        return float(np.sum(ct) / np.sum(n[: len(ct)]))

    lines = [
        f"Seeds {rows[0]['seed']}–{rows[-1]['seed']} ({len(rows)} tasks, {sum(n_obj)} objects)",
        "",
        "| | SR object (%) | SR task (%) | CT/object (s) | ET (s) | D | RMSE (mm) |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| live (sim + node), the simulator's truth | {lo:.1f} | {lt:.1f} | {ct_obj('node'):.3f} "
        f"| {np.mean([r['node'].get('et_s', np.nan) for r in rows]):.1f} "
        f"| {np.nanmean([r['node'].get('manipulability', np.nan) for r in rows]):.3f} "
        f"| {np.nanmean([r['node'].get('rmse_mm', np.nan) for r in rows]):.2f} |",
        f"| live, the node's own judgement | {oo:.1f} | {ot:.1f} | | | | |",
        f"| gdil bench (offline) | {bo:.1f} | {bt:.1f} | {ct_obj('bench'):.3f} "
        f"| {np.mean([r['bench']['et_s'] for r in rows]):.1f} "
        f"| {np.mean([r['bench']['manipulability'] for r in rows]):.3f} "
        f"| {np.mean([r['bench']['rmse_mm'] for r in rows]):.2f} |",
        "",
        f"SR difference (live − bench): {lo - bo:+.1f} points per object, {lt - bt:+.1f} per task.",
        "",
        "Added latency per pick on top of CT (ms): "
        + (
            f"median {np.median(lat):.1f}, p90 {np.percentile(lat, 90):.1f}, max {lat.max():.1f} "
            f"({len(lat)} picks; the live view on the loop's thread, the first goal's points "
            f"and its dispatch, sent → accepted: median {np.median(disp):.1f} over all goals). "
            f"In CT, as the "
            f"simulator's: tf + self filter median {np.median(selff):.1f}, segmentation median "
            f"{np.median(seg):.1f}. Sensing, not CT: the wait for a fresh frame (the camera's "
            f"period) median {np.median(wait):.1f}"
            if len(lat)
            else "no picks"
        ),
        "",
        breakdown,
        "",
        "| seed | objects | live (truth) | live (own) | bench | live failures | bench failures |",
        "|---:|---:|---:|---:|---:|---|---|",
    ]
    for r, n, a, b, c in zip(rows, n_obj, live_true, live_own, bench, strict=True):
        lf = [
            o["name"] + ":" + o["location"]
            for o in r["truth"].get("objects", [])
            if o["location"] != "basket"
        ]
        bf = [f"{k}:{v}" for k, v in r["bench"]["outcomes"].items() if v != "basket"]
        stop = r["node"].get("stopped", "")
        lines.append(
            f"| {r['seed']} | {n} | {a} | {b} | {c} | {', '.join(lf)}{' ' + stop if stop else ''} "
            f"| {', '.join(bf)} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--speed", type=float, default=0.0, help="the simulator's speed (0: max)")
    ap.add_argument("--out", default="bench-out/live")
    ap.add_argument("--no-bench", action="store_true", help="skip the offline trials")
    args = ap.parse_args()
    from gdil.live.ros_install import ros1_unavailable

    reason = ros1_unavailable()
    if reason:
        print(f"live_loop: skipped: {reason}", file=sys.stderr)
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    done = {}
    if results.exists():
        for line in results.read_text().splitlines():
            row = json.loads(line)
            done[row["seed"]] = row
    port = _free_port()
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=f"http://127.0.0.1:{port}",
        ROS_IP="127.0.0.1",
        ROS_HOME=str(out / "ros"),
        ROS_LOG_DIR=str(out / "ros" / "log"),
        PYTHONUNBUFFERED="1",
    )
    core = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        time.sleep(5.0)
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            if seed in done:
                continue
            row = live_trial(seed, env, out, args.speed)
            row["bench"] = {"outcomes": {}, "ct_s": 0, "et_s": 0, "manipulability": 0, "rmse_mm": 0}
            if not args.no_bench:
                row["bench"] = bench_trial(seed)
            done[seed] = row
            with results.open("a") as f:
                f.write(json.dumps(row) + "\n")
            live = sum(o["location"] == "basket" for o in row["truth"].get("objects", []))
            print(
                f"seed {seed}: live {live}/{len(row['truth'].get('objects', []))}, bench "
                f"{sum(v == 'basket' for v in row['bench']['outcomes'].values())}/"
                f"{len(row['bench']['outcomes'])}, {row['wall_s']:.0f} s",
                flush=True,
            )
    finally:
        for p in [*RUNNING, core]:
            if p.poll() is None:
                _stop(p)
    rows = [done[s] for s in sorted(done) if args.first_seed <= s < args.first_seed + args.seeds]
    text = report(rows)
    (out / "report.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
