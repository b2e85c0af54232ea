"""The exported joints: each ``twin.model.Joint`` with its dynamics by the rule (``twin.dynamics``), its
limits with headroom (``twin.headroom``), and the grasp sites of the parts (``twin.layout.HandleSite``).

Joint convention (every writer): q = 0 is the closed state, opening is positive, the range starts at 0.
Headroom goes only to joints whose range is exactly the observed span (a reconstruction's); a model that
states its own range (a procedural object) keeps it (``headroom_source`` 'model').
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from twin.dynamics import joint_dynamics, moving
from twin.headroom import hinge_headroom, slide_headroom
from twin.layout import AssetLayout, HandleSite, JointAsset, PartAsset
from twin.model import ArticulatedObject, Handle, Joint
from twin.report import HandleRecord, JointRecord
from twin.settings import ExportSettings


def subtree(obj: ArticulatedObject, i: int) -> list[int]:
    """Part ``i`` and every part below it."""
    out = [i]
    for j in obj.joints:
        if j.parent == i:
            out += subtree(obj, j.child)
    return out


def joint_asset(obj: ArticulatedObject, j: Joint, parts: dict[int, PartAsset], size: float, diag: float,
                settings: ExportSettings) -> tuple[JointAsset, JointRecord, list[str]]:
    """The joint as written, its report record (before headroom) and the degradations (zero-width limits
    widened). ``parts``: part index -> PartAsset (mass, com and inertia in the body frame at ``pos``);
    ``size``: the child's extent (m), for the limit softness."""
    degraded = []
    lo, hi = (float(v) for v in j.limits)
    min_span = 1e-4 if j.type == "revolute" else 1e-4 * diag
    if hi - lo < min_span:
        lo, hi = lo, lo + min_span
        degraded.append(f"{j.name}: zero-width limits widened to {hi - lo:.3g}")
    sub = [parts[k] for k in subtree(obj, j.child)]
    axis = np.asarray(j.axis, np.float64) / np.linalg.norm(j.axis)
    origin = parts[j.child].pos
    mv = moving(j.type, axis, origin, [p.mass for p in sub], [p.pos + p.com for p in sub], [p.inertia for p in sub])
    dyn = joint_dynamics(j.type, mv, diag, settings.dynamics)
    values = {k: float(v) for k, v in j.state_values.items()}
    q_open = max(values.values(), default=0.0)
    ja = JointAsset(j.name, j.type, obj.parts[j.parent].name, obj.parts[j.child].name, axis, (lo, hi), dyn.damping,
                    dyn.frictionloss, dyn.armature, dyn.effort, dyn.velocity, values,
                    max(0.004, settings.dynamics.limit_timeconst * float(np.sqrt(size))), q_open)
    rec = JointRecord(ja.type, ja.parent, ja.child, tuple(axis.tolist()), tuple(origin.tolist()), ja.limits,
                      ja.damping, ja.frictionloss, ja.armature, values, ja.effort, ja.velocity, mv.mass, mv.inertia,
                      mv.gravity_load, hi - q_open, "model")
    return ja, rec, degraded


def needs_headroom(ja: JointAsset, settings: ExportSettings) -> bool:
    """Whether the joint's range is only the observed span (so headroom is added)."""
    span = max(abs(ja.open_value), 1e-12)
    return settings.limits.headroom and abs(ja.limits[1] - ja.open_value) <= 1e-9 * max(1.0, span)


def _world_points(pa: PartAsset, mesh_pts: np.ndarray) -> np.ndarray:
    return np.asarray(mesh_pts, float) + pa.pos  # [N, 3] body frame -> asset world (orientation = world)


def add_headroom(layout: AssetLayout, records: dict[str, JointRecord], points: dict[str, np.ndarray],
                 mjcf_path: str, settings: ExportSettings) -> tuple[AssetLayout, dict[str, JointRecord]]:
    """Upper limits with headroom (module doc): slides from the points of each part (``points``: part name
    -> [N, 3] body-frame vertices), hinges by sweeping the asset already written at ``mjcf_path``."""
    by_name = {pa.name: pa for pa in layout.parts}
    base = layout.parts[0]
    joints, out = [], dict(records)
    for ja in layout.joints:
        if not needs_headroom(ja, settings):
            joints.append(ja)
            continue
        if ja.type == "prismatic":
            h = slide_headroom(ja.axis, _world_points(by_name[ja.child], points[ja.child]),
                               _world_points(base, points[base.name]), ja.open_value, settings.limits)
        else:
            h = hinge_headroom(mjcf_path, ja.name, ja.open_value, layout.diagonal, layout.floor_z, settings.limits)
        joints.append(replace(ja, limits=(ja.limits[0], max(h.upper, ja.limits[1]))))
        lim = joints[-1].limits
        out[ja.name] = replace(records[ja.name], limits=lim, headroom=lim[1] - ja.open_value, headroom_source=h.source)
    return replace(layout, joints=tuple(joints)), out


def handle_site(handle: Handle, pos: np.ndarray, T: np.ndarray) -> HandleSite:
    """A model handle (world frame at q = 0) as a site of the body at ``pos`` (asset world), ``T`` [4, 4]
    the asset-world-from-model transform."""
    R = T[:3, :3]
    z = R @ np.asarray(handle.approach, float)
    z = z / np.linalg.norm(z)
    x = R @ np.asarray(handle.axis, float)
    x = x - z * float(x @ z)
    if np.linalg.norm(x) < 1e-9:  # no closing axis across the approach: any perpendicular one
        x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    frame = np.stack([x, np.cross(z, x), z], axis=1)  # [3, 3] columns x, y, z
    p = R @ np.asarray(handle.position, float) + T[:3, 3] - pos
    return HandleSite(p, frame, float(handle.width), float(handle.length), float(handle.standoff), handle.source)


def handle_record(pa: PartAsset, site: str) -> HandleRecord:
    """The report entry of a written site (asset world frame at q = 0)."""
    h = pa.handle
    return HandleRecord(pa.name, site, tuple((pa.pos + h.pos).tolist()), tuple(h.frame[:, 2].tolist()),
                        tuple(h.frame[:, 0].tolist()), h.width, h.length, h.standoff, h.source)

