"""Planar parts: PCA aspect ratio, plane fits, and the rotation about the intersection line of a
part's planes in the two states (the seed's structure-aware init)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear.maths import rotation_about_line


@dataclass(frozen=True)
class Plane:
    """A least-squares plane through a point set."""

    normal: np.ndarray
    """[3] unit normal (smallest principal direction)."""
    point: np.ndarray
    """[3] centroid of the points."""
    aspect: float
    """sqrt(λ_mid / λ_min) of the point covariance: > 3 means planar in the seed's test."""


def fit_plane(points: np.ndarray) -> Plane:
    """PCA plane of [N, 3] points (N >= 3)."""
    c = points.mean(0)
    w, V = np.linalg.eigh(np.cov((points - c).T))  # ascending eigenvalues
    w = np.maximum(w, 1e-18)
    return Plane(normal=V[:, 0], point=c, aspect=float(np.sqrt(w[1] / w[0])))


def plane_intersection(p0: Plane, p1: Plane, min_angle_deg: float = 5.0):
    """Line where two planes meet: (direction [3], point [3]) or None when they are near parallel.
    The point is the one closest to the midpoint of the two centroids."""
    d = np.cross(p0.normal, p1.normal)
    s = float(np.linalg.norm(d))
    if s < np.sin(np.radians(min_angle_deg)):
        return None
    d = d / s
    # Solve n0·x = n0·p0, n1·x = n1·p1, d·x = d·m (closest to the midpoint m along the line).
    m = 0.5 * (p0.point + p1.point)
    A = np.stack([p0.normal, p1.normal, d])
    b = np.array([p0.normal @ p0.point, p1.normal @ p1.point, d @ m])
    return d, np.linalg.solve(A, b)


def plane_hinge_candidates(src: np.ndarray, dst: np.ndarray) -> list[np.ndarray]:
    """Rotations about the intersection line of the planes of ``src`` (canonical) and ``dst`` (other
    state) taking the first plane onto the second: both signs of the dihedral angle and its
    supplement (the part may face either way). Empty when the planes are parallel."""
    p0, p1 = fit_plane(src), fit_plane(dst)
    line = plane_intersection(p0, p1)
    if line is None:
        return []
    d, o = line
    ang = float(np.arccos(np.clip(abs(p0.normal @ p1.normal), -1.0, 1.0)))
    return [rotation_about_line(d, o, a) for a in (ang, -ang, np.pi - ang, ang - np.pi)]
