"""Cluttered scenes: household meshes, fixtures, touching and leaning objects, settling."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.sim import (
    HOUSEHOLD_KINDS,
    Bin,
    ClutterConfig,
    Mount,
    Wall,
    box,
    build_scene,
    clutter_scene,
    make_household,
    touching_pairs,
)
from gdil.sim import bowl as bowl_object
from gdil.sim.camera import intrinsics, make_renderer, render_segmentation
from gdil.sim.household import TOP_GRASPABLE
from gdil.sim.look import look_pose
from gdil.sim.meshes import bottle, bowl, cup, mug_handle
from gdil.sim.objects import footprint_distance


@pytest.mark.parametrize(
    "mesh, volume",
    [
        (cup(0.04, 0.09), None),
        (mug_handle(0.04, 0.09), None),
        (bottle(0.03, 0.2), math.pi * 0.03**2 * 0.2),
        (bowl(0.07, 0.05), None),
    ],
)
def test_meshes_are_closed_and_wound_outward(mesh, volume):
    f = mesh.faces
    edges = np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()  # every edge joins two faces: closed
    assert mesh.signed_volume > 0
    if volume is not None:  # a bottle is a little less than its bounding cylinder
        assert 0.6 * volume < mesh.volume < volume


def test_household_objects_have_real_sizes(rng):
    for kind in HOUSEHOLD_KINDS:
        o = make_household(kind, kind, rng)
        lo, hi = o.footprint()[0].min(0), o.footprint()[0].max(0)
        assert 0.02 < o.height < 0.31 and (hi - lo).max() < 0.22, kind
        if kind in TOP_GRASPABLE:  # bowls and flat books are wider than the gripper
            assert o.graspable_width() < 0.075 or kind == "mug"


def test_mesh_objects_render_where_they_stand():
    scene = build_scene([bowl_object("m", x=0.5, y=0.05, yaw=0.4)], overhead=True)
    m, d = scene.model, scene.data
    seg = render_segmentation(m, d, "overhead", width=320, height=240)
    K = intrinsics(m, "overhead", 320, 240)
    v, u = np.nonzero(seg == m.body("m").id)
    # overhead camera: image right = +x, image up = +y, 1.1 m above the table
    x = 0.55 + (u.mean() - K.cx) / K.fx * (1.1 - 0.03)
    y = 0.0 - (v.mean() - K.cy) / K.fy * (1.1 - 0.03)
    assert abs(x - 0.5) < 0.003 and abs(y - 0.05) < 0.003


def test_tilted_footprint_and_height():
    flat = box("b", (0.16, 0.1, 0.02))
    leaning = box("b", (0.16, 0.1, 0.02), pitch=math.radians(30))
    assert leaning.height == pytest.approx(0.16 * 0.5 + 0.02 * math.cos(math.radians(30)))
    ext = np.ptp(np.vstack(leaning.footprint()), axis=0)
    assert ext[0] == pytest.approx(0.16 * math.cos(math.radians(30)) + 0.01, abs=1e-9)
    np.testing.assert_allclose(flat.footprint()[0], box("b", (0.16, 0.1, 0.02)).footprint()[0])


def test_fixtures_are_static_bodies_with_unique_names():
    fx = [Bin(), Wall(center=(0.55, -0.27)), Mount()]
    scene = build_scene([], fixtures=fx)
    m = scene.model
    assert scene.fixture_names == ("bin", "wall", "mount")
    for name in scene.fixture_names:
        assert m.body_jntnum[m.body(name).id] == 0
    with pytest.raises(InvalidInputError, match="taken"):
        build_scene([box("wall")], fixtures=[Wall()])


@pytest.fixture(scope="module")
def scenes():
    return [clutter_scene(seed) for seed in (0, 1, 2)]


def test_clutter_scene_is_cluttered_and_at_rest(scenes):
    for scene in scenes:
        names = set(scene.object_names)
        assert 4 <= len(names) <= 8
        pairs = touching_pairs(scene)
        touching = {n for p in pairs if set(p) <= names for n in p}
        assert len(touching) >= len(names) / 2
        m, d = scene.model, scene.data
        for _ in range(100):  # already at rest: nothing moves
            mujoco.mj_step(m, d)
        for n in scene.object_names:
            np.testing.assert_allclose(scene.object_pose(n), scene.true_poses[n], atol=1e-3)
        scene.reset()


def test_clutter_scene_same_seed_same_scene(scenes):
    again = clutter_scene(1)
    assert again.object_names == scenes[1].object_names
    for n in again.object_names:
        np.testing.assert_array_equal(again.true_poses[n], scenes[1].true_poses[n])


def test_clutter_scene_the_camera_sees_every_object(scenes):
    scene = scenes[2]
    m, d = scene.model, scene.data
    d.qpos[scene.arm_qpos_adr] = look_pose(scene)
    mujoco.mj_forward(m, d)
    r = make_renderer(m, intrinsics(m, scene.camera))
    seg = render_segmentation(m, d, scene.camera, r)
    r.close()
    for n in scene.object_names:
        assert (seg == m.body(n).id).sum() > 200, n
    scene.reset()


def test_clutter_config_checks():
    with pytest.raises(InvalidInputError, match="n_objects"):
        ClutterConfig(n_objects=(5, 3))
    with pytest.raises(InvalidInputError, match="touching"):
        ClutterConfig(touching=1.5)
    with pytest.raises(InvalidInputError, match="kinds"):
        ClutterConfig(kinds=("teapot",))


def test_touching_placement_is_within_a_tenth_of_a_millimetre():
    from gdil.sim.clutter import _draw

    objects, _ = _draw(3, 0, ClutterConfig(bin=0, wall=0, mount=0, leaning=0, touching=1))
    d = [min(footprint_distance(a, b) for b in objects if b is not a) for a in objects[1:]]
    assert max(d) < 1e-3 and np.median(d) < 1e-4
