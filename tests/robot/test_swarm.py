"""One A-PSO swarm for both stage-2 optimisers (issue 23): SwarmConfig, its one validation."""

from __future__ import annotations

import dataclasses

import pytest
from gdil.errors import InvalidInputError
from gdil.experiments.settings import apply_settings, valid_keys
from gdil.robot.pose_optimizer import PoseOptimizerConfig, minimize
from gdil.robot.self_motion import SelfMotionConfig
from gdil.robot.swarm import SWARM_FIELDS, SwarmConfig


def test_the_defaults_are_the_papers_swarm():
    s = SwarmConfig()
    assert (s.n_particles, s.omega_max, s.omega_min, s.c1, s.c2) == (80, 0.3, 0.1, 1.5, 1.5)
    assert (s.delta, s.n_stall, s.max_iter) == (1e-3, 10, 100)
    assert PoseOptimizerConfig().swarm == s == SelfMotionConfig().swarm


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_particles", 0),
        ("n_particles", 2.5),
        ("max_iter", -1),
        ("omega_max", float("nan")),
        ("v_max_frac", 0.0),
        ("inertia", "cubic"),
        ("coefficients", "random"),
    ],
)
def test_a_bad_swarm_is_refused_where_it_is_made(field, value):
    with pytest.raises(InvalidInputError, match=f"SwarmConfig.{field}"):
        SwarmConfig(**{field: value})
    # the generic A-PSO checks its keywords with the same rules
    with pytest.raises(InvalidInputError, match=f"SwarmConfig.{field}"):
        minimize(lambda X: X[:, 0], [(0.0, 1.0)], **{field: value})


def test_the_inertia_range():
    with pytest.raises(InvalidInputError, match="omega_min: must not exceed omega_max"):
        SwarmConfig(omega_min=0.5)


@pytest.mark.parametrize("config", [PoseOptimizerConfig, SelfMotionConfig])
def test_both_optimisers_hold_one_swarm(config):
    with pytest.raises(InvalidInputError, match=f"{config.__name__}.swarm"):
        config(swarm={"n_particles": 8})  # type: ignore[arg-type]
    cfg = config(swarm=SwarmConfig(n_particles=8, seed=2**64 + 3))
    core = cfg._as_dict()  # what the Rust core reads: flat, the seed a u64
    assert "swarm" not in core and set(SWARM_FIELDS) <= set(core)
    assert core["n_particles"] == 8 and core["seed"] == 3
    assert not set(SWARM_FIELDS) & {f.name for f in dataclasses.fields(config)}


def test_the_dotted_keys_name_the_swarm_in_its_optimisers_namespace():
    keys = valid_keys()
    for ns in ("pso", "sm"):
        assert set(SWARM_FIELDS) <= set(keys[ns]) and "swarm" not in keys[ns]
    _, _, tsril = apply_settings(
        "gdil", {"pso.n_particles": 40, "pso.posture_weight": 2.0, "sm.seed": 4, "sm.basis": 2}
    )
    assert tsril.optimizer.swarm == SwarmConfig(n_particles=40)
    assert tsril.optimizer.posture_weight == 2.0
    assert tsril.self_motion.swarm == SwarmConfig(seed=4) and tsril.self_motion.basis == 2
