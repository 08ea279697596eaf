"""Robot kernels: batched gdil vs a Python loop over pinocchio.

Per configuration both sides compute the end-effector pose, the
LOCAL_WORLD_ALIGNED Jacobian, the CRBA mass matrix and D of Eq. 26
(pinocchio: ``computeJointJacobians`` + ``updateFramePlacements`` +
``getFrameJacobian`` + ``crba`` + ``numpy.linalg.pinv``). The single-thread
figure runs the same batched call in a subprocess with ``RAYON_NUM_THREADS=1``.

Standalone: ``python benches/compare_robot.py [--quick]`` prints the rows;
``--single-thread N`` is the child mode (prints seconds per configuration).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _setup(n: int):
    from gdil.robot.franka import panda

    robot = panda()
    qs = robot.random_configurations(n, seed=0)
    dirs = np.random.default_rng(1).normal(size=(n, 3))
    return robot, qs, dirs


def _gdil_batch(robot, qs, dirs):
    return robot.evaluate(qs, dirs)


def _pinocchio_loop(robot, qs, dirs):
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    fid = model.getFrameId(robot.ee_frame)
    out = np.empty(len(qs))
    for i, q in enumerate(qs):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        _pose = data.oMf[fid].homogeneous
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        p = dirs[i] / np.linalg.norm(dirs[i])
        out[i] = 1.0 / np.linalg.norm(m @ np.linalg.pinv(jac[:3], rcond=1e-6) @ p)
    return out


def _time(fn, repeat: int) -> float:
    fn()
    best = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best.append(time.perf_counter() - t0)
    best.sort()
    return best[len(best) // 2]


def _cpu_time(fn, repeat: int) -> float:
    """Median process CPU time of ``fn()`` (robust to other load on the machine)."""
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    ts.sort()
    return ts[len(ts) // 2]


def _single_thread_child(n: int) -> None:
    robot, qs, dirs = _setup(n)
    t = _time(lambda: _gdil_batch(robot, qs, dirs), 7)
    c = _cpu_time(lambda: _gdil_batch(robot, qs, dirs), 7)
    # Same kernel (FK + J + M + D per configuration), only D returned.
    k = _cpu_time(lambda: robot.chain.manipulability(qs, dirs), 7)
    print(t / n, c / n, k / n)


def _single_thread_per_config(n: int) -> tuple[float, float, float]:
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--single-thread", str(n)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    wall, cpu, kernel = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu), float(kernel)


def run(quick: bool) -> list:
    from compare import Row

    n = 10_000
    n_peer = 1_000 if quick else 10_000
    robot, qs, dirs = _setup(n)
    # Same numbers on both sides (sanity check of the comparison).
    d_ref = _pinocchio_loop(robot, qs[:50], dirs[:50])
    d_gdil = robot.manipulability(qs[:50], dirs[:50])
    assert np.allclose(d_ref, d_gdil, rtol=1e-9), "gdil and pinocchio disagree"

    t_gdil = _time(lambda: _gdil_batch(robot, qs, dirs), 3 if quick else 7)
    t_peer = _time(lambda: _pinocchio_loop(robot, qs[:n_peer], dirs[:n_peer]), 1 if quick else 3)
    t_peer *= n / n_peer
    t1, c1, k1 = _single_thread_per_config(n)
    c_peer = _cpu_time(lambda: _pinocchio_loop(robot, qs[:n_peer], dirs[:n_peer]), 1) / n_peer
    threads = os.environ.get("RAYON_NUM_THREADS", str(os.cpu_count()))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = [
        Row(
            f"FK+J+M+D, {n:,} configs, one batched call",
            t_gdil,
            "pinocchio loop (computeJointJacobians+crba+np.pinv)",
            t_peer,
            f"{n / t_gdil:,.0f} vs {n / t_peer:,.0f} configs/s; {threads} threads; "
            f"load average {load:.1f}",
        ),
        Row(
            "FK+J+M+D per configuration, 1 thread (batched)",
            t1,
            "pinocchio loop, per configuration",
            t_peer / n,
            f"wall {t1 * 1e6:.3f} µs vs {t_peer / n * 1e6:.1f} µs; CPU time "
            f"{c1 * 1e6:.3f} µs vs {c_peer * 1e6:.1f} µs per config",
        ),
    ]
    rows.append(
        Row(
            "FK+J+M+D per configuration, 1 thread, only D returned (CPU time)",
            k1,
            "pinocchio loop, per configuration (CPU time)",
            c_peer,
            f"{k1 * 1e6:.3f} µs vs {c_peer * 1e6:.1f} µs; no pose/J/M output arrays to fill",
        )
    )
    # A single configuration through the Python front (call overhead included).
    q1, p1 = qs[0], dirs[0]
    t_one = _time(lambda: [robot.evaluate(q1, p1) for _ in range(1000)], 5) / 1000
    t_one_peer = _time(lambda: _pinocchio_loop(robot, qs[:1000], dirs[:1000]), 1) / 1000
    rows.append(
        Row(
            "FK+J+M+D, one configuration per Python call",
            t_one,
            "pinocchio, one configuration",
            t_one_peer,
            "includes Python/validation overhead",
        )
    )
    return rows


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--single-thread":
        _single_thread_child(int(sys.argv[2]))
        raise SystemExit(0)
    sys.path.insert(0, str(HERE))
    for row in run("--quick" in sys.argv):
        ratio = "n/a" if row.ratio is None else f"{row.ratio:.1f}x"
        print(
            f"{row.case}: gdil {row.gdil_s:.3e} s | {row.peer} {row.peer_s:.3e} s"
            f" | {ratio} | {row.note}"
        )
