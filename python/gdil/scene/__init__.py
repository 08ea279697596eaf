"""The MuJoCo tabletop world: Panda, table, basket, wrist camera and objects.

>>> from gdil.scene import random_scene
>>> scene = random_scene(4, seed=0)          # doctest: +SKIP
>>> scene.model, scene.data, scene.camera    # doctest: +SKIP
"""

from __future__ import annotations

from ._panda import GRIP_MAX, HOME, KV_RATIO
from .builder import (
    OVERHEAD,
    PLACEMENT_REGION,
    TABLE_HEIGHT,
    Basket,
    CameraSpec,
    Scene,
    Table,
    build_scene,
    random_objects,
    random_scene,
)
from .objects import (
    GRASPABLE_WIDTH,
    KINDS,
    GeomSpec,
    ObjectSpec,
    bar,
    box,
    cylinder,
    footprint_distance,
    l_shape,
    make_object,
    sphere,
    t_shape,
    u_shape,
)

__all__ = [
    "GRASPABLE_WIDTH",
    "GRIP_MAX",
    "HOME",
    "KINDS",
    "KV_RATIO",
    "OVERHEAD",
    "PLACEMENT_REGION",
    "TABLE_HEIGHT",
    "Basket",
    "CameraSpec",
    "GeomSpec",
    "ObjectSpec",
    "Scene",
    "Table",
    "bar",
    "box",
    "build_scene",
    "cylinder",
    "footprint_distance",
    "l_shape",
    "make_object",
    "random_objects",
    "random_scene",
    "sphere",
    "t_shape",
    "u_shape",
]
