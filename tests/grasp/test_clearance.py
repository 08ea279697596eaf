"""Hand clearance against fixtures (issue 24): gdil.grasp.clearance, the detector's
``fixtures``, and the fixture points of a depth observation."""

from __future__ import annotations

import numpy as np
import pytest
from _grasp_shapes import box_cloud
from gdil.grasp import top_down_pose
from gdil.grasp.clearance import PANDA_HAND, hand_clearance
from gdil.perception.camera import Intrinsics, looking_down
from gdil.perception.segmentation import Observation, Segmentation


def _hits(*args, **kw) -> int:
    return hand_clearance(*args, **kw)[0]


def _lift(*args, **kw) -> float:
    return hand_clearance(*args, **kw)[1]


def _wall(x=None, y=None, height=0.2, spacing=0.004) -> np.ndarray:
    """Points of a vertical wall face at x = ``x`` (along y) or y = ``y`` (along x)."""
    s, h = np.meshgrid(np.arange(-0.2, 0.2, spacing), np.arange(0.0, height, spacing))
    s, h = s.ravel(), h.ravel()
    if x is not None:
        return np.column_stack([np.full(s.size, x), s, h])
    return np.column_stack([0.5 + s, np.full(s.size, y), h])


def _pose(z=0.05) -> np.ndarray:
    """TCP at (0.5, 0, z), tool x = base x, the jaws along base y."""
    return top_down_pose(0.5, 0.0, z, 0.0, 1.0)


def test_hand_hits_each_part_above_its_bottom():
    pose = _pose()
    # beside the jaws, 7 cm above the TCP: the hand (bottom 37 mm above the TCP)
    assert _hits(pose, 0.08, [[0.5, 0.08, 0.12]]) == 1
    # the same spot 1 cm above the TCP: below the hand, outside the fingers
    assert _hits(pose, 0.08, [[0.5, 0.08, 0.06]]) == 0
    # under a finger (outward of the pad face at 4 cm), at TCP height, and below the tip
    assert _hits(pose, 0.08, [[0.5, 0.05, 0.05]]) == 1
    assert _hits(pose, 0.08, [[0.5, 0.05, 0.03]]) == 0
    # a narrower opening moves the fingers in
    assert _hits(pose, 0.08, [[0.5, 0.057, 0.05]]) == 1
    assert _hits(pose, 0.04, [[0.5, 0.057, 0.05]]) == 0
    assert _hits(pose, 0.04, [[0.5, 0.03, 0.05]]) == 1
    # across the jaws the hand is only ±31.6 mm wide (link 7 ±43.9 mm from 104 mm up)
    assert _hits(pose, 0.08, [[0.54, 0.0, 0.12]]) == 0
    assert _hits(pose, 0.08, [[0.54, 0.0, 0.2]]) == 1
    assert _hits(pose, 0.08, np.zeros((0, 3))) == 0
    assert len(PANDA_HAND.boxes) == 3


def test_hand_hits_follows_the_yaw():
    wall = _wall(y=0.09)  # along x, 9 cm beside the grasp point
    assert _hits(_pose(), 0.06, wall) > 0  # jaws (and the 21 cm hand) toward it
    turned = top_down_pose(0.5, 0.0, 0.05, np.pi / 2, 1.0)  # jaws along x
    assert _hits(turned, 0.06, wall) == 0


def test_hand_lift_is_where_the_descent_stops():
    pose = _pose()
    assert _lift(pose, 0.08, [[0.5, 0.3, 0.2]]) == 0.0  # out of the way
    # a rim 2 cm above the TCP under the hand's end: the hand (bottom 37.4 mm up) is
    # clear; 5 cm above: the descent stops 12.6 mm + the margin above the grasp
    assert _lift(pose, 0.08, [[0.5, 0.09, 0.07]]) == 0.0
    assert _lift(pose, 0.08, [[0.5, 0.09, 0.10]]) == pytest.approx(0.0176)
    assert _lift(pose, 0.08, [[0.5, 0.09, 0.10]], margin=0.0) == pytest.approx(0.0126)


def test_a_grasp_raised_over_a_low_rim_is_kept_a_high_one_is_not(detector, q_home):
    # a 6 x 3 x 5 cm box, the jaws along y, a rim 9 cm off along y
    pts = box_cloud(np.random.default_rng(3), (0.5, 0.05), (0.06, 0.03, 0.05))
    free = detector.detect_object(pts, q_home).grasp

    def rim(z):  # a bin's rim along x at height z, 9 cm off along y
        return np.column_stack([np.arange(0.3, 0.7, 0.003), np.full(134, 0.14), np.full(134, z)])

    low = rim(free.z + 0.038)  # the hand (bottom 37.4 mm up) stops on it
    lift = _lift(free.pose, free.approach_opening, low)
    assert 0.0 < lift <= free.z_top - detector.config.fixture_depth - free.z
    g = detector.detect_object(pts, q_home, fixtures=low).grasp
    assert g is not None and g.z == pytest.approx(free.z + lift, abs=1e-3)
    # raised to stop a margin above the rim: clear of it, a margin apart
    assert _hits(g.pose, g.approach_opening, low, margin=0.0) == 0
    assert _hits(g.pose, g.approach_opening, low, margin=0.0051) > 0
    high = rim(free.z + 0.05)  # the hand would stop 17.6 mm higher: above the top
    det = detector.detect_object(pts, q_home, fixtures=high)
    assert det.status == "ungraspable" and "fixture" in det.reason


def test_no_fixtures_detects_as_before(detector, q_home):
    pts = box_cloud(np.random.default_rng(0), (0.5, 0.05), (0.04, 0.06, 0.05))
    a = detector.detect_object(pts, q_home)
    for fixtures in (None, np.zeros((0, 3)), np.full((3, 3), np.nan)):
        b = detector.detect_object(pts, q_home, fixtures=fixtures)
        assert b.grasp.g == a.grasp.g and b.grasp.yaw == a.grasp.yaw
        assert all(c.hand_clear for c in b.candidates)


def test_near_square_part_turns_its_hand_along_a_wall(detector, q_home):
    # 44 mm along y, 40 mm along x: the jaws close along x, toward a wall at x + 6 cm
    pts = box_cloud(np.random.default_rng(1), (0.5, 0.05), (0.04, 0.044, 0.05))
    wall = _wall(x=0.56)
    free = detector.detect_object(pts, q_home).grasp
    assert _hits(free.pose, free.approach_opening, wall) > 0
    det = detector.detect_object(pts, q_home, fixtures=wall)
    g = det.grasp
    assert det.status == "ok" and g is not None
    assert _hits(g.pose, g.approach_opening, wall) == 0
    assert abs(abs(np.sin(g.yaw - free.yaw)) - 1.0) < 0.05  # turned a quarter turn
    assert any(not c.hand_clear for c in det.candidates)


def test_every_candidate_on_a_fixture_is_ungraspable(detector, q_home):
    # 6 x 3 cm: the jaws close along y, and a wall stands 5 cm off along y
    pts = box_cloud(np.random.default_rng(2), (0.5, 0.05), (0.06, 0.03, 0.05))
    res = detector.detect([pts], q_home, fixtures=_wall(y=0.1))
    (det,) = res.objects
    assert det.status == "ungraspable" and "fixture" in det.reason
    assert res.order == ()


def _observation(depth: np.ndarray, labels: np.ndarray, organized: bool = True) -> Observation:
    h, w = depth.shape
    K = Intrinsics(400.0, 400.0, (w - 1) / 2, (h - 1) / 2, w, h)
    seg = Segmentation(objects=[], labels=labels, table_height=0.0, removes_fixtures=organized)
    return Observation(depth, K, looking_down(0.5, 0.0, 0.6), seg)


def test_fixture_points_are_what_stands_high_and_is_no_object():
    depth = np.full((240, 320), 0.6)  # the table, 0.6 m below the camera
    labels = np.full(depth.shape, -1, dtype=np.int32)
    depth[:, 240:] = 0.45  # a wall 15 cm high along the image's right side (0.27 m long)
    depth[40:80, 40:80] = 0.55  # an object, 5 cm high
    labels[40:80, 40:80] = 0
    depth[150:210, 60:120] = 0.52  # a piece of an object the segmentation missed (8 cm)
    depth[120:122, 10:200] = 0.5  # a 2-pixel strip of flying pixels
    pts = _observation(depth, labels).fixture_points(stride=1)
    assert len(pts) == 240 * 80  # the wall only
    assert np.allclose(pts[:, 2], 0.15)
    assert pts[:, 0].min() > 0.5  # image right = base +x
    sparse = _observation(depth, labels).fixture_points()  # every third row and column
    assert len(sparse) == 80 * 27
    small = _observation(depth, labels).fixture_points(stride=1, min_extent=0.05)
    assert len(small) == 240 * 80 + 60 * 60
    none = _observation(depth, np.zeros(depth.shape, dtype=np.int32))  # all object
    assert none.fixture_points().shape == (0, 3)
    # a segmentation that keeps every cluster an object (Euclidean) names no fixtures
    assert _observation(depth, labels, organized=False).fixture_points().shape == (0, 3)
