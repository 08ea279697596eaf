"""Household objects of real size and shape: mugs, bottles, bowls, cans, cereal boxes, books.

Mugs, bottles, bowls and cans are procedural meshes (:mod:`gdil.sim.meshes`:
surfaces of revolution, a swept handle); cereal boxes and books are boxes of
their usual proportions. Sizes follow common products (a 250-350 ml mug, a
0.5 l bottle, a cereal bowl, a 400 g can, a 375 g cereal box standing up, a
paperback). Every kind but the bowl and the book (lying flat) has a side the
Panda's 8 cm opening spans from above (:data:`TOP_GRASPABLE`).
"""

from __future__ import annotations

import numpy as np

from .meshes import bottle as _bottle
from .meshes import bowl as _bowl
from .meshes import can as _can
from .meshes import cup, mug_handle
from .objects import GeomSpec, ObjectSpec, _centred

#: Kinds built here (:func:`make_household`; :func:`gdil.sim.objects.make_object` accepts them).
HOUSEHOLD_KINDS = ("mug", "bottle", "bowl", "can", "cereal", "book")
#: The household kinds a top-down parallel gripper of 8 cm can take.
TOP_GRASPABLE = ("mug", "bottle", "can", "cereal")


def mug(name: str, radius: float = 0.036, height: float = 0.095, **kw) -> ObjectSpec:
    """A mug: an open cup (4 mm wall) with a C handle on its +x side."""
    body = GeomSpec.from_mesh(cup(radius, height, taper=0.003))
    handle = GeomSpec.from_mesh(mug_handle(radius, height))
    return ObjectSpec(name, "mug", _centred([body, handle]), **kw)


def bottle(name: str, radius: float = 0.032, height: float = 0.21, **kw) -> ObjectSpec:
    """A closed bottle with a shoulder, a neck and a cap, standing."""
    return ObjectSpec(name, "bottle", _centred([GeomSpec.from_mesh(_bottle(radius, height))]), **kw)


def bowl(name: str, radius: float = 0.07, height: float = 0.055, **kw) -> ObjectSpec:
    """An open bowl (5 mm wall) on a foot half its rim's radius."""
    return ObjectSpec(name, "bowl", _centred([GeomSpec.from_mesh(_bowl(radius, height))]), **kw)


def can(name: str, radius: float = 0.037, height: float = 0.11, **kw) -> ObjectSpec:
    """A food can with a recessed lid."""
    return ObjectSpec(name, "can", _centred([GeomSpec.from_mesh(_can(radius, height))]), **kw)


def cereal_box(name: str, size=(0.065, 0.19, 0.28), **kw) -> ObjectSpec:
    """A cereal box standing on its narrow base (full extents x, y, z; thin along x)."""
    return ObjectSpec(name, "cereal", (GeomSpec("box", tuple(map(float, size))),), **kw)


def book(name: str, size=(0.18, 0.12, 0.025), **kw) -> ObjectSpec:
    """A book lying flat (full extents x, y, z); lean it with ``pitch``."""
    return ObjectSpec(name, "book", (GeomSpec("box", tuple(map(float, size))),), **kw)


def make_household(kind: str, name: str, rng: np.random.Generator, **kw) -> ObjectSpec:
    """A household object of ``kind`` (:data:`HOUSEHOLD_KINDS`) with sizes sampled from ``rng``."""
    u = rng.uniform
    if kind == "mug":
        return mug(name, u(0.03, 0.036), u(0.08, 0.1), mass=u(0.2, 0.35), **kw)
    if kind == "bottle":
        return bottle(name, u(0.028, 0.034), u(0.18, 0.24), mass=u(0.3, 0.6), **kw)
    if kind == "bowl":
        return bowl(name, u(0.06, 0.08), u(0.045, 0.065), mass=u(0.2, 0.4), **kw)
    if kind == "can":
        return can(name, u(0.03, 0.036), u(0.07, 0.12), mass=u(0.2, 0.45), **kw)
    if kind == "cereal":
        size = (u(0.055, 0.07), u(0.17, 0.21), u(0.24, 0.3))
        return cereal_box(name, size, mass=u(0.3, 0.5), **kw)
    if kind == "book":
        size = (u(0.13, 0.2), u(0.09, 0.14), u(0.015, 0.035))
        return book(name, size, mass=u(0.15, 0.4), **kw)
    raise ValueError(f"unknown household kind {kind!r}; expected one of {HOUSEHOLD_KINDS}")


__all__ = [
    "HOUSEHOLD_KINDS",
    "TOP_GRASPABLE",
    "book",
    "bottle",
    "bowl",
    "can",
    "cereal_box",
    "make_household",
    "mug",
]
