"""Object extraction: clustering, plane removal, and accuracy against ground truth."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from gdil.errors import InvalidInputError
from gdil.perception.camera import DepthNoise
from gdil.perception.segmentation import (
    PerceptionConfig,
    euclidean_clusters,
    extract_objects,
    fit_plane_ransac,
    score_segmentation,
    voxel_downsample,
)
from gdil.sim import random_scene
from gdil.sim.camera import intrinsics, make_renderer, observe, render_segmentation
from gdil.sim.look import look_pose


def _blob(rng, centre, n=500, size=0.02):
    return np.asarray(centre) + rng.uniform(-size / 2, size / 2, size=(n, 3))


def test_clusters_split_at_gap_and_merge_close(rng):
    a = _blob(rng, (0.0, 0.0, 0.0))
    b = _blob(rng, (0.05, 0.0, 0.0))  # 3 cm gap
    c = _blob(rng, (0.0, 0.023, 0.0))  # 3 mm gap to a
    noise = _blob(rng, (0.3, 0.3, 0.3), n=20)
    pts = np.vstack([a, b, c, noise])
    clusters = euclidean_clusters(pts, 0.01, 100)
    assert len(clusters) == 2
    sets = sorted(clusters, key=len)
    assert set(sets[0]) == set(range(500, 1000))
    assert set(sets[1]) == set(range(500)) | set(range(1000, 1500))
    assert euclidean_clusters(np.zeros((0, 3))) == []
    with pytest.raises(InvalidInputError):
        euclidean_clusters(np.zeros((4, 2)))


def test_clusters_chain_connectivity():
    # a line of points 4 mm apart is one cluster; a 2 cm hole splits it
    x = np.r_[np.arange(0, 0.4, 0.004), np.arange(0.42, 0.8, 0.004)]
    pts = np.c_[x, np.zeros_like(x), np.zeros_like(x)]
    clusters = euclidean_clusters(pts, 0.01, 10)
    assert [len(c) for c in clusters] == [100, len(x) - 100]


def test_voxel_downsample(rng):
    pts = rng.uniform(0, 0.1, size=(20000, 3))
    out = voxel_downsample(pts, 0.002, 5000, seed=1)
    assert len(out) == 5000
    np.testing.assert_array_equal(out, voxel_downsample(pts, 0.002, 5000, seed=1))
    few = voxel_downsample(np.zeros((10, 3)), 0.002, 5000)
    assert len(few) == 1
    assert voxel_downsample(np.zeros((0, 3))).shape == (0, 3)


def test_ransac_plane(rng):
    xy = rng.uniform(-0.3, 0.3, size=(3000, 2))
    z = 0.02 + 0.05 * xy[:, 0] + rng.normal(0, 0.001, 3000)
    obj = _blob(rng, (0.0, 0.0, 0.1), n=300)
    pts = np.vstack([np.c_[xy, z], obj])
    plane, inl = fit_plane_ransac(pts, 0.005, 100, seed=0)
    n = np.array([-0.05, 0.0, 1.0]) / np.linalg.norm([-0.05, 0.0, 1.0])
    np.testing.assert_allclose(plane[:3], n, atol=2e-3)
    assert inl[:3000].mean() > 0.99 and not inl[3000:].any()
    seg = extract_objects(pts, PerceptionConfig(plane="ransac", workspace_min=(-1, -1, -1)))
    assert len(seg) == 1 and seg.raw_counts[0] == 300
    with pytest.raises(InvalidInputError):
        fit_plane_ransac(np.zeros((2, 3)))
    with pytest.raises(InvalidInputError):
        PerceptionConfig(plane="magic")


def test_extract_objects_handles_bad_points():
    pts = np.full((10, 3), np.nan)
    assert len(extract_objects(pts)) == 0
    assert len(extract_objects(np.zeros((0, 3)))) == 0


def _look(seed, n):
    scene = random_scene(n, seed)
    m, d = scene.model, scene.data
    d.qpos[scene.arm_qpos_adr] = look_pose(scene)
    mujoco.mj_forward(m, d)
    return scene


def _score(scene, config=None, noise=None):
    m, d = scene.model, scene.data
    r = make_renderer(m, intrinsics(m, scene.camera))
    obs = observe(m, d, scene.camera, config, renderer=r, noise=noise)
    gt = render_segmentation(m, d, scene.camera, r)
    r.close()
    ids = {m.body(n).id: n for n in scene.object_names}
    return obs, score_segmentation(obs.segmentation, gt, ids)


@pytest.mark.parametrize("seed", [*range(9), 79])  # 79: a sparse side face (regression)
def test_scene_segmentation_matches_ground_truth(seed):
    scene = _look(seed, 1 + seed % 6)
    obs, score = _score(scene)
    assert score.ok, (score.missed, score.mixed)
    assert not score.extra
    assert len(obs.objects) == len(scene.objects)
    for pts in obs.objects:
        assert pts.shape[1] == 3 and 0 < len(pts) <= 5000
        assert pts[:, 2].min() > 0.0  # table removed
    # the clusters sit where the objects are
    for pts in obs.objects:
        c = pts[:, :2].mean(0)
        d = min(np.linalg.norm(c - scene.true_poses[n][:2, 3]) for n in scene.object_names)
        assert d < 0.05


@pytest.mark.parametrize("seed", [100, 101])
def test_segmentation_with_noise_and_ransac(seed):
    scene = _look(seed, 5)
    _, score = _score(scene, PerceptionConfig(plane="ransac"), DepthNoise(seed=seed))
    assert score.ok, (score.missed, score.mixed)


@pytest.mark.slow
def test_segmentation_success_rate_200_scenes():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benches"))
    from perception_eval import evaluate

    res = evaluate(200)
    assert res["rate"] >= 0.98, res["failures"]
