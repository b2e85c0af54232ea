"""Load an exported asset into a simulator the way it is meant to move.

``load_pybullet(urdf, physics_client=None) -> body id``: PyBullet gives every revolute / prismatic joint a
velocity motor with target 0 that locks it (a spinning door stops in a fraction of a second) and ignores the
URDF's joint friction. This loader replaces each motor by the joint friction the URDF states (a zero-target
velocity motor whose force limit is that friction, as PyBullet's documentation advises), keeps the URDF's
joint damping and contact friction, and switches off PyBullet's default link damping (0.04), which MuJoCo
does not have, so a push moves the part the same in both simulators.

Import it as ``from twin.sim import load_pybullet``: ``twin`` itself imports nothing, and this module
imports PyBullet (which prints its build banner on import).
"""
from __future__ import annotations

import pybullet as p

JOINT_KINDS = (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)


def load_pybullet(urdf: str, physics_client: int | None = None, *, base_position=(0.0, 0.0, 0.0),
                  base_orientation=(0.0, 0.0, 0.0, 1.0), fixed_base: bool = True) -> int:
    """Load ``urdf`` into ``physics_client`` (None: PyBullet's default client, which must be connected) with
    a fixed base and the file's inertials; free the joints (see module doc). Returns the body id."""
    cid = {} if physics_client is None else {"physicsClientId": int(physics_client)}
    body = p.loadURDF(urdf, list(base_position), list(base_orientation), useFixedBase=fixed_base,
                      flags=p.URDF_USE_INERTIA_FROM_FILE, **cid)
    for link in range(-1, p.getNumJoints(body, **cid)):
        p.changeDynamics(body, link, linearDamping=0.0, angularDamping=0.0, **cid)
    free_joints(body, physics_client)
    return body


def free_joints(body: int, physics_client: int | None = None) -> None:
    """Replace PyBullet's default velocity motors of ``body`` by the URDF's joint friction (a velocity
    motor with target 0 and that force limit). Call it again after using a joint's motor for control to
    hand the joint back to friction."""
    cid = {} if physics_client is None else {"physicsClientId": int(physics_client)}
    for i in range(p.getNumJoints(body, **cid)):
        info = p.getJointInfo(body, i, **cid)
        if info[2] in JOINT_KINDS:
            p.setJointMotorControl2(body, i, p.VELOCITY_CONTROL, targetVelocity=0.0, force=float(info[7]), **cid)
