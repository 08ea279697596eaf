"""The look-out posture: one Rust search per look configuration and nominal task (issue 23)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from gdil.errors import InvalidInputError, LookPostureWarning
from gdil.geometry import hand_yaw
from gdil.plan import GDIL, GDILConfig
from gdil.plan.look_posture import choose_look_posture, clear_look_posture_cache
from gdil.plan.tsril import TSRIL, GraspTarget
from gdil.robot.franka import panda
from gdil.robot.self_motion import self_motion_grid

ROBOT = panda()
LOOK_Q = ROBOT.q_home + np.array([0.0, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0])


def _loop(config: GDILConfig | None = None) -> GDIL:
    loop = GDIL(ROBOT, None, TSRIL(ROBOT), config)  # type: ignore[arg-type]
    loop._ensure_fitted(LOOK_Q)
    return loop


@pytest.fixture(scope="module")
def loop() -> GDIL:
    return _loop()


def _former_search(loop: GDIL) -> np.ndarray:
    """The search before issue 23: every candidate through every waypoint of all
    three tasks, one batched Robot.ik per waypoint (300 iterations), then D."""
    cfg, tsril = loop.config, loop.tsril
    sm = tsril.config.self_motion
    steps = int(np.ceil(cfg.look_range / sm.step))
    T = np.asarray(ROBOT.fk(LOOK_Q))
    grid = self_motion_grid(ROBOT, T, LOOK_Q, config=dataclasses.replace(sm, steps=steps))
    every = int(round(cfg.look_spacing / sm.step))
    cols = [j for j in range(2 * steps + 1) if (j - steps) % every == 0]
    cand = np.stack([LOOK_Q] + [grid.q[0, j] for j in cols if grid.valid[0, j] and j != steps])
    lo, hi = ROBOT.lower + sm.limit_margin - 1e-9, ROBOT.upper - sm.limit_margin + 1e-9
    scores = []
    for turn in (0.0, cfg.look_yaw_turn, -cfg.look_yaw_turn):
        grasp = GraspTarget(np.asarray(cfg.nominal_grasp), hand_yaw(T[:3, :3]) + turn)
        wp = tsril.waypoints(T, grasp, cfg.nominal_place)
        q, qs, conv = cand, [], []
        for pose in wp.poses:
            r = ROBOT.ik(np.broadcast_to(pose, (len(cand), 4, 4)), q)
            q = np.asarray(r.q)
            qs.append(q)
            conv.append(np.asarray(r.converged))
        Q, m = np.stack(qs, 1), len(wp.poses)
        ok = np.all(conv, 0) & (Q >= lo).all((1, 2)) & (Q <= hi).all((1, 2))
        dirs = np.tile(wp.directions, (len(cand), 1))
        d = np.asarray(ROBOT.manipulability(Q.reshape(-1, 7), dirs)).reshape(-1, m)
        scores.append(np.where(ok, d.mean(axis=1), 0.0))
    feasible = (scores[0] > 0) & (np.minimum(scores[1], scores[2]) > 0)
    return cand[int(np.argmax(np.where(feasible, scores[0], -np.inf)))]


def test_the_search_chooses_what_the_former_one_chose(loop):
    clear_look_posture_cache()
    with warnings.catch_warnings():
        warnings.simplefilter("error", LookPostureWarning)  # a few refusals: no warning
        q = loop.look_posture(LOOK_Q)
    np.testing.assert_array_equal(q, _former_search(loop))
    lp = loop.look_posture_
    assert lp is not None and lp.feasible[lp.index]
    np.testing.assert_array_equal(lp.candidates[0], LOOK_Q)
    assert lp.scores[lp.index] == lp.scores[lp.feasible].max()


def test_one_search_per_look_configuration_and_nominal_task(loop):
    clear_look_posture_cache()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LookPostureWarning)
        loop.look_posture(LOOK_Q)
        first = loop.look_posture_
        loop.look_posture(LOOK_Q)
        assert loop.look_posture_ is first  # the same search, not a new one
        fresh = _loop()  # another loop, the same robot and nominal task (as every trial)
        fresh.look_posture(LOOK_Q)
        assert fresh.look_posture_ is first
        other = LOOK_Q + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2])
        loop.look_posture(other)
        assert loop.look_posture_ is not first
        moved = _loop(GDILConfig(nominal_grasp=(0.6, 0.0, 0.02)))
        moved.look_posture(LOOK_Q)
        assert moved.look_posture_ is not first
        clear_look_posture_cache()
        again = loop.look_posture(LOOK_Q)
    assert loop.look_posture_ is not first
    np.testing.assert_array_equal(again, first.q)


def test_candidates_that_do_not_converge_are_refused_with_a_warning(loop):
    with pytest.warns(LookPostureWarning, match="did not converge within 1 iterations") as rec:
        lp = choose_look_posture(
            ROBOT,
            loop.tsril,
            LOOK_Q,
            (0.62, 0.12, 0.02),
            (0.45, -0.46, 0.06),
            max_iter=1,
            cache=False,
        )
    assert "look_ik_iters" in str(rec[0].message)
    assert lp.n_not_converged > 0
    assert not lp.feasible[lp.starts.refused == 1].any()
    assert np.all(lp.scores[lp.starts.refused != 0] == 0.0)


def test_the_iteration_cap_is_validated():
    with pytest.raises(InvalidInputError, match="look_ik_iters"):
        GDILConfig(look_ik_iters=0)
