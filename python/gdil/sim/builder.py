"""Building the tabletop world with :class:`mujoco.MjSpec` (no hand-written MJCF).

Frames: the world frame *is* the robot base frame {B} (``panda_link0`` at the
origin, z up). The table top is the plane z = 0 (:data:`TABLE_HEIGHT`), spanning
x in [0.1, 1.0] m and y in [-0.3, 0.3] m (0.9 m x 0.6 m) in front of the robot.
The basket stands on the robot's right (negative y), next to the table, its floor
level with the table top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..errors import InvalidInputError
from . import panda as _panda
from .fixtures import Fixture, add_box, add_fixture, add_open_box
from .household import HOUSEHOLD_KINDS, make_household
from .objects import KINDS, PALETTE, ObjectSpec, footprint_distance, make_object

#: Height of the table top in the base frame (m).
TABLE_HEIGHT = 0.0


@dataclass(frozen=True)
class Table:
    """The table: a box whose top face is at ``height``.

    Attributes:
        center: (x, y) of the table top's centre (m).
        size: (length along x, width along y) (m).
        height: z of the top face (m).
    """

    center: tuple[float, float] = (0.55, 0.0)
    size: tuple[float, float] = (0.9, 0.6)
    height: float = TABLE_HEIGHT

    @property
    def lower(self) -> np.ndarray:
        return np.subtract(self.center, np.divide(self.size, 2))

    @property
    def upper(self) -> np.ndarray:
        return np.add(self.center, np.divide(self.size, 2))


@dataclass(frozen=True)
class Basket:
    """An open box (floor and four walls) to place objects in.

    Attributes:
        center: (x, y) of the basket's centre (m).
        inner_size: inner (x, y) extents (m).
        floor_z: z of the floor's top face (m).
        wall_height: wall height above the floor (m).
        wall_thickness: wall thickness (m).
    """

    center: tuple[float, float] = (0.45, -0.46)
    inner_size: tuple[float, float] = (0.24, 0.2)
    floor_z: float = TABLE_HEIGHT
    wall_height: float = 0.08
    wall_thickness: float = 0.008

    def contains(self, p: np.ndarray, margin: float = 0.0, max_height: float = 0.25) -> bool:
        """True when point ``p`` (3,) is inside the basket's footprint (shrunk by
        ``margin``), above its floor and at most ``max_height`` above it (objects
        resting on a pile of earlier ones still count)."""
        half = np.divide(self.inner_size, 2) - margin
        dx, dy = abs(p[0] - self.center[0]), abs(p[1] - self.center[1])
        return bool(
            dx <= half[0]
            and dy <= half[1]
            and self.floor_z - 0.005 <= p[2] <= self.floor_z + max_height
        )

    def drop_points(self, n: int, clearance: float = 0.06) -> np.ndarray:
        """``n`` (x, y) release points spread over the basket (n, 2), cycling a
        2 x 3 grid whose points keep ``clearance`` from the walls, so objects
        placed one after another do not pile up."""
        hx = self.inner_size[0] / 2 - clearance
        hy = self.inner_size[1] / 2 - clearance
        grid = (
            [(x, y) for y in (hy, -hy) for x in (-hx, 0.0, hx)] if hx > 0 and hy > 0 else [(0, 0)]
        )
        pts = np.array([grid[i % len(grid)] for i in range(int(n))], dtype=float).reshape(-1, 2)
        return pts + np.asarray(self.center)


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera attached to a body (defaults: the eye-in-hand D435i-like camera).

    The default pose is on ``panda_hand``, 6 cm along hand x and 3 cm along the
    approach axis, turned 180 deg about hand x so the camera looks along the
    approach axis (camera -z = hand +z) with image-up = hand -y. fovy 58 deg
    (D435 colour stream, vertical), 640 x 480.
    """

    name: str = "wrist"
    body: str = _panda.HAND_BODY
    pos: tuple[float, float, float] = (0.06, 0.0, 0.03)
    quat: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0)
    fovy: float = 58.0
    resolution: tuple[int, int] = (640, 480)


#: The fixed overhead camera (optional): 1.1 m above the table centre, looking down,
#: image right = +x, image up = +y.
OVERHEAD = CameraSpec(
    name="overhead", body="world", pos=(0.55, 0.0, 1.1), quat=(1.0, 0.0, 0.0, 0.0)
)

#: An oblique fixed camera for figures and videos (always added; rendering is opt-in).
VIEW_CAMERA = "view"
_VIEW_EYE = (1.75, -1.25, 1.2)
_VIEW_TARGET = (0.35, -0.1, 0.22)


def _look_at_quat(eye, target) -> list[float]:
    """Quaternion of a MuJoCo camera at ``eye`` looking at ``target`` (world z up)."""
    f = np.subtract(target, eye)
    f /= np.linalg.norm(f)
    x = np.cross(f, (0.0, 0.0, 1.0))
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    R = np.column_stack([x, y, -f])  # MuJoCo camera: x right, y up, looks along -z
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return q.tolist()


#: Region where :func:`random_scene` puts objects (x range, y range), inside the
#: part of the table the Panda reaches top-down; footprints stay inside it.
PLACEMENT_REGION = ((0.33, 0.72), (-0.25, 0.25))


@dataclass
class Scene:
    """A compiled world and the names the rest of gdil needs.

    Attributes:
        model, data: the MuJoCo model and its state (data is at the initial state).
        spec: the :class:`mujoco.MjSpec` it was compiled from.
        arm_joints, arm_actuators: names of the 7 arm joints / position actuators.
        gripper_actuator: name of the gripper actuator (ctrl = finger gap, m).
        finger_joints: names of the two finger joints.
        tcp_site: name of the tool-centre-point site.
        base_body, hand_body: robot base body and hand body names.
        camera: name of the eye-in-hand camera (or ``None``).
        overhead_camera: name of the overhead camera (or ``None``).
        view_camera: name of the oblique fixed camera for figures and videos.
        objects: the object specifications.
        true_poses: object name -> 4x4 pose at build time (base frame).
        table, basket: geometry of the table and basket.
        home: the arm configuration of the initial state.
        fixtures: the static structures on the table (:mod:`gdil.sim.fixtures`:
            bins, walls, mounts); never objects.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    spec: mujoco.MjSpec
    arm_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    gripper_actuator: str
    finger_joints: tuple[str, ...]
    tcp_site: str
    base_body: str
    hand_body: str
    camera: str | None
    overhead_camera: str | None
    objects: tuple[ObjectSpec, ...]
    true_poses: dict[str, np.ndarray]
    table: Table
    basket: Basket
    home: np.ndarray
    view_camera: str = VIEW_CAMERA
    fixtures: tuple[Fixture, ...] = ()
    _qpos0: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    _ctrl0: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def object_names(self) -> tuple[str, ...]:
        """Body names of the objects, in :attr:`objects` order."""
        return tuple(o.name for o in self.objects)

    @property
    def fixture_names(self) -> tuple[str, ...]:
        """Body names of the fixtures (bins, walls, mounts)."""
        return tuple(f.name for f in self.fixtures)

    @property
    def arm_qpos_adr(self) -> np.ndarray:
        m = self.model
        return np.array([m.jnt_qposadr[m.joint(j).id] for j in self.arm_joints])

    @property
    def arm_dof_adr(self) -> np.ndarray:
        m = self.model
        return np.array([m.jnt_dofadr[m.joint(j).id] for j in self.arm_joints])

    @property
    def arm_actuator_ids(self) -> np.ndarray:
        return np.array([self.model.actuator(a).id for a in self.arm_actuators])

    def object_pose(self, name: str) -> np.ndarray:
        """Current 4x4 pose of object ``name`` (base frame)."""
        body = self.model.body(name).id
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[body]
        return T

    def reset(self) -> None:
        """Restore the initial state (arm at :attr:`home`, objects at their true poses)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._qpos0
        self.data.ctrl[:] = self._ctrl0
        mujoco.mj_forward(self.model, self.data)


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _body_quat(obj: ObjectSpec, T: np.ndarray) -> list[float]:
    if not obj.pitch:
        return _yaw_quat(obj.yaw)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, T[:3, :3].ravel())
    return q.tolist()


def _add_mesh_geom(spec, body, name: str, g, rgba, mass: float):
    """A mesh geom; the mesh's vertices are given in the geom frame (at ``g.pos``).

    MuJoCo moves a mesh to its inertial frame and offsets the geom by the same
    transform, so the mesh is drawn (and collides, as its convex hull) where its
    vertices say."""
    mesh = spec.add_mesh(name=f"{name}_mesh")
    mesh.uservert = np.asarray(g.mesh.vertices, dtype=float).ravel().tolist()
    mesh.userface = np.asarray(g.mesh.faces, dtype=np.int64).ravel().tolist()
    return body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=mesh.name,
        pos=g.pos,
        rgba=rgba,
        mass=mass,
    )


_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}


def build_scene(
    objects=(),
    *,
    camera: CameraSpec | None = CameraSpec(),
    overhead: bool = False,
    table: Table = Table(),
    basket: Basket = Basket(),
    home=None,
    fixtures=(),
) -> Scene:
    """Build and compile the world: Panda, table, basket, cameras and ``objects``.

    Args:
        objects: :class:`ObjectSpec` instances (unique names), placed at their poses.
        camera: the eye-in-hand camera, or ``None`` for none.
        overhead: also add the fixed overhead camera :data:`OVERHEAD`.
        table, basket: geometry.
        home: initial arm configuration (7,); default :data:`gdil.scene.HOME`.
        fixtures: static structures (:class:`gdil.sim.fixtures.Bin`, ``Wall``,
            ``Mount``), unique names.

    Returns:
        The :class:`Scene`, with ``data`` at the initial state (arm at ``home``, its
        servos holding it, gripper open, objects at rest on the table).
    """
    objects = tuple(objects)
    fixtures = tuple(fixtures)
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise InvalidInputError("objects: names must be unique")
    taken = {"table", "floor", "basket", "world", *names}
    for f in fixtures:
        if f.name in taken:
            raise InvalidInputError(f"fixtures: the name {f.name!r} is taken")
        taken.add(f.name)
    home = _panda.HOME.copy() if home is None else np.asarray(home, dtype=float).copy()
    if home.shape != (7,):
        raise InvalidInputError(f"home must have shape (7,), got {home.shape}")

    spec = _panda.panda_spec()
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.stat.extent = 1.5
    spec.stat.center = (0.5, 0.0, 0.2)
    spec.add_exclude(bodyname1=_panda.FINGER_BODIES[0], bodyname2=_panda.FINGER_BODIES[1])
    world = spec.worldbody

    floor_z = table.height - 0.75
    world.add_light(name="top", pos=(0.5, 0.0, 2.0), dir=(0.0, 0.0, -1.0), castshadow=False)
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=(3.0, 3.0, 0.1),
        pos=(0.0, 0.0, floor_z),
        rgba=(0.5, 0.55, 0.6, 1.0),
    )
    half_h = (table.height - floor_z) / 2
    add_box(
        world,
        "table",
        (table.size[0] / 2, table.size[1] / 2, half_h),
        (table.center[0], table.center[1], table.height - half_h),
        (0.72, 0.6, 0.45, 1.0),
    )

    bk = spec.worldbody.add_body(name="basket", pos=(basket.center[0], basket.center[1], 0.0))
    ix, iy = basket.inner_size[0] / 2, basket.inner_size[1] / 2
    blue = (0.15, 0.3, 0.8, 1.0)
    add_open_box(
        bk,
        "basket",
        basket.inner_size,
        basket.floor_z,
        basket.wall_height,
        basket.wall_thickness,
        blue,
    )
    for f in fixtures:
        add_fixture(world, f, table.height, floor_z)
    stand_h = (basket.floor_z - 0.01 - floor_z) / 2
    add_box(
        bk,
        "basket_stand",
        (ix, iy, stand_h),
        (0, 0, floor_z + stand_h),
        (0.4, 0.4, 0.4, 1.0),
        contact=False,
    )

    cams = []
    for cam in ([camera] if camera is not None else []) + ([OVERHEAD] if overhead else []):
        parent = spec.worldbody if cam.body == "world" else spec.body(cam.body)
        if parent is None:
            raise InvalidInputError(f"camera {cam.name!r}: no body {cam.body!r}")
        parent.add_camera(
            name=cam.name, pos=cam.pos, quat=cam.quat, fovy=cam.fovy, resolution=cam.resolution
        )
        cams.append(cam.name)

    world.add_camera(
        name=VIEW_CAMERA,
        pos=_VIEW_EYE,
        quat=_look_at_quat(_VIEW_EYE, _VIEW_TARGET),
        fovy=45.0,
        resolution=(640, 480),
    )

    poses = {}
    for i, obj in enumerate(objects):
        T = obj.pose(table.height)
        poses[obj.name] = T
        body = world.add_body(name=obj.name, pos=T[:3, 3], quat=_body_quat(obj, T))
        body.add_freejoint(name=f"{obj.name}_free")
        vol = sum(g.volume for g in obj.geoms)
        rgba = obj.rgba if obj.rgba is not None else PALETTE[i % len(PALETTE)]
        for k, g in enumerate(obj.geoms):
            name = f"{obj.name}_g{k}"
            mass = obj.mass * g.volume / vol
            if g.type == "mesh":
                geom = _add_mesh_geom(spec, body, name, g, rgba, mass)
            else:
                geom = body.add_geom(
                    name=name,
                    type=_GEOM_TYPES[g.type],
                    size=g.mujoco_size(),
                    pos=g.pos,
                    rgba=rgba,
                    mass=mass,
                )
            _panda.apply_contact(geom)

    model = spec.compile()
    data = mujoco.MjData(model)
    scene = Scene(
        model=model,
        data=data,
        spec=spec,
        arm_joints=_panda.ARM_JOINTS,
        arm_actuators=_panda.ARM_ACTUATORS,
        gripper_actuator=_panda.GRIPPER_ACTUATOR,
        finger_joints=_panda.FINGER_JOINTS,
        tcp_site=_panda.TCP_SITE,
        base_body=_panda.BASE_BODY,
        hand_body=_panda.HAND_BODY,
        camera=camera.name if camera is not None else None,
        overhead_camera=OVERHEAD.name if overhead else None,
        objects=objects,
        true_poses=poses,
        table=table,
        basket=basket,
        home=home,
        fixtures=fixtures,
    )
    qpos = data.qpos.copy()
    qpos[scene.arm_qpos_adr] = home
    for j in _panda.FINGER_JOINTS:
        qpos[model.jnt_qposadr[model.joint(j).id]] = _panda.GRIP_MAX / 2
    ctrl = np.zeros(model.nu)
    ctrl[scene.arm_actuator_ids] = home
    ctrl[model.actuator(_panda.GRIPPER_ACTUATOR).id] = _panda.GRIP_MAX
    scene._qpos0, scene._ctrl0 = qpos, ctrl
    scene.reset()
    return scene


#: Every object kind: the primitives and composites of :mod:`gdil.sim.objects` and the
#: household objects of :mod:`gdil.sim.household`.
ALL_KINDS = KINDS + HOUSEHOLD_KINDS


def check_kinds(kinds) -> tuple[str, ...]:
    """``kinds`` as a tuple, each one of :data:`ALL_KINDS` (else InvalidInputError)."""
    kinds = tuple(kinds)
    for k in kinds:
        if k not in ALL_KINDS:
            raise InvalidInputError(f"kinds: unknown kind {k!r}; expected some of {ALL_KINDS}")
    if not kinds:
        raise InvalidInputError("kinds: empty")
    return kinds


def any_object(kind: str, name: str, rng: np.random.Generator, **kw) -> ObjectSpec:
    """A random object of any kind of :data:`ALL_KINDS` (sizes sampled from ``rng``)."""
    if kind in HOUSEHOLD_KINDS:
        return make_household(kind, name, rng, **kw)
    return make_object(kind, name, rng, **kw)


def random_objects(
    n_objects: int,
    seed: int,
    *,
    kinds=None,
    region=PLACEMENT_REGION,
    min_gap: float = 0.03,
    max_tries: int = 2000,
) -> list[ObjectSpec]:
    """Sample ``n_objects`` (1-6) graspable objects placed without overlap.

    Footprints stay inside ``region`` ((x range), (y range)) and are at least
    ``min_gap`` apart (exact convex-polygon distance; circles are circumscribed
    polygons). Same seed, same objects.
    """
    if not 1 <= int(n_objects) <= 6:
        raise InvalidInputError(f"n_objects must be in 1..6, got {n_objects}")
    kinds = check_kinds(KINDS if kinds is None else kinds)
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = region
    placed: list[ObjectSpec] = []
    tries = 0
    while len(placed) < n_objects:
        i = len(placed)
        kind = kinds[int(rng.integers(len(kinds)))]
        obj = any_object(kind, f"obj{i}_{kind}", rng, rgba=PALETTE[i % len(PALETTE)])
        for _ in range(60):
            tries += 1
            cand = obj.at(
                float(rng.uniform(x0, x1)),
                float(rng.uniform(y0, y1)),
                float(rng.uniform(-math.pi, math.pi)),
            )
            pts = np.vstack(cand.footprint())
            if pts[:, 0].min() < x0 or pts[:, 0].max() > x1:
                continue
            if pts[:, 1].min() < y0 or pts[:, 1].max() > y1:
                continue
            if all(footprint_distance(cand, o) >= min_gap for o in placed):
                placed.append(cand)
                break
        if tries > max_tries:  # crowded: start again with a fresh draw
            placed, tries = [], 0
    return placed


def random_scene(n_objects: int, seed: int, *, kinds=None, **kwargs) -> Scene:
    """A scene of ``n_objects`` random objects (see :func:`random_objects`).

    Keyword arguments other than ``kinds`` go to :func:`build_scene`. The same
    seed gives the same scene.
    """
    return build_scene(random_objects(n_objects, seed, kinds=kinds), **kwargs)
