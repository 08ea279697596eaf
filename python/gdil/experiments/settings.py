"""Dotted config overrides: the one way to change a setting of the method (issues 8, 12).

A setting key is ``NAMESPACE.FIELD`` on the real, frozen configuration objects:

- ``gdil.*``  :class:`gdil.GDILConfig` (the task loop)
- ``grasp.*`` :class:`gdil.GraspConfig` (f_s, k_max, l_max, …)
- ``tsril.*`` :class:`gdil.TSRILConfig` (n_wp, use_dtw, forcing, …)
- ``dmp.*``   :class:`gdil.learn.DMPConfig`, ``TSRILConfig.dmp`` (n_basis, alpha_z, …)
- ``pso.*``   :class:`gdil.PoseOptimizerConfig`, ``TSRILConfig.optimizer`` (n_particles,
  omega_max, w_manipulability, w_pose, …)
- ``ik.*``    :class:`gdil.robot.IkConfig`, ``TSRILConfig.ik`` (the DLS ablation's IK)
- ``sm.*``    :class:`gdil.SelfMotionConfig`, ``TSRILConfig.self_motion`` (path_weight,
  basis, step, …)

The swarm of both stage-2 optimisers is a nested :class:`gdil.SwarmConfig`
(``PoseOptimizerConfig.swarm``, ``SelfMotionConfig.swarm``); its fields are
named in their optimiser's namespace: ``pso.n_particles`` sets
``optimizer.swarm.n_particles``, ``sm.seed`` ``self_motion.swarm.seed``.

:func:`apply_settings` turns a variant (:mod:`gdil.experiments.variants`, itself
a set of such overrides) and a setting's overrides into the :class:`Configs`
the factory assembles. Unknown keys raise :class:`SweepConfigError` naming the
valid fields; bad values raise it with the config's own message.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from functools import cache
from typing import Any, NamedTuple

from ..errors import InvalidInputError
from ..grasp import GraspConfig
from ..plan.loop import GDILConfig
from ..plan.tsril import TSRILConfig
from ..robot.swarm import SWARM_FIELDS
from .variants import variant as _variant

__all__ = [
    "NAMESPACES",
    "NESTED",
    "ROOTS",
    "Configs",
    "SweepConfigError",
    "apply_settings",
    "valid_keys",
]


class SweepConfigError(InvalidInputError):
    """A sweep config or setting that cannot be run (unknown key, bad value, duplicate id…)."""


class Configs(NamedTuple):
    """The configuration of one GD-IL loop (unpacks as ``gdil, grasp, tsril``)."""

    gdil: GDILConfig
    grasp: GraspConfig
    tsril: TSRILConfig


#: The namespaces of the configs of :class:`Configs` themselves ...
ROOTS = ("gdil", "grasp", "tsril")
#: ... and those of the typed settings nested in ``TSRILConfig`` (namespace: field).
NESTED = {"dmp": "dmp", "pso": "optimizer", "ik": "ik", "sm": "self_motion"}
#: Every namespace of a setting key.
NAMESPACES = (*ROOTS, *NESTED)


def _defaults() -> Configs:
    return Configs(GDILConfig(), GraspConfig(), TSRILConfig())


def _config(configs: Configs, ns: str) -> Any:
    if ns in NESTED:
        return getattr(configs.tsril, NESTED[ns])
    return getattr(configs, ns)


def _fields(cfg: Any) -> list[str]:
    """A config's setting fields; a nested swarm's fields stand for ``swarm`` itself."""
    names = [f.name for f in dataclasses.fields(cfg)]
    if "swarm" in names:
        names = [*SWARM_FIELDS, *(n for n in names if n != "swarm")]
    return names


@cache
def valid_keys() -> dict[str, tuple[str, ...]]:
    """The valid fields of every setting namespace (``{"grasp": ("f_s", …), …}``)."""
    base = _defaults()
    return {
        ns: tuple(
            name
            for name in _fields(_config(base, ns))
            if not (ns == "tsril" and name in NESTED.values())
        )
        for ns in NAMESPACES
    }


def _split(settings: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Group dotted overrides by namespace, rejecting unknown keys (naming the valid ones)."""
    keys = valid_keys()
    out: dict[str, dict[str, Any]] = {ns: {} for ns in keys}
    for key, value in settings.items():
        ns, dot, name = str(key).partition(".")
        if not dot or ns not in keys:
            raise SweepConfigError(
                f"setting key {key!r}: expected NAMESPACE.FIELD with NAMESPACE one of "
                f"{sorted(keys)} (e.g. grasp.f_s, pso.n_particles, dmp.n_basis)"
            )
        if name not in keys[ns]:
            raise SweepConfigError(
                f"setting key {key!r}: {ns} has no field {name!r}; valid {ns}.* fields: "
                + ", ".join(keys[ns])
            )
        out[ns][name] = value
    return out


def _replace(cfg, changes: dict[str, Any]):
    """``dataclasses.replace`` with YAML lists as tuples where the field holds a tuple."""
    if not changes:
        return cfg
    if hasattr(cfg, "swarm"):  # pso.n_particles → optimizer.swarm.n_particles
        swarm = {k: v for k, v in changes.items() if k in SWARM_FIELDS}
        changes = {k: v for k, v in changes.items() if k not in SWARM_FIELDS}
        if swarm:
            changes["swarm"] = _replace(cfg.swarm, swarm)
    changes = {
        k: tuple(v) if isinstance(v, list) and isinstance(getattr(cfg, k), tuple) else v
        for k, v in changes.items()
    }
    return dataclasses.replace(cfg, **changes)


def apply_settings(variant: str, settings: Mapping[str, Any] | None = None) -> Configs:
    """The :class:`Configs` of ``variant`` with the dotted ``settings`` applied on top.

    Every config validates itself on construction; an unknown variant, key
    or a bad value raises :class:`SweepConfigError`.
    """
    settings = dict(settings or {})
    try:
        overrides = _variant(variant).overrides
    except ValueError as exc:
        raise SweepConfigError(str(exc)) from None
    groups = _split({**overrides, **settings})
    try:
        base = _defaults()
        nested = {
            field: _replace(_config(base, ns), groups[ns])
            for ns, field in NESTED.items()
            if groups[ns]
        }
        tsril = _replace(base.tsril, {**groups["tsril"], **nested})
        return Configs(
            _replace(base.gdil, groups["gdil"]), _replace(base.grasp, groups["grasp"]), tsril
        )
    except (ValueError, TypeError) as exc:
        raise SweepConfigError(f"settings {settings}: {exc}") from exc
