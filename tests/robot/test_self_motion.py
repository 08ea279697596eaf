"""Stage 2 over segments (gdil.robot.self_motion, issue 13): the traced
self-motion manifolds hold the pose (checked with pinocchio), the optimised
glide is smooth, accurate, inside the limits and at least as manipulable as
the DLS continuation, and bad input is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from gdil.errors import InvalidInputError, ShapeError
from gdil.geometry import top_down_rotation
from gdil.plan.trajectory import path_length, reversals_per_100
from gdil.robot.franka import panda
from gdil.robot.self_motion import SelfMotionConfig, SelfMotionOptimizer, self_motion_grid
from gdil.robot.swarm import SwarmConfig

ROBOT = panda()


def _line(n: int = 20, start=(0.45, -0.15, 0.35), end=(0.55, 0.2, 0.2), yaw: float = 0.3):
    """A top-down straight-line path: poses (n, 4, 4), directions (n, 3), phase (n,)."""
    u = np.linspace(0.0, 1.0, n)
    P = np.asarray(start) + u[:, None] * (np.asarray(end) - np.asarray(start))
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, :3] = top_down_rotation(yaw)
    T[:, :3, 3] = P
    d = np.asarray(end) - np.asarray(start)
    return T, np.repeat((d / np.linalg.norm(d))[None], n, axis=0), u


def _start(T0: np.ndarray) -> np.ndarray:
    r = ROBOT.ik(T0, ROBOT.q_home, max_iter=500, pos_tol=1e-8, rot_tol=1e-8)
    assert r.converged
    return np.asarray(r.q)


def _pin_fk(q: np.ndarray) -> np.ndarray:
    """The TCP pose by pinocchio, from the URDF model the robot was built from."""
    model = ROBOT.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(ROBOT.ee_frame)].homogeneous


def test_grid_points_hold_the_pose_and_follow_the_null_space():
    T, dirs, _ = _line(4)
    q0 = _start(T[0])
    Q = ROBOT.ik(T, np.repeat(q0[None], 4, axis=0), max_iter=500, pos_tol=1e-9, rot_tol=1e-9).q
    cfg = SelfMotionConfig(steps=8)
    g = self_motion_grid(ROBOT, T, Q, dirs, cfg)
    assert g.q.shape == (4, 17, 7) and g.manipulability.shape == (4, 17) == g.valid.shape
    np.testing.assert_allclose(g.offsets, 0.1 * np.arange(-8, 9))
    assert g.valid.sum() >= 40
    for i, j in zip(*np.nonzero(g.valid), strict=True):
        np.testing.assert_allclose(_pin_fk(g.q[i, j]), T[i], atol=1e-5)
    # Consecutive points: about one step of arc length apart, along J's null space.
    for i in range(4):
        for j in range(16):
            if g.valid[i, j] and g.valid[i, j + 1]:
                dq = g.q[i, j + 1] - g.q[i, j]
                assert 0.08 < np.linalg.norm(dq) < 0.12
                J = ROBOT.jacobian(g.q[i, j])
                assert np.linalg.norm(J @ dq) < 0.02 * np.linalg.norm(dq)
    np.testing.assert_allclose(g.manipulability[:, 8], ROBOT.manipulability(Q, dirs), rtol=1e-9)


def test_a_segment_glide_is_accurate_smooth_and_at_least_as_manipulable():
    T, dirs, u = _line(20)
    q0 = _start(T[0])
    opt = SelfMotionOptimizer(ROBOT)
    sol = opt.solve_path(T, dirs, q0, u)
    assert sol.all_converged
    assert sol.position_error.max() < 1e-6 and sol.orientation_error.max() < 1e-5
    m = opt.config.limit_margin
    assert np.all(sol.q >= ROBOT.lower + m - 1e-9) and np.all(sol.q <= ROBOT.upper - m + 1e-9)
    nominal = opt.nominal_
    d_nom = ROBOT.manipulability(nominal, dirs)
    assert sol.manipulability.mean() >= d_nom.mean() - 1e-12
    np.testing.assert_allclose(sol.manipulability, ROBOT.manipulability(sol.q, dirs), rtol=1e-9)
    full = np.vstack([q0, sol.q])
    assert path_length(full) <= 1.3 * path_length(np.vstack([q0, nominal])) + 0.5
    assert reversals_per_100(full) <= 2 * reversals_per_100(np.vstack([q0, nominal])) + 10
    # No jump between two waypoints (the energy term): steps stay near the nominal's.
    nominal_step = np.abs(np.diff(np.vstack([q0, nominal]), axis=0)).max()
    assert np.abs(np.diff(full, axis=0)).max() <= max(1.5 * nominal_step, 0.3)
    assert opt.coefficients_.shape == (1, 3)


def test_the_nominal_path_is_the_dls_continuation():
    T, dirs, u = _line(10)
    q0 = _start(T[0])
    opt = SelfMotionOptimizer(ROBOT)
    opt.solve_path(T, dirs, q0, u)
    q, rows = q0, []
    for Ti in T:
        q = np.asarray(ROBOT.ik(Ti, q).q)
        rows.append(q)
    np.testing.assert_allclose(opt.nominal_, np.stack(rows), atol=1e-12)


def test_segments_chain_and_runs_repeat_bit_for_bit():
    T1, d1, u1 = _line(12, (0.45, -0.15, 0.35), (0.55, 0.2, 0.2))
    T2, d2, u2 = _line(12, (0.55, 0.2, 0.2), (0.4, 0.25, 0.4))
    T, dirs = np.concatenate([T1, T2]), np.concatenate([d1, d2])
    phase = np.concatenate([u1, np.linspace(1 / 12, 1.0, 12)])
    q0 = _start(T[0])
    a = SelfMotionOptimizer(ROBOT).solve_path(T, dirs, q0, phase, [0, 12])
    b = SelfMotionOptimizer(ROBOT).solve_path(T, dirs, q0, phase, [0, 12])
    np.testing.assert_array_equal(a.q, b.q)
    assert a.all_converged
    c = SelfMotionOptimizer(ROBOT, SelfMotionConfig(swarm=SwarmConfig(seed=7))).solve_path(
        T, dirs, q0, phase, [0, 12]
    )
    assert c.all_converged


@pytest.mark.parametrize(
    ("field", "value"),
    [("step", 0.0), ("steps", 0), ("basis", 0), ("limit_margin", -0.1), ("path_weight", np.nan)],
)
def test_bad_config_is_refused_on_construction(field, value):
    with pytest.raises(InvalidInputError, match=f"SelfMotionConfig.{field}"):
        dataclasses.replace(SelfMotionConfig(), **{field: value})


def test_bad_input_is_refused():
    T, dirs, u = _line(5)
    q0 = _start(T[0])
    opt = SelfMotionOptimizer(ROBOT)
    with pytest.raises(ShapeError):
        opt.solve_path(T, dirs[:3], q0, u)
    with pytest.raises(ShapeError):
        opt.solve_path(T, dirs, q0[:6], u)
    with pytest.raises(ValueError):
        opt.solve_path(T, dirs, q0, u, [1])  # segments must start at 0
    bad = T.copy()
    bad[2, 0, 0] = np.nan
    with pytest.raises(ValueError):
        opt.solve_path(bad, dirs, q0, u)
    with pytest.raises(ValueError):
        opt.solve_path(T, np.zeros_like(dirs), q0, u)
    with pytest.raises(InvalidInputError):
        SelfMotionOptimizer(object())
