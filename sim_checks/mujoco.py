"""MuJoCo side of the checks: load (MJCF or URDF) with every compiler message captured, read the joint
table and keyframes, pose links by qpos, drive joints with position servos, physics sanity runs, and
self-penetration at rest. Pure functions over (model, data); nothing here knows about reports.

Joint values are displacements from the model's reference configuration: qpos = qpos0 + value.
"""
from __future__ import annotations

import copy
import logging
import warnings
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_checks.compare import RefJoint, Run, pose
from sim_checks.stdio import capture_fds

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Loaded:
    """A compiled model or the reason it failed."""

    model: object | None
    """mujoco.MjModel, or None when loading failed."""
    messages: tuple[str, ...]
    """Errors, compiler warnings and any text MuJoCo printed while loading."""


def load(path: str, spec_edit=None) -> Loaded:
    """Compile an MJCF or URDF file. ``spec_edit(spec)`` may modify the MjSpec before compiling (used to
    add servos). Every message is kept; a failure returns model None."""
    msgs: list[str] = []
    model = None
    with warnings.catch_warnings(record=True) as caught, capture_fds() as out:
        warnings.simplefilter("always")
        try:
            spec = mujoco.MjSpec.from_file(path)
            if spec_edit is not None:
                spec_edit(spec)
            model = spec.compile()
        except Exception as e:  # mujoco raises ValueError with the compiler's text
            msgs.append(f"MuJoCo failed to load {path}: {e}")
    msgs += [f"MuJoCo warning: {w.message}" for w in caught]
    if out.text.strip():
        msgs.append(f"MuJoCo output while loading {path}: {out.text.strip()}")
    return Loaded(model, tuple(msgs))


def warning_text(data) -> list[str]:
    """Names and counts of every MuJoCo runtime warning raised so far (menagerie: warnings are failures)."""
    return [f"{mujoco.mjtWarning(i).name}: count={int(n)}" for i, n in enumerate(data.warning.number) if n]


def joints(model) -> list[int]:
    """Ids of the hinge and slide joints (the articulation); free/ball joints are not part of a twin."""
    keep = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
    return [j for j in range(model.njnt) if int(model.jnt_type[j]) in keep]


def joint_table(model, states: tuple[str, ...] = ("start", "end")) -> tuple[list[RefJoint], list[str]]:
    """The compiled model's joints in the world frame at the reference configuration, with the keyframe
    values named after ``states``. Returns (joints, problems)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    keys = {model.key(k).name: model.key_qpos[k] for k in range(model.nkey)}
    problems = [f"MJCF has no keyframe {s!r} (the observed joint values)" for s in states if s not in keys]
    out = []
    for j in joints(model):
        adr, body = model.jnt_qposadr[j], model.jnt_bodyid[j]
        parent = model.body_parentid[body]
        lim = tuple(model.jnt_range[j]) if model.jnt_limited[j] else (-np.inf, np.inf)
        q0 = float(model.qpos0[adr])
        out.append(RefJoint(
            name=model.joint(j).name, type="revolute" if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) else "prismatic",
            parent=model.body(parent).name if parent > 0 else "", child=model.body(body).name,
            axis=data.xaxis[j].copy(), origin=data.xanchor[j].copy(),
            limits=(float(lim[0]) - q0, float(lim[1]) - q0),
            values={s: float(keys[s][adr]) - q0 for s in states if s in keys}))
    return out, problems


def set_q(model, data, q: dict[str, float]) -> None:
    """qpos = qpos0 + value for the named joints (others at qpos0), zero velocity, forward kinematics."""
    data.qpos[:] = model.qpos0
    data.qvel[:] = 0
    for name, v in q.items():
        j = model.joint(name).id
        data.qpos[model.jnt_qposadr[j]] = model.qpos0[model.jnt_qposadr[j]] + v
    mujoco.mj_forward(model, data)


def link_poses(model, data, links) -> dict[str, np.ndarray]:
    """Link name -> [4, 4] world pose of the body frame (links MuJoCo fused into the world are omitted)."""
    out = {}
    for name in links:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b >= 0:
            out[name] = pose(data.xpos[b], data.xquat[b])
    return out


def posed(model, q: dict[str, float], links) -> dict[str, np.ndarray]:
    """Link poses with the joints set directly to ``q``."""
    data = mujoco.MjData(model)
    set_q(model, data, q)
    return link_poses(model, data, links)


def geom_boxes(model, data) -> dict[str, np.ndarray]:
    """Body name -> [2, 3] world AABB of its (non-plane) geoms in the current configuration ('' = world).

    A mesh geom's box is that of its vertices. MuJoCo stores a mesh in its principal inertia frame, and the
    corners of the box in that frame, turned into the world, enclose a larger box wherever the principal
    axes are not the world's: on reconstructed meshes that made the diagonal (the unit of every relative
    threshold) up to twice the object's."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)  # [8, 3]
    boxes: dict[str, list] = {}
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            m = model.geom_dataid[g]
            local = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]  # [V, 3]
        else:
            c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            local = c + signs * h  # [8, 3]
        world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        b = model.geom_bodyid[g]
        boxes.setdefault(model.body(b).name if b > 0 else "", []).append(world)
    return {k: np.stack([np.concatenate(v).min(0), np.concatenate(v).max(0)]) for k, v in boxes.items()}


def add_servos(spec, names: list[str]) -> None:
    """MjSpec edit: one position actuator per named joint (unit gains; ``set_servo_gains`` scales them)."""
    for n in names:
        a = spec.add_actuator()
        a.name = f"gear_check_servo_{n}"
        a.target = n
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=1.0, kv=0.0)
        a.ctrllimited = 0


def set_servo_gains(model, data, omega: float, zeta: float = 1.0) -> np.ndarray:
    """Critically damped servos: kp = M_jj * omega^2, kv = 2 zeta M_jj omega from the joint-space inertia at
    the current configuration; implicit damping (implicitfast) so stiff gains stay stable. Returns kp [nu]."""
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    kp = np.zeros(model.nu)
    for i in range(model.nu):
        dof = model.jnt_dofadr[model.actuator_trnid[i, 0]]
        m = M[dof, dof]
        kp[i] = m * omega ** 2
        model.actuator_gainprm[i, 0] = kp[i]
        model.actuator_biasprm[i, :3] = (0.0, -kp[i], -2 * zeta * m * omega)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return kp


def servo_step(model, data, targets: np.ndarray, kp: np.ndarray, feedforward: bool) -> None:
    """One step with actuator i tracking ``targets[i]`` (joint displacement); with ``feedforward`` the
    bias force (gravity + Coriolis) at the current state is added through the servo's set-point."""
    for i in range(model.nu):
        j = model.actuator_trnid[i, 0]
        ctrl = model.qpos0[model.jnt_qposadr[j]] + targets[i]
        if feedforward:
            ctrl += data.qfrc_bias[model.jnt_dofadr[j]] / kp[i]
        data.ctrl[i] = ctrl
    mujoco.mj_step(model, data)


def drive(model, q_from: dict[str, float], q_to: dict[str, float], links, *, omega: float,
          ramp_s: float, settle_s: float, feedforward: bool) -> tuple[dict[str, np.ndarray], list[str]]:
    """Start at ``q_from``, ramp the servo targets linearly to ``q_to`` over ``ramp_s`` s, hold ``settle_s`` s
    with gravity on; return the final link poses and notes (runtime warnings, contacts still active).
    ``model`` must carry ``add_servos``. Joint dry friction is off for the drive: it asks where the joints put the links, and a finite-gain servo
    stalls short of its target where the friction holds it (the friction itself is the physics rows' business)."""
    model = copy.copy(model)  # gains, integrator and friction are set on a private copy
    model.dof_frictionloss[:] = 0.0
    data = mujoco.MjData(model)
    set_q(model, data, q_from)
    kp = set_servo_gains(model, data, omega)
    names = [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)]
    a = np.array([q_from.get(n, 0.0) for n in names])
    b = np.array([q_to.get(n, 0.0) for n in names])
    n_ramp, n_total = int(ramp_s / model.opt.timestep), int((ramp_s + settle_s) / model.opt.timestep)
    for k in range(n_total):
        s = min(1.0, (k + 1) / max(n_ramp, 1))
        servo_step(model, data, a + s * (b - a), kp, feedforward)
    mujoco.mj_forward(model, data)
    notes = warning_text(data)
    depth, pair, n = contacts(model, data)
    if n:
        notes.append(f"{n} contacts at the end of the drive, deepest {pair} ({depth:.3g} scene units)")
    return link_poses(model, data, links), notes


def simulate(model, q_start: dict[str, float], seconds: float, targets=None, *, omega: float = 0.0,
             feedforward: bool = False) -> Run:
    """Run ``seconds`` from ``q_start``; with ``targets(t) -> [nu]`` the servos track them (model must carry
    ``add_servos``), otherwise the joints are free (actuators, if any, disabled)."""
    model = copy.copy(model)
    data = mujoco.MjData(model)
    set_q(model, data, q_start)
    js = joints(model)
    adr = np.array([model.jnt_qposadr[j] for j in js], int)
    dadr = np.array([model.jnt_dofadr[j] for j in js], int)
    kp = set_servo_gains(model, data, omega) if targets is not None else None
    if targets is None:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    lo, hi, vmax, finite = np.full(len(js), np.inf), np.full(len(js), -np.inf), np.zeros(len(js)), True
    with capture_fds() as out:  # MuJoCo prints its runtime warnings too
        for _ in range(int(seconds / model.opt.timestep)):
            if targets is not None:
                servo_step(model, data, targets(data.time), kp, feedforward)
            else:
                mujoco.mj_step(model, data)
            q, v = data.qpos[adr] - model.qpos0[adr], data.qvel[dadr]
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                finite = False
                break
            lo, hi, vmax = np.minimum(lo, q), np.maximum(hi, q), np.maximum(vmax, np.abs(v))
    names = [model.joint(j).name for j in js]
    printed = list(dict.fromkeys(ln.strip() for ln in out.text.splitlines() if ln.strip()))
    return Run(finite, dict(zip(names, vmax.tolist())), dict(zip(names, lo.tolist())), dict(zip(names, hi.tolist())),
               tuple(warning_text(data) + printed))


def contacts(model, data, skip: set | None = None) -> tuple[float, str, int]:
    """(deepest penetration, 'body_a/body_b', number of contacts) over the active contacts between
    different bodies, except body-name pairs in ``skip`` (frozensets)."""
    deepest, where, n = 0.0, "", 0
    for c in data.contact[: data.ncon]:
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        n1, n2 = model.body(b1).name or "world", model.body(b2).name or "world"
        if b1 == b2 or frozenset((n1, n2)) in (skip or set()):
            continue
        n += 1
        if -c.dist > deepest:
            deepest, where = float(-c.dist), f"{n1}/{n2}"
    return deepest, where, n


def penetration(model, relaxed, q: dict[str, float], adjacent: set) -> tuple[float, str]:
    """Deepest penetration at joint values ``q`` over (a) every pair ``model`` really collides and (b) every
    non-adjacent pair of ``relaxed`` (the same asset without contact excludes; parent-child filtering is
    switched off here and ``adjacent`` body-name pairs skipped). Returns (depth >= 0, 'body_a/body_b')."""
    data = mujoco.MjData(model)
    set_q(model, data, q)
    d1, w1, _ = contacts(model, data)
    relaxed = copy.copy(relaxed)
    relaxed.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    data = mujoco.MjData(relaxed)
    set_q(relaxed, data, q)
    d2, w2, _ = contacts(relaxed, data, adjacent)
    return (d1, w1) if d1 >= d2 else (d2, w2)
