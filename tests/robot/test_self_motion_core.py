"""Segment self-motion optimisation: the Rust kernel behind
``_core.self_motion_path`` / ``_core.self_motion_grid``."""

from __future__ import annotations

import numpy as np
import pytest
from gdil import _core, errors
from gdil.robot import panda

# The fields of gdil.robot.self_motion.SelfMotionConfig with their defaults.
DEFAULTS: dict[str, object] = {
    "step": 0.1,
    "steps": 12,
    "limit_margin": 0.05,
    "basis": 3,
    "coefficient_bound": 1.5,
    "path_weight": 0.1,
    "path_floor": 0.1,
    "manipulability": "dynamic",
    "rcond": 1e-6,
    "n_particles": 80,
    "omega_max": 0.3,
    "omega_min": 0.1,
    "c1": 1.5,
    "c2": 1.5,
    "delta": 1e-3,
    "n_stall": 10,
    "max_iter": 100,
    "v_max_frac": 0.2,
    "v_init_frac": 0.1,
    "inertia": "linear",
    "coefficients": "constant",
    "c1_final": 0.5,
    "c2_final": 2.5,
    "seed": 0,
    "ik_damping": 0.05,
    "ik_max_iter": 300,
    "ik_pos_tol": 1e-4,
    "ik_rot_tol": 1e-3,
    "ik_max_step": 0.2,
    "ik_rotation_weight": 1.0,
    "project_iters": 20,
    "project_position_tol": 1e-6,
    "project_orientation_tol": 1e-5,
    "final_position_tol": 1e-7,
    "final_orientation_tol": 1e-7,
    "position_tol": 1e-3,
    "orientation_tol": 1e-2,
}

TOP_DOWN = np.diag([1.0, -1.0, -1.0])


@pytest.fixture(scope="module")
def robot():
    return panda()


def _line(n=20):
    """A straight top-down line around (0.5, 0, 0.3), D along its direction."""
    s = np.linspace(0.0, 1.0, n)
    p = np.stack([0.45 + 0.1 * s, -0.15 + 0.3 * s, 0.3 + 0.02 * s], axis=1)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = TOP_DOWN
    T[:, :3, 3] = p
    dirs = np.tile(np.gradient(p, axis=0)[0] / np.linalg.norm(np.gradient(p, axis=0)[0]), (n, 1))
    return T, dirs, s


Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])


@pytest.fixture(scope="module")
def solved(robot):
    T, dirs, u = _line()
    out = _core.self_motion_path(robot.chain, T, dirs, Q0, u, np.array([0]), dict(DEFAULTS))
    return T, dirs, u, out


def test_path_reaches_targets_within_limits_and_improves_d(robot, solved):
    T, dirs, _, (q, d, pe, oe, conv, nominal, coef) = solved
    n = len(T)
    assert q.shape == (n, 7) and nominal.shape == (n, 7) and coef.shape == (1, 3)
    assert d.shape == pe.shape == oe.shape == conv.shape == (n,)
    assert conv.dtype == np.bool_ and conv.all()
    fk = np.asarray(robot.chain.fk(q))
    assert np.all(np.linalg.norm(fk[:, :3, 3] - T[:, :3, 3], axis=1) < 1e-6)
    assert np.all(pe < 1e-6) and np.all(oe < 1e-5)
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    np.testing.assert_allclose(d, robot.manipulability(q, dirs), rtol=1e-12)
    assert d.mean() >= np.mean(robot.manipulability(nominal, dirs)) - 1e-12


def test_nominal_is_the_ik_continuation(robot, solved):
    T, _, _, out = solved
    q = Q0
    for i, Ti in enumerate(T):
        q = np.asarray(robot.ik(Ti, q).q)
        np.testing.assert_array_equal(out[5][i], q)


def test_multi_segment_and_determinism(robot):
    T, dirs, _ = _line(24)
    starts = np.array([0, 8, 16])
    u = np.concatenate([np.linspace(0, 1, 8)] * 3)
    cfg = dict(DEFAULTS, n_particles=30, max_iter=40)
    a = _core.self_motion_path(robot.chain, T, dirs, Q0, u, starts, cfg)
    b = _core.self_motion_path(robot.chain, T, dirs, Q0, u, starts, cfg)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[6].shape == (3, 3)
    assert a[4].all()


def test_grid(robot, solved):
    T, dirs, _, out = solved
    nominal = out[5]
    J = 5
    gq, gd, valid = _core.self_motion_grid(robot.chain, T, dirs, nominal, dict(DEFAULTS, steps=J))
    n = len(T)
    assert gq.shape == (n, 2 * J + 1, 7) and gd.shape == valid.shape == (n, 2 * J + 1)
    np.testing.assert_array_equal(gq[:, J], nominal)
    assert valid.dtype == np.bool_ and valid[:, J].all()
    # Off the nominal (DLS to 1e-4 m), every valid point is projected to 1e-6 m.
    off = valid.copy()
    off[:, J] = False
    assert off.sum() > n
    fk = np.asarray(robot.chain.fk(gq[off]))
    pos = np.repeat(T[:, None, :3, 3], 2 * J + 1, axis=1)[off]
    assert np.all(np.linalg.norm(fk[:, :3, 3] - pos, axis=1) < 1e-5)
    # Consecutive points are one step apart along the manifold.
    steps = np.linalg.norm(np.diff(gq, axis=1), axis=2)[valid[:, 1:] & valid[:, :-1]]
    assert np.all(steps < 0.2) and np.median(steps) > 0.05
    np.testing.assert_allclose(
        gd[valid], robot.manipulability(gq[valid], np.repeat(dirs, 2 * J + 1, 0)[valid.ravel()])
    )


@pytest.mark.parametrize(
    ("change", "exc", "word"),
    [
        ({"segment_starts": np.array([1])}, errors.InvalidInputError, "segment_starts"),
        ({"segment_starts": np.array([0, 5, 3])}, errors.InvalidInputError, "segment_starts"),
        ({"segment_starts": np.array([0, 99])}, errors.InvalidInputError, "segment_starts"),
        ({"segment_starts": np.array([-1])}, errors.InvalidInputError, "segment_starts"),
        ({"q0": np.zeros(6)}, errors.ShapeError, "q0"),
        ({"phase": np.full(20, 2.0)}, errors.InvalidInputError, "phase"),
        ({"phase": np.zeros(3)}, errors.ShapeError, "phase"),
        ({"directions": np.zeros((20, 3))}, errors.InvalidInputError, "directions"),
        ({"directions": np.zeros((20, 2))}, errors.ShapeError, "directions"),
        ({"targets": np.zeros((20, 4, 4))}, errors.InvalidInputError, "targets"),
        ({"targets": np.full((20, 4, 4), np.nan)}, errors.NonFiniteError, "targets"),
        ({"config": {"bogus": 1}}, errors.InvalidInputError, "bogus"),
        ({"config": {"step": -0.1}}, errors.InvalidInputError, "step"),
        ({"config": {"steps": 0}}, errors.InvalidInputError, "steps"),
        ({"config": {"basis": 0}}, errors.InvalidInputError, "basis"),
        ({"config": {"manipulability": "x"}}, errors.InvalidInputError, "manipulability"),
        ({"config": {"step": "big"}}, errors.InvalidInputError, "step"),
    ],
)
def test_bad_inputs_raise(robot, change, exc, word):
    T, dirs, u = _line()
    args = {
        "targets": T,
        "directions": dirs,
        "q0": Q0,
        "phase": u,
        "segment_starts": np.array([0]),
        "config": dict(DEFAULTS),
    }
    cfg = change.pop("config", None)
    args.update(change)
    if cfg is not None:
        args["config"] = dict(DEFAULTS, **cfg)
    with pytest.raises(exc, match=word) as ei:
        _core.self_motion_path(robot.chain, **args)
    assert isinstance(ei.value, ValueError)


def _planar_chain():
    """A 2-joint chain: no redundant degree of freedom for a 6-D pose."""
    inertia = np.zeros((2, 3, 3))
    inertia[:, 2, 2] = 0.03
    return _core.Chain(
        np.stack([np.eye(3)] * 2),
        np.array([[0.0, 0, 0], [0.7, 0, 0]]),
        np.array([[0.0, 0, 1], [0, 0, 1]]),
        np.full(2, -3.0),
        np.full(2, 3.0),
        np.ones(2),
        np.ones(2),
        np.array([2.0, 1.5]),
        np.array([[0.7, 0, 0], [0.4, 0, 0]]),
        inertia,
        np.eye(3),
        np.array([0.4, 0.0, 0.0]),
    )


def test_wrong_dof_is_an_error(robot):
    T, dirs, u = _line(3)
    ch = _planar_chain()
    with pytest.raises(errors.InvalidInputError, match="redundant"):
        _core.self_motion_path(ch, T, dirs, np.zeros(2), u, np.array([0]), dict(DEFAULTS))
    with pytest.raises(errors.InvalidInputError, match="redundant"):
        _core.self_motion_grid(ch, T, dirs, np.zeros((3, 2)), dict(DEFAULTS))
    with pytest.raises(errors.ShapeError, match="q_nominal"):
        _core.self_motion_grid(robot.chain, T, dirs, np.zeros((3, 6)), dict(DEFAULTS))
