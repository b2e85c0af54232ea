"""ArticulationResult on disk (``gear.io.result``) -> ``ArticulatedObject`` for export.

A result's part meshes ``parts/{canonical_state}/*.ply`` hold the geometry at the canonical state's
joint values; the model wants geometry at q = 0, so each movable part is moved back by its joint's
motion at the canonical value (identity when that value is 0, the usual case). A part whose canonical
mesh is missing is taken from the other state and moved by the inverse of the result's recorded
state-to-state transform (noted in ``meta['conversion_degraded']``, which the exporter copies into
``ExportReport.degraded``). Joint limits span the observed values, widened
by ``limit_margin`` × range on each side.
"""
from __future__ import annotations

import logging
import os
import re

import numpy as np
import trimesh

from gear.io.result import load_result, part_mesh_path
from twin.model import ArticulatedObject, Joint, Part

log = logging.getLogger(__name__)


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


def _limits(values: list[float], margin: float) -> tuple[float, float]:
    lo, hi = min(values), max(values)
    pad = margin * (hi - lo)
    return (lo - pad, hi + pad)


def result_to_object(result, result_dir: str, limit_margin: float = 0.0, name: str | None = None) -> ArticulatedObject:
    """Build the model from a loaded ``ArticulationResult`` whose meshes live under ``result_dir``."""
    problems, notes = [], []
    K = len(result.parts)
    if K < 2 or len(result.joints) != K - 1:
        problems.append(f"need K+1 parts and K joints, got {K} parts and {len(result.joints)} joints")
    states = _state_order(result)
    part_names = ["base"] + [_safe(result.parts[k].name) for k in range(1, K)]
    if len(set(part_names)) != len(part_names):
        part_names = ["base"] + [f"part_{k}" for k in range(1, K)]
    joints = []
    for jr in result.joints:
        missing = [s for s in states if s not in jr.state_values]
        if missing:
            problems.append(f"joint of part {jr.part}: no value for states {missing}")
            continue
        axis = np.asarray(jr.axis, np.float64)
        n = float(np.linalg.norm(axis))
        if not np.isfinite(n) or n < 1e-9:
            problems.append(f"joint of part {jr.part}: degenerate axis {jr.axis}")
            continue
        suffix = "hinge" if jr.type == "revolute" else "slide"
        joints.append(Joint(f"{part_names[jr.part]}_{suffix}", jr.type, 0, int(jr.part), axis / n,
                            np.asarray(jr.origin, np.float64), _limits(list(jr.state_values.values()), limit_margin),
                            {s: float(jr.state_values[s]) for s in states}))
    if problems:
        raise ValueError(f"result in {result_dir!r} cannot become a model:\n  - " + "\n  - ".join(problems))
    parts = []
    for k in range(K):
        mesh = _part_mesh(result_dir, result, k, notes)
        j = next((j for j in joints if j.child == k), None)
        q_c = j.state_values.get(result.canonical_state, 0.0) if j else 0.0
        if j is not None and q_c != 0.0:
            mesh.apply_transform(np.linalg.inv(j.transform(q_c)))  # canonical pose -> q = 0
        parts.append(Part(part_names[k], mesh))
    meta = {"source": result.source or "(unknown capture)", "result_dir": os.path.abspath(result_dir),
            "canonical_state": result.canonical_state, "region_source": result.region_source,
            "result_degraded": list(result.degraded), "conversion_degraded": notes}
    obj = ArticulatedObject(name or _safe(os.path.basename(os.path.normpath(result.source or result_dir)) or "asset"),
                            tuple(parts), tuple(joints), states, meta)
    obj.validate()
    return obj


def load_articulated(result_dir: str, limit_margin: float = 0.0, name: str | None = None) -> ArticulatedObject:
    """Read RESULT_DIR (result.json + part meshes) into an ``ArticulatedObject``."""
    return result_to_object(load_result(result_dir), result_dir, limit_margin, name)
