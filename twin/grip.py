"""The collision of a part's handle (``twin.collision`` step 2): hulls of its own for the part of the
protrusion in front of the outer face, leaving the gap behind it free for fingers, or a box of the handle's
measured size where the mesh lacks it (a thin bar the fusion smoothed away)."""
from __future__ import annotations

import numpy as np
import trimesh

from twin.convex import convex_hull
from twin.model import Handle


def handle_hulls(m: trimesh.Trimesh, h: Handle, tol: float) -> tuple[np.ndarray, list]:
    """([F] bool: the faces of the handle's protrusion, [hull]) for a handle given in the mesh's frame. The
    outer face's level is read off the mesh around the handle's footprint; the protrusion is what lies in
    front of it by more than ``tol`` within the footprint (``length`` × ``width``, plus 2 tol), and its
    hull keeps only the front half of the protrusion's height (at least 2 tol), so a finger fits behind.
    No protrusion taller than 2 tol, too few of its points in that front half to hull, or a hull the line
    through the site along the approach misses (a fragment of the bar): the handle's measured box
    (``measured_handle_box``)."""
    a = np.asarray(h.approach, float) / np.linalg.norm(h.approach)
    x = np.asarray(h.axis, float) - a * float(np.dot(h.axis, a))
    x /= max(np.linalg.norm(x), 1e-12)
    y = np.cross(a, x)
    rel = np.asarray(m.vertices) - np.asarray(h.position, float)  # [V, 3]
    hv, xv, yv = rel @ a, rel @ x, rel @ y  # [V] height (into the face), across, along the handle
    hx, hy = 0.5 * float(h.width) + 2 * tol, 0.5 * float(h.length) + 2 * tol
    foot = (np.abs(xv) <= hx) & (np.abs(yv) <= hy)
    ring = ~foot & (np.abs(xv) <= hx + 10 * tol) & (np.abs(yv) <= hy + 10 * tol) & (hv > -4 * tol)
    none = np.zeros(len(m.faces), bool), []
    if ring.sum() < 10 or foot.sum() < 4:
        return none
    face = float(np.percentile(hv[ring], 5)) + tol  # the outer face around the handle (nearest level)
    pro = foot & (hv < face - tol)  # [V]
    if pro.sum() < 4 or face - hv[pro].min() < 2 * tol:
        return none[0], measured_handle_box(h, (a, x, y), tol)
    faces = pro[np.asarray(m.faces)].all(axis=1)
    keep = pro & (hv <= face - max(2 * tol, 0.5 * (face - hv[pro].min())))
    box = measured_handle_box(h, (a, x, y), tol)  # too few points in front to hull: the handle as measured
    if keep.sum() < 4:
        return faces, box
    try:
        hull = convex_hull(np.asarray(m.vertices)[keep])
    except Exception:  # noqa: BLE001 - qhull on a flat set of points
        return faces, box
    if hull.volume <= 0 or not _on_approach(hull, np.asarray(h.position, float), a):
        return faces, box  # a fragment of the handle, off the line a finger comes in along
    return faces, [hull]


def _on_approach(hull: trimesh.Trimesh, p: np.ndarray, a: np.ndarray) -> bool:
    """Whether the line through the handle's site ``p`` [3] along its approach ``a`` [3] meets the convex
    ``hull`` (the finger that grasps it comes in along that line)."""
    lo, hi = -np.inf, np.inf
    for n, d in zip(hull.face_normals, np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])):
        na, rest = float(n @ a), float(d - n @ p)  # inside: t (n·a) <= d - n·p
        if abs(na) < 1e-12:
            if rest < 0:
                return False
        elif na > 0:
            hi = min(hi, rest / na)
        else:
            lo = max(lo, rest / na)
    return lo <= hi


def measured_handle_box(h: Handle, frame: tuple, tol: float) -> list:
    """[box] over the front half of a handle the mesh lacks (found from the surfels: a bar the fusion smoothed
    away), of its measured width x length x standoff in ``frame`` (approach, across, along), the width and
    length at least 2 ``tol`` (a bar measured thinner than that is still a bar to close fingers on); [] when
    it stands off less than 2 ``tol`` ('far_edge': standoff 0). Without it the fingers would close on air."""
    a, x, y = frame
    depth = 0.5 * float(h.standoff)
    if depth < tol:
        return []
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.stack([x, y, a], 1), np.asarray(h.position, float) + 0.5 * depth * a
    return [trimesh.creation.box(extents=[max(float(h.width), 2 * tol), max(float(h.length), 2 * tol), depth],
                                 transform=T)]
