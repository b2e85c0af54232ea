"""Rigid-motion maths shared by every package: rotations, joints <-> transforms, the object's scale.

Angles are radians everywhere; a caller that reports degrees converts at the edge (``np.degrees``).
Transforms are [4, 4] float64, world frame, acting on column vectors (``T @ [x, 1]``).

A 1-DoF joint is (type, axis, origin): revolute turns about the line (origin, axis) by q radians
(right-hand rule), prismatic slides along ``axis`` by q scene units. ``joint_transform`` gives the
motion at q; ``joint_from_transform`` reads the joint back off a rigid motion (the pivot nearest a
given centre, since any point of the axis line is a pivot).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

JOINT_TYPES = ("revolute", "prismatic")


def unit(v) -> np.ndarray:
    """[..., 3] vectors scaled to unit length (float64)."""
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def perpendicular_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (u, d × u) spanning the plane across the unit direction ``d`` [3]; u is d × x̂ (or
    d × ŷ where d is near x̂), so the pair depends on ``d`` alone."""
    u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(d, u)


def skew(a) -> np.ndarray:
    """[3, 3] cross-product matrix of a [3] vector: ``skew(a) @ b == cross(a, b)``."""
    a = np.asarray(a, dtype=np.float64)
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """[3, 3] rotation by ``angle`` radians about ``axis`` [3] (normalized here; Rodrigues)."""
    K = skew(unit(axis))
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_about_line(axis, point, angle: float) -> np.ndarray:
    """[4, 4] rotation by ``angle`` radians about the line through ``point`` [3] along ``axis`` [3]."""
    R = rotation_matrix(axis, angle)
    p = np.asarray(point, dtype=np.float64)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p - R @ p
    return T


def rotation_angle(R) -> float:
    """Angle of a rotation ([3, 3], or the rotation block of a [4, 4]) in radians, in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)[:3, :3]
    c = (np.trace(R) - 1.0) / 2.0  # cos, from the symmetric part
    s = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0  # sin, antisymmetric part
    return float(np.arctan2(s, np.clip(c, -1.0, 1.0)))  # accurate near 0 and pi, where arccos is not


def geodesic(R_a, R_b) -> float:
    """Geodesic distance between two rotations [3, 3]: the angle of R_a R_b^T, radians."""
    return rotation_angle(np.asarray(R_a, dtype=np.float64)[:3, :3] @ np.asarray(R_b, dtype=np.float64)[:3, :3].T)


def line_angle(d_a, d_b) -> float:
    """Angle between two lines' directions ignoring sign, radians in [0, pi/2]."""
    c = abs(float(np.clip(np.dot(unit(d_a), unit(d_b)), -1.0, 1.0)))
    return float(np.arccos(min(c, 1.0)))


def joint_transform(kind: str, axis, origin, q: float) -> np.ndarray:
    """[4, 4] world motion of a 1-DoF joint at value ``q`` (radians about the line (origin, axis), or
    scene units along ``axis``)."""
    if kind == "prismatic":
        T = np.eye(4)
        T[:3, 3] = float(q) * unit(axis)
        return T
    if kind == "revolute":
        return rotation_about_line(axis, origin, float(q))
    raise ValueError(f"unknown joint type {kind!r}; use one of {JOINT_TYPES}")


@dataclass(frozen=True)
class JointFit:
    """A 1-DoF joint read off one rigid motion (canonical state -> other state)."""

    type: str
    """'revolute' or 'prismatic'."""
    axis: np.ndarray
    """[3] unit axis (revolute: rotation axis, sign such that the angle is in [0, pi], except a half-turn
    that ``half_turn_path`` turned round; prismatic: translation direction)."""
    origin: np.ndarray
    """[3] revolute: the axis point nearest the given centre; prismatic: the centre itself."""
    amount: float
    """Joint value of the other state: radians (revolute, up to pi + the half-turn tolerance) or scene
    units (prismatic), >= 0."""
    rotation: float
    """Rotation angle of the input motion, radians (the evidence for the type)."""
    screw: float
    """Translation along the axis that a revolute joint cannot explain (scene units); 0 for prismatic."""

    def transform(self, q: float | None = None) -> np.ndarray:
        """[4, 4] motion of this joint at value ``q`` (default: ``amount``, the other state)."""
        return joint_transform(self.type, self.axis, self.origin, self.amount if q is None else q)


def classify_motion(T, prismatic_below: float) -> str:
    """'prismatic' when the motion turns by less than ``prismatic_below`` radians, else 'revolute'."""
    return "prismatic" if rotation_angle(T) < prismatic_below else "revolute"


def joint_from_transform(T, center, prismatic_below: float = np.radians(10.0), kind: str | None = None) -> JointFit:
    """The joint of rigid motion ``T`` [4, 4] of a part centred at ``center`` [3].

    ``kind`` forces the type; otherwise a rotation under ``prismatic_below`` radians is prismatic (the
    seed's 10°). A prismatic joint ignores the rotation (the caller fixed it to identity)."""
    T = np.asarray(T, dtype=np.float64)
    c = np.asarray(center, dtype=np.float64).reshape(3)
    ang = rotation_angle(T)
    kind = kind or classify_motion(T, prismatic_below)
    R, t = T[:3, :3], T[:3, 3]
    if kind == "prismatic":
        d = float(np.linalg.norm(t))
        axis = t / d if d > 0 else np.array([0.0, 0.0, 1.0])
        return JointFit("prismatic", axis, c.copy(), d, ang, 0.0)
    if kind != "revolute":
        raise ValueError(f"unknown joint type {kind!r}; use one of {JOINT_TYPES}")
    axis = _rotation_axis(R, ang)
    screw = float(t @ axis)
    # (I - R) o = t_perp has a line of solutions along the axis: the min-norm one, slid to the centre
    o0 = np.linalg.lstsq(np.eye(3) - R, t - screw * axis, rcond=None)[0]
    o0 = o0 - (o0 @ axis) * axis
    return JointFit("revolute", axis, o0 + ((c - o0) @ axis) * axis, ang, ang, screw)


def _rotation_axis(R: np.ndarray, angle: float) -> np.ndarray:
    """[3] unit axis of rotation ``R`` [3, 3] by ``angle`` (> 0) radians, right-handed."""
    if angle < 1e-9:
        raise ValueError("revolute joint from a motion with no rotation")
    rotvec = Rotation.from_matrix(R).as_rotvec()  # angle in [0, pi]
    return rotvec / np.linalg.norm(rotvec)


def robust_bounds(points, trim: float = 0.001) -> np.ndarray:
    """[2, 3] bounds of [N, 3] ``points`` ignoring the ``trim`` share of points on each side per axis
    (a few stray depth points must not set the object's size). Exact bounds under 50 points."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) < 50 or trim <= 0:
        return np.stack([p.min(0), p.max(0)])
    return np.quantile(p, [trim, 1.0 - trim], axis=0)


def object_scale(points, trim: float = 0.001) -> float:
    """The object's size: the diagonal of its robust bounds (``robust_bounds``). Every length
    threshold in the project is a fraction of this."""
    lo, hi = robust_bounds(points, trim)
    return float(np.linalg.norm(hi - lo))


def sweep_intrusion(fit: JointFit, part, static, steps: int = 5, inset: float = 0.02) -> float:
    """Mean share of the part's points ``part`` [N, 3] (canonical state) inside the static points' robust
    bounding box, shrunk by ``inset`` x its diagonal, at ``steps`` poses evenly inside the joint's path
    from 0 to ``fit.amount``: how much of the path runs through the static body."""
    p = np.asarray(part, np.float64).reshape(-1, 3)
    lo, hi = robust_bounds(static, 0.01)
    pad = inset * float(np.linalg.norm(hi - lo))
    lo, hi = lo + pad, hi - pad
    shares = []
    for t in np.arange(1, steps + 1) / (steps + 1):
        T = fit.transform(t * fit.amount)
        q = p @ T[:3, :3].T + T[:3, 3]
        shares.append(float(np.mean(np.all((q > lo) & (q < hi), axis=1))))
    return float(np.mean(shares))


def half_turn_path(fit: JointFit, part, static, tol: float = np.radians(5.0)) -> tuple[JointFit, dict | None]:
    """A revolute motion within ``tol`` of a half-turn reaches the same pose turning either way: about
    ``axis`` by ``amount``, or about ``-axis`` by 2 pi - ``amount``. Two states cannot tell the two paths
    apart, but a lid does not swing through its box: keep the path through less of the static body's
    bounding box (``sweep_intrusion``), the given one unless the other is clearly freer. Returns (fit,
    evidence or None when the motion is no half-turn)."""
    if fit.type != "revolute" or fit.amount < np.pi - tol or len(part) == 0 or len(static) < 4:
        return fit, None
    other = JointFit("revolute", -fit.axis, fit.origin, 2.0 * np.pi - fit.amount, fit.rotation, -fit.screw)
    here, there = sweep_intrusion(fit, part, static), sweep_intrusion(other, part, static)
    flip = there < 0.5 * here and here - there > 0.05
    return (other if flip else fit), {"intrusion": here, "other_way": there, "turned_round": bool(flip)}
