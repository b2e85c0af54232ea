"""Planar parts and joint guesses: PCA aspect ratio, plane fits, the rotation about the intersection
line of a part's planes in the two states (the seed's structure-aware init), and joint parameters
read off a rigid transform."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear.init.registration import axis_angle_matrix, rotation_angle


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


def rotation_about_line(direction: np.ndarray, point: np.ndarray, angle: float) -> np.ndarray:
    """[4, 4] rotation by ``angle`` radians about the line (point, direction)."""
    R = axis_angle_matrix(direction, angle)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = point - R @ point
    return T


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


@dataclass(frozen=True)
class JointGuess:
    """Joint parameters read off one rigid transform (canonical -> other)."""

    type: str
    """'revolute' or 'prismatic'."""
    axis: np.ndarray
    """[3] unit axis (revolute: rotation axis; prismatic: translation direction)."""
    origin: np.ndarray
    """[3] revolute: point on the axis closest to the part centre; prismatic: the part centre."""
    amount: float
    """Revolute: angle in degrees; prismatic: translation length in scene units."""


def joint_from_transform(T: np.ndarray, center: np.ndarray, prismatic_below_deg: float) -> JointGuess:
    """Revolute when the rotation angle is at least ``prismatic_below_deg`` degrees, else prismatic."""
    R, t = T[:3, :3], T[:3, 3]
    ang = rotation_angle(R)
    if ang < prismatic_below_deg:
        n = float(np.linalg.norm(t))
        axis = t / n if n > 0 else np.array([0.0, 0.0, 1.0])
        return JointGuess("prismatic", axis, np.asarray(center, dtype=np.float64), n)
    w, V = np.linalg.eig(R)
    axis = np.real(V[:, int(np.argmin(np.abs(w - 1.0)))])
    axis = axis / np.linalg.norm(axis)
    if np.abs(axis_angle_matrix(axis, np.radians(ang)) - R).max() > np.abs(axis_angle_matrix(-axis, np.radians(ang)) - R).max():
        axis = -axis  # right-hand rule: T rotates by +amount about axis
    # Pivot o solves (I - R) o = t on the plane ⟂ axis; choose the solution closest to the centre.
    A = np.vstack([np.eye(3) - R, axis[None, :]])
    b = np.concatenate([t, [axis @ center]])
    origin = np.linalg.lstsq(A, b, rcond=None)[0]
    return JointGuess("revolute", axis, origin, ang)
