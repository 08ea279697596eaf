"""The A-PSO swarm settings shared by both stage-2 optimisers (spec §4.8, §10; issue 23).

:class:`SwarmConfig` holds the swarm of the paper's adaptive PSO: its size,
inertia schedule, learning factors, velocity clamp, stall rule and seed. The
per-waypoint pose optimiser (:class:`gdil.PoseOptimizerConfig`, the paper's
stage 2), the segment glide (:class:`gdil.SelfMotionConfig`, the default
stage 2) and the generic :func:`gdil.pso.minimize` all run this one swarm and
validate it here, once.

The A-PSO (A28): ``v ← ω(t)v + c1 r1⊙(pbest − x) + c2 r2⊙(gbest − x)``,
``|v| ≤ v_max_frac · box width``, ω from ``omega_max`` to ``omega_min`` over
``max_iter`` iterations (``inertia="linear"``) or fitness-adaptive, stop when
gbest improves by less than ``delta`` over ``n_stall`` iterations.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from .._validation import check_config
from ..errors import InvalidInputError

__all__ = ["SWARM_FIELDS", "SwarmConfig", "check_swarm", "core_config"]


@dataclass(frozen=True)
class SwarmConfig:
    """The A-PSO swarm (PAPER unless marked, spec §10).

    Attributes:
        n_particles: swarm size (80).
        omega_max, omega_min: inertia weights (0.3, 0.1 ASSUMED; ω_min ≤ ω_max).
        c1, c2: cognitive and social learning factors (1.5).
        delta, n_stall: stop when gbest improves by less than ``delta``
            (1e-3, RESOLVED) over ``n_stall`` (10) iterations; ``n_stall=0``
            disables the rule.
        max_iter: T_max, the iteration cap (100, ASSUMED).
        v_max_frac: velocity clamp, a fraction of the box width (0.2, ASSUMED).
        v_init_frac: initial velocities, a fraction of v_max (0.1).
        inertia: ``"linear"`` (ω decreases linearly) or ``"adaptive"``
            (fitness-adaptive ω).
        coefficients: ``"constant"`` or ``"time_varying"`` (c1 → ``c1_final``,
            c2 → ``c2_final`` over the run).
        seed: the swarm's RNG seed (ChaCha8 streams, one per particle: runs
            repeat bit for bit whatever the thread count).
    """

    n_particles: int = 80
    omega_max: float = 0.3
    omega_min: float = 0.1
    c1: float = 1.5
    c2: float = 1.5
    delta: float = 1e-3
    n_stall: int = 10
    max_iter: int = 100
    v_max_frac: float = 0.2
    v_init_frac: float = 0.1
    inertia: Literal["linear", "adaptive"] = "linear"
    coefficients: Literal["constant", "time_varying"] = "constant"
    c1_final: float = 0.5
    c2_final: float = 2.5
    seed: int = 0

    def __post_init__(self) -> None:
        # The core's rules (pso.rs), so that a bad swarm fails where it is made.
        check_config(
            self,
            choices={
                "inertia": ("linear", "adaptive", "fitness_adaptive"),
                "coefficients": ("constant", "time_varying"),
            },
            positive=("v_max_frac",),
            nonneg=(
                "omega_max",
                "omega_min",
                "c1",
                "c2",
                "c1_final",
                "c2_final",
                "v_init_frac",
                "delta",
            ),
            ints={"n_particles": 1, "n_stall": 0, "max_iter": 0},
        )
        if self.omega_min > self.omega_max:
            raise InvalidInputError(
                f"SwarmConfig.omega_min: must not exceed omega_max "
                f"({self.omega_min} > {self.omega_max})"
            )


#: The fields of :class:`SwarmConfig` (the ``pso.*`` / ``sm.*`` setting keys that map to it).
SWARM_FIELDS = tuple(f.name for f in dataclasses.fields(SwarmConfig))


def check_swarm(config: object) -> None:
    """An optimiser config's ``swarm`` must be a :class:`SwarmConfig` (validated when made)."""
    swarm = getattr(config, "swarm", None)
    if not isinstance(swarm, SwarmConfig):
        raise InvalidInputError(
            f"{type(config).__name__}.swarm: must be a gdil.SwarmConfig, got {type(swarm).__name__}"
        )


def core_config(config: object) -> dict:
    """An optimiser config as the core's flat dict: its fields, its ``swarm``'s
    fields beside them, the seed as a u64."""
    d = dataclasses.asdict(config)  # type: ignore[call-overload]
    d.update(d.pop("swarm", {}))
    d["seed"] = int(d["seed"]) & 0xFFFF_FFFF_FFFF_FFFF
    return d
