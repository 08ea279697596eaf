"""Image-space segmentation (method="organized"): touching objects, supports, fixtures,
partial flags, normals and convexity, instance scores, RealSense-like noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.perception import DepthNoise, Intrinsics
from gdil.perception.normals import concavity, depth_jumps, surface_normals
from gdil.perception.organized import OrganizedConfig, _grow_square, _holes, _merge_parts
from gdil.perception.scoring import score_instances
from gdil.perception.segmentation import PerceptionConfig, segment_depth
from gdil.sim import Bin, box, build_scene, clutter_scene, cylinder
from gdil.sim.household import mug
from gdil.sim.look import look_frame
from scipy import ndimage

K = Intrinsics(400.0, 400.0, 159.5, 119.5, 320, 240)
ORGANIZED = PerceptionConfig(method="organized")


def _look(scene, size=(640, 480)):
    f = look_frame(scene, size)
    return f.depth, f.rgb, f.body, f.robot, f.intrinsics, f.T_base_cam


def _score(scene, seg, body, depth, robot):
    m = scene.model
    objects = {m.body(n).id: n for n in scene.object_names}
    fixtures = {0: "table", **{m.body(n).id: n for n in scene.fixture_names}}
    return score_instances(seg, body, objects, fixtures=fixtures, valid=(depth > 0) & ~robot)


def test_touching_boxes_apart_where_euclidean_joins_them():
    # two boxes of different heights face to face, a cylinder touching the taller one
    objs = [
        box("a", (0.05, 0.05, 0.04), x=0.5, y=0.0),
        box("b", (0.05, 0.05, 0.06), x=0.5, y=0.05),
        cylinder("c", 0.02, 0.05, x=0.5, y=0.0975),
    ]
    scene = build_scene(objs)
    depth, rgb, body, robot, Kc, T = _look(scene)
    euclid = segment_depth(depth, Kc, T, exclude=robot)
    organized = segment_depth(depth, Kc, T, ORGANIZED, exclude=robot)
    assert len(euclid) < 3  # today's clustering joins what touches
    sc = _score(scene, organized, body, depth, robot)
    assert sorted(sc.individual()) == ["a", "b", "c"], sc.iou
    assert not sc.merged and not sc.fixtures
    assert organized.partial == [False] * 3


def test_bin_walls_and_floor_are_no_objects():
    scene = build_scene(
        [box("a", (0.05, 0.04, 0.05), x=0.52, y=0.1, z=0.035)],
        fixtures=[Bin(center=(0.55, 0.1), inner_size=(0.28, 0.2))],
    )
    depth, rgb, body, robot, Kc, T = _look(scene)
    seg = segment_depth(depth, Kc, T, ORGANIZED, exclude=robot)
    sc = _score(scene, seg, body, depth, robot)
    assert sc.individual() == ["a"] and not sc.fixtures and len(seg) == 1
    assert seg.n_fixtures >= 1  # the walls
    assert any(abs(s.height - 0.01) < 0.004 for s in seg.supports)  # the floor


def test_partial_flag_at_the_image_border():
    scene = build_scene([box("a", (0.05, 0.05, 0.05), x=0.5, y=0.0)])
    depth, rgb, body, robot, Kc, T = _look(scene)
    v, u = np.nonzero(body == scene.model.body("a").id)
    keep = (slice(None), slice(int(u.mean()), None))  # cut the image through the box
    d, r = depth[keep], robot[keep]
    Kcut = Intrinsics(Kc.fx, Kc.fy, Kc.cx - int(u.mean()), Kc.cy, d.shape[1], d.shape[0])
    for cfg in (ORGANIZED, PerceptionConfig()):
        seg = segment_depth(np.ascontiguousarray(d), Kcut, T, cfg, exclude=r)
        assert len(seg) == 1 and seg.partial == [True]


@pytest.fixture(scope="module")
def clutter():
    scene = clutter_scene(3)
    return scene, _look(scene)


def test_clutter_scene_with_realsense_noise(clutter):
    scene, (depth, rgb, body, robot, Kc, T) = clutter
    noisy = DepthNoise.realsense(seed=3)(depth, Kc)
    for use_rgb in (False, True):
        seg = segment_depth(noisy, Kc, T, ORGANIZED, exclude=robot, rgb=rgb if use_rgb else None)
        sc = _score(scene, seg, body, noisy, robot)
        assert len(sc.individual()) >= len(sc.iou) - 1, sc.iou
        assert not sc.fixtures
        assert seg.labels.shape == depth.shape
        for i, pix in enumerate(seg.pixels):
            assert (seg.labels.ravel()[pix] == i).all()
            assert seg.objects[i].shape[1] == 3 and len(seg.objects[i]) <= 5000


def test_normals_of_a_tilted_plane_and_the_sign_of_a_crease():
    u = np.mgrid[0 : K.height, 0 : K.width][1].astype(float)
    rx = (u - K.cx) / K.fx
    # the plane z = 0.6 + 0.3 x seen by the camera: depth solves z = 0.6 + 0.3 rx z
    z = 0.6 / (1 - 0.3 * rx)
    n, _ = surface_normals(z, K, np.ones(z.shape, bool), window=5, step=2)
    expect = np.array([0.3, 0.0, -1.0]) / math.hypot(0.3, 1.0)
    np.testing.assert_allclose(n[:, 20:-20, 20:-20].reshape(3, -1).mean(axis=1), expect, atol=1e-3)
    # a ridge (convex: the middle column nearest) and a V (concave: the middle farthest)
    for sign in (1.0, -1.0):
        zz = 0.6 + sign * 0.5 * np.abs(rx * 0.6)
        n, p = surface_normals(zz, K, np.ones(zz.shape, bool), window=3, step=2)
        cu, _ = concavity(p, n, 2)
        mid = cu[100:140, int(K.cx) - 1 : int(K.cx) + 2]
        assert (np.sign(mid) == sign).all()


def test_depth_jumps_mark_the_far_side():
    d = np.full((10, 10), 0.7)
    d[:, 5:] = 0.6  # a nearer surface on the right
    far, both = depth_jumps(d, np.ones(d.shape, bool), 0.012)
    assert far[:, 4].all() and not far[:, 5].any()
    assert both[:, 4].all() and both[:, 5].all()


def test_score_instances_counts_individual_merged_and_fixtures():
    labels = np.zeros((10, 10), int)
    labels[:, :3], labels[:, 3:6], labels[:, 6:] = 1, 2, 9  # objects 1, 2 and a fixture 9
    segs = [np.flatnonzero(labels.ravel() != 9), np.flatnonzero(labels.ravel() == 9)]
    sc = score_instances(segs, labels, {1: "a", 2: "b"}, fixtures={9: "bin"}, min_pixels=5)
    assert sorted(sc.merged) == ["a", "b"] and sc.fixtures == [1] and not sc.individual()
    segs = [np.flatnonzero(labels.ravel() == 1), np.flatnonzero(labels.ravel() == 2)]
    sc = score_instances(segs, labels, {1: "a", 2: "b"}, fixtures={9: "bin"}, min_pixels=5)
    assert sc.iou == {"a": 1.0, "b": 1.0} and not sc.merged and not sc.fixtures
    sc = score_instances(segs, labels, {1: "a", 2: "b", 3: "c"}, min_pixels=5)
    assert sc.hidden == ["c"] and not sc.split
    halves = [np.flatnonzero(labels.ravel() == 1)[i::2] for i in (0, 1)]  # 'a' in two
    sc = score_instances(halves, labels, {1: "a", 2: "b"}, min_pixels=5)
    assert sc.split == ["a"] and sc.iou["a"] == 0.5
    with pytest.raises(InvalidInputError):
        score_instances(segs, labels.ravel(), {1: "a"})


def test_config_checks():
    with pytest.raises(InvalidInputError, match="method"):
        PerceptionConfig(method="watershed")
    with pytest.raises(InvalidInputError, match="organized"):
        PerceptionConfig(organized={"jump": 0.01})
    with pytest.raises(InvalidInputError, match="jump"):
        OrganizedConfig(jump=-1.0)
    with pytest.raises(InvalidInputError, match="face_hug"):
        OrganizedConfig(face_hug=0.0)
    with pytest.raises(InvalidInputError, match="fill_inside"):
        OrganizedConfig(fill_inside="yes")
    with pytest.raises(InvalidInputError, match="rgb"):
        segment_depth(np.full((240, 320), 0.6), K, np.eye(4), ORGANIZED, rgb=np.zeros((10, 10, 3)))


def test_realsense_noise_shadow_flying_pixels_and_tilt():
    d = np.full((240, 320), 0.7, np.float32)
    d[100:140, 150:200] = 0.55  # a box 15 cm nearer
    with pytest.raises(InvalidInputError, match="intrinsics"):
        DepthNoise.realsense()(d)
    out = DepthNoise.realsense(seed=1, flying=0.0, dropout=0.0, edge_dropout=0.0)(d, K)
    width = K.fx * 0.05 * (1 / 0.55 - 1 / 0.7)  # the stereo shadow left of the box: 8 px
    row = out[120, 130:150]
    assert (row[-int(width) :] == 0).all() and (row[: -int(width) - 1] > 0).all()
    flying = DepthNoise.realsense(
        seed=1, flying=1.0, dropout=0.0, edge_dropout=0.0, tilt=0.0, shadow=0.0, sigma_quadratic=0.0
    )(d, K)
    between = (flying > 0.56) & (flying < 0.69)
    assert between.sum() > 100 and between[99:141, 149:201].sum() == between.sum()
    tilted = DepthNoise(sigma=0, dropout=0, edge_dropout=0, quantum=0, tilt=0.02, seed=2)(d, K)
    assert 0 < np.abs(tilted - d).max() < 0.02 * 0.7


def _parts(edge_rows: slice) -> np.ndarray:
    """A region standing on the table (1) and a lifted part beside it (2), whose depths
    are continuous across their shared edge only in ``edge_rows``."""
    regions = np.zeros((40, 60), np.int32)
    regions[:, :30] = 1
    regions[10:30, 30:40] = 2  # 20 x 10 pixels
    depth = np.full(regions.shape, 0.6)
    depth[10:30, 30:40] = 0.55  # the part is 5 cm nearer: a jump all round ...
    depth[edge_rows, 30] = 0.6  # ... but where it meets region 1
    lift = np.where(regions == 1, 0.0, 0.05)
    return _merge_parts(regions, depth, lift, OrganizedConfig())


def test_a_lifted_part_joins_what_it_is_attached_to_along_its_width():
    # attached along its length (20 rows: a handle, a mug's rim): one region
    out = _parts(slice(10, 30))
    assert len(np.unique(out[out > 0])) == 1
    # meeting the other along 4 rows only (a neighbour leaning on it): two regions
    out = _parts(slice(10, 14))
    assert len(np.unique(out[out > 0])) == 2


def test_a_region_seen_over_less_than_min_area_is_dropped():
    # an object (1) and, apart from it, a strip of 150 pixels (2): above min_pixels, but
    # at 0.6 m through a D435 at 1280 x 720 (fx ~ 900) it covers 0.7 cm^2: flying pixels
    regions = np.zeros((60, 80), np.int32)
    regions[5:45, 5:45] = 1
    regions[50:53, 10:60] = 2
    depth = np.full(regions.shape, 0.6)
    lift = np.zeros(regions.shape)
    area = (depth / 900.0) ** 2
    cfg = OrganizedConfig()
    assert cfg.min_pixels < 150 and 150 * area[0, 0] < cfg.min_area
    out = _merge_parts(regions.copy(), depth, lift, cfg, area=area)
    assert set(np.unique(out)) == {0, 1}
    # the same pixels nearer a coarser camera (fx 200: 13 cm^2) stay an object
    out = _merge_parts(regions.copy(), depth, lift, cfg, area=(depth / 200.0) ** 2)
    assert set(np.unique(out)) == {0, 1, 2}
    # without pixel areas only min_pixels counts
    out = _merge_parts(regions.copy(), depth, lift, cfg)
    assert set(np.unique(out)) == {0, 1, 2}


def _cap_and_shoulder(cap_center):
    """A bottle seen from above: its shoulder (a ring, region 1) and a disc (region 2)
    at ``cap_center``, apart by a band without depth, the shoulder's left side in a
    stereo shadow that runs out of the picture."""
    yy, xx = np.mgrid[0:60, 0:80]
    r = np.hypot(yy - 30, xx - 30)
    regions = np.zeros((60, 80), np.int32)
    regions[(r >= 9) & (r <= 20)] = 1
    shadow = (xx < 30) & (np.abs(yy - 30) < 4)  # the shadow, from the cap to the border
    regions[shadow] = 0
    rc = np.hypot(yy - cap_center[0], xx - cap_center[1])
    regions[rc <= 6] = 2
    blind = (regions == 0) & ((r < 9) | shadow | ((r > 20) & (rc > 6) & (rc < 9)))
    depth = np.where(regions == 2, 0.5, 0.55)
    lift = np.full(regions.shape, 0.1)  # neither reaches the table: seen from above
    xy = np.stack([xx * 0.002, yy * 0.002])
    return _merge_parts(regions, depth, lift, OrganizedConfig(), xy=xy, blind=blind)


def test_a_cap_seen_inside_its_shoulder_joins_it_across_the_shadow():
    out = _cap_and_shoulder((30, 30))
    assert len(np.unique(out[out > 0])) == 1
    # a disc as close beside the ring, out of its footprint, stays apart
    out = _cap_and_shoulder((30, 57))
    assert len(np.unique(out[out > 0])) == 2


def test_holes_match_binary_fill_holes():
    """_holes labels the background once; binary_fill_holes dilates to convergence."""
    rng = np.random.default_rng(3)
    for p in (0.3, 0.5, 0.7):
        mask = rng.random((40, 57)) < p
        expected = ndimage.binary_fill_holes(mask) & ~mask
        np.testing.assert_array_equal(_holes(mask), expected)
    assert not _holes(np.ones((5, 5), dtype=bool)).any()
    ring = np.zeros((5, 5), dtype=bool)
    ring[1:4, 1:4] = True
    ring[2, 2] = False
    assert _holes(ring)[2, 2] and _holes(ring).sum() == 1


def test_grow_square_matches_maximum_filter():
    rng = np.random.default_rng(5)
    for p in (0.01, 0.1):
        mask = rng.random((30, 41)) < p
        mask[0, 7] = mask[-1, -1] = True  # at the border too
        for r in (1, 2):
            expected = ndimage.maximum_filter(mask.view(np.uint8), size=2 * r + 1).view(bool)
            np.testing.assert_array_equal(_grow_square(mask, r), expected)


@pytest.mark.parametrize(("x", "y"), [(0.5, 0.0), (0.45, -0.1)])
def test_a_mug_seen_from_above_is_one_object(x, y):
    # its floor, level with the table's band, and its inner wall, cut apart by the
    # rim's shadows, are one object; without the cavity rules they are not
    scene = build_scene([mug("m", x=x, y=y)])
    depth, rgb, body, robot, Kc, T = _look(scene)
    apart = PerceptionConfig(
        method="organized", organized=OrganizedConfig(fill_inside=False, face_hug=None)
    )
    for seed in (0, 1):
        noisy = DepthNoise.realsense(seed=seed)(depth, Kc)
        seg = segment_depth(noisy, Kc, T, ORGANIZED, exclude=robot)
        old = segment_depth(noisy, Kc, T, apart, exclude=robot)
        iou, iou_old = (_score(scene, s, body, noisy, robot).iou["m"] for s in (seg, old))
        assert len(seg) == 1 and iou >= 0.65 and iou > iou_old + 0.03, (len(seg), iou, iou_old)
        assert seg.n_fixtures == 0


def test_a_side_seen_apart_from_its_top_joins_it_not_the_fixtures():
    # a wall-shaped region (a strip 5 cm long, 5 mm thick) along a box's edge, no
    # higher than the box's top, is the box's side; the same strip 30 cm long is a wall
    from gdil.perception.organized import _faces_to_objects

    h, w = 40, 120
    regions = np.zeros((h, w), dtype=np.int32)
    xs, ys = np.meshgrid(np.arange(w) * 0.002, np.arange(h) * 0.002)
    pb = np.stack([xs, ys, np.full((h, w), 0.05)])
    regions[5:25, 10:35] = 1  # the box's top: 5 x 4 cm
    regions[26:29, 10:35] = 2  # its side below the edge: 5 cm x 6 mm
    pb[2][26:29, 10:35] = 0.03
    cfg = OrganizedConfig()
    out = regions.copy()
    _faces_to_objects(out, pb, cfg)
    assert (out[26:29, 10:35] == 1).all()
    long = regions.copy()
    long[26:29, 10:] = 2  # 22 cm long, but the box's footprint holds a fifth of it
    pb[2][26:29, 10:] = 0.03
    out = long.copy()
    _faces_to_objects(out, pb, cfg)
    assert (out[26:29, 40:] == 2).all()
