"""Headroom: how far beyond its observed opening a joint may go, where free space allows
(``twin.settings.LimitSettings``). q = 0 is closed, so only the upper limit moves.

- A slide that carries its part out of the base's box (a drawer) opens until only ``drawer_keep`` of the
  part's depth along the slide is left inside the box (beyond, it would leave the carcass); any other
  slide until its leading face reaches the base's side.
- A hinge is swept in MuJoCo on the exported collision geometry: the compiled asset, contact excludes
  removed and parent-child filtering off, the other joints closed; the joint steps from its observed
  opening by ``sweep_step_deg`` until the moving parts touch another body deeper than the deepest contact
  they had with it over the observed span (which the object went through, so it is free) by
  ``contact_tol`` × diagonal, or go below the floor, or ``max_angle_deg``. Contacts within ``hinge_zone`` × diagonal of the hinge axis do not count:
  there the hulls of the hinge edge and the carcass overlap at every angle, where a real hinge has its
  hardware. The limit is
  set ``margin_deg`` short of that.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin.settings import LimitSettings


@dataclass(frozen=True)
class Headroom:
    """One joint's upper limit and why."""

    upper: float
    """Upper limit (rad / m); never below the observed opening."""
    source: str
    """What set it: 'contact with <body> at <q>', 'floor at <q>', 'cap', 'carcass', 'observed' (no room)."""


def slide_headroom(axis: np.ndarray, part_pts: np.ndarray, base_pts: np.ndarray, q_open: float,
                   s: LimitSettings) -> Headroom:
    """Upper limit of a slide moving ``part_pts`` [N, 3] (closed pose) along unit ``axis`` (opening
    direction), from the base's points [M, 3] (see module doc)."""
    p, b = part_pts @ axis, base_pts @ axis  # [N], [M]
    depth = float(p.max() - p.min())
    lead_out = float(p.max()) + q_open - float(b.max())
    if lead_out > 0.3 * max(q_open, 1e-12):  # a drawer: its front stands out of the base when open
        upper, what = float(b.max()) - float(p.min()) - s.drawer_keep * depth, "carcass (drawer keeps "
        what += f"{s.drawer_keep:g} of its depth inside)"
    else:
        upper, what = float(b.max()) - float(p.max()), "carcass (leading face at the base's side)"
    return Headroom(upper, what) if upper > q_open else Headroom(q_open, "observed (no room beyond)")


def subtree(model, body: int) -> set[int]:
    """Ids of ``body`` and every body below it in ``model``'s tree (what a joint on ``body`` moves)."""
    out = {body}
    for b in range(model.nbody):
        if b not in out and model.body_parentid[b] in out:
            out.add(b)
    return out


def _mesh_points(model, bodies: set[int]) -> list[tuple[int, np.ndarray]]:
    """(geom id, [V, 3] vertices in the geom frame) of the collision meshes on ``bodies``."""
    out = []
    for g in range(model.ngeom):
        collides = model.geom_contype[g] | model.geom_conaffinity[g]
        if model.geom_bodyid[g] in bodies and collides and model.geom_dataid[g] >= 0:
            m = model.geom_dataid[g]
            out.append((g, model.mesh_vert[model.mesh_vertadr[m]: model.mesh_vertadr[m] + model.mesh_vertnum[m]]))
    return out


def _probe(model, data, jid: int, q: float, moving: set[int], pts, zone: float) -> tuple[dict, float]:
    """Contacts of the moving bodies at joint value ``q`` farther than ``zone`` from the hinge axis:
    ({other body: deepest contact with it}, lowest point z)."""
    qadr = int(model.jnt_qposadr[jid])
    data.qpos[:] = model.qpos0
    data.qpos[qadr] = model.qpos0[qadr] + q
    mujoco.mj_forward(model, data)
    a, o = data.xaxis[jid], data.xanchor[jid]  # [3], [3] the hinge line (it does not move with q)
    depth = {}
    for c in data.contact[: data.ncon]:
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        if (b1 in moving) != (b2 in moving) and np.linalg.norm(np.cross(c.pos - o, a)) > zone:
            other = int(b2 if b1 in moving else b1)
            depth[other] = max(depth.get(other, 0.0), float(-c.dist))
    low = min((float((v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])[:, 2].min()) for g, v in pts),
              default=np.inf)
    return depth, low


def relaxed_model(mjcf_path: str):
    """The asset ``mjcf_path`` compiled with its contact excludes removed and parent-child filtering off:
    every pair of bodies collides."""
    spec = mujoco.MjSpec.from_file(mjcf_path)
    for e in list(spec.excludes):
        spec.delete(e)
    model = spec.compile()
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    return model


def hinge_headroom(mjcf_path: str, joint: str, q_open: float, diagonal: float, floor_z: float,
                   s: LimitSettings) -> Headroom:
    """Upper limit of hinge ``joint`` of the asset ``mjcf_path`` by the MuJoCo sweep (module doc)."""
    model = relaxed_model(mjcf_path)
    data = mujoco.MjData(model)
    jid = model.joint(joint).id
    moving = subtree(model, int(model.jnt_bodyid[jid]))
    pts = _mesh_points(model, moving)
    step, tol, zone = np.radians(s.sweep_step_deg), s.contact_tol * diagonal, s.hinge_zone * diagonal
    cap = max(np.radians(s.max_angle_deg), q_open)
    seen: dict = {}
    low0 = np.inf
    for q in np.linspace(0.0, q_open, max(2, int(np.ceil(q_open / step)) + 1)):  # the observed span is free
        d, low = _probe(model, data, jid, float(q), moving, pts, zone)
        low0 = min(low0, low)
        for k, v in d.items():
            seen[k] = max(seen.get(k, 0.0), v)
    floor = min(floor_z, low0) - tol
    q = q_open
    while q < cap:
        q = min(q + step, cap)
        d, low = _probe(model, data, jid, q, moving, pts, zone)
        hit = [k for k, v in d.items() if v > seen.get(k, 0.0) + tol]
        if hit or low < floor:
            upper = max(q_open, q - step - np.radians(s.margin_deg))
            if hit:
                what = f"contact with {model.body(hit[0]).name or 'world'}"
            else:
                what = "floor"
            return Headroom(upper, f"{what} at {np.degrees(q):.0f} deg" if upper > q_open else
                            f"observed (no room beyond: {what} at {np.degrees(q):.0f} deg)")
    return Headroom(cap, f"cap ({np.degrees(cap):.0f} deg)")
