"""Scoring a detection against the true object poses of a :mod:`gdil.scene` world.

The acceptance checks of issue 5: grasp centre within 5 mm of the true centre for
convex objects grasped whole (K = 1), on the part's long axis and inside it when a
long bar is split, inside one sub-part for composite (L/T/U) parts; grasp yaw
within 5° of the true minor axis for objects (or sub-parts) with an aspect ratio
above 1.5; W ≤ L_max for every chosen box; K ≥ 2 non-overlapping candidates for
composite parts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from ..grasp.detector import DetectionResult
from ..grasp.geometry import criterion2
from ..perception.segmentation import segment_depth
from ..sim import random_scene
from ..sim.camera import camera_pose, intrinsics, make_renderer, render_depth
from ..sim.look import look_pose

COMPOSITE_KINDS = ("L", "T", "U")


@dataclass(frozen=True)
class ObjectScore:
    """How one detected object compares with the truth.

    Attributes:
        name, kind: the true object matched to the detection (``None`` if unmatched).
        graspable: a grasp was returned.
        K: components of the chosen fit.
        center_err: distance (m) from the grasp centre to the true centre (K = 1
            convex), or to the long axis of the matched part (split bars,
            composite sub-parts).
        inside: the grasp centre lies inside the matched (sub-)part footprint.
        yaw_err: angle (deg) between the box long side and the part's long axis
            (``nan`` when the part's aspect ratio is ≤ 1.5). Checked for convex
            objects only; for composite parts it is reported, not required.
        aspect: aspect ratio of the matched (sub-)part.
        w_ok: the chosen box has W ≤ L_max.
        composite_ok: for L/T/U parts, K ≥ 2 and ≥ 2 non-overlapping candidates.
        ok: all checks that apply hold.
        reason: the detector's reason when ungraspable.
        seed: the scene seed (set by :func:`evaluate_random_scenes`).
        com_lever: distance (m) from the object's true centre of mass (uniform
            density) to the jaw closing line through the grasp centre, i.e. the
            lever of gravity about the jaw axis (informative; a large lever lets
            the part pivot and slip out of the fingers).
        edge_margin: distance (m) from the grasp centre to the nearest side of
            the matched (sub-)part (negative when outside; informative).
        jaw_crosses_joint: the jaw closing segment (grasp centre ± half the
            approach opening along v_min) passes over another sub-part of a
            composite part, i.e. the grasp sits across a joint (informative).
    """

    name: str | None
    kind: str | None
    graspable: bool
    K: int
    center_err: float
    inside: bool
    yaw_err: float
    aspect: float
    w_ok: bool
    composite_ok: bool
    ok: bool
    reason: str | None = None
    seed: int | None = None
    com_lever: float = math.nan
    edge_margin: float = math.nan
    jaw_crosses_joint: bool = False


def _axis_err(a: float, b: float) -> float:
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2) * 180.0 / math.pi


def _parts(obj: Any) -> list[tuple[np.ndarray, float, float, float, float]]:
    """Per geom: (centre (2,), yaw of its long axis, long, short, is_round)."""
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    R = np.array([[c, -s], [s, c]])
    out = []
    for g in obj.geoms:
        centre = np.array([obj.x, obj.y]) + R @ np.asarray(g.pos[:2], float)
        sx, sy = float(g.size[0]), float(g.size[1])
        yaw = obj.yaw if sx >= sy else obj.yaw + math.pi / 2
        out.append((centre, yaw, max(sx, sy), min(sx, sy), g.type != "box"))
    return out


def score_detection(
    scene: Any,
    result: DetectionResult,
    *,
    l_max: float = 0.08,
    tol_center: float = 0.005,
    tol_yaw_deg: float = 5.0,
    min_aspect: float = 1.5,
) -> list[ObjectScore]:
    """Score every detected object of ``result`` against ``scene.objects``.

    Each detection is matched to the true object nearest to its point centroid.
    """
    objs = list(scene.objects)
    scores = []
    for det in result.objects:
        if len(det.points) == 0 or not objs:
            scores.append(
                ObjectScore(
                    None,
                    None,
                    False,
                    0,
                    math.nan,
                    False,
                    math.nan,
                    0,
                    False,
                    False,
                    False,
                    det.reason,
                )
            )
            continue
        c = det.points[:, :2].mean(axis=0)
        obj = min(objs, key=lambda o: math.hypot(o.x - c[0], o.y - c[1]))
        g = det.grasp
        if g is None:
            scores.append(
                ObjectScore(
                    obj.name,
                    obj.kind,
                    False,
                    det.K,
                    math.nan,
                    False,
                    math.nan,
                    0,
                    False,
                    False,
                    False,
                    det.reason,
                )
            )
            continue
        p = np.array([g.x, g.y])
        parts = _parts(obj)
        # the part that contains the grasp centre (or the nearest one)
        best, best_d = parts[0], math.inf
        inside = False
        for part in parts:
            centre, yaw, long, short, rnd = part
            d = p - centre
            if rnd:
                ins = np.linalg.norm(d) <= long / 2
                dist = max(np.linalg.norm(d) - long / 2, 0.0)
            else:
                u = np.array([math.cos(yaw), math.sin(yaw)])
                v = np.array([-u[1], u[0]])
                a, b = abs(d @ u) - long / 2, abs(d @ v) - short / 2
                ins = a <= 0 and b <= 0
                dist = math.hypot(max(a, 0.0), max(b, 0.0))
            if ins and not inside or (ins == inside and dist < best_d):
                best, best_d, inside = part, dist, bool(ins) or inside
        centre, yaw, long, short, rnd = best
        aspect = long / short if short > 0 else math.inf
        composite = obj.kind in COMPOSITE_KINDS
        if not composite and g.K == 1:
            err = float(np.linalg.norm(p - np.array([obj.x, obj.y])))
        else:  # distance to the part's long axis
            u = np.array([math.cos(yaw), math.sin(yaw)])
            err = float(abs((p - centre) @ np.array([-u[1], u[0]]))) if not rnd else 0.0
        yaw_err = _axis_err(g.theta, yaw) if (aspect > min_aspect and not rnd) else math.nan
        w_ok = g.W <= l_max + 1e-12
        boxes = [cand.box for cand in det.candidates]
        comp_ok = (not composite) or (g.K >= 2 and len(boxes) >= 2 and criterion2(boxes)[0])
        center_ok = inside if composite else (err <= tol_center and inside)
        yaw_ok = composite or math.isnan(yaw_err) or yaw_err <= tol_yaw_deg
        ok = bool(center_ok and yaw_ok and w_ok and comp_ok)
        lever, margin, cross = _grasp_geometry(obj, parts, best, g)
        scores.append(
            ObjectScore(
                obj.name,
                obj.kind,
                True,
                g.K,
                err,
                inside,
                yaw_err,
                aspect,
                w_ok,
                comp_ok,
                ok,
                com_lever=lever,
                edge_margin=margin,
                jaw_crosses_joint=cross,
            )
        )
    return scores


def _part_margin(part: tuple, p: np.ndarray) -> float:
    """Signed distance (m) from ``p`` inward to the nearest side of a part."""
    centre, yaw, long, short, rnd = part
    d = p - centre
    if rnd:
        return float(long / 2 - np.linalg.norm(d))
    u = np.array([math.cos(yaw), math.sin(yaw)])
    v = np.array([-u[1], u[0]])
    return float(min(long / 2 - abs(d @ u), short / 2 - abs(d @ v)))


def _grasp_geometry(obj: Any, parts: list, best: tuple, g: Any) -> tuple[float, float, bool]:
    """(lever of gravity about the jaw axis, edge margin, jaw line across a joint)."""
    areas = np.array(
        [math.pi * (part[2] / 2) ** 2 if part[4] else part[2] * part[3] for part in parts]
    )
    com = sum(a * part[0] for a, part in zip(areas, parts, strict=True)) / areas.sum()
    p = np.array([g.x, g.y])
    lever = abs(float((com - p) @ g.box.v_max))
    margin = _part_margin(best, p)
    cross = False
    if len(parts) > 1:
        half = 0.5 * float(getattr(g, "approach_opening", g.H))
        for t in np.linspace(-half, half, 21):
            q = p + t * g.box.v_min
            if any(part is not best and _part_margin(part, q) > 0 for part in parts):
                cross = True
                break
    return lever, margin, cross


@dataclass(frozen=True)
class EvaluationSummary:
    """Aggregate of :func:`evaluate_random_scenes`.

    Attributes:
        n_scenes, n_objects: scenes run and true objects placed.
        n_detected: objects segmented (one detection per true object when perception works).
        scores: every :class:`ObjectScore`.
        times: wall time per scene of depth → ranked grasps (s), rendering excluded.
    """

    n_scenes: int
    n_objects: int
    n_detected: int
    scores: tuple[ObjectScore, ...]
    times: tuple[float, ...]

    def rate(self, kinds: tuple[str, ...] | None = None) -> float:
        """Fraction of scored objects (of ``kinds``) passing every check."""
        s = [x for x in self.scores if kinds is None or x.kind in kinds]
        return sum(x.ok for x in s) / len(s) if s else math.nan

    def table(self) -> str:
        """Per-kind pass rates, centre and yaw errors, as Markdown."""
        kinds = sorted({x.kind for x in self.scores if x.kind is not None})
        lines = [
            "| kind | objects | pass | graspable | median centre err (mm) | max centre err (mm) "
            "| median yaw err (°) | max yaw err (°) | K (median) | median CoM lever (mm) "
            "| jaw across joint |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for k in kinds + ["all"]:
            s = [x for x in self.scores if k == "all" or x.kind == k]
            ce = np.array([x.center_err for x in s if x.graspable]) * 1e3
            ye = np.array([x.yaw_err for x in s if x.graspable and not math.isnan(x.yaw_err)])
            ks = [x.K for x in s if x.graspable]
            lev = np.array([x.com_lever for x in s if x.graspable]) * 1e3
            cross = sum(x.jaw_crosses_joint for x in s if x.graspable)

            def f(a, fn):
                return f"{fn(a):.2f}" if len(a) else "—"

            lines.append(
                f"| {k} | {len(s)} | {sum(x.ok for x in s) / len(s):.1%} "
                f"| {sum(x.graspable for x in s) / len(s):.1%} | {f(ce, np.median)} "
                f"| {f(ce, np.max)} | {f(ye, np.median)} | {f(ye, np.max)} "
                f"| {np.median(ks) if ks else '—'} | {f(lev, np.median)} | {cross} |"
            )
        t = np.array(self.times) * 1e3
        lines.append("")
        lines.append(
            f"{self.n_scenes} scenes, {self.n_objects} objects, {self.n_detected} detected; "
            f"depth → ranked grasps: median {np.median(t):.1f} ms, max {t.max():.1f} ms"
        )
        return "\n".join(lines)


def evaluate_random_scenes(
    detector: Any,
    seeds: Any,
    *,
    n_objects: int | None = None,
    l_max: float | None = None,
    noise: Any = None,
) -> EvaluationSummary:
    """Detect grasps in seeded :func:`gdil.scene.random_scene` worlds and score them.

    The arm is put at :func:`gdil.scene.look.look_pose` (wrist camera 0.68 m above
    the table centre); each scene's depth is rendered once, then the timed part is
    depth → segmentation → ranked grasps.

    Args:
        detector: a :class:`GraspDetector`.
        seeds: iterable of ints.
        n_objects: objects per scene (default: 1–6 drawn from the seed).
        noise: optional factory ``noise(seed) -> corrupter`` of a depth corruption
            (``depth -> depth``) applied before segmentation, e.g.
            ``lambda s: DepthNoise(seed=s)`` (:class:`gdil.camera.DepthNoise`).
    """
    lm = detector.l_max if l_max is None else l_max
    scores: list[ObjectScore] = []
    times: list[float] = []
    n_obj = n_det = n_sc = 0
    renderer = None
    for seed in seeds:
        n = n_objects if n_objects is not None else 1 + int(seed) % 6
        scene = random_scene(n, int(seed))
        q = look_pose(scene)
        scene.data.qpos[scene.arm_qpos_adr] = q
        mujoco.mj_forward(scene.model, scene.data)
        K = intrinsics(scene.model, scene.camera)
        renderer = make_renderer(scene.model, K)
        depth = render_depth(scene.model, scene.data, scene.camera, renderer)
        renderer.close()
        if noise is not None:
            depth = noise(int(seed))(depth)
        T = camera_pose(scene.model, scene.data, scene.camera)
        t0 = time.perf_counter()
        seg = segment_depth(depth, K, T)
        res = detector.detect(seg.objects, q, table_z=seg.table_height)
        times.append(time.perf_counter() - t0)
        scores += [replace(x, seed=int(seed)) for x in score_detection(scene, res, l_max=lm)]
        n_obj += len(scene.objects)
        n_det += len(seg.objects)
        n_sc += 1
    return EvaluationSummary(n_sc, n_obj, n_det, tuple(scores), tuple(times))
