"""Closed state and grasp handle of each movable part, from the part meshes (no ground truth).

Closed state: of the two observed states, the one in which the part is nearest the static body — the
larger share of its mesh vertices inside the static mesh's bounding box or within a small distance of the
static surface (a drawer pushed in, a door shut); a near tie goes to the smaller median distance.

Handle, on the part's mesh in its closed state:
1. the outward direction n: a drawer's opening direction; for a hinged part the mean velocity of its
   vertices when it starts to open (a door's far edge moves out of the carcass), turned round when the
   static body lies in front of it and not behind (a lid flipped by 180° has no sign of its own), and
   refined to the normal of the largest flat patch facing that way (a seeded RANSAC: neither a smeared
   edge nor a mislabelled patch of another part tilts it);
2. the outer face: the highest (along n) flat level that holds a large share of the faces facing that
   way, as far as its largest connected piece reaches; the part's other free sides (no static body in
   front, e.g. a chest lid's front skirt) are searched next, larger first, when they are real faces;
3. protrusions: vertices (and the part's surfels, ``surfel_evidence``) in front of the face that stand
   off it by more than ``high_frac`` and less than ``max_frac`` of the part size, linked when closer than ``link_frac`` (a bar whose middle the
   fusion flattened stays one piece); the cluster with the largest area is the handle. Its top (above
   ``top_frac`` of its height) gives the in-face centre, ``axis`` (the bar's thin in-face direction),
   ``width`` (the thickness there) and ``length`` (the long extent); ``standoff`` is its height above
   the face, and the grasp point sits at that height (the fusion rounds a thin bar down to about its
   middle); ``approach = -n``;
4. no protrusion ('far_edge'): for a hinged part the outer-face point farthest from the hinge line at
   the face's mid-height (set in from the edge), for a sliding part the centre of its front face (the
   largest free side: a drawer's front, a sliding panel's face); the fingers close along the face, not
   across its edge, so both pads rest on it.
A sliding panel (``panel_frac``) is searched on its broad faces only: the face it slides toward is its thin
end edge, which abuts the carcass when shut, and a track or a seam there reads as a protrusion.
Every threshold is a fraction of the part's size (the diagonal of its robust bounds).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from gear.io.result import HandleResult, JointResult
from gear.maths import robust_bounds, unit
from gear.mesh.handle_faces import OuterFace, candidate_faces, in_face_basis, panel_normal, vertex_area
from gear.mesh.handle_settings import HandleSettings


_MIN_FACES = 20  # a part mesh with fewer triangles has no face to find a handle on


def closed_state(part: dict[str, trimesh.Trimesh], static: np.ndarray, scale: float,
                 s: HandleSettings = HandleSettings()) -> tuple[str, dict]:
    """The state (a key of ``part``: state -> mesh) in which the part is nearest ``static`` [S, 3], and
    the per-state scores {state: {'near': share, 'median': distance}}."""
    tol = s.closed_near_frac * scale
    lo, hi = robust_bounds(static)
    tree = cKDTree(static)
    scores = {}
    for state, mesh in part.items():
        v = np.asarray(mesh.vertices, np.float64)  # [V, 3]
        d, _ = tree.query(v)  # [V]
        inside = np.all((v > lo - tol) & (v < hi + tol), axis=1)  # [V]
        scores[state] = {"near": float(np.mean(inside | (d < tol))), "median": float(np.median(d))}
    order = sorted(scores, key=lambda k: -scores[k]["near"])
    best = order[0]
    if len(order) > 1 and scores[order[0]]["near"] - scores[order[1]]["near"] < s.closed_tie:
        best = min(order[:2], key=lambda k: scores[k]["median"])
    return best, scores


def outward_direction(points: np.ndarray, joint_type: str, axis, origin, opening: float) -> np.ndarray:
    """[3] unit direction in which the part leaves the static body as it starts to open; ``opening`` is
    the sign of the joint's motion from the closed to the open state."""
    a = unit(np.asarray(axis, np.float64)) * np.sign(opening)
    if joint_type == "prismatic":
        return a
    v = np.cross(a, np.asarray(points, np.float64) - np.asarray(origin, np.float64))  # [V, 3] velocities
    return unit(v.sum(0))


def evidence_points(mesh: trimesh.Trimesh, extra: tuple | None) -> tuple[np.ndarray, np.ndarray]:
    """(points [V + P, 3], area [V + P]): the mesh vertices with their share of the surface, then the
    ``extra`` (points [P, 3], area [P]) when given (the part's surfels)."""
    v, area = np.asarray(mesh.vertices, np.float64), vertex_area(mesh)
    if extra is None or len(extra[0]) == 0:
        return v, area
    return np.concatenate([v, np.asarray(extra[0], np.float64)]), np.concatenate([area, np.asarray(extra[1], np.float64)])


def protrusion(v: np.ndarray, v_area: np.ndarray, face: OuterFace,
               s: HandleSettings = HandleSettings()) -> np.ndarray | None:
    """Indices [M] into the points ``v`` [V, 3] (each standing for ``v_area`` [V] of surface:
    ``evidence_points``) of the largest protrusion off ``face``, or None when nothing stands off it enough."""
    if len(face.points) < 3:
        return None
    dh = v @ face.normal - face.level  # [V] height above the face
    basis = np.stack(in_face_basis(face.normal), 1)  # [3, 2]
    lo, hi = np.quantile(face.points @ basis, [0.001, 0.999], axis=0)  # [2] each: the face's extent
    uv = v @ basis  # [V, 2]
    over = np.all((uv >= lo) & (uv <= hi), axis=1)  # [V] in front of the face, not beside it
    if not over.any() or np.quantile(dh[over], 0.999) > s.max_frac * face.size:
        return None  # much of the part lies beyond this level: it is not an outer face
    idx = np.flatnonzero(over & (dh > s.high_frac * face.size) & (dh < s.max_frac * face.size))  # [C]
    if len(idx) < 3:
        return None
    pairs = cKDTree(v[idx]).query_pairs(s.link_frac * face.size, output_type="ndarray")  # [E, 2]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(idx), len(idx)))
    _, lab = connected_components(graph, directed=False)  # [C]
    comp_area = np.bincount(lab, weights=v_area[idx])  # [K] area per protrusion
    best = int(np.argmax(comp_area))
    if comp_area[best] < (s.min_area_frac * face.size) ** 2:
        return None
    return idx[lab == best]


def protrusion_handle(v: np.ndarray, face: OuterFace, s: HandleSettings = HandleSettings()) -> dict:
    """Grasp frame of the protrusion vertices ``v`` [M >= 3, 3] on ``face``: its top (standing off more than
    ``top_frac`` of its height; the whole protrusion when that is under three vertices) gives the in-face
    centre, the bar direction (principal axis) and extents."""
    n = face.normal
    dh = v @ n - face.level  # [M]
    standoff = float(np.quantile(dh, 0.95))
    top = v[dh >= s.top_frac * standoff]  # [T, 3] the bar / knob head, not the smear below it
    if len(top) < 3:  # a head of one or two vertices (a spike of a small fused protrusion) has no in-face shape
        top = v
    u, w = in_face_basis(n)
    uv = top @ np.stack([u, w], 1)  # [T, 2]
    lo, hi = np.quantile(uv, [0.02, 0.98], axis=0)
    centre_uv = 0.5 * (lo + hi)
    _, _, vt = np.linalg.svd(uv - uv.mean(0), full_matrices=True)  # [2, 2] even for one or two vertices
    major, minor = vt[0], vt[1]  # [2] in-face directions: along the bar, across it
    width, length = (float(np.subtract(*np.quantile((uv - centre_uv) @ d, [0.98, 0.02]))) for d in (minor, major))
    depth = face.level + standoff  # the fused top: the fusion rounds a thin bar down to about its middle
    position = centre_uv[0] * u + centre_uv[1] * w + depth * n
    axis = unit(minor[0] * u + minor[1] * w)
    return dict(position=position, approach=-n, axis=axis, width=width, length=length, standoff=standoff,
                source="protrusion")


def far_edge_handle(mesh: trimesh.Trimesh, face: OuterFace, joint_type: str, axis, origin,
                    s: HandleSettings = HandleSettings()) -> dict:
    """Grasp frame without a protrusion: the outer-face point farthest from the hinge line at the face's
    mid-height, set in by ``edge_inset_frac`` (hinged), or the front face's centre (sliding).

    There is nothing to pinch, so the fingers close along the face's long side (for a hinged part: along the
    free edge) and both pads come down side by side on the face; closing across the edge instead would leave
    one pad hanging past it. ``width`` is the slab's thickness there (how far the pads stand apart at first)."""
    n, p = face.normal, face.points  # [M, 3]
    v = np.asarray(mesh.vertices, np.float64)
    if joint_type == "prismatic":
        lo, hi = robust_bounds(p)
        c = 0.5 * (lo + hi)
        position = c + (face.level - c @ n) * n
        u, w = in_face_basis(n)
        ext_u, ext_w = (np.ptp(p @ d) for d in (u, w))
        close = u if ext_u >= ext_w else w  # along the face's long side: both pads stay on it
    else:
        a, o = unit(np.asarray(axis, np.float64)), np.asarray(origin, np.float64)
        a = unit(a - (a @ n) * n)  # the hinge direction in the face
        t_lo, t_hi = robust_bounds(np.c_[(p - o) @ a, np.zeros((len(p), 2))])[:, 0]  # the face's extent along it
        across = unit(np.cross(n, a))
        across = across * np.sign(np.mean((p - o) @ across) or 1.0)  # in-face, away from the hinge
        r_far = float(robust_bounds(np.c_[(p - o) @ across, np.zeros((len(p), 2))])[1, 0])
        position = o + 0.5 * (t_lo + t_hi) * a + (r_far - s.edge_inset_frac * face.size) * across
        position = position + (face.level - position @ n) * n  # mid-height, at the free edge, on the face
        close = a  # along the free edge, not across it
    local = np.linalg.norm(v - position, axis=1) < s.pinch_radius_frac * face.size  # [V] the part around it
    width = float(np.ptp(v[local] @ n)) if local.sum() >= 2 else 0.0  # the slab's thickness there
    return dict(position=position, approach=-n, axis=unit(close), width=width, length=0.0, standoff=0.0,
                source="far_edge")


def part_handle(mesh: trimesh.Trimesh, joint: JointResult, closed: str, static: np.ndarray,
                s: HandleSettings = HandleSettings(), extra: tuple | None = None):
    """(grasp frame dict in the closed state's world frame or None, evidence) of one part whose mesh ``mesh`` is
    in state ``closed``, next to the static body's vertices ``static`` [S, 3]; the joint's axis line is the
    same in both states (its own motion keeps it). ``extra`` (points [P, 3] in the same state, area [P])
    joins the protrusion search."""
    other = [k for k in joint.state_values if k != closed]
    opening = joint.state_values[other[0]] - joint.state_values[closed] if other else 1.0
    n0 = outward_direction(mesh.vertices, joint.type, joint.axis, joint.origin, opening or 1.0)
    thin = panel_normal(np.asarray(mesh.vertices, np.float64), joint, s)
    if thin is not None:  # a sliding panel: its handle is on a broad face, not on the end edge it slides to
        n0 = thin
    faces = candidate_faces(mesh, joint, n0, static, s, sides=thin is None)
    if len(faces[0].points) < 3:
        return None, {"source": None, "note": "no outer face found"}
    pts, area = evidence_points(mesh, extra)  # [V (+ P), 3], [V (+ P)]
    found = next(((f, i) for f in faces if (i := protrusion(pts, area, f, s)) is not None), None)
    if found is not None:
        face, idx = found
        frame = protrusion_handle(pts[idx], face, s)
    else:  # a drawer's front is its outer face; a sliding panel's is its largest free side
        face, idx = (faces[0] if joint.type == "revolute" else max(faces, key=lambda f: f.area)), None
        frame = far_edge_handle(mesh, face, joint.type, joint.axis, joint.origin, s)
    evidence = {"normal": face.normal.tolist(), "face_level": face.level, "part_size": face.size,
                "sides_searched": len(faces), "protrusion_vertices": 0 if idx is None else int(len(idx)),
                "source": frame["source"]}
    return frame, evidence


def _moved(frame: dict, T: np.ndarray) -> dict:
    """``frame`` with its point and directions moved by the rigid motion ``T`` [4, 4]."""
    R, t = T[:3, :3], T[:3, 3]
    out = dict(frame, position=R @ frame["position"] + t)
    out.update(approach=R @ frame["approach"], axis=R @ frame["axis"])
    return out


def find_handles(joints, meshes: dict, canonical: str, scale: float, s: HandleSettings = HandleSettings(),
                 surfels: dict | None = None):
    """Closed state and handle of every joint's part. ``meshes`` {(part, state): trimesh} (part 0 the
    static body); ``surfels`` {part: (centres [P, 3] in the canonical state, area × opacity [P])} join the
    protrusion search when ``s.surfel_evidence``; handles are returned in the ``canonical`` state's world
    frame.

    Returns (joints with ``closed_state`` set, HandleResults, evidence {part name: record})."""
    static = np.asarray(meshes[(0, canonical)].vertices, np.float64) if (0, canonical) in meshes else None
    out_joints, handles, evidence = [], [], {}
    for j in joints:
        states = {st: m for (k, st), m in meshes.items() if k == j.part and len(m.faces) >= _MIN_FACES}
        if static is None or not states:
            out_joints.append(j)
            continue
        closed, scores = closed_state(states, static, scale, s)
        out_joints.append(dataclasses.replace(j, closed_state=closed))
        extra = (surfels or {}).get(j.part) if s.surfel_evidence else None
        if extra is not None and closed != canonical:
            T = np.asarray(j.transform, np.float64)  # canonical -> the other state
            extra = (np.asarray(extra[0], np.float64) @ T[:3, :3].T + T[:3, 3], extra[1])
        frame, rec = part_handle(states[closed], j, closed, static, s, extra)
        evidence[f"dynamic_{j.part}"] = {"closed_state": closed, "closed_scores": scores, **rec}
        if frame is None:
            continue
        if closed != canonical:  # the closed mesh is the canonical one moved by the joint's motion
            frame = _moved(frame, np.linalg.inv(np.asarray(j.transform, np.float64)))
        handles.append(HandleResult(part=j.part, position=tuple(map(float, frame["position"])),
                                    approach=tuple(map(float, frame["approach"])),
                                    axis=tuple(map(float, frame["axis"])), width=float(frame["width"]),
                                    length=float(frame["length"]), standoff=float(frame["standoff"]),
                                    source=frame["source"]))
    return out_joints, tuple(handles), evidence
