"""Singulation (issue 24): a clump not graspable whole gives its part on top first."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _grasp_shapes import box_cloud
from gdil.grasp import GraspConfig, GraspDetector
from gdil.grasp.singulation import singulation_parts
from gdil.robot.franka import panda


@pytest.fixture(scope="module")
def robot():
    return panda()


def _cube_on_tray(rng) -> tuple[np.ndarray, np.ndarray]:
    """A 4 cm cube standing on a 14 x 11 x 2 cm tray: one clump; and the cube's mask."""
    tray = box_cloud(rng, (0.55, 0.0), (0.14, 0.11, 0.02))
    under = (np.abs(tray[:, 0] - 0.56) < 0.02) & (np.abs(tray[:, 1] - 0.01) < 0.02)
    tray = tray[~under]  # hidden under the cube
    cube = box_cloud(rng, (0.56, 0.01), (0.04, 0.04, 0.04))
    cube[:, 2] += 0.02
    return np.vstack([tray, cube]), np.r_[np.zeros(len(tray), bool), np.ones(len(cube), bool)]


def test_the_part_on_top_comes_first(rng):
    pts, is_cube = _cube_on_tray(rng)
    parts = singulation_parts(pts)
    assert parts, "a cube standing on a tray is a part on top"
    first = parts[0]
    assert is_cube[first].mean() > 0.95 and is_cube[first].sum() > 0.6 * is_cube.sum()
    # one object alone has no part on top; nor do two side by side of one height
    assert singulation_parts(box_cloud(rng, (0.5, 0.0), (0.06, 0.04, 0.05))) == []
    pair = np.vstack(
        [
            box_cloud(rng, (0.5, 0.0), (0.05, 0.05, 0.05)),
            box_cloud(rng, (0.5, 0.05), (0.05, 0.05, 0.05)),
        ]
    )
    assert singulation_parts(pair) == []


def test_a_clump_gives_a_grasp_on_its_top_part(rng, robot):
    pts, is_cube = _cube_on_tray(rng)
    det = GraspDetector(robot, GraspConfig(table_z=0.0)).detect([pts], robot.q_home)
    (obj,) = det.objects
    assert obj.graspable and any("singulation" in n for n in obj.notes)
    g = obj.grasp
    assert abs(g.x - 0.56) < 0.01 and abs(g.y - 0.01) < 0.01  # on the cube
    assert g.z > 0.04  # above the tray: the fingers close on the cube
    assert len(obj.points) < len(pts)  # the detection is the part's
    off = GraspDetector(robot, GraspConfig(table_z=0.0, singulate=False)).detect(
        [pts], robot.q_home
    )
    assert not any("singulation" in n for n in off.objects[0].notes)


def test_objects_standing_apart_are_detected_as_without_it(rng, robot):
    objs = [
        box_cloud(rng, (0.45, -0.1), (0.06, 0.04, 0.05)),
        box_cloud(rng, (0.6, 0.1), (0.12, 0.03, 0.03), yaw=0.4),
    ]
    cfg = GraspConfig(table_z=0.0)
    on = GraspDetector(robot, cfg).detect(objs, robot.q_home)
    off = GraspDetector(robot, dataclasses.replace(cfg, singulate=False)).detect(objs, robot.q_home)
    assert on.order == off.order
    for a, b in zip(on.objects, off.objects, strict=True):
        assert a.grasp.g == b.grasp.g and a.notes == b.notes
