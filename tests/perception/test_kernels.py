"""The Rust kernels of the organised segmentation (gdil._core, via
gdil.perception._kernels) against the numpy/scipy code they replace: bit for bit on
random images with missing and zero depth, the same segmentation with and without
them, and clear errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest
from gdil import _core
from gdil.errors import InvalidInputError, ShapeError
from gdil.perception import DepthNoise, Intrinsics, _kernels
from gdil.perception import organized as O
from gdil.perception.normals import concavity, depth_jumps, surface_normals
from gdil.perception.segmentation import PerceptionConfig, segment_depth
from gdil.sim import clutter_scene
from gdil.sim.look import look_frame
from scipy import ndimage


def _depth(rng, h, w):
    """Depth with steps, noise, zeros and NaN, float32, and its valid mask."""
    d = 0.5 + 0.1 * (rng.random((h, w)) > 0.7) + 0.002 * rng.standard_normal((h, w))
    d[rng.random((h, w)) < 0.1] = 0.0
    d[rng.random((h, w)) < 0.05] = np.nan
    d = d.astype(np.float32)
    with np.errstate(invalid="ignore"):
        return d, np.isfinite(d) & (d > 0)


def _same(a, b):
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("size", [1, 2, 3, 5])
def test_box_filter_is_scipys_uniform_filter(size):
    rng = np.random.default_rng(size)
    for h, w in [(1, 1), (1, 7), (6, 1), (3, 4), (17, 29)]:
        x = (rng.random((h, w)) * (rng.random((h, w)) > 0.3)).astype(np.float32)
        assert _same(_core.box_filter(x, size), ndimage.uniform_filter(x, size, mode="nearest"))
        x64 = x.astype(np.float64) / 7.0
        ref = ndimage.uniform_filter(x64, size, mode="nearest")
        assert _same(_core.box_filter(x64, size), ref)


@pytest.mark.parametrize("fx", [np.float64(523.7), 523.7])  # promoting and weak scalars
def test_surface_normals_jumps_and_creases_match_numpy(monkeypatch, fx):
    rng = np.random.default_rng(0)
    for h, w in [(1, 1), (7, 1), (1, 6), (2, 3), (9, 4), (40, 57)]:
        d, valid = _depth(rng, h, w)
        K = Intrinsics(fx, fx * 1.01, 0.4 * w + 0.3, 0.6 * h - 0.2, w, h)
        for window, step in [(5, 2), (3, 1), (4, 3)]:
            fast = surface_normals(d, K, valid, window=window, step=step)
            far, both = depth_jumps(d, valid, 0.012)
            crease = O._creases(fast[1], fast[0], step, -0.25)
            monkeypatch.setattr(_kernels, "ENABLED", False)
            ref = surface_normals(d, K, valid, window=window, step=step)
            assert all(_same(a, b) for a, b in zip(fast, ref, strict=True))
            ref_far, ref_both = depth_jumps(d, valid, 0.012)
            assert _same(far, ref_far) and _same(both, ref_both)
            cu, cv = concavity(ref[1], ref[0], step)
            assert _same(crease, O._below(cu, -0.25) | O._below(cv, -0.25))
            monkeypatch.setattr(_kernels, "ENABLED", True)


def test_color_edges_match_numpy(monkeypatch):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (23, 31, 3), dtype=np.uint8)
    rgb[5:15, 5:20] = (200, 30, 30)  # a flat patch and its border
    for step in (1, 2):
        fast = O._color_edges(rgb, 0.12, step)
        monkeypatch.setattr(_kernels, "ENABLED", False)
        assert _same(fast, O._color_edges(rgb, 0.12, step))
        monkeypatch.setattr(_kernels, "ENABLED", True)


def _labels(rng, h=30, w=40, n=12):
    lab = rng.integers(0, n + 1, (h // 3, w // 4)).repeat(3, axis=0).repeat(4, axis=1)
    return lab.astype(np.int32)


def test_region_bookkeeping_matches_numpy(monkeypatch):
    rng = np.random.default_rng(2)
    lab = _labels(rng)
    lab[lab == 5] = 0  # a label without pixels
    depth = (0.5 + 0.02 * rng.random(lab.shape)).astype(np.float32)
    blind = rng.random(lab.shape) > 0.5
    fast = [
        _kernels.find_objects(lab),
        O._contacts(lab, depth, 0.012),
        O._pair_counts(lab.ravel(), lab[::-1].ravel(), 13),
        O._pair_counts(lab.ravel(), lab[::-1].ravel(), 13, np.arange(lab.size)),
        _core.ring_pairs(lab, blind),
        _core.ring_pairs(lab, None),
    ]
    monkeypatch.setattr(_kernels, "ENABLED", False)
    n1 = int(lab.max()) + 1
    ref = [
        ndimage.find_objects(lab),
        O._contacts(lab, depth, 0.012),
        O._pair_counts(lab.ravel(), lab[::-1].ravel(), 13),
        O._pair_counts(lab.ravel(), lab[::-1].ravel(), 13, np.arange(lab.size)),
        O._ring_pairs(lab, blind, n1),
        O._ring_pairs(lab, None, n1),
    ]
    assert fast[0] == ref[0]
    for f, r in zip(fast[1:], ref[1:], strict=True):
        assert all(np.array_equal(a, b) for a, b in zip(f, r, strict=True))


def test_bad_input_is_a_clear_error():
    d = np.zeros((4, 5), np.float32)
    with pytest.raises(ShapeError, match="valid"):
        _core.depth_jumps_f32(d, np.zeros((4, 4), bool), 0.01)
    with pytest.raises(InvalidInputError, match="float32"):
        _core.depth_jumps_f32(d.astype(np.float64), np.zeros((4, 5), bool), 0.01)
    with pytest.raises(ShapeError, match="normals"):
        _core.creases(np.zeros((3, 4, 5), np.float32), np.zeros((3, 4, 4), np.float32), 1, -0.2)
    with pytest.raises(ShapeError, match="rgb"):
        _core.color_edges(np.zeros((4, 5), np.uint8), 0.1, 1)
    with pytest.raises(InvalidInputError, match="size"):
        _core.box_filter(d, 0)
    with pytest.raises(InvalidInputError, match="labels"):
        _core.pair_counts(np.array([3]), np.array([0]), 2)
    with pytest.raises(ShapeError, match="b"):
        _core.pair_counts(np.array([1, 0]), np.array([0]), 2)


@pytest.fixture(scope="module")
def clutter_frame():
    f = look_frame(clutter_scene(3), (640, 480))
    depth = DepthNoise.realsense(seed=3)(f.depth, f.intrinsics)
    return depth, f.rgb, f.robot, f.intrinsics, f.T_base_cam


@pytest.mark.parametrize("with_rgb", [False, True])
def test_segmentation_is_the_same_with_the_rust_kernels(monkeypatch, clutter_frame, with_rgb):
    depth, rgb, robot, K, T = clutter_frame
    cfg = PerceptionConfig(method="organized")
    rgb = rgb if with_rgb else None
    fast = segment_depth(depth, K, T, cfg, exclude=robot, rgb=rgb)
    monkeypatch.setattr(_kernels, "ENABLED", False)
    ref = segment_depth(depth, K, T, cfg, exclude=robot, rgb=rgb)
    assert np.array_equal(fast.labels, ref.labels) and len(ref) > 0
    assert fast.partial == ref.partial and fast.supports == ref.supports
    assert fast.n_fixtures == ref.n_fixtures
