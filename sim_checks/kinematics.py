"""Kinematics stage of ``validate``: joint values per observed state, the reference motion, and every
loader's link motions between the states (joints set directly, and driven by servos) against it.

A link's motion is ``X(end) @ inv(X(start))`` (world frame, see sim_checks.compare), so MJCF bodies, URDF
links and reconstructed parts compare whatever frame each file puts them in.

Servo drives run in each simulator on its own format: MuJoCo on the MJCF, PyBullet on the URDF. The URDF
through MuJoCo is checked by loading and by set-joint kinematics only: MuJoCo welds a URDF's base to the
world and never filters world-child contacts, and a URDF has no way to exclude them (the MJCF does).
"""
from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from gear.io.result import ArticulationResult, load_result
from sim_checks import mujoco as mj
from sim_checks import pybullet as pb
from sim_checks.asset import AssetFiles, Loaded
from sim_checks.compare import RefJoint, chain_motions, inv, motion_between, motion_error, screw_pitch
from sim_checks.report import Check, bound, flag
from sim_checks.settings import CheckSettings, KinematicsSettings

log = logging.getLogger(__name__)
STATES = ("start", "end")
"""Observed states in dataset order: motions are compared from STATES[0] to STATES[1]."""


@dataclass(frozen=True)
class Setup:
    """What every later stage needs, read from the loaded asset (and the reference source)."""

    joints: tuple[RefJoint, ...]
    """The asset's joints (MJCF when it loads, else the URDF through MuJoCo) with keyframe values."""
    q: dict
    """State -> {joint name: value}: the observed joint values the asset carries."""
    links: tuple[str, ...]
    """Movable link names (joint children)."""
    parts: tuple[str, ...]
    """Every body with geometry, base first (render part order)."""
    centres: dict
    """Link -> [3] centre of its geometry at the 'start' state (asset frame)."""
    diagonal: float
    """Bounding diagonal of the asset at q = 0 (scene units)."""
    reference: str
    """Label of the reference motion's source."""
    ref_motion: dict
    """Link -> [4, 4] expected world motion from 'start' to 'end'."""
    files: AssetFiles
    """The asset checked."""


def setup(files: AssetFiles, loaded: Loaded, result: ArticulationResult | str | None, checks: list[Check],
          messages: list[str]) -> Setup | None:
    """Joint table, keyframe values, sizes and the reference motion; None (with failing rows) when no
    MuJoCo model loaded at all."""
    model = loaded.mj_mjcf if loaded.mj_mjcf is not None else loaded.mj_urdf
    if model is None:
        checks.append(flag("kinematics", "joints", False, "neither the MJCF nor the URDF loaded in MuJoCo"))
        return None
    joints, problems = mj.joint_table(model, STATES)
    if loaded.mj_mjcf is None:
        problems = ["MJCF did not load: joint values taken from the export report / result"]
    q = {s: {j.name: j.values[s] for j in joints if s in j.values} for s in STATES}
    if any(len(q[s]) < len(joints) for s in STATES):
        q = _values_from_source(files, result, joints, q)
    checks.append(flag("load", "keyframes", not problems and all(len(q[s]) == len(joints) for s in STATES),
                       "; ".join(problems)))
    boxes_q0, boxes_start = _boxes(model, {}), _boxes(model, q[STATES[0]])
    allb = np.concatenate(list(boxes_q0.values()))
    diag = float(np.linalg.norm(allb.max(0) - allb.min(0)))
    links = tuple(j.child for j in joints)
    parts = tuple(n for n in boxes_q0 if n) if loaded.mj_mjcf is not None else ()
    centres = {n: b.mean(0) for n, b in boxes_start.items()}
    try:
        label, ref = reference_motion(files, result, joints, q, messages)
    except (OSError, ValueError, KeyError, TypeError) as e:  # unreadable / inconsistent result
        checks.append(flag("kinematics", "reference", False, f"cannot read the reference result {result}: {e}"))
        label, ref = reference_motion(files, None, joints, q, messages, use_source=False)
    return Setup(tuple(joints), q, links, parts, centres, diag, label, ref, files)


def _boxes(model, q):
    data = mujoco.MjData(model)
    mj.set_q(model, data, q)
    return mj.geom_boxes(model, data)


def _values_from_source(files: AssetFiles, result, joints, q):
    """Fill missing state values from the export report's joint table (or the result)."""
    rep = files.export_report.joints if files.export_report else {}
    for s in STATES:
        for j in joints:
            if j.name not in q[s] and j.name in rep:
                q[s][j.name] = float(rep[j.name].state_values[s])
    return q


def source_result(files: AssetFiles) -> str | None:
    """The result folder the asset was exported from, when its export report records one that exists."""
    d = files.export_report.meta.get("result_dir") if files.export_report else None
    return d if d and os.path.isfile(os.path.join(d, "result.json")) else None


def reference_motion(files: AssetFiles, result, joints, q, messages: list[str], use_source: bool = True) -> tuple[str, dict]:
    """(label, {link: [4, 4] motion start -> end}) from the result (given, or recorded by the export), else
    the export report's joint table, else the MJCF."""
    if result is None and use_source and source_result(files):
        result = source_result(files)
        messages.append(f"reference motion: the result the asset was exported from ({result})")
    if result is not None:
        return _result_motion(files, result, joints, messages)
    rep = files.export_report.joints if files.export_report else {}
    if rep:
        ref = [RefJoint(n, r.type, r.parent, r.child, np.asarray(r.axis, float), np.asarray(r.origin, float),
                        tuple(r.limits), dict(r.state_values))
               for n, r in rep.items()]
        return "export_report.json (the joint table of the exported model)", _chain_between(
            ref, {s: {j.name: j.values[s] for j in ref} for s in STATES})
    messages.append("no result and no export_report.json: the reference motion is the MJCF's own joints, so "
                    "kinematics only test the loaders against each other")
    return "mjcf (asset's own joints)", _chain_between(joints, q)


def _chain_between(joints, q) -> dict:
    a, b = chain_motions(list(joints), q[STATES[0]]), chain_motions(list(joints), q[STATES[1]])
    return {k: b[k] @ inv(a[k]) for k in b}


def _result_motion(files: AssetFiles, result, joints, messages) -> tuple[str, dict]:
    """Part motions of an ArticulationResult (capture frame) in the asset frame, mapped to links by name."""
    label = "result"
    if isinstance(result, (str, os.PathLike)):
        label = f"result:{os.fspath(result)}"
        result = load_result(os.fspath(result))
    W = files.world_from_capture
    recorded = (files.export_report.meta.get("result_links") if files.export_report else None) or {}
    link_of = result_link_names(result, [j.child for j in joints], recorded)
    out = {}
    for jr in result.joints:
        T = W @ np.asarray(jr.transform, float) @ inv(W)  # canonical -> other state, asset frame
        M = T if result.canonical_state == STATES[0] else inv(T)
        name = link_of.get(jr.part)
        if name is None:
            messages.append(f"result part {jr.part} ({result.parts[jr.part].name}) has no link in the asset")
            continue
        out[name] = M
    return label, out


def result_link_names(result, links, recorded: dict[str, str] | None = None) -> dict[int, str]:
    """Result part index -> asset link name: the link the export recorded for the part's name
    (``ExportReport.meta['result_links']``, names by role such as ``door_left``), else the part's name
    itself, with characters outside [A-Za-z0-9_] replaced (prefixed 'p_' when it starts with a digit), or
    'part_{k}'."""
    out = {}
    for k, p in enumerate(result.parts):
        safe = re.sub(r"[^A-Za-z0-9_]", "_", p.name)
        safe = safe if safe and not safe[0].isdigit() else f"p_{safe}"
        for cand in ((recorded or {}).get(p.name), p.name, safe, f"part_{k}"):
            if cand in links:
                out[k] = cand
                break
    return out


def loader_motions(setup: Setup, loaded: Loaded, settings: CheckSettings) -> dict[str, dict]:
    """'{loader}/{mode}' -> {link: motion start -> end}; a loader that failed is absent. Modes: 'qpos'
    (joints set) and 'servo' (driven by position control from the start values, gravity on)."""
    qa, qb = setup.q[STATES[0]], setup.q[STATES[1]]
    out = {}
    kin = settings.kinematics
    omega = 2 * np.pi * kin.servo_hz
    for label, model, path in (("mujoco-mjcf", loaded.mj_mjcf, setup.files.mjcf),
                               ("mujoco-urdf", loaded.mj_urdf, setup.files.urdf)):
        if model is None:
            continue
        Xa, Xb = mj.posed(model, qa, setup.links), mj.posed(model, qb, setup.links)
        out[f"{label}/qpos"] = {k: motion_between(Xa[k], Xb[k]) for k in Xa if k in Xb}
        if label != "mujoco-mjcf":  # see module doc: a URDF cannot exclude base-child contacts in MuJoCo
            continue
        servo = mj.load(path, spec_edit=lambda s: mj.add_servos(s, list(qa)))
        if servo.model is None:
            log.warning("could not add servos to %s: %s", path, servo.messages)
            continue
        omega_ok = min(omega, 0.3 / servo.model.opt.timestep)  # explicit stiffness: keep ω·dt small
        Xs, warns = mj.drive(servo.model, qa, qb, setup.links, omega=omega_ok, ramp_s=kin.ramp_s,
                             settle_s=kin.settle_s, feedforward=settings.gravity_feedforward)
        out[f"{label}/servo"] = {k: motion_between(Xa[k], Xs[k]) for k in Xa if k in Xs}
        out[f"{label}/servo"]["_notes"] = warns
    if loaded.pb is not None:
        s = loaded.pb
        Xa, Xb = pb.posed(s, qa), pb.posed(s, qb)
        out["pybullet-urdf/qpos"] = {k: motion_between(Xa[k], Xb[k]) for k in setup.links if k in Xa and k in Xb}
        Xs = pb.drive(s, qa, qb, ramp_s=kin.ramp_s, settle_s=kin.settle_s,
                      force_scale=settings.pybullet_force_scale)
        out["pybullet-urdf/servo"] = {k: motion_between(Xa[k], Xs[k]) for k in setup.links if k in Xa and k in Xs}
    return out


def _compare(group: str, name: str, motions: dict, ref: dict, setup: Setup, settings: KinematicsSettings) -> list[Check]:
    """Two rows (rotation, translation): the worst link of ``motions`` vs ``ref``."""
    worst_r, worst_t, where_r, where_t, missing = 0.0, 0.0, "", "", []
    for link in setup.links:
        if link not in motions or link not in ref:
            missing.append(link)
            continue
        r, t = motion_error(motions[link], ref[link], setup.centres.get(link, np.zeros(3)))
        if r >= worst_r:
            worst_r, where_r = r, link
        if t >= worst_t:
            worst_t, where_t = t, link
    d = max(setup.diagonal, 1e-12)
    extra = f"; links missing: {missing}" if missing else ""
    pitch = screw_pitch(ref[where_t]) if where_t in ref else 0.0
    if group == "kinematics" and abs(pitch) > 0.1 * settings.trans_tol * d:
        extra += f"; the reference motion slides {pitch:.3g} along its rotation axis, which a revolute joint cannot"
    rows = [bound(group, f"{name}/rot", worst_r, settings.rot_tol_deg, unit="deg", detail=f"worst link {where_r}{extra}"),
            bound(group, f"{name}/trans", worst_t / d, settings.trans_tol, unit="rel",
                  detail=f"worst link {where_t}: {worst_t:.3g} scene units{extra}")]
    if missing:
        rows = [Check(c.group, c.name, False, c.value, c.threshold, c.op, c.unit, c.detail) for c in rows]
    return rows


def limit_rows(setup: Setup, loaded: Loaded) -> list[Check]:
    """One row per joint: every observed state value lies inside the MJCF range and the URDF limits."""
    urdf = {n: (v[2], v[3]) for n, v in loaded.pb.joints.items()} if loaded.pb is not None else {}
    rows = []
    for j in setup.joints:
        bad = []
        for src, lim in (("MJCF", j.limits), ("URDF", urdf.get(j.name))):
            if lim is None:
                continue
            span_tol = 1e-6 * max(1.0, abs(lim[1] - lim[0]))
            for s in STATES:
                v = setup.q[s].get(j.name)
                if v is not None and not lim[0] - span_tol <= v <= lim[1] + span_tol:
                    bad.append(f"{s} value {v:.6g} outside {src} limits [{lim[0]:.6g}, {lim[1]:.6g}]")
        rows.append(flag("kinematics", f"limits/{j.name}", not bad, "; ".join(bad) or "observed values inside limits"))
    return rows


def joint_table_row(setup: Setup, loaded: Loaded) -> Check:
    """The URDF (as PyBullet reads it) declares the same joints, types and limits as the MJCF."""
    if loaded.pb is None:
        return flag("agreement", "joint-table", False, "the URDF did not load in PyBullet")
    urdf = loaded.pb.joints
    bad = [f"{j.name}: missing in the URDF" for j in setup.joints if j.name not in urdf]
    bad += [f"{n}: not in the MJCF" for n in urdf if n not in {j.name for j in setup.joints}]
    for j in setup.joints:
        if j.name in urdf:
            _, kind, lo, hi, *_r = urdf[j.name]
            tol = 1e-6 * max(1.0, abs(j.limits[1] - j.limits[0]))
            if kind != j.type:
                bad.append(f"{j.name}: {j.type} in the MJCF, {kind} in the URDF")
            elif abs(lo - j.limits[0]) > tol or abs(hi - j.limits[1]) > tol:
                bad.append(f"{j.name}: limits [{j.limits[0]:.6g}, {j.limits[1]:.6g}] in the MJCF, [{lo:.6g}, {hi:.6g}] in the URDF")
    return flag("agreement", "joint-table", not bad, "; ".join(bad) or f"{len(setup.joints)} joints agree")


def run(setup: Setup, loaded: Loaded, settings: CheckSettings, checks: list[Check]) -> None:
    """Kinematics and agreement rows."""
    checks.extend(limit_rows(setup, loaded))
    checks.append(joint_table_row(setup, loaded))
    motions = loader_motions(setup, loaded, settings)
    for key, m in motions.items():
        notes = m.pop("_notes", [])
        rows = _compare("kinematics", key, m, setup.ref_motion, setup, settings.kinematics)
        checks.extend(replace(c, detail="; ".join([c.detail] + notes)) for c in rows)
        warns = [n for n in notes if n.startswith("mjWARN")]
        if warns:
            checks.append(flag("kinematics", f"{key}/warnings", False, "; ".join(warns)))
    for key, m in motions.items():
        base = "mujoco-mjcf/" + key.split("/")[1]
        if not key.startswith("mujoco-mjcf") and base in motions:
            rows = _compare("agreement", key, m, motions[base], setup, settings.kinematics)
            checks.extend(replace(c, detail=f"vs {base}; {c.detail}") for c in rows)
    for label in ("mujoco-mjcf", "mujoco-urdf", "pybullet-urdf"):
        if f"{label}/qpos" not in motions:
            checks.append(flag("kinematics", f"{label}", False, f"{label} did not load: no kinematics"))
