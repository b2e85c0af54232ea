"""ArticulationResult on disk (``gear.io.result``) -> ``ArticulatedObject`` for export, in the asset's joint
convention: **q = 0 is the closed state and opening is positive**.

A result's part meshes ``parts/{canonical_state}/*.ply`` hold the geometry at the canonical state's joint
values. Each movable part's closed state is the result's ``JointResult.closed_state``, or, when the result
does not say (version 1), the observed state in which the part sits nearest the static body
(``closed_state``, the reconstruction's rule). The joint is re-zeroed there: the part's mesh is moved to
its closed pose, the axis flipped when the observed values decrease on opening, and the state values become
``sign × (q - q_closed)`` (0 at the closed state, the opening amount at the other). The limits are the
observed span ``[0, open]``; the exporter adds headroom where free space allows.

A part whose canonical mesh is missing is taken from the other state and moved by the inverse of the
result's recorded state-to-state transform (noted in ``meta['conversion_degraded']``, which the exporter
copies into ``ExportReport.degraded``). Parts are named by role and place (``twin.naming``), joints
``<link>_joint``; ``meta['result_links']`` maps each reconstruction part name to its link. A result's
handles (``ArticulationResult.handles``, world frame at the canonical state) move with their part like its
mesh and become ``Part.handle``.
"""
from __future__ import annotations

import logging
import os
import re
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from gear.io.result import ArticulationResult, HandleResult, JointResult, load_result, part_mesh_path
from gear.maths import joint_transform, object_scale, robust_bounds
from twin.model import ArticulatedObject, Handle, Joint, Part
from twin.naming import rename, role_names

log = logging.getLogger(__name__)
CLOSED_NEAR = 0.02
"""A part point is near the static body within this fraction of the object's size (also the margin around
the static body's bounding box) when deciding the closed state."""
CLOSED_TIE = 0.05
"""Near-point shares closer than this are a tie, decided by the median distance instead."""


def _safe(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return s if s and not s[0].isdigit() else f"p_{s}"


def _load_mesh(path: str) -> trimesh.Trimesh:
    m = trimesh.load(path, process=False, force="mesh")
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise ValueError(f"{path}: no triangles")
    return m


def _state_order(result) -> tuple[str, ...]:
    names = {s for j in result.joints for s in j.state_values} | {result.canonical_state}
    first = [s for s in ("start", "end") if s in names]
    return tuple(first + sorted(names - set(first)))


def _part_mesh(result_dir: str, result, k: int, notes: list[str]) -> trimesh.Trimesh:
    """Part k's mesh at the canonical state (world frame)."""
    c = result.canonical_state
    path = part_mesh_path(result_dir, result, k, c)
    if path and os.path.isfile(path):
        return _load_mesh(path)
    for s, rel in result.parts[k].meshes.items():
        other = os.path.join(result_dir, rel)
        if s == c or not os.path.isfile(other):
            continue
        mesh = _load_mesh(other)
        if k > 0:
            jr = next(j for j in result.joints if j.part == k)
            mesh.apply_transform(np.linalg.inv(np.asarray(jr.transform, np.float64)))
        notes.append(f"part {k}: no {c!r} mesh, used the {s!r} mesh moved back to {c!r}")
        log.warning(notes[-1])
        return mesh
    raise ValueError(f"part {k} ({result.parts[k].name}) has no mesh in {result_dir!r}")


def closed_state(base: np.ndarray, part_by_state: dict[str, np.ndarray], scale: float) -> str:
    """The state in which the part is closed, by the rule the reconstruction uses (``gear.mesh.handles``):
    the larger share of the part's points [N, 3] (per state) inside the static body's robust bounding box
    (points ``base`` [M, 3]) or near its points, within ``CLOSED_NEAR`` × ``scale``; shares within
    ``CLOSED_TIE`` of each other go to the smaller median distance (a drawer pushed in, a door shut)."""
    tol = CLOSED_NEAR * scale
    lo, hi = robust_bounds(base)
    tree = cKDTree(base)
    near, median = {}, {}
    for s, p in part_by_state.items():
        d, _ = tree.query(p)  # [N]
        inside = np.all((p > lo - tol) & (p < hi + tol), axis=1)  # [N]
        near[s], median[s] = float(np.mean(inside | (d < tol))), float(np.median(d))
    order = sorted(near, key=lambda k: -near[k])
    if len(order) > 1 and near[order[0]] - near[order[1]] < CLOSED_TIE:
        return min(order[:2], key=lambda k: median[k])
    return order[0]


def _joint(jr: JointResult, states: tuple[str, ...], closed: str) -> Joint:
    """The joint re-zeroed at ``closed``: axis flipped when the result's values decrease on opening, values
    ``sign × (q - q_closed)``, range the observed span."""
    axis = np.asarray(jr.axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    q_c = float(jr.state_values[closed])
    opens = [float(jr.state_values[s]) - q_c for s in states]
    sign = -1.0 if min(opens) < 0 and abs(min(opens)) > abs(max(opens)) else 1.0
    values = {s: sign * (float(jr.state_values[s]) - q_c) + 0.0 for s in states}
    values = {s: max(v, 0.0) for s, v in values.items()}  # rounding: the closed value is exactly 0
    return Joint(f"part_{jr.part}_joint", jr.type, 0, int(jr.part), sign * axis, np.asarray(jr.origin, np.float64),
                 (0.0, max(values.values())), values)


def _handle(h: HandleResult, T: np.ndarray) -> Handle:
    """A result's handle moved by ``T`` [4, 4] (its part's motion from the canonical to the closed pose)."""
    R = T[:3, :3]
    return Handle(R @ np.asarray(h.position, float) + T[:3, 3], R @ np.asarray(h.approach, float),
                  R @ np.asarray(h.axis, float), float(h.width), float(h.length), float(h.standoff), h.source)


def _check(result: ArticulationResult, states: tuple[str, ...], result_dir: str) -> None:
    """Raise ValueError listing every reason the result cannot become a model."""
    problems = []
    K = len(result.parts)
    if K < 2 or len(result.joints) != K - 1:
        problems.append(f"need K+1 parts and K joints, got {K} parts and {len(result.joints)} joints")
    for jr in result.joints:
        missing = [s for s in states if s not in jr.state_values]
        if missing:
            problems.append(f"joint of part {jr.part}: no value for states {missing}")
        n = float(np.linalg.norm(jr.axis))
        if not np.isfinite(n) or n < 1e-9:
            problems.append(f"joint of part {jr.part}: degenerate axis {jr.axis}")
        if jr.closed_state is not None and jr.closed_state not in states:
            problems.append(f"joint of part {jr.part}: closed state {jr.closed_state!r} is not one of {states}")
    if problems:
        raise ValueError(f"result in {result_dir!r} cannot become a model:\n  - " + "\n  - ".join(problems))


def result_to_object(result: ArticulationResult, result_dir: str, name: str | None = None) -> ArticulatedObject:
    """Build the model (q = 0 closed, opening positive) from a loaded ``ArticulationResult`` whose meshes live
    under ``result_dir``."""
    notes: list[str] = []
    states = _state_order(result)
    _check(result, states, result_dir)
    canon = {k: _part_mesh(result_dir, result, k, notes) for k in range(len(result.parts))}  # canonical pose
    base_pts = np.asarray(canon[0].vertices, float)
    scale = object_scale(np.concatenate([np.asarray(m.vertices, float) for m in canon.values()]))
    joints, motion, closed_of = [], {0: np.eye(4)}, {}
    for jr in result.joints:
        c = result.canonical_state
        at = {s: joint_transform(jr.type, jr.axis, jr.origin, float(jr.state_values[s]) - float(jr.state_values[c]))
              for s in states}  # canonical pose -> pose at s
        pts = np.asarray(canon[jr.part].vertices, float)
        closed = jr.closed_state or closed_state(
            base_pts, {s: pts @ T[:3, :3].T + T[:3, 3] for s, T in at.items()}, scale)
        joints.append(_joint(jr, states, closed))
        motion[jr.part], closed_of[jr.part] = at[closed], closed
    handles = {h.part: _handle(h, motion[h.part]) for h in result.handles if h.part in motion}
    parts = []
    for k in range(len(result.parts)):
        mesh = canon[k].copy()
        mesh.apply_transform(motion[k])  # canonical pose -> closed (q = 0)
        parts.append(Part(f"part_{k}" if k else "base", mesh, handle=handles.get(k)))
    meta = {"source": result.source or "(unknown capture)", "result_dir": os.path.abspath(result_dir),
            "canonical_state": result.canonical_state, "region_source": result.region_source,
            "result_degraded": list(result.degraded), "conversion_degraded": notes,
            "closed_states": {result.parts[k].name: s for k, s in closed_of.items()},
            "closed_state_source": ("result" if all(j.closed_state for j in result.joints)
                                    else "twin (nearest the base)"),
            "result_links": {p.name: parts[k].name for k, p in enumerate(result.parts)}}
    obj = ArticulatedObject(name or _safe(os.path.basename(os.path.normpath(result.source or result_dir)) or "asset"),
                            tuple(parts), tuple(joints), states, meta)
    return rename(obj, dict(enumerate(role_names(obj))))


def load_articulated(result_dir: str, name: str | None = None) -> ArticulatedObject:
    """Read RESULT_DIR (result.json + part meshes) into an ``ArticulatedObject`` (q = 0 closed)."""
    return result_to_object(load_result(result_dir), result_dir, name)
