"""Interaction-dynamics stage of ``validate``: can a robot script use the twin the way it uses any asset?

- handle reachable: at the ``closed`` and ``open`` keyframes, a free spherical fingertip (radius
  ``finger_radius``) is moved along each ``<part>_handle`` site's approach axis (its z) from
  ``approach_from`` in front of the handle towards the site; the first geometry it touches must belong to
  the site's part (or a part it carries), not to the base or another part, and it must touch something
  before it is a handle's width past the site.
- push response: each movable joint, from closed (q = 0), gets the same generalized force in MuJoCo (the
  MJCF, ``qfrc_applied``) and in PyBullet (the URDF through ``twin.sim.load_pybullet``, an external torque
  about / force along the joint axis); force = (friction + gravity load) × (1 + ``push_excess``) + damping ×
  (``push_travel`` × the observed opening / ``push_s``), all read from the MuJoCo model. The push lasts until
  MuJoCo's travel reaches ``push_travel`` × the opening (at most ``push_s``), and PyBullet's travel after as
  many of its own steps is compared with MuJoCo's at that time: the two must agree within ``push_tol``.
- rest stability: left alone for ``rest_s`` (gravity on) at the ``closed`` and ``open`` keyframes, no joint
  drifts more than ``rest_drift_rad`` (hinge) / ``rest_drift_rel`` × diagonal (slide), in either simulator.
"""
from __future__ import annotations

import mujoco
import numpy as np

from sim_checks import mujoco as mj
from sim_checks import pybullet as pb
from sim_checks.asset import Loaded
from sim_checks.kinematics import STATES, Setup
from sim_checks.report import Check, bound, flag
from sim_checks.settings import CheckSettings, InteractionSettings

GROUP = "interaction"
FINGER = "gear_check_finger"
HANDLE_SUFFIX = "_handle"
PUSH_MIN_STEPS = 10
"""A push lasts at least this many PyBullet steps, so a joint that reaches its travel at once is still
compared over more than a step or two of either integrator."""


def keyframes(setup: Setup) -> dict[str, dict[str, float]]:
    """'closed' (every joint 0) and 'open' (every joint at its largest observed value)."""
    names = [j.name for j in setup.joints]
    return {"closed": {n: 0.0 for n in names},
            "open": {n: max(setup.q[s].get(n, 0.0) for s in STATES) for n in names}}


def _with_finger(path: str, radius: float) -> mj.Loaded:
    def edit(spec) -> None:
        b = spec.worldbody.add_body(name=FINGER, pos=[0.0, 0.0, 0.0])
        b.add_freejoint()
        b.add_geom(name=FINGER, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0.0, 0.0], mass=0.01)
    return mj.load(path, spec_edit=edit)


def _touch(model, data, q: dict[str, float], finger_adr: int, points: np.ndarray) -> tuple[str, int]:
    """Move the fingertip through ``points`` [N, 3] with the joints at ``q``; (body it first touches or '',
    index of that point)."""
    g = model.geom(FINGER).id
    for k, x in enumerate(points):
        mj.set_q(model, data, q)
        data.qpos[finger_adr: finger_adr + 7] = (*x, 1.0, 0.0, 0.0, 0.0)
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            if g in (c.geom1, c.geom2):
                other = c.geom2 if c.geom1 == g else c.geom1
                return model.body(model.geom_bodyid[other]).name, k
    return "", len(points)


def _carried(model, body: int) -> set[str]:
    """Names of ``body`` and every body below it."""
    ids = {body}
    for b in range(model.nbody):
        if model.body_parentid[b] in ids:
            ids.add(b)
    return {model.body(b).name for b in ids}


def reach_rows(setup: Setup, settings: InteractionSettings) -> list[Check]:
    """One row per handle site and keyframe (module doc)."""
    d = setup.diagonal
    res = _with_finger(setup.files.mjcf, settings.finger_radius * d)
    if res.model is None:
        return [flag(GROUP, "handle/reach", False, "; ".join(res.messages))]
    model = res.model
    sites = [i for i in range(model.nsite) if model.site(i).name.endswith(HANDLE_SUFFIX)]
    if not sites:
        return [flag(GROUP, "handle/sites", False, "no <part>_handle site in the MJCF: nothing marks where to grasp")]
    data = mujoco.MjData(model)
    adr = int(model.jnt_qposadr[model.body(FINGER).jntadr[0]])
    rows = []
    for i in sites:
        name, part = model.site(i).name, int(model.site_bodyid[i])
        mine = _carried(model, part)
        half = float(model.site_size[i][0])  # width / 2
        for key, q in keyframes(setup).items():
            mj.set_q(model, data, q)
            p, z = data.site_xpos[i].copy(), data.site_xmat[i].reshape(3, 3)[:, 2].copy()
            start = settings.approach_from * d + float(model.site_size[i][2]) * 2
            t = np.arange(-start, 2 * half + settings.finger_radius * d, 0.25 * settings.finger_radius * d)
            hit, k = _touch(model, data, q, adr, p + t[:, None] * z)
            ok = hit in mine
            where = f"{t[k]:+.4f} m from the site along its approach" if hit else ""
            detail = (f"fingertip first touches {hit} {where}" if hit else
                      "the fingertip reached the site without touching any collision geometry")
            wanted = "" if ok else f" (wanted {model.body(part).name})"
            rows.append(flag(GROUP, f"handle/{name}/{key}", ok, detail + wanted))
    return rows


def _push_force(model, j: int, q_open: float, settings: InteractionSettings) -> float:
    """Generalized force of the push on joint ``j`` (module doc)."""
    dof = int(model.jnt_dofadr[j])
    data = mujoco.MjData(model)
    load = 0.0
    for q in (0.0, q_open):
        mj.set_q(model, data, {model.joint(j).name: q})
        load = max(load, abs(float(data.qfrc_bias[dof])))
    rate = settings.push_travel * abs(q_open) / settings.push_s
    resistance = float(model.dof_frictionloss[dof]) + load
    return resistance * (1.0 + settings.push_excess) + float(model.dof_damping[dof]) * rate


def _mujoco_push(model, name: str, force: float, seconds: float, travel: float,
                 min_seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's travel under ``force`` until it reaches ``travel`` (and ``min_seconds`` have passed) or
    ``seconds`` pass: (times [T], travels [T])."""
    data = mujoco.MjData(model)
    mj.set_q(model, data, {})
    j = model.joint(name).id
    adr = model.jnt_qposadr[j]
    q0 = model.qpos0[adr]
    times, moved = [0.0], [0.0]
    for _ in range(int(round(seconds / model.opt.timestep))):
        data.qfrc_applied[model.jnt_dofadr[j]] = force
        mujoco.mj_step(model, data)
        times.append(float(data.time))
        moved.append(float(data.qpos[adr] - q0))
        if abs(moved[-1]) >= travel and data.time >= min_seconds:
            break
    return np.array(times), np.array(moved)


def _pybullet_push(s: pb.Session, name: str, axis: np.ndarray, force: float, steps: int) -> float:
    """Travel after ``steps`` steps of ``force`` about / along the world ``axis`` [3] (the MJCF's; PyBullet
    states its joint axes in the link's principal inertia frame)."""
    p = pb.p
    pb.set_q(s, {})
    pb.free_joints(s)
    i, kind = s.joints[name][0], s.joints[name][1]
    axis = np.asarray(axis, float) / np.linalg.norm(axis)  # a hinge's axis does not turn as it opens
    for _ in range(steps):
        if kind == "revolute":
            p.applyExternalTorque(s.body, i, (force * axis).tolist(), p.WORLD_FRAME, physicsClientId=s.client)
        else:
            com = p.getLinkState(s.body, i, physicsClientId=s.client)[0]
            p.applyExternalForce(s.body, i, (force * axis).tolist(), com, p.WORLD_FRAME, physicsClientId=s.client)
        p.stepSimulation(physicsClientId=s.client)
    return float(p.getJointState(s.body, i, physicsClientId=s.client)[0])


def push_rows(setup: Setup, loaded: Loaded, settings: InteractionSettings) -> list[Check]:
    """One row per movable joint: |PyBullet travel − MuJoCo travel| / MuJoCo travel."""
    if loaded.mj_mjcf is None or loaded.pb is None:
        return [flag(GROUP, "push", False, "needs the MJCF in MuJoCo and the URDF in PyBullet")]
    model, rows = loaded.mj_mjcf, []
    opened = keyframes(setup)["open"]
    for jt in setup.joints:
        if jt.name not in loaded.pb.joints:
            rows.append(flag(GROUP, f"push/{jt.name}", False, "joint missing in the URDF"))
            continue
        force = _push_force(model, model.joint(jt.name).id, opened[jt.name], settings)
        dt = pb.timestep(loaded.pb)
        times, moved = _mujoco_push(model, jt.name, force, settings.push_s, settings.push_travel * abs(opened[jt.name]),
                                    PUSH_MIN_STEPS * dt)
        steps = max(int(np.floor(times[-1] / dt + 1e-9)), 1)
        b = _pybullet_push(loaded.pb, jt.name, jt.axis, force, steps)
        a = float(np.interp(steps * dt, times, moved))  # MuJoCo's travel at PyBullet's last step
        unit = "N·m" if jt.type == "revolute" else "N"
        rows.append(bound(GROUP, f"push/{jt.name}", abs(b - a) / max(abs(a), 1e-9), settings.push_tol, unit="rel",
                          detail=f"{force:.4g} {unit} for {steps * dt:.3g} s: MuJoCo {a:.4g}, "
                                 f"PyBullet {b:.4g}"))
    return rows


def rest_rows(setup: Setup, loaded: Loaded, settings: InteractionSettings) -> list[Check]:
    """One row per simulator and keyframe: the largest drift, as a share of its bound."""
    bounds = {j.name: settings.rest_drift_rad if j.type == "revolute" else settings.rest_drift_rel * setup.diagonal
              for j in setup.joints}
    rows = []
    for key, q in keyframes(setup).items():
        runs = {}
        if loaded.mj_mjcf is not None:
            runs["mujoco"] = mj.simulate(loaded.mj_mjcf, q, settings.rest_s)
        if loaded.pb is not None:
            runs["pybullet"] = pb.simulate(loaded.pb, q, settings.rest_s)
        for sim, run in runs.items():
            worst, where = 0.0, ""
            for n, b in bounds.items():
                drift = max(run.q_max.get(n, q[n]) - q[n], q[n] - run.q_min.get(n, q[n]), 0.0)
                if drift / b >= worst:
                    worst, where = drift / b, f"{n}: {drift:.3g} (bound {b:.3g})"
            rows.append(bound(GROUP, f"rest/{sim}/{key}", worst if run.finite else float("nan"), 1.0, unit="of bound",
                              detail=where if run.finite else "NaN / inf in joint state"))
    return rows


def run(setup: Setup, loaded: Loaded, settings: CheckSettings, checks: list[Check]) -> None:
    """Handle reach, push agreement and rest-stability rows."""
    s = settings.interaction
    checks.extend(reach_rows(setup, s))
    checks.extend(push_rows(setup, loaded, s))
    checks.extend(rest_rows(setup, loaded, s))
