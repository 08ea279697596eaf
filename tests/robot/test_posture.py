"""Start postures scored by DLS continuations in one Rust call (issue 23)."""

from __future__ import annotations

import numpy as np
import pytest
from gdil.errors import InvalidInputError, ShapeError
from gdil.geometry import top_down_rotation
from gdil.robot.franka import panda
from gdil.robot.posture import REFUSALS, score_starts

ROBOT = panda()


def _line(a, b, n=30, yaw=0.0):
    """Top-down poses from a to b (n, 4, 4) and their directions (n, 3)."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = top_down_rotation(yaw)
    T[:, :3, 3] = np.linspace(a, b, n)
    d = np.tile((np.asarray(b) - np.asarray(a)) / np.linalg.norm(np.subtract(b, a)), (n, 1))
    return T, d


def _starts(T0):
    """Configurations on the pose T0: DLS from q_home, then turned along joint 1/3 and re-solved."""
    q = np.asarray(ROBOT.ik(T0, ROBOT.q_home).q)
    out = [q]
    for k in (-0.6, -0.3, 0.3, 0.6, 1.2):
        seed = q + np.array([k, 0, -k, 0, 0, 0, 0])
        out.append(np.asarray(ROBOT.ik(T0, seed).q))
    return np.stack(out)


def _reference(poses, dirs, Q, max_iter=300, margin=0.05):
    """The former scheme: one batched Robot.ik per waypoint, Robot.manipulability, the mean."""
    qs, conv = [], []
    q = Q
    for T in poses:
        r = ROBOT.ik(np.broadcast_to(T, (len(Q), 4, 4)), q, max_iter=max_iter)
        q = np.asarray(r.q)
        qs.append(q)
        conv.append(np.asarray(r.converged))
    Qs, conv = np.stack(qs, 1), np.stack(conv, 1)
    lo, hi = ROBOT.lower, ROBOT.upper
    ok = (
        conv.all(1)
        & (Qs >= lo + margin - 1e-9).all((1, 2))
        & (Qs <= hi - margin + 1e-9).all((1, 2))
    )
    n = len(poses)
    d = np.asarray(ROBOT.manipulability(Qs.reshape(-1, 7), np.tile(dirs, (len(Q), 1)))).reshape(
        -1, n
    )
    return np.where(ok, d.mean(axis=1), 0.0), ok


def test_scores_are_bit_for_bit_those_of_the_per_waypoint_ik():
    T, d = _line([0.35, 0.25, 0.45], [0.55, -0.15, 0.12])
    Q = _starts(T[0])
    st = score_starts(ROBOT, [(T, d)], Q)
    ref, ok = _reference(T, d, Q)
    np.testing.assert_array_equal(st.scored, ok)
    np.testing.assert_array_equal(st.mean(), ref)  # exactly, not approximately
    assert st.manipulability.shape == (len(Q), len(T))
    assert np.isnan(st.manipulability[~st.scored]).all()
    assert (st.solves[st.scored] == len(T)).all() and (st.iterations >= 0).all()


def test_refused_starts_stop_at_their_first_failing_waypoint():
    T0, d0 = _line([0.4, 0.1, 0.4], [0.45, 0.0, 0.3], n=10)
    far, dfar = _line([0.45, 0.0, 0.3], [1.4, 0.0, 0.3], n=20)  # out of reach at the end
    Q = _starts(T0[0])
    st = score_starts(ROBOT, [(T0, d0), (far, dfar)], Q, ik={"max_iter": 20})
    assert not st.scored.any()
    assert set(st.reasons()) == {"not converged"}
    assert (st.task == 1).all() and (st.waypoint < 19).all()
    # early exit: the first task in full, the second up to the refusing waypoint
    np.testing.assert_array_equal(st.solves, 10 + st.waypoint + 1)
    wide = score_starts(ROBOT, [(T0, d0)], Q, limit_margin=2.0)
    assert set(wide.reasons()) == {REFUSALS[2]} and (wide.waypoint == 0).all()
    np.testing.assert_array_equal(wide.mean(), 0.0)


def test_bad_input_is_refused_clearly():
    T, d = _line([0.4, 0.1, 0.4], [0.45, 0.0, 0.3], n=5)
    Q = ROBOT.q_home[None]
    with pytest.raises(InvalidInputError, match="at least one"):
        score_starts(ROBOT, [], Q)
    with pytest.raises(ShapeError, match="starts"):
        score_starts(ROBOT, [(T, d)], np.zeros((2, 6)))
    with pytest.raises(ShapeError, match="directions"):
        score_starts(ROBOT, [(T, d[:3])], Q)
    with pytest.raises(InvalidInputError, match="waypoint 2"):
        bad = d.copy()
        bad[2] = 0.0
        score_starts(ROBOT, [(T, bad)], Q)
    with pytest.raises(InvalidInputError, match="task 1"):
        skew = T.copy()
        skew[1, 0, 1] = 0.5
        score_starts(ROBOT, [(T, d), (skew, d)], Q)
    with pytest.raises(InvalidInputError, match="limit_margin"):
        score_starts(ROBOT, [(T, d)], Q, limit_margin=-1.0)
    with pytest.raises(InvalidInputError, match="robot"):
        score_starts(object(), [(T, d)], Q)
