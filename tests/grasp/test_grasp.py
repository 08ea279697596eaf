"""Manipulability–GMM grasp detection (spec §3): geometry, K loop, detector, plot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _grasp_shapes import box_cloud, composite_cloud, disk_cloud
from gdil.errors import InvalidInputError
from gdil.grasp import (
    GraspBox,
    GraspConfig,
    GraspDetector,
    boxes_overlap,
    criterion1,
    criterion2,
    dynamic_manipulability,
    intersection_area,
    plane_points,
    plot_detection,
    run_kloop,
    sample_gaussian,
    wrap_half_pi,
)
from gdil.sim.camera import detect_from_camera
from hypothesis import given, settings
from hypothesis import strategies as st

L_MAX = 0.08


# ----------------------------------------------------------------------------- fixtures
def _fitter():
    """The EM fitter of the K loop: gdil.GaussianMixture with the spec §3.2 settings."""
    from gdil.learn.gmm import GaussianMixture

    def fit(xy, k):
        gm = GaussianMixture(
            n_components=k, tol=1e-4, max_iter=200, reg_covar=1e-6, n_init=3, random_state=0
        ).fit(xy)
        return gm.weights_, gm.means_, gm.covariances_

    return fit


@pytest.fixture(scope="module")
def fitter():
    return _fitter()


def _angle_err(a: float, b: float) -> float:
    """Distance between two axis angles (mod π), in degrees."""
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2) * 180 / math.pi


# ----------------------------------------------------------------------------- Eq. 13
def test_box_from_gaussian_eq13_known_covariance():
    th = 0.3
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    lam_max, lam_min = 4e-4, 1e-4
    cov = R @ np.diag([lam_max, lam_min]) @ R.T
    b = GraspBox.from_gaussian([0.5, -0.1], cov, f_s=1.25)
    assert b.W == pytest.approx(2 * 1.25 * math.sqrt(lam_max))
    assert b.H == pytest.approx(math.sqrt(lam_min / lam_max) * b.W)
    assert b.H == pytest.approx(2 * 1.25 * math.sqrt(lam_min))
    assert b.theta == pytest.approx(th)
    assert (b.x, b.y) == pytest.approx((0.5, -0.1))
    c = b.corners
    # corners = μ ± W/2 v_max ± H/2 v_min; sides W and H
    assert np.linalg.norm(c[1] - c[0]) == pytest.approx(b.W)
    assert np.linalg.norm(c[2] - c[1]) == pytest.approx(b.H)
    assert c.mean(axis=0) == pytest.approx([0.5, -0.1])
    assert b.v_max @ b.v_min == pytest.approx(0.0)


@pytest.mark.parametrize("th", [-1.5, -0.8, 0.0, 0.7, 1.5, 2.0, -2.5, math.pi / 2])
def test_theta_wrapped_to_half_open_interval(th):
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    b = GraspBox.from_gaussian([0, 0], R @ np.diag([9e-4, 1e-4]) @ R.T)
    assert -math.pi / 2 < b.theta <= math.pi / 2
    assert _angle_err(b.theta, th) < 1e-6
    assert wrap_half_pi(-math.pi / 2) == pytest.approx(math.pi / 2)


def test_box_degenerate_and_validation():
    b = GraspBox.from_gaussian([0, 0], np.zeros((2, 2)))
    assert b.W == 0 and b.H == 0
    with pytest.raises(InvalidInputError):
        GraspBox.from_gaussian([0, 0], np.eye(2), f_s=-1)
    with pytest.raises(InvalidInputError):
        GraspBox(0, 0, 0, -1.0, 0.0)
    with pytest.raises(InvalidInputError):
        GraspBox(0, 0, float("nan"), 1.0, 0.5)
    sw = GraspBox(0, 0, 0.0, 0.02, 0.05)  # H > W: swapped so that W is the long side
    assert (sw.W, sw.H) == (0.05, 0.02) and sw.theta == pytest.approx(math.pi / 2)


def test_criterion1_sides():
    b = GraspBox(0, 0, 0, 0.10, 0.03)
    assert not criterion1(b, L_MAX, "W")
    assert criterion1(b, L_MAX, "H")
    assert criterion1(GraspBox(0, 0, 0, 0.08, 0.03), L_MAX)  # W = L_max still fits
    with pytest.raises(InvalidInputError):
        criterion1(b, L_MAX, "X")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- Criterion 2
def test_overlap_separated_touching_overlapping():
    a = GraspBox(0, 0, 0, 0.04, 0.02)
    assert not boxes_overlap(a, GraspBox(0.1, 0, 0, 0.04, 0.02))  # separated
    assert not boxes_overlap(a, GraspBox(0.04, 0, 0, 0.04, 0.02))  # share an edge: touching
    assert not boxes_overlap(a, GraspBox(0.04, 0.02, 0, 0.04, 0.02))  # share a corner
    assert boxes_overlap(a, GraspBox(0.039, 0, 0, 0.04, 0.02))  # 1 mm overlap
    assert boxes_overlap(a, GraspBox(0.0, 0, 0, 0.01, 0.005))  # contained
    assert boxes_overlap(a, a)


def test_overlap_rotated_boxes():
    sq = GraspBox(0, 0, 0, 0.02, 0.02)
    # a 45° square along the diagonal: its bounding box overlaps the square, but the
    # diagonal axis (the rotated box's own edge normal) separates them
    reach = 0.01 * math.sqrt(2) + 0.01  # square corner + diamond half-side
    for t, expect in ((reach + 0.001, False), (reach - 0.001, True)):
        dia = GraspBox(t / math.sqrt(2), t / math.sqrt(2), math.pi / 4, 0.02, 0.02)
        assert boxes_overlap(sq, dia) is expect
    touching = GraspBox(reach / math.sqrt(2), reach / math.sqrt(2), math.pi / 4, 0.02, 0.02)
    assert not boxes_overlap(sq, touching, tol=1e-9)
    # a thin rotated bar crossing the square
    assert boxes_overlap(sq, GraspBox(0, 0, 1.0, 0.1, 0.001))


def test_intersection_area_and_thresholds():
    a = GraspBox(0, 0, 0, 0.04, 0.04)
    b = GraspBox(0.02, 0, 0, 0.04, 0.04)
    assert intersection_area(a, b) == pytest.approx(0.02 * 0.04)
    assert intersection_area(a, GraspBox(0.05, 0, 0, 0.04, 0.04)) == 0.0
    # a square and its 45° turn about the same centre meet in an octagon of 2(√2−1)s²
    r = GraspBox(0, 0, math.pi / 4, 0.04, 0.04)
    assert intersection_area(a, r) == pytest.approx(0.04**2 * 2 * (math.sqrt(2) - 1))
    assert boxes_overlap(a, b, eps_area=1e-4)
    assert not boxes_overlap(a, b, eps_area=1e-3)  # 8e-4 m² < ε_A
    iou = 8e-4 / (2 * 16e-4 - 8e-4)
    assert boxes_overlap(a, b, iou=iou - 0.01)
    assert not boxes_overlap(a, b, iou=iou + 0.01)
    ok, pairs = criterion2([a, b, GraspBox(0.2, 0, 0, 0.01, 0.01)])
    assert not ok and pairs == [(0, 1)]


boxes_st = st.builds(
    GraspBox,
    st.floats(-0.05, 0.05),
    st.floats(-0.05, 0.05),
    st.floats(-1.5, 1.5),
    st.floats(0.005, 0.06),
    st.floats(0.005, 0.06),
)


@settings(max_examples=150, deadline=None)
@given(boxes_st, boxes_st)
def test_sat_agrees_with_polygon_clipping(a, b):
    area = intersection_area(a, b)
    if area > 1e-9:
        assert boxes_overlap(a, b)
    if not boxes_overlap(a, b):
        assert area == pytest.approx(0.0, abs=1e-12)
    assert boxes_overlap(a, b) == boxes_overlap(b, a)


def test_contains():
    b = GraspBox(0.5, 0.1, 0.4, 0.06, 0.02)
    inside = b.center + 0.02 * b.v_max + 0.009 * b.v_min
    outside = b.center + 0.02 * b.v_max + 0.011 * b.v_min
    assert b.contains(np.array([inside, outside])).tolist() == [True, False]


# ----------------------------------------------------------------------------- K loop
def test_k1_uses_sample_mean_and_covariance(rng):
    xy = rng.normal([0.5, 0.0], [0.01, 0.005], (500, 2))
    r = run_kloop(xy, lambda x, k: pytest.fail("EM must not run at K = 1"), l_max=L_MAX)
    mu, cov = sample_gaussian(xy)
    assert np.allclose(cov, np.cov(xy.T, bias=True))
    assert r.status == "accepted" and r.K == 1
    assert r.boxes == [GraspBox.from_gaussian(mu, cov)]


@pytest.mark.parametrize("length", [0.16, 0.30])
def test_kloop_long_bar(rng, fitter, length):
    xy = plane_points(box_cloud(rng, (0.5, 0.0), (length, 0.03, 0.03), 0.4), 0.002, 5000)
    r = run_kloop(xy, fitter, l_max=L_MAX)
    assert r.status in ("accepted", "fallback")
    assert r.K >= 2
    assert r.steps[0].K == 1 and not r.steps[0].s_w[0]  # one box is longer than L_max
    assert len(r.boxes) >= 2 and all(b.W <= L_MAX for b in r.boxes)
    assert criterion2(r.boxes)[0]
    for b in r.boxes:  # every box lies along the bar
        assert _angle_err(b.theta, 0.4) < 5


@pytest.mark.parametrize("kind,yaw", [("L", 0.0), ("T", 0.3), ("U", 1.0), ("L", -2.0)])
def test_kloop_composites_give_k2_nonoverlapping(rng, detector, kind, yaw):
    pts = composite_cloud(rng, kind, (0.5, 0.05), yaw)
    o = detector.detect_object(pts, np.zeros(7) + [0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    assert o.graspable, o.reason
    assert o.K >= 2
    boxes = [c.box for c in o.candidates]
    assert len(boxes) >= 2
    assert criterion2(boxes)[0]
    assert all(b.W <= L_MAX for b in boxes)


def test_kloop_modes_and_fallback(rng, fitter):
    xy = plane_points(box_cloud(rng, (0.5, 0.0), (0.30, 0.03, 0.03)), 0.002, 5000)
    lit = run_kloop(xy, fitter, l_max=L_MAX, mode="literal")
    assert lit.status == "accepted" and lit.K == 2  # Criterion 2 only once K ≥ 2
    assert len(lit.boxes) == 2 and not all(b.W <= L_MAX for b in lit.boxes)
    filt = run_kloop(xy, fitter, l_max=L_MAX, mode="filter")
    assert filt.status == "accepted" and all(b.W <= L_MAX for b in filt.boxes)
    assert 1 <= len(filt.boxes) <= filt.K
    # side H: the 3 cm short side fits at K = 1
    h = run_kloop(xy, fitter, l_max=L_MAX, side="H")
    assert h.K == 1 and h.status == "accepted"
    # nothing fits a 1 cm gripper: ungraspable after K_max, every K recorded
    bad = run_kloop(xy, fitter, l_max=0.01, k_max=4)
    assert bad.status == "ungraspable" and bad.boxes == [] and "no K" in bad.reason
    assert [s.K for s in bad.steps] == [1, 2, 3, 4]
    # K_max = 1: no split possible
    assert run_kloop(xy, fitter, l_max=L_MAX, k_max=1).status == "ungraspable"
    with pytest.raises(InvalidInputError):
        run_kloop(xy, fitter, l_max=L_MAX, mode="nope")  # type: ignore[arg-type]


def test_kloop_fallback_selects_most_fitting(rng):
    xy = rng.uniform([0, 0], [0.3, 0.03], (600, 2))

    def fitter(x, k):  # K = 2: no box fits; K = 3: two fit; K ≥ 4: overlapping
        if k >= 4:
            return np.ones(k) / k, np.zeros((k, 2)), np.tile(np.eye(2) * 1e-4, (k, 1, 1))
        cuts = {2: [0.0, 0.15, 0.3], 3: [0.0, 0.05, 0.1, 0.3]}[k]
        means, covs = [], []
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            s = x[(x[:, 0] >= lo) & (x[:, 0] < hi)]
            m, c = sample_gaussian(s)
            means.append(m)
            covs.append(c)
        return np.ones(k) / k, np.array(means), np.array(covs)

    r = run_kloop(xy, fitter, l_max=L_MAX, k_max=5)
    assert r.status == "fallback" and r.K == 3
    assert len(r.boxes) == 2 and all(b.W <= L_MAX for b in r.boxes)
    assert [s.s_o for s in r.steps] == [True, True, True, False, False]
    assert r.step is not None and r.step.accepted


def test_kloop_fitter_failure_is_recorded(rng):
    xy = rng.uniform([0, 0], [0.3, 0.03], (300, 2))

    def boom(x, k):
        raise ValueError("EM diverged")

    r = run_kloop(xy, boom, l_max=L_MAX, k_max=3)
    assert r.status == "ungraspable"
    assert [s.error for s in r.steps[1:]] == ["EM diverged"] * 2


# ----------------------------------------------------------------------------- detector
def _check_pose(robot, cand):
    T = np.asarray(robot.fk(cand.q))
    assert np.linalg.norm(T[:3, 3] - cand.pose[:3, 3]) < 1e-3
    assert T[:3, 2] @ np.array([0, 0, -1.0]) > 0.999  # tool z along −z_B
    closing = T[:3, 1]  # Panda jaws close along the hand y axis
    assert abs(closing[:2] @ cand.box.v_min) > 0.999  # ... along v_min ⟂ θ_t


def test_detect_synthetic_accuracy(rng, robot, detector, q_home):
    objs, truth = {}, {}
    for i in range(12):
        kind = ["box", "cyl", "bar"][i % 3]
        cx, cy = rng.uniform(0.35, 0.7), rng.uniform(-0.25, 0.25)
        yaw = rng.uniform(-math.pi, math.pi)
        if kind == "box":
            size = (rng.uniform(0.03, 0.06), rng.uniform(0.02, 0.04), rng.uniform(0.03, 0.06))
            objs[i] = box_cloud(rng, (cx, cy), size, yaw, noise=0.0005)
            ar = size[0] / size[1]
        elif kind == "cyl":
            objs[i] = disk_cloud(rng, (cx, cy), rng.uniform(0.015, 0.03), 0.05)
            ar = 1.0
        else:
            size = (rng.uniform(0.06, 0.1), rng.uniform(0.02, 0.035), 0.03)
            objs[i] = box_cloud(rng, (cx, cy), size, yaw)
            ar = size[0] / size[1]
        truth[i] = (cx, cy, yaw, ar)
    res = detector.detect(objs, q_home)
    assert len(res.ranked) == 12
    for o in res.objects:
        cx, cy, yaw, ar = truth[o.key]
        g = o.grasp
        assert g.K == 1
        assert math.hypot(g.x - cx, g.y - cy) < 0.005
        if ar > 1.5:
            assert _angle_err(g.theta, yaw) < 5
        assert g.W <= L_MAX and g.opening == pytest.approx(min(g.H, L_MAX))
        # Pre-shaped, not fully open: the part's width plus a margin, at most L_max.
        assert g.approach_opening == pytest.approx(detector.approach_opening(g.box, o.xy))
        assert g.approach_opening >= detector.approach_opening(g.box)
        assert min(g.H, L_MAX) < g.approach_opening <= L_MAX
        assert g.pre_grasp_pose[2, 3] == pytest.approx(g.z + 0.10)
        _check_pose(robot, o.candidates[0])
    d = [o.d_max for o in res.ranked]
    assert d == sorted(d, reverse=True) and all(v > 0 for v in d)
    assert res.grasps[0] is res.ranked[0].grasp


def test_grasp_height_median_top_and_clamp(rng, detector, q_home):
    pts = box_cloud(rng, (0.5, 0.0), (0.04, 0.03, 0.05), 0.2)
    g = detector.detect_object(pts, q_home).grasp
    assert g.z_top == pytest.approx(0.05, abs=1e-6)
    assert g.z == pytest.approx(0.04, abs=1e-6)
    flat = box_cloud(rng, (0.5, 0.0), (0.04, 0.03, 0.012), 0.2)
    g = detector.detect_object(flat, q_home).grasp
    assert g.z == pytest.approx(0.0 + 0.01)  # clamped at table + finger clearance


def test_bad_inputs_reported_others_detected(rng, detector, q_home):
    good = box_cloud(rng, (0.5, 0.0), (0.04, 0.03, 0.04))
    nanpts = good.copy()
    nanpts[::7] = np.nan
    line = np.c_[np.linspace(0.45, 0.55, 60), np.zeros(60), np.full(60, 0.03)]
    objs = {
        "good": good,
        "empty": np.zeros((0, 3)),
        "one": [[0.5, 0.0, 0.03]],
        "line": line,
        "allnan": np.full((30, 3), np.nan),
        "nan": nanpts,
        "far": box_cloud(rng, (1.6, 0.0), (0.04, 0.03, 0.04)),
        "shape": np.zeros((10, 2)),
        "text": "abc",
        "unreachable": box_cloud(rng, (0.9, 0.28), (0.04, 0.03, 0.04)),
    }
    cfg = GraspConfig(workspace=None)
    det2 = GraspDetector(detector.robot, cfg, fitter=detector.fitter)
    res = det2.detect(objs, q_home)
    by = {o.key: o for o in res.objects}
    assert by["good"].graspable and by["nan"].graspable
    assert any("non-finite" in n for n in by["nan"].notes)
    expect = {
        "empty": "empty",
        "one": "only 1 point",
        "line": "collinear",
        "allnan": "non-finite",
        "shape": "shape (n, 3)",
        "text": "float array",
    }
    for k, word in expect.items():
        assert not by[k].graspable
        assert by[k].reason.startswith("ungraspable: ") and word in by[k].reason, by[k].reason
    assert [res.objects[i].key for i in res.order][0] in ("good", "nan")
    # the workspace check (default: the table of gdil.scene)
    far = detector.detect_object(objs["far"], q_home)
    assert not far.graspable and "outside the workspace" in far.reason
    # NaN rejection policy
    rej = GraspDetector(detector.robot, GraspConfig(nan_policy="reject"), fitter=detector.fitter)
    o = rej.detect_object(nanpts, q_home)
    assert not o.graspable and "non-finite" in o.reason
    # the far corner of the table without workspace check is beyond the Panda's reach
    far_reach = det2.detect_object(box_cloud(rng, (1.3, 0.5), (0.04, 0.03, 0.04)), q_home)
    assert not far_reach.graspable and "unreachable" in far_reach.reason
    assert far_reach.candidates and not far_reach.candidates[0].ik_success
    assert far_reach.candidates[0].d == 0.0


def test_config_validation():
    with pytest.raises(InvalidInputError):
        GraspConfig(criterion1_mode="all")
    with pytest.raises(InvalidInputError):
        GraspConfig(f_s=0)
    with pytest.raises(InvalidInputError):
        GraspConfig(k_max=0)
    with pytest.raises(InvalidInputError):
        GraspConfig(min_fill=1.5)
    cfg = GraspConfig()
    assert (cfg.f_s, cfg.k_max, cfg.criterion1_mode, cfg.criterion1_side) == (
        1.25,
        8,
        "both_all",
        "W",
    )
    assert (cfg.em_tol, cfg.em_max_iter, cfg.em_reg_covar, cfg.em_n_init) == (1e-4, 200, 1e-6, 3)
    assert (cfg.grasp_depth_offset, cfg.pre_grasp_height, cfg.rcond) == (0.01, 0.10, 1e-6)


def test_l_max_from_robot(detector):
    assert detector.l_max == pytest.approx(0.08)


def test_dynamic_manipulability_numpy(robot, q_home):
    jv = np.asarray(robot.jacobian(q_home))[:3]
    m = np.asarray(robot.mass_matrix(q_home))
    p = np.array([0.3, -0.2, -0.9])
    p /= np.linalg.norm(p)
    d = dynamic_manipulability(jv, m, p)
    assert d == pytest.approx(1 / np.linalg.norm(m @ np.linalg.pinv(jv) @ p), rel=1e-9)
    dc = dynamic_manipulability(jv, m, p, form="chiacchio")
    minv = np.linalg.inv(m)
    assert dc == pytest.approx((p @ np.linalg.inv(jv @ minv @ minv @ jv.T) @ p) ** -0.5)
    assert dc >= d - 1e-12  # Chiacchio's exact radius is never smaller
    sing = jv.copy()
    sing[2] = 0  # remove the z row: D along z is 0
    assert dynamic_manipulability(sing, m, [0, 0, 1.0]) == 0.0
    assert dynamic_manipulability(jv, m, [0, 0, 0.0]) == 0.0


def test_yaw_policy_and_fixed_direction(rng, robot, q_home, detector):
    pts = box_cloud(rng, (0.5, 0.1), (0.06, 0.025, 0.04), 1.2)
    a = detector.detect_object(pts, q_home).grasp
    cfg = GraspConfig(yaw_policy="best_d", direction_policy="fixed")
    b = GraspDetector(robot, cfg, fitter=detector.fitter).detect_object(pts, q_home).grasp
    assert a is not None and b is not None
    cur = np.asarray(robot.fk(q_home))[:3, :3]
    cur_yaw = math.atan2(cur[1, 0], cur[0, 0])
    # "closest": the hand yaw branch within 90° of the current hand yaw
    assert abs((a.yaw - cur_yaw + math.pi) % (2 * math.pi) - math.pi) <= math.pi / 2 + 1e-9
    assert b.d > 0


def test_determinism(rng, detector, q_home):
    pts = composite_cloud(rng, "U", (0.5, 0.0), 0.5)
    a = detector.detect_object(pts, q_home)
    b = detector.detect_object(pts, q_home)
    assert a.grasp.g == b.grasp.g and a.K == b.K


def test_plot_detection(tmp_path, rng, detector, q_home):
    objs = [
        composite_cloud(rng, "L", (0.45, 0.1), 0.3),
        box_cloud(rng, (0.6, -0.1), (0.04, 0.03, 0.04)),
        np.zeros((0, 3)),
    ]
    res = detector.detect(objs, q_home)
    out = plot_detection(res, tmp_path / "det.png")
    assert out.exists() and out.stat().st_size > 10_000
    out2 = plot_detection(res, tmp_path / "per.png", per_object=True)
    assert out2.exists()
    assert plot_detection(res.objects[0], tmp_path / "one.png").exists()


# ----------------------------------------------------------------------------- scenes
def test_detect_from_camera_random_scene(robot, detector):
    import mujoco
    from gdil.sim import random_scene
    from gdil.sim.look import look_pose

    scene = random_scene(4, 3)
    q = look_pose(scene)
    scene.data.qpos[scene.arm_qpos_adr] = q
    mujoco.mj_forward(scene.model, scene.data)
    res = detect_from_camera(detector, scene.model, scene.data, scene.camera)  # q from data
    assert len(res) == 4 and len(res.ranked) == 4
    assert np.allclose(res.q_current, q)
    assert "observation" in res.extras and res.extras["perception_s"] > 0
    from gdil.experiments.grasp_eval import score_detection

    assert all(s.ok for s in score_detection(scene, res)), score_detection(scene, res)
    # D435-like depth noise and dropout: still every object found and graspable
    from gdil.perception.camera import DepthNoise

    noisy = detect_from_camera(
        detector, scene.model, scene.data, scene.camera, q, noise=DepthNoise()
    )
    assert len(noisy.ranked) == 4
    for s in score_detection(scene, noisy):
        assert s.graspable and s.w_ok
        if s.kind in ("box", "cylinder", "sphere") and s.K == 1:
            assert s.center_err < 0.005


def test_accuracy_random_scenes_fast(detector):
    from gdil.experiments.grasp_eval import evaluate_random_scenes

    summ = evaluate_random_scenes(detector, range(10), n_objects=6)
    assert summ.n_detected == summ.n_objects == 60
    convex = ("box", "cylinder", "sphere", "bar")
    assert summ.rate(convex) == 1.0, summ.table()
    assert all(s.w_ok for s in summ.scores if s.graspable)
    assert summ.rate() >= 0.9, summ.table()


@pytest.mark.slow
def test_accuracy_random_scenes_200(detector):
    from gdil.experiments.grasp_eval import evaluate_random_scenes

    summ = evaluate_random_scenes(detector, range(1000, 1200))
    print(summ.table())
    assert summ.rate(("box", "cylinder", "sphere", "bar")) >= 0.98, summ.table()
    assert all(s.w_ok for s in summ.scores if s.graspable)
    # composite parts: K ≥ 2 non-overlapping boxes, centre within the chosen sub-part
    # (100 % for L, T and U on these seeds with joint_trim / min_fill_split)
    for kind in ("L", "T", "U"):
        assert summ.rate((kind,)) >= 0.98, summ.table()
    assert summ.rate() >= 0.98, summ.table()


def test_dme_forms_and_torque_scaling(rng, robot, detector, q_home):
    pts = box_cloud(rng, (0.55, -0.05), (0.05, 0.03, 0.04), 0.7)
    d0 = detector.detect_object(pts, q_home).grasp
    dc = GraspDetector(robot, GraspConfig(dme_form="chiacchio"), fitter=detector.fitter)
    g = dc.detect_object(pts, q_home).grasp
    assert g.d >= d0.d - 1e-12 and np.allclose(g.q, d0.q)
    # D from the robot equals the NumPy form of Eq. (26) at the same configuration
    jv, m = np.asarray(robot.jacobian(d0.q))[:3], np.asarray(robot.mass_matrix(d0.q))
    p = d0.pose[:3, 3] - np.asarray(robot.fk(q_home))[:3, 3]
    assert d0.d == pytest.approx(dynamic_manipulability(jv, m, p), rel=1e-6)
    ts = GraspDetector(robot, GraspConfig(torque_scaling=True), fitter=detector.fitter)
    gt = ts.detect_object(pts, q_home).grasp
    tau = np.asarray(robot.effort_limits)
    assert gt.d == pytest.approx(dynamic_manipulability(jv, m, p, tau_max=tau), rel=1e-6)


def test_fill_check_splits_t_shape(rng, robot, detector, q_home):
    # a compact T whose single 1-σ box fits the gripper (W ≤ L_max) but straddles
    # the empty corners beside the stem
    pts = composite_cloud(rng, "T", (0.5, 0.0), 0.4, arm=0.09, width=0.025)
    paper = GraspDetector(robot, GraspConfig(min_fill=None, center_on_object=False))
    o1 = paper.detect_object(pts, q_home)
    assert o1.K == 1 and o1.kloop.steps[0].fill == ()
    o2 = detector.detect_object(pts, q_home)
    assert o2.kloop.steps[0].fill[0] < 0.9 and not o2.kloop.steps[0].s_w[0]
    assert o2.K >= 2 and criterion2([c.box for c in o2.candidates])[0]
    for step in o2.kloop.steps[1:]:  # fill recorded but only required at K = 1
        assert len(step.fill) == step.K


def test_occupancy(rng):
    from gdil.grasp import Occupancy

    xy = plane_points(composite_cloud(rng, "U", (0.0, 0.0), arm=0.12, width=0.03), 0.002, 5000)
    occ = Occupancy(xy, 0.004)
    gap = GraspBox(0.0, 0.06, 0.0, 0.03, 0.02)  # inside the U's opening
    arm = GraspBox(-0.045, 0.06, math.pi / 2, 0.05, 0.02)  # on the left arm
    assert not occ.on_object(gap) and occ.fill(gap) < 0.1
    assert occ.on_object(arm) and occ.fill(arm) > 0.95
    assert not occ.on_object(GraspBox(1.0, 1.0, 0.0, 0.01, 0.01))


def test_fill_relaxed_as_last_resort(rng):
    xy = rng.uniform([0, 0], [0.06, 0.03], (400, 2))

    def overlapping(x, k):
        return np.ones(k) / k, np.zeros((k, 2)) + 0.03, np.tile(np.eye(2) * 1e-4, (k, 1, 1))

    r = run_kloop(xy, overlapping, l_max=L_MAX, k_max=3, fill_fn=lambda b: 0.0, min_fill=0.9)
    assert r.status == "fallback" and r.K == 1 and "relaxed" in r.reason
    r2 = run_kloop(
        xy, overlapping, l_max=L_MAX, k_max=3, fill_fn=lambda b: 0.0, center_fn=lambda b: False
    )
    assert r2.status == "ungraspable"


def test_finger_check_keeps_fingers_off_a_t_stem(rng, detector, q_home):
    """A T's cross bar grasped at its centre puts a finger on the stem: rejected."""
    n = 4000
    bar = np.column_stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.015, 0.015, n)])
    stem = np.column_stack([rng.uniform(-0.015, 0.015, n), rng.uniform(-0.105, -0.015, n)])
    xy = np.vstack([bar, stem]) + [0.5, 0.1]
    pts = np.column_stack([xy, np.full(len(xy), 0.03)])
    det = detector.detect_object(pts, q_home)
    assert det.grasp is not None
    chosen = det.candidates[0]
    assert chosen.fingers_clear
    assert detector.fingers_clear(chosen.box, xy)
    # The box centred on the cross bar (y ≈ 0.1) has a finger pad on the stem.
    on_bar = [c for c in det.candidates if abs(c.box.y - 0.1) < 0.01 and abs(c.box.x - 0.5) < 0.01]
    assert all(not c.fingers_clear for c in on_bar)


# ------------------------------------------------------------- joint trimming (issue 5)
def test_trim_cut_clears_a_joint_overlap():
    from gdil.grasp.geometry import shorten, trim_cut, trim_joints

    base = GraspBox(0.0, 0.0, 0.0, 0.08, 0.02)  # along x, y ∈ [−0.01, 0.01]
    arm = GraspBox(0.03, 0.035, math.pi / 2, 0.06, 0.02)  # along y, reaches y = 0.005
    assert boxes_overlap(base, arm)
    cut, sign = trim_cut(arm, base)
    assert cut == pytest.approx(0.005, abs=1e-8) and sign == -1.0  # its lower end
    short = shorten(arm, cut, sign)
    assert short.W == pytest.approx(0.055) and short.H == arm.H
    assert short.theta == pytest.approx(arm.theta)
    assert short.y == pytest.approx(0.035 + 0.0025)  # the centre moves off the joint
    assert not boxes_overlap(base, short)
    # cutting the base instead would take its whole +x end: the arm is trimmed
    out, ok = trim_joints([base, arm], 0.2)
    assert ok and out[0] == base and out[1].W == pytest.approx(0.055)
    assert criterion2(out)[0]
    # the same overlap is too large for a 5 % budget: boxes unchanged, not ok
    out, ok = trim_joints([base, arm], 0.05)
    assert not ok and out == [base, arm]
    # separated boxes: nothing to cut
    assert trim_cut(base, GraspBox(0.0, 0.1, 0.0, 0.02, 0.01)) == (0.0, 0.0)
    assert trim_joints([base], 0.15) == ([base], True)


def test_trim_joints_never_lengthens_and_respects_budget(rng):
    from gdil.grasp.geometry import trim_joints

    for _ in range(200):
        boxes = [
            GraspBox(
                *rng.uniform(-0.03, 0.03, 2),
                rng.uniform(-1.5, 1.5),
                *sorted(rng.uniform(0.005, 0.07, 2), reverse=True),
            )
            for _ in range(int(rng.integers(2, 5)))
        ]
        out, ok = trim_joints(boxes, 0.2)
        if ok:
            assert criterion2(out)[0]
            for a, b in zip(boxes, out, strict=True):
                assert b.W <= a.W + 1e-12 and b.W >= 0.8 * a.W - 1e-9 and b.H <= a.H
                assert _angle_err(a.theta, b.theta) < 1e-6 or b.W == b.H
        else:
            assert out == boxes


def test_criterion2_memo_and_neighbour_window_change_nothing(rng):
    """The speed-ups of issue 24 are exact: memoised pair outcomes give the same
    Criterion-2 answers, trimming with a shared memo the same boxes, and the
    bounding-box pre-filter of ``_others`` the same neighbour points."""
    from gdil.grasp.detector import _bounds, _others
    from gdil.grasp.geometry import trim_joints

    for _ in range(150):
        boxes = [
            GraspBox(
                *rng.uniform(-0.03, 0.03, 2),
                rng.uniform(-1.5, 1.5),
                *sorted(rng.uniform(0.005, 0.07, 2), reverse=True),
            )
            for _ in range(int(rng.integers(2, 7)))
        ]
        memo: dict = {}
        assert criterion2(boxes, 0.0, 0.0, memo) == criterion2(boxes)
        assert criterion2(boxes, 0.0, 0.0, memo) == criterion2(boxes)  # from the memo
        assert trim_joints(boxes, 0.2, memo=memo) == trim_joints(boxes, 0.2)
    planar = [rng.uniform(-0.3, 0.3, 2) + rng.normal(0, 0.03, (200, 2)) for _ in range(8)]
    planar.append(np.zeros((0, 2)))
    bounds = _bounds(planar)
    for i in range(len(planar)):
        np.testing.assert_array_equal(_others(planar, i, 0.072, bounds), _others(planar, i, 0.072))


def test_kloop_records_trimmed_boxes(rng, fitter):
    # an L whose two arm components overlap at the corner (the scene's seed-1173 L)
    from _grasp_shapes import spec_cloud
    from gdil.sim.objects import l_shape

    obj = l_shape("L", 0.0923, 0.0314, 0.0347, x=0.4587, y=-0.0611, yaw=2.2522)
    from gdil.grasp import Occupancy

    xy = plane_points(spec_cloud(obj), 0.002, 5000)
    occ = Occupancy(xy, 0.004)
    kw = dict(l_max=L_MAX, fill_fn=occ.fill, min_fill=0.9, center_fn=occ.on_object)
    strict = run_kloop(xy, fitter, **kw)
    assert strict.status == "ungraspable"  # the paper's strict Criterion 2 never holds
    assert all(not s.s_o for s in strict.steps[1:])
    r = run_kloop(xy, fitter, joint_trim=0.2, **kw)
    assert r.status == "accepted" and r.K >= 2
    st = r.step
    assert st.trimmed and len(st.raw_boxes) == st.K
    assert not criterion2(list(st.raw_boxes))[0] and criterion2(list(st.boxes))[0]
    for raw, b in zip(st.raw_boxes, st.boxes, strict=True):
        assert b.W <= raw.W and b.W >= 0.8 * raw.W - 1e-9


def test_em_retries_deterministic_and_recorded(rng, robot, q_home):
    from _grasp_shapes import spec_cloud
    from gdil.sim.objects import l_shape

    obj = l_shape("L", 0.0923, 0.0314, 0.0347, x=0.4587, y=-0.0611, yaw=2.2522)
    cfg = GraspConfig(joint_trim=None, em_retries=4)
    a = GraspDetector(robot, cfg).detect_object(spec_cloud(obj), q_home)
    b = GraspDetector(robot, cfg).detect_object(spec_cloud(obj), q_home)
    assert a.graspable and a.grasp.g == b.grasp.g
    assert a.kloop.step.attempt >= 1  # the spec's best-of-3 fit overlapped; a retry won
    assert criterion2([c.box for c in a.candidates])[0]
    with pytest.raises(InvalidInputError):
        GraspConfig(em_retries=-1)
    with pytest.raises(InvalidInputError):
        GraspConfig(joint_trim=1.0)


#: L and U parts of the 200-scene evaluation (seeds 1000–1199) that failed before
#: joint trimming and the fill check for every K: (seed, dims, x, y, yaw). With
#: ``joint_trim=None, fill_all_k=False`` the L's came back ungraspable (every
#: K ≥ 2 fit overlapped at the corner) and the U's were split into diagonal halves.
FAILED_COMPOSITES = [
    (1034, "L", (0.0931, 0.0342, 0.0334), 0.5298, 0.0893, 2.563),
    (1173, "L", (0.0923, 0.0314, 0.0347), 0.4587, -0.0611, 2.2522),
    (1198, "L", (0.0973, 0.0338, 0.0333), 0.4232, -0.0198, -0.1799),
    (1017, "U", (0.1215, 0.080, 0.026, 0.0325), 0.4089, -0.1766, 0.9088),
    (1017, "U", (0.1292, 0.082, 0.0257, 0.0292), 0.5688, -0.0148, -1.162),
    (1133, "U", (0.1246, 0.0819, 0.0264, 0.0291), 0.5673, -0.0891, 0.8966),
]


@pytest.mark.parametrize("seed,kind,dims,x,y,yaw", FAILED_COMPOSITES)
def test_regression_failed_composites_synthetic(detector, seed, kind, dims, x, y, yaw):
    import types

    from _grasp_shapes import spec_cloud
    from gdil.experiments.grasp_eval import score_detection
    from gdil.sim.objects import l_shape, u_shape

    make = l_shape if kind == "L" else u_shape
    obj = make(f"{kind}{seed}", *dims, x=x, y=y, yaw=yaw)
    q = np.array([0.0, -0.122, 0.0, -1.484, 0.0, 1.362, 0.785])  # the look-out pose
    res = detector.detect([spec_cloud(obj)], q)
    s = score_detection(types.SimpleNamespace(objects=[obj]), res)[0]
    assert s.ok, (s, res.objects[0].reason)
    o = res.objects[0]
    assert o.K >= 2 and len(o.candidates) >= 2
    assert criterion2([c.box for c in o.candidates])[0]
    assert all(c.box.W <= L_MAX for c in o.candidates)
    # every candidate is a well-filled box on one sub-part, not a diagonal half
    assert min(o.kloop.step.fill) >= 0.9


def test_regression_failed_composites_camera(detector):
    from gdil.experiments.grasp_eval import evaluate_random_scenes

    summ = evaluate_random_scenes(detector, [1017, 1034, 1133, 1173, 1198])
    comp = [s for s in summ.scores if s.kind in ("L", "T", "U")]
    assert len(comp) >= 6
    assert all(s.ok for s in comp), [s for s in comp if not s.ok]
    # grasp-geometry diagnostics: no grasp across a joint, centres well inside
    assert not any(s.jaw_crosses_joint for s in comp)
    assert all(s.edge_margin > 0.005 for s in comp)
    for s in summ.scores:  # K = 1 convex objects: the lever is at most the centre error
        if s.kind in ("box", "cylinder", "sphere") and s.K == 1:
            assert s.com_lever <= s.center_err + 1e-9
    assert "CoM lever" in summ.table()
    # the same scenes with D435-like depth noise
    from gdil.perception.camera import DepthNoise

    noisy = evaluate_random_scenes(detector, [1034, 1173], noise=lambda s: DepthNoise(seed=s))
    assert all(s.ok for s in noisy.scores), [s for s in noisy.scores if not s.ok]


# ------------------------------------------------------- centre-of-mass tie-break
def test_com_tiebreak_selects_the_candidate_nearest_the_centroid(robot, q_home):
    from dataclasses import replace

    det = GraspDetector(robot, GraspConfig(com_tiebreak=0.05))
    box = GraspBox(0.5, 0.0, 0.0, 0.05, 0.02)
    base = dict(K=3, index=0, s_w=True, s_o=True, z=0.02, z_top=0.03, yaw=0.0)
    c0 = __import__("gdil.grasp", fromlist=["GraspCandidate"]).GraspCandidate(
        box=box,
        pose=np.eye(4),
        q=q_home,
        ik_success=True,
        d=1.0,
        direction=np.array([0, 0, -1.0]),
        com_offset=0.03,
        **base,
    )
    near = replace(c0, index=1, d=0.96, com_offset=0.001)  # within 5 % of D_max
    far_d = replace(c0, index=2, d=0.90, com_offset=0.0)  # > 5 % below: not tied
    blocked = replace(c0, index=3, d=0.99, com_offset=0.0, fingers_clear=False)
    assert det.select([c0, near, far_d, blocked]) is near
    # the paper's rule: argmax D (fingers clear first)
    paper = GraspDetector(robot, GraspConfig(com_tiebreak=None))
    assert paper.select([c0, near, far_d, blocked]) is c0
    assert det.select([blocked]) is blocked and det.select([]) is None
    with pytest.raises(InvalidInputError):
        GraspConfig(com_tiebreak=1.5)
    with pytest.raises(InvalidInputError):
        GraspConfig(com_metric="nope")


def test_com_tiebreak_u_shape_takes_the_base(robot, q_home):
    from _grasp_shapes import spec_cloud
    from gdil.sim.objects import u_shape

    # the seed-1133 U: base + two arm boxes; the base box holds the part at its centroid
    obj = u_shape("U", 0.1246, 0.0819, 0.0264, 0.0291, x=0.5673, y=-0.0891, yaw=0.8966)
    pts = spec_cloud(obj)
    q = np.array([0.0, -0.122, 0.0, -1.484, 0.0, 1.362, 0.785])
    # its base box's D is 5.6 % below the best arm box's: tied at t = 0.1, not at 0.05
    on = GraspDetector(robot, GraspConfig(com_tiebreak=0.1)).detect_object(pts, q)
    off = GraspDetector(robot, GraspConfig(com_tiebreak=None)).detect_object(pts, q)
    dflt = GraspDetector(robot, GraspConfig()).detect_object(pts, q)
    assert dflt.grasp.g == off.grasp.g
    assert on.K >= 3 and on.graspable and off.graspable
    g = on.grasp
    chosen = next(c for c in on.candidates if c.box == g.box)
    assert chosen.com_offset == min(c.com_offset for c in on.candidates)
    assert chosen.com_offset < 0.005
    assert abs(math.cos(g.theta - obj.yaw)) > 0.99  # along the base (the U's x axis)
    assert g.d >= 0.9 * on.d_max and on.d_max == off.d_max
    assert off.grasp.d == off.d_max


def test_com_slide_moves_the_jaw_line_toward_the_centroid(rng, robot, q_home):
    pts = box_cloud(rng, (0.5, 0.05), (0.16, 0.03, 0.03), 0.4)
    base = GraspDetector(robot, GraspConfig(com_slide=False)).detect_object(pts, q_home)
    det = GraspDetector(robot, GraspConfig(com_slide=True))
    o = det.detect_object(pts, q_home)
    assert o.K >= 2 and o.graspable
    g, b = o.grasp, o.grasp.box
    assert b == base.grasp.box  # the GMM box is unchanged; only the grasp point moves
    c = o.xy.mean(axis=0)
    p, p0 = np.array([g.x, g.y]), b.center
    shift = p - p0
    assert abs(shift @ b.v_min) < 1e-12  # along the long axis only
    assert np.linalg.norm(shift) <= 0.5 * b.W - 0.5 * det.config.finger_width + 1e-12
    assert abs((c - p) @ b.v_max) < abs((c - p0) @ b.v_max) - 0.01
    assert np.linalg.norm(g.pose[:2, 3] - p) < 1e-12 and g.d > 0
    T = np.asarray(robot.fk(g.q))
    assert np.linalg.norm(T[:3, 3] - g.pose[:3, 3]) < 1e-3
    assert any("slid" in n for n in o.notes)
    # deterministic
    assert det.detect_object(pts, q_home).grasp.g == g.g


def test_a_part_wider_than_the_gripper_opens_is_ungraspable(rng, robot, q_home):
    """A book lying flat (13 x 13 cm): every box the K loop fits leaves a finger on it;
    with the default too_wide it is ungraspable (no futile pick), with None the best
    blocked candidate is kept."""
    pts = box_cloud(rng, (0.5, 0.1), (0.13, 0.13, 0.016), walls=False)
    det = GraspDetector(robot, GraspConfig()).detect_object(pts, q_home)
    assert not det.graspable and "wider than the gripper opens" in det.reason
    kept = GraspDetector(robot, GraspConfig(too_wide=None)).detect_object(pts, q_home)
    assert kept.graspable and any("best blocked one kept" in n for n in kept.notes)
    # a part that fits (6 cm across) is untouched
    bar = box_cloud(rng, (0.5, 0.1), (0.12, 0.06, 0.03), walls=False)
    assert GraspDetector(robot, GraspConfig()).detect_object(bar, q_home).graspable
    with pytest.raises(InvalidInputError, match="too_wide"):
        GraspConfig(too_wide=0.0)
