"""A parallel gripper built from primitives, added to an asset's MuJoCo scene through ``mujoco.MjSpec``.

Why a gripper of our own: the environment must ship a manipulator with nothing downloaded. It is the
smallest one that can grasp a handle: a palm box and two finger boxes on slide joints, coupled by an
equality so they close symmetrically, driven by one position actuator (the finger opening). The hand is a
free body welded (a soft equality) to a mocap body: the environment moves the mocap body and the weld pulls
the hand after it, so contacts stay compliant and the pulling force is bounded by how far the mocap body
leads the hand.

Gripper frame (the tool centre point, TCP, lies between the fingertips): x = the direction the fingers close
along, y = across the fingers, z = the approach direction (fingers point along +z). It matches an asset's
handle site frame, so a hand with the site's orientation grasps the handle across its width.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

PREFIX = "gt_"
"""Prefix of every element the gripper adds, so its names never clash with an asset's."""
HAND, MOCAP, FINGER_L, FINGER_R = PREFIX + "hand", PREFIX + "mocap", PREFIX + "finger_l", PREFIX + "finger_r"
JOINT_L, JOINT_R, ACTUATOR, TCP = PREFIX + "finger_l_joint", PREFIX + "finger_r_joint", PREFIX + "grip", PREFIX + "tcp"
GRASP = PREFIX + "grasp"


@dataclass(frozen=True)
class GripperSettings:
    """Size, mass and strength of the primitive gripper (SI units)."""

    max_opening: float = 0.045
    """Largest travel of each finger from the centre line (m); the gap is twice this minus the pad thickness."""
    finger_half: tuple[float, float, float] = (0.005, 0.012, 0.022)
    """Half-sizes of a finger box (m): thickness along x, width along y, length along z."""
    tip_beyond_tcp: float = 0.004
    """How far the fingertips reach past the TCP along z (m)."""
    palm_half: tuple[float, float, float] = (0.06, 0.02, 0.008)
    """Half-sizes of the palm box (m)."""
    hand_mass: float = 0.6
    """Mass of the palm (kg); each finger weighs a sixth of it."""
    grip_kp: float = 1500.0
    """Position gain of the finger actuator (N/m)."""
    grip_force: float = 40.0
    """Largest squeezing force of the finger actuator (N)."""
    finger_friction: float = 1.5
    """Sliding friction of the finger pads (MuJoCo geom friction[0])."""
    impratio: float = 10.0
    """MuJoCo's frictional-to-normal impedance ratio for the composed scene: a high value keeps a friction
    grasp from creeping (with an elliptic cone)."""
    weld_solref: tuple[float, float] = (0.01, 1.0)
    """solref of the mocap weld (time constant s, damping ratio): its stiffness."""


def _box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    """Diagonal inertia of a solid box of ``half`` sizes (kg m^2)."""  # [3]
    a, b, c = (2.0 * np.asarray(half)) ** 2
    return mass / 12.0 * np.array([b + c, a + c, a + b])


def _finger(hand, name: str, joint: str, side: float, s: GripperSettings) -> None:
    """Add one finger body on a slide joint along ``side`` * x (opening is positive)."""
    half = np.array(s.finger_half)  # [3]
    finger = hand.add_body(name=name, pos=[0.0, 0.0, 0.0])
    finger.explicitinertial = True
    finger.mass = s.hand_mass / 6.0
    finger.inertia = _box_inertia(finger.mass, half)
    finger.ipos = [0.0, 0.0, s.tip_beyond_tcp - half[2]]
    finger.add_joint(name=joint, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[side, 0.0, 0.0],
                     range=[0.0, s.max_opening], damping=2.0, armature=0.01, limited=mujoco.mjtLimited.mjLIMITED_TRUE)
    finger.add_geom(name=name + "_pad", type=mujoco.mjtGeom.mjGEOM_BOX, size=half,
                    pos=[side * half[0], 0.0, s.tip_beyond_tcp - half[2]], rgba=[0.2, 0.2, 0.25, 1.0],
                    friction=[s.finger_friction, 0.01, 0.001], condim=4, solimp=[0.95, 0.99, 0.001, 0.5, 2.0],
                    solref=[0.005, 1.0], mass=0.0, density=0.0)


def add_gripper(spec: mujoco.MjSpec, pos: np.ndarray, quat: np.ndarray, s: GripperSettings = GripperSettings()) -> None:
    """Add the mocap body, the hand (free joint, welded to the mocap body), the fingers and the grip actuator
    to ``spec``'s world at TCP pose ``pos`` [3], ``quat`` [4] (w x y z). Every body gets an explicit inertial,
    so the composed model needs no ``inertiafromgeom``."""
    world = spec.worldbody
    mocap = world.add_body(name=MOCAP, pos=pos, quat=quat, mocap=True)
    mocap.explicitinertial, mocap.mass, mocap.inertia = True, 1e-3, [1e-7, 1e-7, 1e-7]  # kinematic: never moved by forces
    mocap.add_site(name=MOCAP + "_site", size=[0.005, 0.005, 0.005], rgba=[0.0, 1.0, 0.0, 0.0], group=5)
    hand = world.add_body(name=HAND, pos=pos, quat=quat, gravcomp=1.0)
    hand.explicitinertial = True
    palm_half = np.array(s.palm_half)  # [3]
    palm_z = s.tip_beyond_tcp - 2.0 * s.finger_half[2] - palm_half[2]
    hand.mass, hand.ipos = s.hand_mass, [0.0, 0.0, palm_z]
    hand.inertia = _box_inertia(s.hand_mass, palm_half)
    hand.add_freejoint(name=PREFIX + "hand_free")
    hand.add_geom(name=PREFIX + "palm", type=mujoco.mjtGeom.mjGEOM_BOX, size=palm_half, pos=[0.0, 0.0, palm_z],
                  rgba=[0.3, 0.3, 0.35, 1.0], density=0.0, mass=0.0)
    hand.add_geom(name=PREFIX + "wrist", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.015, 0.04, 0.0],
                  pos=[0.0, 0.0, palm_z - palm_half[2] - 0.04], rgba=[0.3, 0.3, 0.35, 1.0], density=0.0,
                  mass=0.0, contype=0, conaffinity=0)
    hand.add_site(name=TCP, size=[0.004, 0.004, 0.004], rgba=[1.0, 0.0, 0.0, 0.5], group=5)
    _finger(hand, FINGER_L, JOINT_L, 1.0, s)
    _finger(hand, FINGER_R, JOINT_R, -1.0, s)
    spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1=MOCAP, name2=HAND, objtype=mujoco.mjtObj.mjOBJ_BODY,
                      solref=list(s.weld_solref), name=PREFIX + "weld",
                      data=[0.0] * 6 + [1.0, 0.0, 0.0, 0.0] + [1.0, 0.0])  # anchor, relative pose = identity, torquescale
    # grasp lock (twin.envs.grasp): body2 is set when the fingers close on a part; inactive until then
    spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1=HAND, name2="world", objtype=mujoco.mjtObj.mjOBJ_BODY,
                      solref=list(s.weld_solref), name=GRASP, active=False,
                      data=[0.0] * 6 + [1.0, 0.0, 0.0, 0.0] + [1.0, 0.0])
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=JOINT_R, name2=JOINT_L, name=PREFIX + "finger_couple",
                      data=[0.0, 1.0, 0.0, 0.0, 0.0] + [0.0] * 7)
    spec.add_exclude(bodyname1=HAND, bodyname2=FINGER_L)
    spec.add_exclude(bodyname1=HAND, bodyname2=FINGER_R)
    spec.add_exclude(bodyname1=FINGER_L, bodyname2=FINGER_R)
    act = spec.add_actuator(name=ACTUATOR, target=JOINT_L, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=s.grip_kp, kv=20.0)
    act.ctrlrange = [0.0, s.max_opening]
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-s.grip_force, s.grip_force]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
