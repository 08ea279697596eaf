"""The MuJoCo tabletop world: Panda, table, basket, wrist camera and objects.

>>> from gdil.sim import random_scene
>>> scene = random_scene(4, seed=0)          # doctest: +SKIP
>>> scene.model, scene.data, scene.camera    # doctest: +SKIP
"""

from __future__ import annotations

from ..geometry import min_jerk
from .builder import (
    ALL_KINDS,
    OVERHEAD,
    PLACEMENT_REGION,
    TABLE_HEIGHT,
    VIEW_CAMERA,
    Basket,
    CameraSpec,
    Scene,
    Table,
    build_scene,
    random_objects,
    random_scene,
)
from .clutter import ClutterConfig, clutter_scene, settle, touching_pairs
from .environment import MujocoEnvironment
from .execution import Executor, TrackLog
from .fixtures import Bin, Mount, Wall
from .household import HOUSEHOLD_KINDS, book, bottle, bowl, can, cereal_box, make_household, mug
from .ik import IkResult, SiteIK, cartesian_segment, top_down
from .judge import MATCH_RADIUS, SceneJudge
from .look import LOOK_HEIGHT, coverage, look_pose, look_target
from .objects import (
    GRASPABLE_WIDTH,
    KINDS,
    GeomSpec,
    ObjectSpec,
    Part,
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
from .panda import GRIP_MAX, HOME, KV_RATIO

__all__ = [
    "ALL_KINDS",
    "Bin",
    "ClutterConfig",
    "HOUSEHOLD_KINDS",
    "Mount",
    "Wall",
    "book",
    "bottle",
    "bowl",
    "can",
    "cereal_box",
    "clutter_scene",
    "make_household",
    "mug",
    "settle",
    "touching_pairs",
    "GRASPABLE_WIDTH",
    "GRIP_MAX",
    "HOME",
    "KINDS",
    "KV_RATIO",
    "LOOK_HEIGHT",
    "MATCH_RADIUS",
    "OVERHEAD",
    "PLACEMENT_REGION",
    "TABLE_HEIGHT",
    "VIEW_CAMERA",
    "Basket",
    "CameraSpec",
    "Executor",
    "MujocoEnvironment",
    "SceneJudge",
    "GeomSpec",
    "IkResult",
    "ObjectSpec",
    "Part",
    "Scene",
    "SiteIK",
    "Table",
    "TrackLog",
    "bar",
    "box",
    "build_scene",
    "cartesian_segment",
    "coverage",
    "cylinder",
    "footprint_distance",
    "l_shape",
    "look_pose",
    "look_target",
    "make_object",
    "min_jerk",
    "random_objects",
    "random_scene",
    "sphere",
    "t_shape",
    "top_down",
    "u_shape",
]
