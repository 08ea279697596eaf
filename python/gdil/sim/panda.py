"""The Franka Panda of ``example-robot-data`` as a MuJoCo :class:`mujoco.MjSpec`.

The URDF cannot be loaded as is (``package://`` URIs and ``.dae`` visual meshes),
so its mesh paths are rewritten to the STL basenames of the collision folder and
a ``<mujoco><compiler/></mujoco>`` block is injected before
:meth:`mujoco.MjSpec.from_string`. The visual geoms are dropped at parse time; the
STL collision geoms (unnamed in the URDF: they get names ``<link>_collision<i>``
here) are also rendered, so the depth camera sees what the physics collides with.

Settings are those measured in ``shared/notes/mujoco-panda-grasping.md`` (FINAL):
position servos with kv = 0.03 kp, joint armature 0.1 and damping 1, gravity
compensation on every robot body, a stiffened mimic equality between the fingers,
a 20 N position actuator on the first finger joint whose length is the finger gap in
metres (gear 2: the mimic equality moves the second finger), finger armature 0.1, and
stiff elliptic-cone finger contacts. (A ``q1 + q2`` tendon drove the gripper before:
from mujoco 4.2 on, its damping no longer enters implicitfast's implicit part, and the
force-limited servo chattered, stopping the fingers at 0.065 m open.)
"""

from __future__ import annotations

import re

import mujoco

from ..robot.assets import panda_mesh_dir, panda_urdf_path
from ..robot.franka import PANDA_Q_HOME

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
ARM_ACTUATORS = tuple(f"panda_act{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
GRIPPER_ACTUATOR = "panda_gripper"
TCP_SITE = "panda_hand_tcp"
HAND_BODY = "panda_hand"
BASE_BODY = "panda_link0"
FINGER_BODIES = ("panda_leftfinger", "panda_rightfinger")

#: Position gains per arm joint (N m / rad), from the notes.
ARM_KP = (4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0)
#: kv = KV_RATIO * kp (no overshoot, 60-85 ms settle; see the notes).
KV_RATIO = 0.03
ARM_FORCE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
ARM_ARMATURE = 0.1
ARM_DAMPING = 1.0
GRIP_KP = 1000.0
GRIP_KV = 100.0
GRIP_FORCE = 20.0
#: Maximum finger gap (m): two fingers of 0.04 m travel.
GRIP_MAX = 0.08
FINGER_ARMATURE = 0.1

#: The initial arm configuration: the Panda "ready" pose of the robot model.
HOME = PANDA_Q_HOME

#: FINAL contact parameters for finger and object geoms (notes, section 2).
CONTACT = {
    "condim": 3,
    "friction": (1.0, 0.005, 0.0001),
    "solref": (0.004, 1.0),
    "solimp": (0.95, 0.99, 0.001, 0.5, 2.0),
    "margin": 0.0,
}


def apply_contact(geom: mujoco.MjsGeom) -> None:
    """Give ``geom`` the FINAL grasping contact parameters."""
    geom.condim = CONTACT["condim"]
    geom.friction = CONTACT["friction"]
    geom.solref = CONTACT["solref"]
    geom.solimp = CONTACT["solimp"]
    geom.margin = CONTACT["margin"]


def panda_urdf_text() -> str:
    """The Panda URDF with its mesh paths rewritten and a MuJoCo compiler block."""
    text = panda_urdf_path().read_text()
    text = re.sub(r"package://[^\"']*/([A-Za-z0-9_]+)\.(?:dae|stl)", r"\1.stl", text)
    meshdir = panda_mesh_dir() / "collision"
    block = (
        f'<mujoco><compiler meshdir="{meshdir}" discardvisual="true" '
        'fusestatic="false" balanceinertia="true"/></mujoco>'
    )
    text, n = re.subn(r"(<robot[^>]*>)", r"\1" + block, text, count=1)
    if n != 1:
        raise ValueError("the Panda URDF has no <robot> element")
    return text


def panda_spec() -> mujoco.MjSpec:
    """Return the Panda as an :class:`mujoco.MjSpec` with actuators and FINAL settings.

    The robot base ``panda_link0`` is at the world origin. Collision geoms are
    named ``<body>_col<i>``; the finger geoms carry the FINAL contact settings.
    """
    spec = mujoco.MjSpec.from_string(panda_urdf_text())
    # Parsing with discardvisual dropped the .dae visuals; keep it off afterwards so
    # geoms added later with contype = conaffinity = 0 survive compilation.
    spec.compiler.discardvisual = False
    opt = spec.option
    opt.timestep = 0.002
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = 10.0
    opt.noslip_iterations = 0

    for b in spec.bodies:  # body by body: MjsGeom.parent is missing before mujoco 3.3
        body = b.name
        for i, geom in enumerate(b.geoms):
            if not geom.name:
                geom.name = f"{body}_col{i}"
            geom.rgba = (0.92, 0.92, 0.95, 1.0) if body not in FINGER_BODIES else (0.3, 0.3, 0.3, 1)
            if body in FINGER_BODIES:
                apply_contact(geom)

    for body in spec.bodies:
        if body.name.startswith("panda_"):
            body.gravcomp = 1.0

    for jname in ARM_JOINTS:
        joint = spec.joint(jname)
        joint.armature = ARM_ARMATURE
        # mujoco 4 takes [damping, 0, 0] (polynomial coefficients), 3.x a scalar
        scalar = isinstance(joint.damping, float)
        joint.damping = ARM_DAMPING if scalar else [ARM_DAMPING, 0.0, 0.0]
    for jname in FINGER_JOINTS:
        joint = spec.joint(jname)
        joint.armature = FINGER_ARMATURE

    for eq in spec.equalities:  # the URDF <mimic>
        eq.solref = (0.005, 1.0)
        eq.solimp = (0.95, 0.99, 0.001, 0.5, 2.0)

    for name, jname, kp, frc in zip(ARM_ACTUATORS, ARM_JOINTS, ARM_KP, ARM_FORCE, strict=True):
        joint = spec.joint(jname)
        act = spec.add_actuator(name=name, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=KV_RATIO * kp)
        act.ctrlrange = joint.range
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = (-frc, frc)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE

    grip = spec.add_actuator(
        name=GRIPPER_ACTUATOR, target=FINGER_JOINTS[0], trntype=mujoco.mjtTrn.mjTRN_JOINT
    )
    grip.gear = [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # actuator length = 2 q1 = the finger gap
    grip.set_to_position(kp=GRIP_KP, kv=GRIP_KV)
    grip.ctrlrange = (0.0, GRIP_MAX)
    grip.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    grip.forcerange = (-GRIP_FORCE, GRIP_FORCE)
    grip.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE

    spec.body("panda_hand_tcp").add_site(name=TCP_SITE, size=(0.004, 0.004, 0.004), group=4)
    return spec
