"""Dotted config overrides: the one way to change a setting of the method (issues 8, 12).

A setting key is ``NAMESPACE.FIELD`` on the real configuration objects:

- ``gdil.*``  :class:`gdil.GDILConfig` (the task loop)
- ``grasp.*`` :class:`gdil.GraspConfig` (f_s, k_max, l_max, …)
- ``tsril.*`` :class:`gdil.TSRILConfig` (n_wp, use_dtw, forcing, …)
- ``dmp.*``   :class:`gdil.DMP` keyword arguments (n_basis, alpha_z, …; ``TSRILConfig.dmp``)
- ``pso.*``   :class:`gdil.PoseOptimizerConfig` (n_particles, omega_max, w_manipulability,
  w_pose, …; ``TSRILConfig.optimizer``)
- ``ik.*``    :meth:`gdil.Robot.ik` keyword arguments of the DLS ablation (``TSRILConfig.ik``)

:func:`apply_settings` turns a variant (:mod:`gdil.experiments.variants`) and
overrides into the :class:`Configs` the factory assembles; unknown keys and
invalid values raise :class:`SettingsError` naming the valid fields.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from functools import cache
from typing import Any, NamedTuple

from ..grasp import GraspConfig
from ..learn.dmp import DMP
from ..plan.loop import GDILConfig
from ..plan.tsril import TSRILConfig
from ..robot.model import Robot
from ..robot.pose_optimizer import PoseOptimizerConfig
from .variants import variant as _variant

__all__ = ["Configs", "SweepConfigError", "apply_settings", "valid_keys"]


class SweepConfigError(ValueError):
    """A sweep config or setting that cannot be run (unknown key, bad value, duplicate id…)."""


class Configs(NamedTuple):
    """The configuration of one GD-IL loop (unpacks as ``gdil, grasp, tsril``)."""

    gdil: GDILConfig
    grasp: GraspConfig
    tsril: TSRILConfig


@cache
def valid_keys() -> dict[str, tuple[str, ...]]:
    """The valid fields of every setting namespace (``{"grasp": ("f_s", …), …}``)."""

    def fields(cls, skip=()):
        return tuple(f.name for f in dataclasses.fields(cls) if f.name not in skip)

    def params(fn, skip=()):
        ps = inspect.signature(fn).parameters.values()
        return tuple(
            p.name for p in ps if p.name not in ("self", *skip) and p.kind is not p.VAR_KEYWORD
        )

    ik = inspect.signature(Robot.ik).parameters.values()
    return {
        "gdil": fields(GDILConfig),
        "grasp": fields(GraspConfig),
        "tsril": fields(TSRILConfig, ("dmp", "optimizer", "ik")),
        "dmp": params(DMP.__init__, ("n_dims",)),
        "pso": fields(PoseOptimizerConfig),
        "ik": tuple(p.name for p in ik if p.kind is p.KEYWORD_ONLY),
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


def _coerce(cls: type, changes: dict[str, Any]) -> dict[str, Any]:
    """YAML lists become tuples where the dataclass field defaults to a tuple."""
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    return {
        k: tuple(v) if isinstance(v, list) and isinstance(defaults.get(k), tuple) else v
        for k, v in changes.items()
    }


def apply_settings(variant: str, settings: Mapping[str, Any] | None = None) -> Configs:
    """The :class:`Configs` of ``variant`` with the dotted ``settings`` applied on top.

    Validates what can be validated without the robot; raises
    :class:`SweepConfigError` on an unknown variant, key or value.
    """
    try:
        base = _variant(variant)
    except ValueError as exc:
        raise SweepConfigError(str(exc)) from None
    settings = dict(settings or {})
    groups = _split({**base.overrides, **settings})
    try:
        gcfg = dataclasses.replace(GDILConfig(), **_coerce(GDILConfig, groups["gdil"]))
        gc = dataclasses.replace(GraspConfig(), **_coerce(GraspConfig, groups["grasp"]))
        tc = TSRILConfig()
        changes = _coerce(TSRILConfig, groups["tsril"])
        if groups["dmp"]:
            changes["dmp"] = {**tc.dmp, **groups["dmp"]}
        if groups["ik"]:
            changes["ik"] = {**tc.ik, **groups["ik"]}
        if groups["pso"]:
            opt = tc.optimizer if tc.optimizer is not None else PoseOptimizerConfig()
            changes["optimizer"] = dataclasses.replace(
                opt, **_coerce(PoseOptimizerConfig, groups["pso"])
            )
        tc = dataclasses.replace(tc, **changes)
        tc.validate()
    except (ValueError, TypeError) as exc:
        raise SweepConfigError(f"settings {settings}: {exc}") from exc
    return Configs(gcfg, gc, tc)
