"""Mass properties of a part: mass from volume × density (or a share of a given total mass), centre
of mass and inertia tensor, made physically valid for MuJoCo and PyBullet.

Volume comes from the visual mesh when it is watertight and consistently wound; otherwise (typical
for reconstructed TSDF meshes, open where no view saw) from the solid the collision decomposition
describes: the union of its convex pieces (slab boxes, handle and leftover hulls), their overlaps taken
out by inclusion-exclusion (``unit_density_properties``), or the convex hull when there are no hulls.
Which source was used is returned so it can be reported.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh

from twin.convex import convex_intersection, halfspaces
from twin.meshes import solid_components

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Inertial:
    """Mass properties in the frame the meshes were given in."""

    mass: float
    """Mass (kg with metre scene units)."""
    com: np.ndarray
    """[3] centre of mass."""
    inertia: np.ndarray
    """[3, 3] inertia tensor about the centre of mass, axes of the input frame."""
    volume: float
    """Volume the mass was derived from."""
    source: str
    """'mesh', 'hulls' or 'convex_hull'."""

    def about(self, point: np.ndarray) -> np.ndarray:
        """[3, 3] inertia tensor about ``point`` (parallel-axis theorem)."""
        return shift_inertia(self.inertia, self.mass, np.asarray(point, np.float64) - self.com)


def shift_inertia(I_com: np.ndarray, mass: float, d: np.ndarray) -> np.ndarray:
    """[3, 3] inertia about a point displaced by ``d`` [3] from the centre of mass."""
    d = np.asarray(d, np.float64)
    return I_com + mass * (float(d @ d) * np.eye(3) - np.outer(d, d))


def volume_source(mesh, hulls) -> tuple[str, list]:
    """Which solids define the volume: ('mesh', closed pieces) when every piece of the mesh is watertight
    with positive volume, else
    ('hulls', hulls) or ('convex_hull', [hull of mesh])."""
    pieces = solid_components(mesh)
    if pieces and all(p.is_watertight and p.is_winding_consistent and p.volume > 0 for p in pieces):
        return "mesh", pieces
    if hulls:
        return "hulls", list(hulls)
    return "convex_hull", [mesh.convex_hull]


def unit_density_properties(solids: list, overlaps: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """(volume, com [3], inertia about com [3, 3]) of the union of convex ``solids`` at density 1. With
    ``overlaps`` the pieces' pairwise and triple intersections are taken out by inclusion-exclusion (slab
    boxes overlap where panels meet; four or more pieces rarely share a point); without, pieces are summed."""
    terms = [(1.0, s) for s in solids]
    if overlaps and len(solids) > 1:
        terms += [(sign, piece) for sign, piece in intersection_terms(solids)]
    vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for sign, s in terms:
        v = float(s.volume)
        if not np.isfinite(v) or v <= 0:
            continue
        c = np.asarray(s.center_mass, np.float64)
        vol += sign * v
        first += sign * v * c
        second += sign * shift_inertia(np.asarray(s.moment_inertia, np.float64), v, -c)  # about the origin
    if not vol > 0:
        raise ValueError("no solid with positive volume")
    com = first / vol
    return vol, com, shift_inertia(second, -vol, -com)  # parallel axis back from the origin to the com


def intersection_terms(solids: list) -> list[tuple[float, trimesh.Trimesh]]:
    """(-1, A ∩ B) for every overlapping pair and (+1, A ∩ B ∩ C) for every overlapping triple of convex
    solids: the inclusion-exclusion corrections of their union."""
    boxes = [np.asarray(s.bounds, np.float64) for s in solids]
    planes = [halfspaces(s) for s in solids]

    def meets(ids) -> bool:
        lo = np.max([boxes[i][0] for i in ids], axis=0)
        hi = np.min([boxes[i][1] for i in ids], axis=0)
        return bool((hi > lo).all())

    out = []
    pairs = [(i, j) for i in range(len(solids)) for j in range(i + 1, len(solids)) if meets((i, j))]
    cut = {}
    for i, j in pairs:
        cut[(i, j)] = convex_intersection([planes[i], planes[j]])
        if cut[(i, j)] is not None:
            out.append((-1.0, cut[(i, j)]))
    for i, j in pairs:
        for k in range(j + 1, len(solids)):
            if cut.get((i, j)) is None or cut.get((i, k)) is None or cut.get((j, k)) is None:
                continue
            piece = convex_intersection([planes[i], planes[j], planes[k]])
            if piece is not None:
                out.append((1.0, piece))
    return out


def part_inertial(mesh, hulls, density: float, mass: float | None = None, rel_min: float = 1e-3) -> Inertial:
    """Mass properties of one part. ``mass`` given: use it (density ignored); otherwise volume × density."""
    source, solids = volume_source(mesh, hulls)
    convex = source != "mesh" or all(_is_convex(p) for p in solids)  # only convex pieces' overlaps are exact
    vol, com, I1 = unit_density_properties(solids, overlaps=convex)
    m = float(mass) if mass is not None else float(density) * vol
    if not np.isfinite(m) or m <= 0:
        raise ValueError(f"non-positive mass {m} (density {density}, volume {vol})")
    I = I1 * (m / vol)
    return Inertial(m, com, make_physical(I, rel_min), vol, source)


def _is_convex(solid) -> bool:
    try:
        return bool(solid.is_convex)
    except Exception:  # noqa: BLE001 - trimesh raises on odd meshes: then treat it as not convex
        return False


def make_physical(I: np.ndarray, rel_min: float = 1e-3) -> np.ndarray:
    """[3, 3] symmetric, positive definite and satisfying the triangle inequality (A + B >= C for the
    principal moments, with a relative margin). Eigenvalues below ``rel_min`` × the largest are raised."""
    I = 0.5 * (I + I.T)
    w, R = np.linalg.eigh(I)  # ascending
    top = max(float(w.max()), 1e-30)
    w = np.maximum(w, rel_min * top)
    # principal moments sorted a <= b <= c: need a + b >= c; raise a and b equally if not
    a, b, c = w
    margin = 1.0 + 1e-6
    if a + b < c * margin:
        extra = 0.5 * (c * margin - a - b)
        a, b = a + extra, b + extra
    w = np.array([a, b, c])
    out = R @ np.diag(w) @ R.T
    return 0.5 * (out + out.T)


def is_physical(I: np.ndarray, tol: float = 1e-9) -> bool:
    """True when I is symmetric positive definite and its principal moments obey A + B >= C."""
    if not np.allclose(I, I.T, atol=tol * max(1.0, float(np.abs(I).max()))):
        return False
    w = np.linalg.eigvalsh(I)
    return bool(w.min() > 0 and w[0] + w[1] >= w[2] * (1 - tol))
