"""Completion of prismatic parts into space no camera saw (numpy + trimesh).

A drawer is pulled out only part of its depth, so the back of its box is inside the carcass in both
states and no view ever sees it: the fused part mesh stops where the part enters the static body.
A prismatic part moves along its axis, so what lies behind that entry is, for the common case, more
of the same cross-section. The completion sweeps the part's cross-section along the slide axis,
slice by slice, for as long as the swept surface stays in space that every view of *both* states
reports as hidden (behind an observed surface), and never beyond the static body's own extent along
the axis. It then closes the sweep with a cap (the convex hull of the cross-section).

Slices within the margin of the seen end are not tested (rays graze the part's own edge there).
The sweep stops at the first of ``complete_free_run`` consecutive slices that each have more than
``complete_free_frac`` of their points seen through (gear.freespace) by at least
``complete_free_views`` views of either state. Both directions along the axis are tried; towards the
front the first slice is already in free space, so nothing is added there. A part that is fully seen
in one state (a sliding panel, a tray pulled all the way out) is left as it is for the same reason.

The swept vertices carry alpha ``gear.io.result.UNSEEN_ALPHA``: the exported asset uses them for
collision and inertia (a box that holds what is put in it), not for its visual mesh (no camera saw
them, and behind a hole in the static mesh they would show). Only captured depth and the part's own
motion are used; the sweep length and why it stopped are recorded in the result. Settings: the
``complete_*`` fields of gear.mesh.MeshSettings.
"""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, cKDTree
from trimesh.intersections import mesh_plane

from gear.freespace import DepthViews, seen_through
from gear.io.result import UNSEEN_ALPHA
from gear.mesh.tsdf import MeshSettings


def _section(mesh: trimesh.Trimesh, e: np.ndarray, at: float):
    """Segments [M, 2, 3] of the mesh's cross-section with the plane x . e = at."""
    return mesh_plane(mesh, e, e * at)


def _profile_points(segments: np.ndarray, spacing: float) -> np.ndarray:
    """[P, 3] points every ``spacing`` along the section segments."""
    pts = [segments[:, 0]]
    length = np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1)
    for seg, n in zip(segments, np.ceil(length / spacing).astype(int)):
        if n > 1:
            t = np.arange(1, n)[:, None] / n
            pts.append(seg[0] + t * (seg[1] - seg[0]))
    return np.concatenate(pts)


def _pick_section(mesh: trimesh.Trimesh, e: np.ndarray, voxel: float, s: MeshSettings):
    """(position along e, segments, end of the seen surface along e) of the cross-section the sweep
    starts from, or None."""
    u = mesh.vertices @ e
    u_end, u_lo = float(np.quantile(u, 0.995)), float(u.min())
    n = int(min(400, (u_end - u_lo) / 2 / voxel))
    if n < 3:
        return None
    at = u_end - voxel * np.arange(1, n + 1)
    sections = [_section(mesh, e, a) for a in at]  # [n] x [M, 2, 3]
    lengths = np.array([np.linalg.norm(g[:, 1] - g[:, 0], axis=1).sum() if len(g) else 0.0 for g in sections])
    ref = float(np.median(lengths))
    if ref <= 0:
        return None
    i = int(np.argmax(lengths >= s.complete_section_frac * ref))
    return float(at[i]), sections[i], u_end


def _sweep_mesh(segments: np.ndarray, e: np.ndarray, length: float, colors_from: trimesh.Trimesh) -> trimesh.Trimesh:
    """Triangles of the section swept by ``length`` along e, closed by the convex hull cap."""
    a, b = segments[:, 0], segments[:, 1]
    m = len(a)
    verts = np.concatenate([a, b, b + length * e, a + length * e])
    idx = np.arange(m)
    faces = np.concatenate([np.stack([idx, idx + m, idx + 2 * m], 1), np.stack([idx, idx + 2 * m, idx + 3 * m], 1)])
    # cap: hull of the section in the plane, at the end of the sweep
    e1 = np.cross(e, [1.0, 0, 0] if abs(e[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e, e1)
    ends = np.concatenate([a, b]) + length * e
    uv = np.stack([ends @ e1, ends @ e2], 1)
    try:
        hull = ConvexHull(uv).vertices
    except Exception:  # degenerate (collinear) section: no cap
        hull = np.zeros(0, int)
    if len(hull) >= 3:
        base = len(verts)
        verts = np.concatenate([verts, ends[hull]])
        fan = np.stack([np.full(len(hull) - 2, base), base + np.arange(1, len(hull) - 1), base + np.arange(2, len(hull))], 1)
        faces = np.concatenate([faces, fan])
    _, nearest = cKDTree(colors_from.vertices).query(verts)
    cols = np.asarray(colors_from.visual.vertex_colors)[nearest].copy()  # [V, 4] RGBA
    cols[:, 3] = UNSEEN_ALPHA  # never seen: the export keeps it out of the visual mesh
    return trimesh.Trimesh(verts, faces, vertex_colors=cols, process=False)


def _sweep_length(segments: np.ndarray, e: np.ndarray, at: float, end: float, n: int,
                  views: tuple[DepthViews, DepthViews], T_other: np.ndarray, margin: float, voxel: float,
                  s: MeshSettings) -> tuple[float, str]:
    """(length, why it stopped) of the sweep of the section ``segments`` [M, 2, 3] at ``at`` along e, over
    at most ``n`` slices one voxel apart: up to the first run of slices seen through in either state."""
    prof = _profile_points(segments, voxel)  # [P, 3]
    steps = voxel * np.arange(1, min(n, 4000) + 1)
    pts = (prof[None] + steps[:, None, None] * e).reshape(-1, 3)  # [S * P, 3]
    bad = np.zeros(len(pts), bool)
    for v, T in zip(views, (np.eye(4), T_other)):
        q = pts @ T[:3, :3].T + T[:3, 3]
        bad |= seen_through(q, v, margin) >= s.complete_free_views
    frac = bad.reshape(len(steps), len(prof)).mean(1)  # [S] seen-through fraction per slice
    # within a margin of the seen end, rays graze the part's own edge: no evidence there
    frac[at + steps <= end + margin] = 0.0
    # a run of slices, not one: a ray grazing between two nearby surfaces can see past a lone slice
    run = max(1, int(s.complete_free_run))
    over_one = np.r_[frac > s.complete_free_frac, np.ones(run - 1, bool)]
    over = np.flatnonzero(np.lib.stride_tricks.sliding_window_view(over_one, run).all(1))
    k = int(over[0]) if len(over) else len(steps)
    length = float(steps[k - 1]) if k > 0 else 0.0
    return length, ("free space" if len(over) else "static body extent")


def complete_prismatic(mesh: trimesh.Trimesh, axis: np.ndarray, T_other: np.ndarray,
                       views: tuple[DepthViews, DepthViews], static_points: np.ndarray, scale: float, voxel: float,
                       s: MeshSettings) -> tuple[trimesh.Trimesh, list[dict]]:
    """Sweep-complete one prismatic part.

    ``mesh``: the part's fused trimesh in the canonical frame; ``axis`` [3] its slide direction;
    ``T_other`` [4, 4] its motion canonical -> other state; ``views``: (canonical, other) observed
    depth; ``static_points`` [S, 3] the static part's canonical surfel centres (bounds the sweep);
    ``scale`` the bounding diagonal; ``voxel`` the TSDF voxel; ``s`` gear.mesh.MeshSettings (its
    ``complete_*`` fields). Returns (mesh, record): the completed mesh (the input when nothing was
    added) and what was done in each direction."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    t = np.asarray(T_other, dtype=np.float64)[:3, 3]
    margin = s.complete_margin_frac * scale
    record, added = [], []
    seen = float(np.ptp(mesh.vertices @ axis))  # extent of the fused surface along the axis
    for sign in (1.0, -1.0):
        e = sign * axis
        picked = _pick_section(mesh, e, voxel, s)
        if picked is None or not len(picked[1]):
            record.append({"direction": e.tolist(), "length": 0.0, "stopped": "no cross-section"})
            continue
        at, segments, end = picked
        # the sweep never leaves the static body's extent along e, in either state
        deepest = at + max(0.0, float(t @ e))
        room = float(np.quantile(static_points @ e, 0.999)) - deepest if len(static_points) else 0.0
        n = int(np.floor(room / voxel))
        if n < 1:
            record.append({"direction": e.tolist(), "length": 0.0, "stopped": "outside the static body"})
            continue
        length, stopped = _sweep_length(segments, e, at, end, n, views, T_other, margin, voxel, s)
        if length < s.complete_min_voxels * voxel:
            record.append({"direction": e.tolist(), "length": 0.0, "stopped": stopped})
            continue
        added.append(_sweep_mesh(segments, e, length, mesh))
        record.append({"direction": e.tolist(), "length": length, "stopped": stopped,
                       "section_at": at, "section_segments": int(len(segments))})
    for r in record:
        r["seen_extent"] = seen
    if not added:
        return mesh, record
    return trimesh.util.concatenate([mesh] + added), record
