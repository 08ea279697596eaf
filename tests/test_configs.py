"""One configuration style (issue 12): frozen dataclasses that check themselves on
construction and raise InvalidInputError naming the field, typed nested settings,
and one way to override them (dotted keys, :mod:`gdil.experiments.settings`)."""

from __future__ import annotations

import dataclasses

import pytest
from gdil.errors import InvalidInputError
from gdil.experiments.settings import SweepConfigError, apply_settings
from gdil.grasp import GraspConfig
from gdil.learn import DMPConfig
from gdil.perception import PerceptionConfig
from gdil.plan import GDILConfig, TSRILConfig
from gdil.robot import IkConfig, PoseOptimizerConfig, SelfMotionConfig, SwarmConfig

CONFIGS = (
    GDILConfig,
    GraspConfig,
    TSRILConfig,
    PoseOptimizerConfig,
    SelfMotionConfig,
    SwarmConfig,
    PerceptionConfig,
)


@pytest.mark.parametrize("cls", CONFIGS + (DMPConfig, IkConfig), ids=lambda c: c.__name__)
def test_every_config_is_a_frozen_dataclass(cls):
    cfg = cls()
    assert dataclasses.is_dataclass(cfg)
    name = dataclasses.fields(cfg)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cfg, name, getattr(cfg, name))


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (GDILConfig, "demo_start", "anywhere"),
        (GDILConfig, "max_attempts", 0),
        (GDILConfig, "look_duration", -1.0),
        (GDILConfig, "nominal_grasp", (0.6, 0.1)),
        (GraspConfig, "f_s", 0.0),
        (TSRILConfig, "n_wp", 1),
        (TSRILConfig, "forcing", "spline"),
        (TSRILConfig, "posture_retry", (-1.0,)),
        (SwarmConfig, "n_particles", 0),
        (SwarmConfig, "inertia", "cubic"),
        (PoseOptimizerConfig, "swarm", {"n_particles": 8}),
        (PoseOptimizerConfig, "w_pose", -1.0),
        (PerceptionConfig, "plane", "magic"),
        (PerceptionConfig, "max_points", 0),
        (DMPConfig, "n_basis", 1),
        (IkConfig, "max_iter", -1),
        (IkConfig, "pos_tol", 0.0),
    ],
)
def test_a_bad_field_fails_on_construction_naming_it(cls, field, value):
    with pytest.raises(InvalidInputError, match=field):
        cls(**{field: value})


def test_tsril_settings_are_typed_and_mappings_are_converted():
    cfg = TSRILConfig()
    assert isinstance(cfg.dmp, DMPConfig) and isinstance(cfg.ik, IkConfig)
    assert isinstance(cfg.optimizer, PoseOptimizerConfig)
    old_style = TSRILConfig(dmp={"n_basis": 15}, ik={"max_iter": 50}, optimizer=None)
    assert old_style.dmp == DMPConfig(n_basis=15) and old_style.ik.kwargs() == {"max_iter": 50}
    assert old_style.optimizer == PoseOptimizerConfig()
    assert repr(DMPConfig(n_basis=15)) == "DMPConfig(n_basis=15)"
    with pytest.raises(InvalidInputError, match="TSRILConfig.optimizer"):
        TSRILConfig(optimizer={"n_particles": 8})


def test_dotted_overrides_are_the_one_way_to_change_a_setting():
    gdil, grasp, tsril = apply_settings(
        "lwr-only",
        {
            "gdil.nominal_grasp": [0.6, 0.1, 0.02],
            "dmp.n_basis": 12,
            "pso.seed": 3,
            "ik.rest": [0] * 7,
            "sm.path_weight": 0.5,
        },
    )
    assert gdil.nominal_grasp == (0.6, 0.1, 0.02)  # a YAML list becomes the field's tuple
    assert tsril.forcing == "lwr" and tsril.dmp.n_basis == 12 and tsril.optimizer.swarm.seed == 3
    assert tsril.ik.rest == (0.0,) * 7
    assert tsril.self_motion.path_weight == 0.5
    with pytest.raises(SweepConfigError, match="SwarmConfig.n_particles"):
        apply_settings("gdil", {"pso.n_particles": 0})
    with pytest.raises(SweepConfigError, match="unknown 'nope'"):
        apply_settings("nope")
