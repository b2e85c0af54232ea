"""Convex solids as half-space sets: a convex mesh's planes, and the solid where several such sets hold at
once (the overlap of two collision hulls, a slab box trimmed to the hull of its points)."""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection


def halfspaces(solid) -> np.ndarray:
    """[F, 4] (n, -n·p) of a convex solid's faces: n·x + d <= 0 inside."""
    n = np.asarray(solid.face_normals, np.float64)
    p = np.asarray(solid.triangles_center, np.float64)
    return np.concatenate([n, -(n * p).sum(1, keepdims=True)], axis=1)


def convex_intersection(sets: list[np.ndarray], rel_min: float = 1e-6) -> trimesh.Trimesh | None:
    """The convex solid where all the half-space sets ([F, 4], n·x + d <= 0) hold, or None when it is empty
    or thinner than ``rel_min`` of its extent."""
    H = np.concatenate(sets)  # [F, 4]
    norms = np.linalg.norm(H[:, :3], axis=1)
    # Chebyshev centre: the deepest point, maximize r with n·x + r |n| <= -d
    res = linprog(np.r_[0.0, 0.0, 0.0, -1.0], A_ub=np.c_[H[:, :3], norms], b_ub=-H[:, 3],
                  bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if res.status != 0 or res.x[3] <= 0:
        return None
    centre, r = res.x[:3], res.x[3]
    try:
        pts = HalfspaceIntersection(H, centre).intersections
        hull = trimesh.convex.convex_hull(pts)
    except Exception:  # noqa: BLE001 - qhull on a sliver: it holds no volume worth counting
        return None
    if hull.extents is None or len(hull.faces) < 4:  # qhull gave back nothing solid (a sliver)
        return None
    if r < rel_min * float(np.linalg.norm(hull.extents)) or not hull.volume > 0:
        return None
    return hull


def convex_hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of points [N, 3] (qhull), outward facing."""
    h = trimesh.convex.convex_hull(np.asarray(points, np.float64))
    h.fix_normals()
    return h
