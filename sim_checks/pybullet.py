"""PyBullet side of the checks (DIRECT mode): load the URDF with its C-level output captured, pose links
by joint values, drive joints with POSITION_CONTROL, physics sanity runs, self-penetration at rest.

PyBullet prints loader warnings from C++ straight to file descriptors 1/2, so ``sim_checks.stdio.capture_fds``
redirects those descriptors to a temporary file for the duration of a call (and of the import, which prints
a build banner). URDF joint values are displacements from the URDF's zero configuration (q = 0 closed).
The asset is loaded as its users load it, with ``twin.sim.load_pybullet``: default velocity motors
replaced by the URDF joint friction (a zero-target velocity motor whose force is the friction), PyBullet's
default link damping off.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from sim_checks.compare import Run, pose
from sim_checks.stdio import capture_fds

with capture_fds():  # the import prints a build banner from C
    import pybullet as p

    from twin.sim import free_joints as free_body_joints
    from twin.sim import load_pybullet

GRAVITY = 9.81
"""Gravity magnitude, scene units / s^2 (scene units are metres for metric captures)."""
UNRATED_FORCE = 1e4
"""Servo force for a joint whose URDF gives no effort limit (N or N·m)."""
log = logging.getLogger(__name__)


@dataclass
class Session:
    """One DIRECT client with the URDF loaded."""

    client: int
    """PyBullet physics client id."""
    body: int
    """Body unique id of the asset (-1 when loading failed)."""
    joints: dict
    """Joint name -> (index, type 'revolute'|'prismatic', lower, upper, friction, child link name)."""
    messages: tuple[str, ...]
    """Loader errors and whatever PyBullet printed while loading."""

    def close(self) -> None:
        with capture_fds():
            p.disconnect(physicsClientId=self.client)


def connect_and_load(urdf: str, timestep: float = 1.0 / 240.0) -> Session:
    """Fresh DIRECT client, gravity on, URDF loaded by ``twin.sim.load_pybullet`` (fixed base, the file's
    inertia, joints free but for their friction)."""
    msgs = []
    body = -1
    with capture_fds() as out:
        cid = p.connect(p.DIRECT)
        p.setGravity(0, 0, -GRAVITY, physicsClientId=cid)
        p.setTimeStep(timestep, physicsClientId=cid)
        try:
            body = load_pybullet(urdf, cid)
        except Exception as e:  # pybullet.error
            msgs.append(f"PyBullet failed to load {urdf}: {e}")
    text = "\n".join(ln for ln in out.text.splitlines() if ln.strip() and not ln.startswith("pybullet build time"))
    if text:
        msgs.append(f"PyBullet output while loading {urdf}: {text}")
    table = {}
    if body >= 0:
        for i in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, i, physicsClientId=cid)
            kind = {p.JOINT_REVOLUTE: "revolute", p.JOINT_PRISMATIC: "prismatic"}.get(info[2])
            if kind:
                table[info[1].decode()] = (i, kind, float(info[8]), float(info[9]), float(info[7]), info[12].decode())
    return Session(cid, body, table, tuple(msgs))


def timestep(s: Session) -> float:
    """The session's fixed step (s)."""
    return float(p.getPhysicsEngineParameters(physicsClientId=s.client)["fixedTimeStep"])


def free_joints(s: Session) -> None:
    """Hand every joint back to the URDF's joint friction (after servo runs)."""
    free_body_joints(s.body, s.client)


def set_q(s: Session, q: dict[str, float]) -> None:
    """Reset the named joints to ``q`` (others to 0), zero velocity."""
    for name, (i, *_rest) in s.joints.items():
        p.resetJointState(s.body, i, q.get(name, 0.0), 0.0, physicsClientId=s.client)


def link_poses(s: Session) -> dict[str, np.ndarray]:
    """Link name -> [4, 4] world pose of the URDF link frame (not the inertial frame)."""
    out = {}
    for i in range(p.getNumJoints(s.body, physicsClientId=s.client)):
        name = p.getJointInfo(s.body, i, physicsClientId=s.client)[12].decode()
        st = p.getLinkState(s.body, i, computeForwardKinematics=True, physicsClientId=s.client)
        x, y, z, w = st[5]
        out[name] = pose(st[4], (w, x, y, z))
    return out


def posed(s: Session, q: dict[str, float]) -> dict[str, np.ndarray]:
    set_q(s, q)
    return link_poses(s)


def motor_forces(s: Session, scale: float = 1.0) -> dict[str, float]:
    """POSITION_CONTROL force per joint: ``scale`` × the URDF effort limit (a joint without an effort
    limit gets UNRATED_FORCE, logged)."""
    out = {}
    for name, (i, *_r) in s.joints.items():
        effort = float(p.getJointInfo(s.body, i, physicsClientId=s.client)[10])
        if effort <= 0:
            log.warning("joint %s has no URDF effort limit; servo force %g used", name, UNRATED_FORCE)
            effort = UNRATED_FORCE
        out[name] = scale * effort
    return out


def track(s: Session, targets: dict[str, float], forces: dict[str, float]) -> None:
    """POSITION_CONTROL towards ``targets`` with the given forces, capped at the URDF velocity limits."""
    for name, (i, *_r) in s.joints.items():
        vmax = float(p.getJointInfo(s.body, i, physicsClientId=s.client)[11])
        kw = {"maxVelocity": vmax} if vmax > 0 else {}
        p.setJointMotorControl2(s.body, i, p.POSITION_CONTROL, targetPosition=targets.get(name, 0.0),
                                force=forces[name], physicsClientId=s.client, **kw)


def drive(s: Session, q_from: dict[str, float], q_to: dict[str, float], *, ramp_s: float, settle_s: float,
          force_scale: float = 1.0) -> dict[str, np.ndarray]:
    """Reset to ``q_from``, ramp POSITION_CONTROL targets to ``q_to`` over ``ramp_s``, hold ``settle_s``
    (gravity on); final link poses."""
    dt = timestep(s)
    set_q(s, q_from)
    forces = motor_forces(s, force_scale)
    n_ramp, n_total = int(ramp_s / dt), int((ramp_s + settle_s) / dt)
    for k in range(n_total):
        a = min(1.0, (k + 1) / max(n_ramp, 1))
        track(s, {n: q_from.get(n, 0.0) + a * (q_to.get(n, 0.0) - q_from.get(n, 0.0)) for n in s.joints}, forces)
        p.stepSimulation(physicsClientId=s.client)
    return link_poses(s)


def simulate(s: Session, q_start: dict[str, float], seconds: float, targets=None, force_scale: float = 1.0) -> Run:
    """``seconds`` from ``q_start``: joints free (URDF friction only) or tracking ``targets(t) -> dict``."""
    dt = timestep(s)
    set_q(s, q_start)
    free_joints(s)
    forces = motor_forces(s, force_scale)
    names = list(s.joints)
    idx = [s.joints[n][0] for n in names]
    lo, hi, vmax, finite = np.full(len(names), np.inf), np.full(len(names), -np.inf), np.zeros(len(names)), True
    with capture_fds() as out:
        for k in range(int(seconds / dt)):
            if targets is not None:
                track(s, targets(k * dt), forces)
            p.stepSimulation(physicsClientId=s.client)
            st = p.getJointStates(s.body, idx, physicsClientId=s.client)
            q, v = np.array([x[0] for x in st]), np.array([x[1] for x in st])
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                finite = False
                break
            lo, hi, vmax = np.minimum(lo, q), np.maximum(hi, q), np.maximum(vmax, np.abs(v))
    warn = (f"PyBullet output during simulation: {out.text.strip()}",) if out.text.strip() else ()
    return Run(finite, dict(zip(names, vmax.tolist())), dict(zip(names, lo.tolist())), dict(zip(names, hi.tolist())), warn)


def penetration(s: Session, q: dict[str, float], skip: set | None = None, base_name: str = "base") -> tuple[float, str]:
    """Deepest penetration between two different links of the asset at ``q`` (scene units, 'a/b'), except
    link-name pairs in ``skip`` (frozensets); the base link is called ``base_name``."""
    set_q(s, q)
    n = p.getNumJoints(s.body, physicsClientId=s.client)
    names = {-1: base_name} | {i: p.getJointInfo(s.body, i, physicsClientId=s.client)[12].decode() for i in range(n)}
    deepest, where = 0.0, ""
    for a in names:
        for b in names:
            if b <= a or frozenset((names[a], names[b])) in (skip or set()):
                continue
            for c in p.getClosestPoints(s.body, s.body, 0.0, a, b, physicsClientId=s.client):
                if -c[8] > deepest:
                    deepest, where = float(-c[8]), f"{names[a]}/{names[b]}"
    return deepest, where
