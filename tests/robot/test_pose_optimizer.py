"""A-PSO and the waypoint pose optimiser (spec §4.8, Eqs. 51–54)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap

import gdil
import numpy as np
import pytest
from gdil import errors
from gdil.robot.franka import panda
from gdil.robot.pose_optimizer import (
    PathSolution,
    PoseOptimizer,
    PoseOptimizerConfig,
    Solution,
    minimize,
)
from gdil.robot.swarm import SwarmConfig


@pytest.fixture(scope="module")
def robot():
    return panda()


@pytest.fixture(scope="module")
def opt(robot):
    return PoseOptimizer(robot)


def _random_targets(robot, n, seed, spread=0.15):
    """FK of random configurations within the limits the optimiser keeps to
    (less ``limit_margin``), and a q_prev within ``spread`` rad per joint of
    each generating configuration."""
    rng = np.random.default_rng(seed)
    m = PoseOptimizerConfig().limit_margin
    lo, hi = robot.lower + m, robot.upper - m
    qs = lo + (hi - lo) * rng.random((n, robot.dof))
    qp = np.clip(qs + rng.uniform(-spread, spread, qs.shape), lo, hi)
    T = np.array([robot.fk(q) for q in qs])
    dirs = rng.normal(size=(n, 3))
    return T, dirs, qp


def _line_path(robot, n=50):
    """A 15 cm straight approach at constant orientation from a comfortable pose."""
    q0 = np.array([0.1, -0.3, 0.05, -2.2, 0.05, 1.9, 0.7])
    T0 = robot.fk(q0)
    shift = np.linspace(0.0, 1.0, n)[:, None] * np.array([0.08, 0.06, -0.1])
    T = np.repeat(T0[None], n, axis=0)
    T[:, :3, 3] += shift
    dirs = np.repeat(np.array([[0.08, 0.06, -0.1]]), n, axis=0)
    return T, dirs, q0


# --------------------------------------------------------------------------
# generic minimize
# --------------------------------------------------------------------------


def test_minimize_sphere_and_rosenbrock():
    def sphere(X):
        return np.sum((X - 0.3) ** 2, axis=1)

    r = minimize(sphere, [(-5, 5)] * 4, max_iter=300, delta=1e-12, n_stall=30)
    assert r.fun < 1e-6
    np.testing.assert_allclose(r.x, 0.3, atol=1e-3)
    assert r.nfev == 80 * (r.nit + 1)

    def rosen(X):
        return 100 * (X[:, 1] - X[:, 0] ** 2) ** 2 + (1 - X[:, 0]) ** 2

    r = minimize(rosen, [(-2, 2), (-2, 2)], omega_max=0.9, omega_min=0.4, max_iter=400, n_stall=0)
    assert r.fun < 1e-4
    np.testing.assert_allclose(r.x, [1.0, 1.0], atol=0.1)


def test_minimize_options_and_forms():
    calls = []

    def f(x):
        calls.append(x.shape)
        return float(np.sum(x**2))

    class Bounds:
        lb = np.array([-1.0, -1.0])
        ub = np.array([1.0, 1.0])

    r = minimize(f, Bounds(), vectorized=False, n_particles=10, max_iter=5, n_stall=0)
    assert calls[0] == (2,) and len(calls) == 10 * 6
    assert r.nit == 5 and isinstance(r, gdil.pso.MinimizeResult)
    # x0 is particle 1: with no iterations it wins when it is the optimum.
    r = minimize(lambda X: np.sum((X - 0.5) ** 2, 1), [(-1, 1)] * 3, x0=[0.5] * 3, max_iter=0)
    np.testing.assert_array_equal(r.x, [0.5, 0.5, 0.5])
    for kw in ({"inertia": "adaptive"}, {"coefficients": "time_varying"}):
        r = minimize(lambda X: np.sum(X**2, 1), [(-3, 3)] * 3, max_iter=200, delta=1e-10, **kw)
        assert r.fun < 1e-4, kw
    # Deterministic per seed.
    a = minimize(lambda X: np.sum(np.sin(3 * X) + X**2, 1), [(-2, 2)] * 5, seed=3)
    b = minimize(lambda X: np.sum(np.sin(3 * X) + X**2, 1), [(-2, 2)] * 5, seed=3)
    assert a.x.tobytes() == b.x.tobytes()


def test_minimize_errors():
    with pytest.raises(errors.ShapeError):
        minimize(lambda X: np.zeros(3), [(-1, 1)])  # wrong number of costs
    with pytest.raises(errors.InvalidInputError, match="low > high"):
        minimize(lambda X: X[:, 0], [(1, -1)])
    with pytest.raises(errors.ShapeError):
        minimize(lambda X: X[:, 0], [1, 2, 3])
    with pytest.raises(errors.NonFiniteError):
        minimize(lambda X: X[:, 0], [(0, np.nan)])
    with pytest.raises(errors.InvalidInputError, match="inertia"):
        minimize(lambda X: X[:, 0], [(0, 1)], inertia="nope")
    with pytest.raises(errors.InvalidInputError, match="omega_min"):
        minimize(lambda X: X[:, 0], [(0, 1)], omega_min=0.5)
    with pytest.raises(errors.InvalidInputError):
        minimize(lambda X: X[:, 0], [(0, 1)], n_particles=0)

    class Boom(RuntimeError):
        pass

    def bad(X):
        raise Boom("inside the objective")

    with pytest.raises(Boom):
        minimize(bad, [(0, 1)])


# --------------------------------------------------------------------------
# pose optimiser: quality
# --------------------------------------------------------------------------


def test_accuracy_on_200_random_reachable_targets(robot, opt, capsys):
    T, dirs, qp = _random_targets(robot, 200, seed=2026)
    sols = [opt.solve(T[i], dirs[i], qp[i]) for i in range(len(T))]
    ok = np.array(
        [s.position_error < 1e-3 and s.orientation_error < 0.01 for s in sols], dtype=bool
    )
    d_opt = np.mean([s.manipulability for s in sols])
    ik = robot.ik(T, qp)
    d_dls = np.mean([robot.manipulability(q, p) for q, p in zip(ik.q, dirs, strict=True)])
    with capsys.disabled():
        print(
            f"\n[pso] 200 random targets: {100 * ok.mean():.1f}% within 1 mm / 0.01 rad "
            f"(DLS IK {100 * np.mean(ik.converged):.1f}%); mean D optimiser {d_opt:.4f}, "
            f"DLS IK {d_dls:.4f}"
        )
    assert ok.mean() >= 0.99, f"{ok.mean():.3f} within 1 mm / 0.01 rad"
    assert all(s.converged == k for s, k in zip(sols, ok, strict=True))
    # joint limits less the margin, exactly; the local search box around q_prev
    # clipped into them
    m = opt.config.limit_margin
    lo, hi = robot.lower + m, robot.upper - m
    for s, q in zip(sols, qp, strict=True):
        assert np.all(s.q >= lo) and np.all(s.q <= hi)
        assert np.all(np.abs(s.q - np.clip(q, lo, hi)) <= 0.3 + 1e-12)
        assert np.isfinite(s.manipulability) and s.manipulability >= 0
        assert s.iterations <= 100


@pytest.mark.filterwarnings("ignore::gdil.errors.UnreachedTargetWarning")
def test_paper_literal_trades_accuracy_for_manipulability(robot, opt):
    """Spec item 7: the paper's objective alone gives up pose accuracy."""
    T, dirs, qp = _random_targets(robot, 20, seed=7)
    lit = PoseOptimizer(robot, PoseOptimizerConfig.paper_literal())
    pe_lit = np.median([lit.solve(T[i], dirs[i], qp[i]).position_error for i in range(20)])
    d_lit = np.mean([lit.solve(T[i], dirs[i], qp[i]).manipulability for i in range(20)])
    pe_def = np.median([opt.solve(T[i], dirs[i], qp[i]).position_error for i in range(20)])
    assert pe_lit > 1e-2 > 1e-3 > pe_def
    assert d_lit > 0
    # The printed Eq. 54 sign maximises the pose error (ablation only).
    worse = PoseOptimizer(robot, PoseOptimizerConfig.paper_literal(paper_literal_norm=True))
    assert worse.solve(T[0], dirs[0], qp[0]).position_error > pe_lit


def test_trajectory_mean_d_beats_dls(robot, opt, capsys):
    T, dirs, q0 = _line_path(robot, 50)
    path = opt.solve_path(T, dirs, q0)
    assert isinstance(path, PathSolution) and len(path) == 50
    assert path.all_converged
    # Continuity: consecutive waypoints within the search half-width.
    steps = np.abs(np.diff(np.vstack([q0, path.q]), axis=0))
    assert steps.max() <= 0.3 + 1e-12
    # Plain damped-least-squares IK on the same targets, warm-started along the path.
    q, d_dls = q0, []
    for i in range(len(T)):
        ik = robot.ik(T[i], q)
        assert ik.converged
        q = ik.q
        d_dls.append(robot.manipulability(q, dirs[i]))
    d_opt, d_dls = float(path.manipulability.mean()), float(np.mean(d_dls))
    with capsys.disabled():
        print(f"\n[pso] mean D along the path: optimiser {d_opt:.4f}, DLS IK {d_dls:.4f}")
    assert d_opt > d_dls


def test_limit_margin_keeps_waypoints_inside_the_joint_limits(robot):
    # Targets generated at configurations on joint 4's upper limit: the swarm
    # must stay limit_margin inside it (the default 0.05 rad), or say it cannot.
    rng = np.random.default_rng(3)
    lo, hi = robot.lower, robot.upper
    qs = lo + (hi - lo) * rng.uniform(0.3, 0.7, (8, robot.dof))
    qs[:, 3] = hi[3]
    T = np.array([robot.fk(q) for q in qs])
    dirs = np.tile([0.0, 0.0, 1.0], (8, 1))
    cfg = PoseOptimizerConfig()
    m = cfg.limit_margin
    assert m == 0.05 and PoseOptimizerConfig.paper_literal().limit_margin == 0
    for T_k, d_k, q_k in zip(T, dirs, qs, strict=True):
        sol = PoseOptimizer(robot, cfg).solve(T_k, d_k, q_k)
        assert np.all(sol.q >= lo + m - 1e-12) and np.all(sol.q <= hi - m + 1e-12)
    with pytest.raises(errors.InvalidInputError, match="limit_margin"):
        PoseOptimizer(robot, PoseOptimizerConfig(limit_margin=5.0)).solve(T[0], dirs[0], qs[0])
    with pytest.raises(errors.InvalidInputError, match="limit_margin"):
        PoseOptimizerConfig(limit_margin=-0.1)


# --------------------------------------------------------------------------
# determinism
# --------------------------------------------------------------------------


def test_seeded_runs_are_bit_for_bit_repeatable(robot):
    T, dirs, q0 = _line_path(robot, 8)
    a = PoseOptimizer(robot, PoseOptimizerConfig(swarm=SwarmConfig(seed=5))).solve_path(T, dirs, q0)
    b = PoseOptimizer(robot, PoseOptimizerConfig(swarm=SwarmConfig(seed=5))).solve_path(T, dirs, q0)
    assert a.q.tobytes() == b.q.tobytes()
    np.testing.assert_array_equal(a.iterations, b.iterations)
    c = PoseOptimizer(
        robot, PoseOptimizerConfig(swarm=SwarmConfig(seed=6), refine_steps=0)
    ).solve_path(T, dirs, q0)
    assert a.q.tobytes() != c.q.tobytes()


_SCRIPT = textwrap.dedent(
    """
    import hashlib, numpy as np
    from gdil.robots import panda
    from gdil.pso import PoseOptimizer, PoseOptimizerConfig
    from gdil import SwarmConfig
    r = panda()
    rng = np.random.default_rng(1)
    q0 = np.array([0.1, -0.3, 0.05, -2.2, 0.05, 1.9, 0.7])
    T = np.repeat(r.fk(q0)[None], 6, axis=0)
    T[:, :3, 3] += np.linspace(0, 1, 6)[:, None] * [0.05, 0.0, -0.05]
    cfg = PoseOptimizerConfig(swarm=SwarmConfig(seed=3))
    out = PoseOptimizer(r, cfg).solve_path(T, rng.normal(size=(6, 3)), q0)
    print(hashlib.sha256(out.q.tobytes() + out.manipulability.tobytes()).hexdigest())
    """
)


def test_result_independent_of_thread_count():
    digests = []
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        res = subprocess.run(
            [sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True, check=True
        )
        digests.append(res.stdout.strip())
    assert digests[0] == digests[1] and len(digests[0]) == 64


# --------------------------------------------------------------------------
# API, options and bad input
# --------------------------------------------------------------------------


def test_solution_fields_and_path_indexing(robot, opt):
    T, dirs, q0 = _line_path(robot, 3)
    s = opt.solve(T[0], dirs[0], q0)
    assert isinstance(s, Solution)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.q = None  # type: ignore[misc]
    assert s.q.shape == (7,) and s.q.dtype == np.float64
    p = opt.solve_path(T, [0.0, 0.0, -1.0], q0)  # one direction for every waypoint
    assert p.q.shape == (3, 7)
    for arr in (p.manipulability, p.pose_error, p.position_error, p.orientation_error):
        assert arr.shape == (3,) and arr.dtype == np.float64
    assert p.iterations.dtype.kind == "i" and p.converged.dtype == bool
    assert isinstance(p[1], Solution) and p[1].q.shape == (7,)
    # The pose error is F2 of Eq. 52c.
    F = robot.fk(p.q[0])
    f2 = np.sqrt(np.sum((F[:3, 3] - T[0][:3, 3]) ** 2) + np.sum((F[:3, :3] - T[0][:3, :3]) ** 2))
    assert abs(f2 - p.pose_error[0]) < 1e-12
    # The manipulability is D of Eq. 26 along the waypoint's direction.
    assert abs(robot.manipulability(p.q[2], [0.0, 0.0, -1.0]) - p.manipulability[2]) < 1e-12


@pytest.mark.parametrize(
    "cfg",
    [
        PoseOptimizerConfig(swarm=SwarmConfig(inertia="adaptive")),
        PoseOptimizerConfig(swarm=SwarmConfig(coefficients="time_varying")),
        PoseOptimizerConfig(normalisation="fixed", fixed_samples=64),
        PoseOptimizerConfig(pose_guard=0.005, pose_guard_mode="fallback"),
        PoseOptimizerConfig(manipulability="chiacchio"),
        PoseOptimizerConfig(lazy_manipulability=True),
        PoseOptimizerConfig(rotation_weight=0.1, w_manipulability=0.2, w_pose=0.8),
    ],
)
def test_options_run_and_reach(robot, cfg):
    T, dirs, q0 = _line_path(robot, 3)
    p = PoseOptimizer(robot, cfg).solve_path(T, dirs, q0)
    assert p.all_converged


def test_unreachable_target_returns_best_effort(robot, opt):
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    s = opt.solve(T, [1.0, 0.0, 0.0], q0)
    assert not s.converged and s.position_error > 0.5
    assert np.all(s.q >= robot.lower) and np.all(s.q <= robot.upper)


def test_bad_input(robot, opt):
    T, dirs, q0 = _line_path(robot, 2)
    with pytest.raises(errors.ShapeError, match="q_prev"):
        opt.solve(T[0], dirs[0], q0[:6])
    with pytest.raises(errors.NonFiniteError, match="q_prev"):
        opt.solve(T[0], dirs[0], np.full(7, np.nan))
    with pytest.raises(errors.InvalidInputError, match="non-zero"):
        opt.solve(T[0], [0.0, 0.0, 0.0], q0)
    with pytest.raises(errors.InvalidInputError, match="non-zero"):
        opt.solve_path(T, [[0, 0, 1], [0, 0, 0]], q0)
    bad = T[0].copy()
    bad[:3, :3] *= 2.0
    with pytest.raises(errors.InvalidInputError, match="rigid"):
        opt.solve(bad, dirs[0], q0)
    bad = T[0].copy()
    bad[3, 0] = 1.0
    with pytest.raises(errors.InvalidInputError, match="rigid"):
        opt.solve(bad, dirs[0], q0)
    with pytest.raises(errors.ShapeError, match="target_pose"):
        opt.solve(T[0][:3], dirs[0], q0)
    with pytest.raises(errors.ShapeError, match="directions"):
        opt.solve_path(T, np.ones((3, 3)), q0)
    with pytest.raises(errors.ShapeError, match="q0"):
        opt.solve_path(T, dirs, np.zeros(8))
    for kw in (
        {"swarm": {"inertia": "cubic"}},  # a swarm is a SwarmConfig
        {"normalisation": "none"},
        {"search_halfwidth": 0.0},
        {"pose_guard_mode": "sometimes"},
        {"manipulability": "kinetic"},
        {"w_pose": -1.0},
    ):
        with pytest.raises(errors.InvalidInputError):
            PoseOptimizer(robot, PoseOptimizerConfig(**kw)).solve(T[0], dirs[0], q0)
    with pytest.raises(errors.InvalidInputError, match="robot"):
        PoseOptimizer(object())
    # Every error is a ValueError.
    assert issubclass(errors.InvalidInputError, ValueError)


# --------------------------------------------------------------------------
# posture factor and fail-fast paths
# --------------------------------------------------------------------------


def _still_hand_path(robot, n=30):
    """The hand stands still from the home pose: any joint motion is self-motion."""
    T = np.repeat(robot.fk(robot.q_home)[None], n, axis=0)
    dirs = np.repeat(np.array([[0.0, 0.0, -1.0]]), n, axis=0)
    return T, dirs, np.asarray(robot.q_home, dtype=float)


def test_posture_factor_stops_the_self_motion_drift(robot):
    T, dirs, q0 = _still_hand_path(robot)
    swarm = {"hold_position": 0.0, "hold_orientation": 0.0}  # the swarm at every waypoint
    cfg = PoseOptimizerConfig(posture_weight=0.0, **swarm)
    free = PoseOptimizer(robot, cfg).solve_path(T, dirs, q0)
    cfg = PoseOptimizerConfig(posture_weight=10.0, **swarm)
    held = PoseOptimizer(robot, cfg).solve_path(T, dirs, q0)
    assert free.all_converged and held.all_converged
    drift_free = np.abs(free.q[-1] - q0).max()
    drift_held = np.abs(held.q[-1] - q0).max()
    # Without it the swarm climbs D along the self-motion manifold.
    assert drift_free > 0.5
    assert drift_held < 0.5 * drift_free
    # The reported manipulability is D itself, not the posture-scored F1.
    d = np.asarray(robot.manipulability(held.q, dirs))
    np.testing.assert_allclose(held.manipulability, d, rtol=1e-9)


def test_posture_options(robot):
    T, dirs, q0 = _still_hand_path(robot, 3)
    mid = PoseOptimizer(robot, PoseOptimizerConfig(posture="mid")).solve_path(T, dirs, q0)
    arr = PoseOptimizer(robot, PoseOptimizerConfig(posture=q0)).solve_path(T, dirs, q0)
    assert mid.all_converged and arr.all_converged
    with pytest.raises(errors.InvalidInputError, match="posture"):
        PoseOptimizer(robot, PoseOptimizerConfig(posture="elbow-up"))
    with pytest.raises(errors.ShapeError, match="posture"):
        PoseOptimizer(robot, PoseOptimizerConfig(posture=np.zeros(6)))
    with pytest.raises(errors.InvalidInputError, match="posture_weight"):
        PoseOptimizer(robot, PoseOptimizerConfig(posture_weight=-1.0)).solve_path(T, dirs, q0)


def test_stop_at_unconverged_returns_the_prefix(robot):
    T, dirs, q0 = _line_path(robot, 6)
    T[3, :3, 3] = [2.0, 0.0, 0.5]  # out of reach
    cfg = PoseOptimizerConfig(stop_at_unconverged=True)
    sol = PoseOptimizer(robot, cfg).solve_path(T, dirs, q0)
    assert len(sol) == 4 and sol.converged[:3].all() and not sol.converged[3]
    full = PoseOptimizer(robot).solve_path(T, dirs, q0)
    assert len(full) == 6
    np.testing.assert_array_equal(sol.q, full.q[:4])


def test_still_waypoints_are_held_without_the_swarm(robot):
    T, dirs, q0 = _still_hand_path(robot, 10)
    T[5:, 0, 3] += 0.05  # one jump in the middle
    sol = PoseOptimizer(robot).solve_path(T, dirs, q0)
    assert sol.all_converged
    assert sol.iterations[0] > 0 and sol.iterations[5] > 0  # the swarm ran
    assert np.all(sol.iterations[1:5] == 0) and np.all(sol.iterations[6:] == 0)  # held
    # Held waypoints only take the null-space ascent steps from the previous one.
    steps = np.abs(np.diff(sol.q[:5], axis=0)).max(axis=1)
    assert np.all(steps <= 3 * 4 * 0.05 + 1e-9)
    off = PoseOptimizerConfig(hold_position=0.0, hold_orientation=0.0)
    assert np.all(PoseOptimizer(robot, off).solve_path(T, dirs, q0).iterations > 0)
