"""Cluttered scenes: touching and leaning objects, bins, walls and mounts (issue 24).

:func:`clutter_scene` draws 4-8 objects (primitives, composites and household
meshes) and some fixtures (:mod:`gdil.sim.fixtures`: a bin the objects stand
in, a wall along a side of the table, a raised mount at the table's edge), then
lets MuJoCo settle them, so every pose is a physical rest pose:

- **touching**: an object is pushed along a random direction until its
  footprint touches a neighbour's (a bisection on the exact polygon distance,
  0.05 mm apart), a fixture's wall included (an object against a wall);
- **leaning**: a flat object (book, bar, box) with one end on the table and
  the other on a neighbour's top edge, or a tall one (cereal box, bottle) tilted
  against a wall, the mount or a bin wall; physics decides where it comes to rest;
- **free**: the rest stand at least ``min_gap`` apart.

The scene is kept when, after settling, no object has left the table and at
least ``min_touching`` of the objects touch another object (MuJoCo's geom
distance, within ``touch_tolerance``); otherwise the next attempt of the same
seed is drawn. Same seed, same scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from .._validation import check_config
from ..errors import InvalidInputError
from .builder import ALL_KINDS, Scene, build_scene, check_kinds
from .builder import any_object as _any_object
from .fixtures import Bin, Fixture, Mount, Wall
from .objects import PALETTE, ObjectSpec, convex_hull, polygon_distance

#: Colours of clutter objects (drawn with replacement: neighbours may share one).
CLUTTER_PALETTE = PALETTE + (
    (0.95, 0.95, 0.92, 1.0),
    (0.15, 0.15, 0.17, 1.0),
    (0.55, 0.35, 0.2, 1.0),
    (0.9, 0.55, 0.65, 1.0),
    (0.45, 0.75, 0.75, 1.0),
    (0.6, 0.62, 0.58, 1.0),
)

#: Kinds that lean with one end on a neighbour's top edge ...
_RESTING = ("book", "bar", "box")
#: ... and kinds that lean against a vertical face.
_AGAINST = ("cereal", "bottle", "book", "bar")


@dataclass(frozen=True)
class ClutterConfig:
    """How :func:`clutter_scene` draws a scene.

    Attributes:
        n_objects: (fewest, most) objects.
        kinds: object kinds to draw from (:data:`gdil.sim.builder.ALL_KINDS`).
        touching: probability that an object is placed against a neighbour
            or a fixture's wall.
        leaning: probability that a leanable object (book, bar, box, cereal box,
            bottle) leans (else it touches or stands free).
        against_fixture: of the touching ones, the share placed against a fixture.
        bin, wall, mount: probability of each fixture in a scene.
        in_bin: probability that an object stands in the bin (when there is one).
        region: ((x range), (y range)) of the table where objects stand (m).
        min_gap: footprint distance of the free objects (m).
        touch_gap: footprint distance of a touching placement (m).
        touch_tolerance: geom distance counted as touching after settling (m).
        min_touching: smallest fraction of objects touching another object.
        settle_time: simulated time for the objects to come to rest (s).
        attempts: draws per seed before giving up.
    """

    n_objects: tuple[int, int] = (4, 8)
    kinds: tuple[str, ...] = ALL_KINDS
    touching: float = 0.85
    leaning: float = 0.6
    against_fixture: float = 0.25
    bin: float = 0.35
    wall: float = 0.3
    mount: float = 0.3
    in_bin: float = 0.4
    region: tuple[tuple[float, float], tuple[float, float]] = ((0.3, 0.8), (-0.28, 0.28))
    min_gap: float = 0.015
    touch_gap: float = 5e-5
    touch_tolerance: float = 0.002
    min_touching: float = 0.5
    settle_time: float = 1.5
    attempts: int = 20

    def __post_init__(self) -> None:
        check_config(
            self,
            positive=("settle_time", "touch_tolerance"),
            nonneg=("min_gap", "touch_gap"),
            ints={"attempts": 1},
        )
        lo, hi = self.n_objects
        if not 1 <= lo <= hi <= 10:
            raise InvalidInputError(
                f"ClutterConfig.n_objects must be 1 <= lo <= hi <= 10, got {self.n_objects}"
            )
        for name in (
            "touching",
            "leaning",
            "against_fixture",
            "bin",
            "wall",
            "mount",
            "in_bin",
            "min_touching",
        ):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InvalidInputError(f"ClutterConfig.{name} must be in [0, 1], got {v}")
        object.__setattr__(self, "kinds", check_kinds(self.kinds))


def _fine_footprint(obj: ObjectSpec) -> list[np.ndarray]:
    return obj.footprint(n_circle=32)


def _distance(polys_a, polys_b) -> float:
    return min(polygon_distance(p, q) for p in polys_a for q in polys_b)


def _clear(polys, obstacles, gap: float) -> bool:
    """True when ``polys`` keeps ``gap`` from every polygon list of ``obstacles``
    (bounding boxes first: most obstacles are far)."""
    pts = np.vstack(polys)
    lo, hi = pts.min(axis=0) - gap, pts.max(axis=0) + gap
    for o in obstacles:
        q = np.vstack(o)
        if (q.min(axis=0) > hi).any() or (q.max(axis=0) < lo).any():
            continue
        if _distance(polys, o) < gap:
            return False
    return True


def _inside(polys, region) -> bool:
    (x0, x1), (y0, y1) = region
    pts = np.vstack(polys)
    return bool(
        pts[:, 0].min() >= x0
        and pts[:, 0].max() <= x1
        and pts[:, 1].min() >= y0
        and pts[:, 1].max() <= y1
    )


def _fixtures(rng: np.random.Generator, cfg: ClutterConfig) -> list[Fixture]:
    out: list[Fixture] = []
    side = 1.0 if rng.random() < 0.5 else -1.0
    if rng.random() < cfg.bin:
        inner = (float(rng.uniform(0.26, 0.32)), float(rng.uniform(0.18, 0.22)))
        centre = (float(rng.uniform(0.5, 0.62)), float(side * rng.uniform(0.06, 0.1)))
        out.append(Bin(centre, inner, wall_height=float(rng.uniform(0.08, 0.12))))
    if rng.random() < cfg.wall:
        out.append(
            Wall(
                (float(rng.uniform(0.48, 0.6)), -side * 0.2875),
                length=float(rng.uniform(0.35, 0.5)),
                height=float(rng.uniform(0.15, 0.3)),
            )
        )
    if rng.random() < cfg.mount:  # at the near corner on the bin's side, the wall's far end
        size = (float(rng.uniform(0.28, 0.36)), float(rng.uniform(0.15, 0.25)))
        x = float(rng.uniform(0.22, 0.3))
        mount = Mount((x, side * 0.3), size, float(rng.uniform(0.08, 0.2)))
        if all(_distance([mount.footprint()], [f.footprint()]) > 0.02 for f in out):
            out.append(mount)
    return out


def _ray_exit(start: np.ndarray, u: np.ndarray, polys_a, polys_b) -> float:
    """The largest t at which ``polys_b`` moved to ``start + t u`` still overlaps
    ``polys_a`` (0 when it never does): a ray through each Minkowski difference
    A - B (convex, Qhull) of a pair of convex polygons."""
    t_max = 0.0
    for a in polys_a:
        for b in polys_b:
            m = convex_hull((a[:, None, :] - b[None, :, :]).reshape(-1, 2))
            e = np.roll(m, -1, axis=0) - m
            n = np.c_[e[:, 1], -e[:, 0]]  # outward normals of a counter-clockwise polygon
            off = (n * m).sum(axis=1)
            nu, ns = n @ u, n @ start
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (off - ns) / nu
            t_in = np.max(t[nu < 0], initial=-np.inf)
            t_out = np.min(t[nu > 0], initial=np.inf)
            if np.any((nu == 0) & (ns > off)) or t_in > t_out or t_out < 0:
                continue  # the ray misses this pair
            t_max = max(t_max, float(t_out))
    return t_max


def _touch(obj, target, centre, theta, obstacles, region, gap) -> ObjectSpec | None:
    """``obj`` moved from ``centre`` along direction ``theta`` until its footprint is
    ``gap`` clear of the polygons ``target``; None when that spot leaves ``region`` or
    comes within 0.01 mm of an ``obstacles`` polygon list."""
    u = np.array([math.cos(theta), math.sin(theta)])
    c = np.asarray(centre, dtype=float)
    t = _ray_exit(c, u, target, _fine_footprint(obj.at(0.0, 0.0)))
    cand = obj.at(*(c + (t + gap) * u))
    polys = _fine_footprint(cand)
    if not _inside(polys, region) or not _clear(polys, obstacles, 1e-5):
        return None
    return cand


def _touch_any(obj, target, centre, thetas, obstacles, region, gap) -> ObjectSpec | None:
    """:func:`_touch` along the first direction of ``thetas`` that fits."""
    for theta in thetas:
        cand = _touch(obj, target, centre, float(theta), obstacles, region, gap)
        if cand is not None:
            return cand
    return None


def _free(obj, rng, obstacles, region, gap) -> ObjectSpec | None:
    (x0, x1), (y0, y1) = region
    cand = obj.at(float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
    polys = _fine_footprint(cand)
    if not _inside(polys, region) or not _clear(polys, obstacles, gap):
        return None
    return cand


def _face_normal(face: np.ndarray, towards) -> tuple[float, np.ndarray, float]:
    """(direction of the rectangle ``face``'s short axis pointing to ``towards``, its long
    axis (2,), its length)."""
    e1, e2 = face[1] - face[0], face[2] - face[1]
    long_, short = (e1, e2) if np.linalg.norm(e1) >= np.linalg.norm(e2) else (e2, e1)
    n = short / np.linalg.norm(short)
    if n @ (np.asarray(towards) - face.mean(axis=0)) < 0:
        n = -n
    return math.atan2(n[1], n[0]), long_ / np.linalg.norm(long_), float(np.linalg.norm(long_))


def _support_z(obj: ObjectSpec, floor: float) -> ObjectSpec:
    """``obj`` with its lowest point 0.5 mm above ``floor`` (it drops onto it when settling)."""
    return replace(obj, z=obj.resting_z(floor) + 0.0005)


def _draw(seed: int, attempt: int, cfg: ClutterConfig) -> tuple[list[ObjectSpec], list[Fixture]]:
    rng = np.random.default_rng([seed, attempt])
    fixtures = _fixtures(rng, cfg)
    the_bin = next((f for f in fixtures if isinstance(f, Bin)), None)
    uprights = [f.footprint() for f in fixtures if not isinstance(f, Bin)]
    lo, hi = cfg.n_objects
    n = int(rng.integers(lo, hi + 1))
    placed: list[ObjectSpec] = []
    where: list[bool] = []  # in the bin?
    tries = 0
    while len(placed) < n and tries < 60:
        tries += 1
        i = len(placed)
        kind = cfg.kinds[int(rng.integers(len(cfg.kinds)))]
        rgba = CLUTTER_PALETTE[int(rng.integers(len(CLUTTER_PALETTE)))]
        obj = _any_object(kind, f"obj{i}_{kind}", rng, rgba=rgba)
        obj = replace(obj, yaw=float(rng.uniform(-math.pi, math.pi)))
        in_bin = the_bin is not None and rng.random() < cfg.in_bin
        if in_bin:
            region, floor, faces = the_bin.inner(), the_bin.floor_z(), the_bin.walls()
            fixed = faces
        else:
            region, floor, faces = cfg.region, 0.0, uprights
            fixed = [f.footprint() for f in fixtures]
        mates = [o for o, b in zip(placed, where, strict=True) if b == in_bin]
        others = [_fine_footprint(o) for o in placed]
        obstacles = others + [[p] for p in fixed]
        centre = np.mean(region, axis=1)
        cand = None
        leanable = kind in _RESTING + _AGAINST
        if leanable and rng.random() < cfg.leaning:
            cand = _lean(obj, rng, mates, faces, obstacles, region, centre)
        if cand is None and rng.random() < cfg.touching:
            use_face = bool(faces) and (not mates or rng.random() < cfg.against_fixture)
            if use_face:
                face = faces[int(rng.integers(len(faces)))]
                theta, along, length = _face_normal(face, centre)
                start = face.mean(axis=0) + along * rng.uniform(-0.35, 0.35) * length
                rest = [o for o in obstacles if not _same(o, [face])]
                cand = _touch(obj, [face], start, theta, rest, region, cfg.touch_gap)
            elif mates:
                tgt = mates[int(rng.integers(len(mates)))]
                rest = [o for o in obstacles if not _same(o, _fine_footprint(tgt))]
                thetas = rng.uniform(-math.pi, math.pi, 8)
                cand = _touch_any(
                    obj, _fine_footprint(tgt), (tgt.x, tgt.y), thetas, rest, region, cfg.touch_gap
                )
        if cand is None:
            for _ in range(15):
                cand = _free(obj, rng, obstacles, region, cfg.min_gap)
                if cand is not None:
                    break
        if cand is None:
            continue
        placed.append(_support_z(cand, floor))
        where.append(in_bin)
    return placed, fixtures


def _lean(obj, rng, mates, faces, obstacles, region, centre) -> ObjectSpec | None:
    """``obj`` tilted against a vertical face (a tall kind), or with one end on a
    neighbour's top edge (a flat kind); None when it does not fit (4 tries)."""
    tall = [o for o in mates if o.height > 0.12]
    for _ in range(4):
        if (
            obj.kind in _AGAINST
            and (faces or tall)
            and (obj.kind not in _RESTING or rng.random() < 0.5)
        ):
            cand = _lean_against(obj, rng, faces, tall, obstacles, region, centre)
        else:
            cand = _lean_on(obj, rng, mates, obstacles, region)
        if cand is not None:
            return cand
    return None


def _lean_against(obj, rng, faces, tall, obstacles, region, centre) -> ObjectSpec | None:
    """``obj`` leaning against a fixture's face or a tall neighbour: a tall kind tilted
    just past its tipping angle (its top toward the target), a flat one (a book, a
    bar) stood up at 60-75 deg (its raised end toward the target)."""
    k = int(rng.integers(len(faces) + len(tall)))
    if k < len(faces):
        face = faces[k]
        theta, along, length = _face_normal(face, centre)
        start = face.mean(axis=0) + along * rng.uniform(-0.3, 0.3) * length
        target = [face]
    else:
        mate = tall[k - len(faces)]
        theta = float(rng.uniform(-math.pi, math.pi))
        start, target = np.array([mate.x, mate.y]), _fine_footprint(mate)
    sx, _, sz = obj.geoms[0].size
    if sz > sx:  # tall: +x toward the target, a positive pitch turns the top toward +x
        com = 0.4 * sz if obj.kind == "bottle" else 0.5 * sz
        tip = math.atan2(0.5 * sx, com)
        tilted = replace(obj, yaw=theta + math.pi, pitch=tip + float(rng.uniform(0.07, 0.2)))
    else:  # flat: +x away from the target, the -x end up against it
        tilted = replace(obj, yaw=theta, pitch=float(rng.uniform(1.05, 1.3)))
    rest = [o for o in obstacles if not _same(o, target)]
    return _touch(tilted, target, start, theta, rest, region, 5e-4)


def _lean_on(obj, rng, mates, obstacles, region) -> ObjectSpec | None:
    """A flat ``obj`` with one end on the support and the other on a neighbour's top edge."""
    if obj.kind not in _RESTING or not mates or len(obj.geoms) != 1:
        return None
    lx, _, lz = obj.geoms[0].size
    if lx < 2.5 * lz:
        return None
    target = mates[int(rng.integers(len(mates)))]
    overlap = 0.2 * lx
    # the underside clears the target's near edge by 3 mm
    ok = [
        p
        for p in np.linspace(0.12, 0.9, 40)
        if (lx * math.cos(p) - overlap) * math.tan(p) >= target.height + 0.003
    ]
    if not ok:
        return None
    pitch = float(ok[0])
    tpolys = _fine_footprint(target)
    theta = float(rng.uniform(-math.pi, math.pi))
    flat = replace(obj, yaw=theta)  # +x away from the target, so the -x end rises
    cand = _touch(flat, tpolys, (target.x, target.y), theta, [], region, 0.0)
    if cand is None:
        return None
    u = np.array([math.cos(theta), math.sin(theta)])
    x, y = np.array([cand.x, cand.y]) - (overlap - 0.5 * lx * (1 - math.cos(pitch))) * u
    leaned = replace(cand, x=float(x), y=float(y), pitch=pitch)
    polys = _fine_footprint(leaned)
    rest = [o for o in obstacles if not _same(o, tpolys)]
    if not _inside(polys, region) or not _clear(polys, rest, 1e-5):
        return None
    return leaned


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        p.shape == q.shape and np.array_equal(p, q) for p, q in zip(a, b, strict=True)
    )


def touching_pairs(scene: Scene, tolerance: float = 0.002) -> set[tuple[str, str]]:
    """Pairs of bodies (objects, and objects with fixtures) whose geoms are within
    ``tolerance`` of each other in the scene's current state (MuJoCo's geom distance;
    meshes by their convex hulls)."""
    m, d = scene.model, scene.data
    names = list(scene.object_names) + list(scene.fixture_names)
    geoms = {n: [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(n).id] for n in names}
    out = set()
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if a in scene.fixture_names and b in scene.fixture_names:
                continue
            if any(
                mujoco.mj_geomDistance(m, d, ga, gb, tolerance, None) < tolerance
                for ga in geoms[a]
                for gb in geoms[b]
            ):
                out.add((a, b))
    return out


def settle(scene: Scene, duration: float = 1.5) -> float:
    """Step the scene's physics for ``duration`` s (the arm held at home) and make the
    rest state the scene's initial state; returns the largest object speed at the end."""
    m, d = scene.model, scene.data
    scene.reset()
    for _ in range(int(round(duration / m.opt.timestep))):
        mujoco.mj_step(m, d)
    speed = 0.0
    for name in scene.object_names:
        j = m.joint(f"{name}_free")
        speed = max(speed, float(np.linalg.norm(d.qvel[j.dofadr[0] : j.dofadr[0] + 3])))
    qpos = d.qpos.copy()
    for name in scene.object_names:  # keep the arm and fingers as built; objects at rest
        j = m.joint(f"{name}_free")
        scene._qpos0[j.qposadr[0] : j.qposadr[0] + 7] = qpos[j.qposadr[0] : j.qposadr[0] + 7]
    scene.reset()
    for name in scene.object_names:
        scene.true_poses[name] = scene.object_pose(name)
    return speed


def clutter_objects(seed: int, config: ClutterConfig | None = None, attempt: int = 0):
    """The objects (:class:`ObjectSpec`) and fixtures of draw ``attempt`` of ``seed``,
    before settling (:func:`clutter_scene` settles and checks them)."""
    return _draw(int(seed), int(attempt), ClutterConfig() if config is None else config)


def clutter_scene(seed: int, config: ClutterConfig | None = None, **kwargs) -> Scene:
    """A settled cluttered scene (module doc); keyword arguments go to :func:`build_scene`.

    Raises:
        InvalidInputError: when no draw of ``seed`` passes the checks within
            ``config.attempts`` (e.g. ``min_touching`` too high for the kinds).
    """
    cfg = ClutterConfig() if config is None else config
    for attempt in range(cfg.attempts):
        objects, fixtures = _draw(int(seed), attempt, cfg)
        if len(objects) < cfg.n_objects[0]:
            continue
        scene = build_scene(objects, fixtures=fixtures, **kwargs)
        speed = settle(scene, cfg.settle_time)
        if speed > 0.02 or not _on_table(scene):
            continue
        pairs = touching_pairs(scene, cfg.touch_tolerance)
        objs = set(scene.object_names)
        touching = {n for p in pairs if p[0] in objs and p[1] in objs for n in p}
        if len(touching) >= cfg.min_touching * len(objects):
            return scene
    raise InvalidInputError(
        f"clutter_scene: no draw of seed {seed} passed the checks in {cfg.attempts} attempts"
    )


def _on_table(scene: Scene) -> bool:
    lo, hi = scene.table.lower, scene.table.upper
    for name in scene.object_names:
        p = scene.object_pose(name)[:3, 3]
        if not (lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and p[2] > scene.table.height):
            return False
    return True


__all__ = [
    "CLUTTER_PALETTE",
    "ClutterConfig",
    "clutter_objects",
    "clutter_scene",
    "settle",
    "touching_pairs",
]
