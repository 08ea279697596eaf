"""A third-party-style MuJoCo scene for the bring-your-own-scene tests (issue 14).

It differs from :mod:`gdil.scene` in every way a user's own scene may:

* the robot base stands on a pedestal: base body ``robot0_link0`` at world
  (-0.56, 0.1, 0.912), the table top at world z = 0.8, i.e. 0.112 m *below* the base;
* the Panda is prefixed ``robot0_`` (joints ``robot0_joint1…7``, bodies
  ``robot0_link0…``, hand ``robot0_hand``);
* the wrist camera has no ``resolution`` (MuJoCo's default 1 x 1) and the model's
  offscreen buffer is MuJoCo's default 640 x 480;
* marker sites with negative alpha: a 10 m grip-site cylinder along the approach
  axis and a sphere at the TCP (MuJoCo still draws them);
* near-square boxes (sides 40-44 mm) at arbitrary yaw;
* two boxes 5 mm apart;
* a thin-walled, open-top carton as a mesh (2 mm walls, 2 mm floor).

Everything is built here from gdil's own Panda :class:`mujoco.MjSpec` (renamed)
and primitives; nothing is downloaded.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import mujoco
import numpy as np

#: world z of the table top; the base is 0.112 m above it.
TABLE_TOP = 0.8
BASE_POS = (-0.56, 0.1, 0.912)
TABLE_BELOW_BASE = BASE_POS[2] - TABLE_TOP
CAMERA = "robot0_eye_in_hand"
#: a fixed front camera that sees the arm (no resolution either)
AGENTVIEW = "agentview"
PREFIX = "robot0_"
ARM_JOINTS = tuple(f"{PREFIX}joint{i}" for i in range(1, 8))


@dataclass
class ForeignObject:
    """Ground truth of one object, in the robot base frame.

    Attributes:
        name: body name. kind: ``"box"`` or ``"carton"``.
        center: (x, y) of the footprint centre (base frame).
        size: (sx, sy, sz) full extents (m). yaw: rotation about z (rad).
    """

    name: str
    kind: str
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float


@dataclass
class ForeignScene:
    model: mujoco.MjModel
    data: mujoco.MjData
    camera: str
    objects: list[ForeignObject]
    q: np.ndarray
    T_world_base: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def table_z_base(self) -> float:
        """Table-top height in the base frame (-0.112 m)."""
        return -TABLE_BELOW_BASE


def _renamed_panda_xml() -> str:
    """gdil's Panda as MJCF text with every ``panda_`` name prefixed ``robot0_``."""
    from gdil.sim.panda import panda_spec

    spec = panda_spec()
    spec.compile()
    xml = spec.to_xml()
    return re.sub(r'"panda_', '"' + PREFIX, xml)


def _carton_mesh(sx: float, sy: float, sz: float, wall: float) -> tuple[list, list]:
    """Vertices and faces of an open-top box: a floor and four walls, each a cuboid."""
    hx, hy = sx / 2, sy / 2
    parts = [
        ((0.0, 0.0, wall / 2), (hx, hy, wall / 2)),  # floor
        ((hx - wall / 2, 0.0, sz / 2), (wall / 2, hy, sz / 2)),
        ((-hx + wall / 2, 0.0, sz / 2), (wall / 2, hy, sz / 2)),
        ((0.0, hy - wall / 2, sz / 2), (hx, wall / 2, sz / 2)),
        ((0.0, -hy + wall / 2, sz / 2), (hx, wall / 2, sz / 2)),
    ]
    verts, faces = [], []
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for c, h in parts:
        base = len(verts) // 3
        for dx in (-1, 1):
            for dy in (-1, 1):
                for dz in (-1, 1):
                    verts += [c[0] + dx * h[0], c[1] + dy * h[1], c[2] + dz * h[2]]
        for a, b, cc, d in quads:
            faces += [base + a, base + b, base + cc, base + a, base + cc, base + d]
    return verts, faces


def default_objects() -> list[ForeignObject]:
    """Near-square boxes, a pair 5 mm apart and a thin-walled carton (base frame)."""
    objs = [
        ForeignObject("cube_a", "box", (0.46, -0.10), (0.040, 0.040, 0.040), 0.35),
        ForeignObject("cube_b", "box", (0.60, -0.08), (0.042, 0.040, 0.045), -0.6),
        ForeignObject("cube_c", "box", (0.62, 0.09), (0.044, 0.040, 0.040), 1.1),
        ForeignObject("carton", "carton", (0.46, 0.12), (0.041, 0.060, 0.070), 0.2),
    ]
    # a pair 5 mm apart along x (same yaw), beside the others
    a, gap = 0.042, 0.005
    x0, y0 = 0.53, 0.02
    objs.append(ForeignObject("pair_l", "box", (x0 - (a + gap) / 2, y0), (a, 0.044, 0.04), 0.0))
    objs.append(ForeignObject("pair_r", "box", (x0 + (a + gap) / 2, y0), (a, 0.041, 0.04), 0.0))
    return objs


def build_foreign_scene(
    objects: list[ForeignObject] | None = None,
    *,
    look_at: tuple[float, float] = (0.54, 0.01),
    look_height: float = 0.55,
) -> ForeignScene:
    """Compile the foreign world and put the arm where its wrist camera looks down.

    Args:
        objects: objects in the base frame (default :func:`default_objects`).
        look_at: (x, y) in the base frame the wrist camera looks straight down at.
        look_height: camera height above the table (m).
    """
    objects = default_objects() if objects is None else objects
    root = mujoco.MjSpec.from_string(_renamed_panda_xml())
    root.visual.global_.offwidth, root.visual.global_.offheight = 640, 480  # MuJoCo's default
    world = root.worldbody
    world.add_light(name="light", pos=(0, 0, 3), dir=(0, 0, -1))
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(3, 3, 0.1))
    world.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=(0.4, 0.4, 0.025),
        pos=(0.0, 0.1, TABLE_TOP - 0.025),
        rgba=(0.7, 0.6, 0.5, 1),
    )
    # the robot on a pedestal
    root.body(PREFIX + "link0").pos = BASE_POS
    world.add_geom(
        name=PREFIX + "pedestal",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=(0.1, BASE_POS[2] / 2 - 0.001, 0.0),
        pos=(BASE_POS[0], BASE_POS[1], BASE_POS[2] / 2 - 0.001),
    )
    hand = root.body(PREFIX + "hand")
    # the eye-in-hand camera: no resolution (MuJoCo gives 1 x 1)
    hand.add_camera(name=CAMERA, pos=(0.06, 0.0, 0.03), quat=(0.0, 1.0, 0.0, 0.0), fovy=65.0)
    eye = np.array([0.55 + BASE_POS[0], -0.75 + BASE_POS[1], TABLE_TOP + 0.75])
    world.add_camera(
        name=AGENTVIEW,
        pos=eye,
        quat=_look_at_quat(eye, np.array([0.5 + BASE_POS[0], BASE_POS[1], TABLE_TOP + 0.1])),
        fovy=50.0,
    )
    tcp = root.body(PREFIX + "hand_tcp")
    # suite-style marker sites, hidden by negative alpha (MuJoCo still draws them)
    tcp.add_site(
        name=PREFIX + "grip_site_cylinder",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=(0.005, 10.0, 0),
        rgba=(0, 1, 0, -0.3),
    )
    tcp.add_site(name=PREFIX + "grip_site", size=(0.01, 0, 0), rgba=(1, 0, 0, -1))

    for i, o in enumerate(objects):
        x, y = _base_to_world_xy(o.center)
        body = world.add_body(
            name=o.name,
            pos=(x, y, TABLE_TOP + o.size[2] / 2 + 1e-4),
            quat=(math.cos(o.yaw / 2), 0, 0, math.sin(o.yaw / 2)),
        )
        body.add_freejoint()
        rgba = (0.2 + 0.1 * i, 0.5, 0.8 - 0.1 * i, 1)
        if o.kind == "box":
            body.add_geom(
                name=o.name + "_g",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=tuple(s / 2 for s in o.size),
                rgba=rgba,
                mass=0.1,
            )
        else:
            v, f = _carton_mesh(*o.size, wall=0.002)
            mesh = root.add_mesh(name=o.name + "_mesh", uservert=v, userface=f)
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            body.add_geom(
                name=o.name + "_g",
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=o.name + "_mesh",
                pos=(0, 0, -o.size[2] / 2),
                rgba=rgba,
                mass=0.05,
            )
    model = root.compile()
    data = mujoco.MjData(model)
    q = _look_configuration(model, data, look_at, look_height)
    return ForeignScene(model, data, CAMERA, list(objects), q, _T_world_base())


def _look_at_quat(eye: np.ndarray, target: np.ndarray) -> list[float]:
    fwd = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(fwd, (0.0, 0.0, 1.0))
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(x, fwd), -fwd])  # MuJoCo camera looks along -z
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return q.tolist()


def _T_world_base() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = BASE_POS
    return T


def _base_to_world_xy(xy: tuple[float, float]) -> tuple[float, float]:
    return xy[0] + BASE_POS[0], xy[1] + BASE_POS[1]


def _look_configuration(model, data, look_at, height) -> np.ndarray:
    """Arm configuration whose wrist camera looks straight down at ``look_at``."""
    from gdil.sim import HOME
    from gdil.sim.ik import SiteIK

    qadr = [model.jnt_qposadr[model.joint(j).id] for j in ARM_JOINTS]
    for j in ("finger_joint1", "finger_joint2"):
        data.qpos[model.jnt_qposadr[model.joint(PREFIX + j).id]] = 0.04
    data.qpos[qadr] = HOME
    mujoco.mj_forward(model, data)
    cid = model.camera(CAMERA).id
    sid = model.site(PREFIX + "hand_tcp").id
    T_w_cam = np.eye(4)
    T_w_cam[:3, :3] = data.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    T_w_cam[:3, 3] = data.cam_xpos[cid]
    T_w_tcp = np.eye(4)
    T_w_tcp[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    T_w_tcp[:3, 3] = data.site_xpos[sid]
    T_cam_tcp = np.linalg.inv(T_w_cam) @ T_w_tcp
    T_des = np.eye(4)
    T_des[:3, :3] = np.diag([1.0, -1.0, -1.0])
    x, y = _base_to_world_xy(look_at)
    T_des[:3, 3] = (x, y, TABLE_TOP + height)
    ik = SiteIK(model, PREFIX + "hand_tcp", ARM_JOINTS, q_rest=HOME)
    res = ik.solve(T_des @ T_cam_tcp, HOME, iterations=500, qpos=data.qpos)
    if not res.success:
        raise RuntimeError(f"foreign scene: no look-out configuration ({res.pos_err:.4f} m)")
    data.qpos[qadr] = res.q
    mujoco.mj_forward(model, data)
    return np.asarray(res.q, float)


def yaw_error_mod90(a: float, b: float) -> float:
    """|a - b| modulo 90° (a square's yaw is defined mod 90°), radians in [0, π/4]."""
    d = (a - b) % (math.pi / 2)
    return min(d, math.pi / 2 - d)


# ------------------------------------------------------- the loop behind the seam
#: Where placed objects go (base frame): beside the table, out of the camera's view.
PLACE_AT = (0.30, -0.32)


class ForeignEnvironment:
    """The foreign scene as a :class:`gdil.plan.Environment`, kinematically.

    What the loop senses is real (the wrist camera's depth, segmented by
    :func:`gdil.sim.camera.observe`); its motions are not simulated: the arm is
    set to each configuration it is sent to, and the object nearest the TCP
    when the jaws close is taken off the table when they open (the judge then
    finds it placed). The clock advances by the planned durations. It measures
    the loop's planning on a scene gdil did not build (issue 23), not physics.
    """

    def __init__(self, scene: ForeignScene, robot) -> None:
        self.scene, self.robot = scene, robot
        m = scene.model
        self._qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in ARM_JOINTS])
        self._clock = 0.0
        self._renderer = None
        self.held: str | None = None
        self.placed: list[str] = []

    @property
    def time(self) -> float:
        return self._clock

    @property
    def table_height(self) -> float:
        return self.scene.table_z_base

    def arm_q(self) -> np.ndarray:
        return self.scene.data.qpos[self._qadr].copy()

    def tcp_pose(self) -> np.ndarray:
        return np.asarray(self.robot.fk(self.arm_q()))

    def look_configuration(self) -> np.ndarray:
        return self.scene.q.copy()

    def observe(self):
        from gdil.sim import camera as cam

        m, d = self.scene.model, self.scene.data
        if self._renderer is None:
            self._renderer = cam.make_renderer(m, cam.intrinsics(m, self.scene.camera))
        return cam.observe(m, d, self.scene.camera, renderer=self._renderer)

    def _set_arm(self, q) -> None:
        self.scene.data.qpos[self._qadr] = q
        mujoco.mj_forward(self.scene.model, self.scene.data)

    def move_to(self, q, duration: float) -> None:
        self._set_arm(q)
        self._clock += float(duration)

    def _nearest_object(self) -> str | None:
        p = self.tcp_pose()[:3, 3]
        best, dist = None, 0.04
        for o in self.scene.objects:
            if o.name in self.placed:
                continue
            r = math.hypot(p[0] - o.center[0], p[1] - o.center[1])
            if r < dist:
                best, dist = o.name, r
        return best

    def _take_away(self, name: str) -> None:
        m, d = self.scene.model, self.scene.data
        adr = m.jnt_qposadr[m.body_jntadr[m.body(name).id]]
        d.qpos[adr : adr + 3] = (0.0, -3.0 - len(self.placed), 0.05)  # far off the table
        self.placed.append(name)
        mujoco.mj_forward(m, d)

    def execute(self, trajectory, guard=None):
        from gdil.plan import ExecutionLog

        traj = trajectory
        t = self._clock + traj.times - traj.times[0]
        for ev in sorted(traj.gripper_events, key=lambda e: e.index):
            self._set_arm(traj.q[ev.index])
            if ev.action == "close":
                self.held = self._nearest_object()
            elif self.held is not None:
                self._take_away(self.held)
                self.held = None
        self._set_arm(traj.q[-1])
        self._clock = float(t[-1])
        tcp = np.asarray(self.robot.fk(traj.q))[:, :3, 3]
        return ExecutionLog(t, traj.q.copy(), traj.qd.copy(), tcp, t.copy())

    def open_gripper(self, width: float | None = None) -> None:
        pass

    def close_gripper(self, width: float | None = None) -> None:
        pass

    def wait(self, duration: float) -> None:
        self._clock += float(duration)

    def place_point(self, k: int) -> np.ndarray:
        return np.array([PLACE_AT[0], PLACE_AT[1] + 0.06 * (k % 3), self.table_height])

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class ForeignJudge:
    """The books of a :class:`ForeignEnvironment`: a detection is the object whose
    true footprint centre is nearest its centroid (within 35 mm); an object the
    environment took away is placed, every other one is still on the table."""

    def __init__(self, env: ForeignEnvironment) -> None:
        self.env = env

    def objects(self) -> dict[str, str]:
        return {o.name: o.kind for o in self.env.scene.objects}

    def attribute(self, points, candidates) -> list[str | None]:
        centers = {o.name: o.center for o in self.env.scene.objects if o.name in candidates}
        out: list[str | None] = []
        for p in points:
            c = np.nanmean(np.asarray(p)[:, :2], axis=0) if len(p) else None
            best, dist = None, 0.035
            for name, xy in centers.items():
                r = math.hypot(c[0] - xy[0], c[1] - xy[1]) if c is not None else math.inf
                if r < dist:
                    best, dist = name, r
            out.append(best)
        return out

    def locate(self, name: str) -> str:
        return "basket" if name in self.env.placed else "table"
