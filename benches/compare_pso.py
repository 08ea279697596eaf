"""A-PSO pose optimiser (spec §4.8) against pyswarms driving a pinocchio objective.

Cases:
- one waypoint (80 particles, ≤ 100 iterations), default configuration (stall stop);
- the same with the stall stop off (exactly 80 × 100 evaluations), paper-literal
  objective: the like-for-like comparison with pyswarms' ``GlobalBestPSO``
  (80 particles, 100 iterations, w = 0.3, c1 = c2 = 1.5) whose objective evaluates
  pinocchio FK + ``computeJointJacobians`` + ``crba`` + numpy pseudo-inverse per
  particle (D of Eq. 26 and F2 of Eq. 52c, weighted sum);
- a 50-waypoint path in one call.

Run: ``python benches/compare.py --only pso`` (pyswarms is a bench-only peer:
``pip install pyswarms``).
"""

from __future__ import annotations

import numpy as np
from compare import Row, median_time
from gdil.robot.franka import panda
from gdil.robot.pose_optimizer import PoseOptimizer, PoseOptimizerConfig
from gdil.robot.swarm import SwarmConfig

Q0 = np.array([0.1, -0.3, 0.05, -2.2, 0.05, 1.9, 0.7])


def _problem(robot):
    target = robot.fk(Q0)
    q_prev = np.clip(Q0 + 0.1 * np.sin(np.arange(7.0)), robot.lower, robot.upper)
    direction = np.array([0.0, 0.0, -1.0])
    return target, direction, q_prev


def _path(robot, n=50):
    T = np.repeat(robot.fk(Q0)[None], n, axis=0)
    step = np.array([0.08, 0.06, -0.1])
    T[:, :3, 3] += np.linspace(0.0, 1.0, n)[:, None] * step
    return T, np.repeat(step[None], n, axis=0)


def _pyswarms_solve(robot, target, direction, q_prev, iters=100):
    import pinocchio as pin
    import pyswarms as ps

    model = robot.model
    data = model.createData()
    fid = model.getFrameId(robot.ee_frame)
    p = direction / np.linalg.norm(direction)
    lo = np.maximum(robot.lower, q_prev - 0.3)
    hi = np.minimum(robot.upper, q_prev + 0.3)

    def cost(X):
        out = np.empty(len(X))
        for i, q in enumerate(X):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            M = pin.crba(model, data, q)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            D = 1.0 / np.linalg.norm(M @ np.linalg.pinv(J, rcond=1e-6) @ p)
            T = data.oMf[fid]
            f2 = np.sqrt(
                np.sum((T.translation - target[:3, 3]) ** 2)
                + np.sum((T.rotation - target[:3, :3]) ** 2)
            )
            out[i] = -0.5 * D + 0.5 * f2
        return out

    opt = ps.single.GlobalBestPSO(
        n_particles=80,
        dimensions=7,
        options={"c1": 1.5, "c2": 1.5, "w": 0.3},
        bounds=(lo, hi),
    )
    return opt.optimize(cost, iters=iters, verbose=False)


def run(quick: bool) -> list[Row]:
    robot = panda()
    target, direction, q_prev = _problem(robot)
    rows: list[Row] = []
    repeat = 3 if quick else 7

    default = PoseOptimizer(robot)
    s = default.solve(target, direction, q_prev)
    t_def = median_time(lambda: default.solve(target, direction, q_prev), repeat=repeat)

    fixed = PoseOptimizer(robot, PoseOptimizerConfig.paper_literal(swarm=SwarmConfig(n_stall=0)))
    t_fix = median_time(lambda: fixed.solve(target, direction, q_prev), repeat=repeat)

    peer_t, peer_name = None, "pyswarms + pinocchio"
    try:
        import pyswarms  # noqa: F401

        peer_t = median_time(
            lambda: _pyswarms_solve(robot, target, direction, q_prev, iters=100),
            repeat=1 if quick else 3,
            min_time=0.0,
        )
    except ImportError:
        peer_name += " (not installed)"

    rows.append(
        Row(
            "pso: one waypoint, default (80 particles, stall stop)",
            t_def,
            peer_name,
            peer_t,
            f"{s.iterations} it, pos err {s.position_error:.1e} m, D {s.manipulability:.3f}",
        )
    )
    rows.append(
        Row(
            "pso: one waypoint, 80 × 100 evaluations (paper-literal, no stall)",
            t_fix,
            peer_name,
            peer_t,
            "like-for-like with pyswarms GlobalBestPSO 80 × 100",
        )
    )

    T, dirs = _path(robot, 10 if quick else 50)
    path = default.solve_path(T, dirs, Q0)
    t_path = median_time(lambda: default.solve_path(T, dirs, Q0), repeat=3, min_time=0.0)
    rows.append(
        Row(
            f"pso: {len(T)}-waypoint path, default",
            t_path,
            "",
            None,
            f"mean {path.iterations.mean():.1f} it/waypoint, "
            f"{int(path.converged.sum())}/{len(T)} converged, "
            f"mean D {path.manipulability.mean():.3f}",
        )
    )
    return rows
