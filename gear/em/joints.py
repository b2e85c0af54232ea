"""Joints from rigid part motions: type by rotation angle, revolute axis/pivot/angle, prismatic
direction/distance, limits spanning the observed states (numpy, float64).

A part's motion ``T`` ([4, 4], canonical state -> other state, world frame) is a screw motion.
Revolute: axis = rotation axis (sign chosen so the angle is in [0, pi]), pivot = the point on the
axis closest to the part's centre, amount = angle. Prismatic: axis = t / |t|, pivot = part centre,
amount = |t|. A rotation below ``threshold_deg`` (the seed's 10°) is prismatic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class JointEstimate:
    """One movable part's joint, estimated from its rigid motion."""

    type: str
    """'revolute' or 'prismatic'."""
    axis: np.ndarray
    """[3] unit axis direction, world frame."""
    origin: np.ndarray
    """[3] pivot (revolute: closest axis point to the part centre; prismatic: part centre)."""
    amount: float
    """Joint value of the other state relative to the canonical one (radians / scene units, >= 0)."""
    rotation_deg: float
    """Rotation angle of the input motion in degrees (the classification evidence)."""
    screw: float
    """Translation along the axis left unexplained by a revolute joint (scene units); 0 for prismatic."""


def rotation_angle_deg(T: np.ndarray) -> float:
    """Rotation angle of a [4, 4] (or [3, 3]) rigid transform, degrees in [0, 180]."""
    R = np.asarray(T, dtype=np.float64)[:3, :3]
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def classify_joint(T: np.ndarray, threshold_deg: float = 10.0) -> str:
    """'prismatic' when the rotation is below ``threshold_deg``, else 'revolute'."""
    return "prismatic" if rotation_angle_deg(T) < threshold_deg else "revolute"


def revolute_from_transform(T: np.ndarray, center: np.ndarray) -> JointEstimate:
    """Revolute joint of motion T [4, 4]; pivot nearest to ``center`` [3]."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    rotvec = Rotation.from_matrix(R).as_rotvec()  # angle in [0, pi]
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-9:
        raise ValueError("revolute joint from a motion with no rotation")
    axis = rotvec / angle
    screw = float(t @ axis)
    t_perp = t - screw * axis
    # (I - R) o = t_perp has a line of solutions along the axis; min-norm one, then slide to the centre
    o0 = np.linalg.lstsq(np.eye(3) - R, t_perp, rcond=None)[0]
    o0 = o0 - (o0 @ axis) * axis
    c = np.asarray(center, dtype=np.float64)
    origin = o0 + ((c - o0) @ axis) * axis
    return JointEstimate("revolute", axis, origin, angle, float(np.degrees(angle)), screw)


def prismatic_from_transform(T: np.ndarray, center: np.ndarray) -> JointEstimate:
    """Prismatic joint of motion T [4, 4] (its rotation is ignored: the caller fixed it to identity)."""
    T = np.asarray(T, dtype=np.float64)
    t = T[:3, 3]
    d = float(np.linalg.norm(t))
    axis = t / d if d > 0 else np.array([0.0, 0.0, 1.0])
    return JointEstimate("prismatic", axis, np.asarray(center, dtype=np.float64).copy(), d,
                         rotation_angle_deg(T), 0.0)


def extract_joint(T: np.ndarray, center: np.ndarray, threshold_deg: float = 10.0,
                  joint_type: str | None = None) -> JointEstimate:
    """Joint of motion T [4, 4] of a part whose centre is ``center`` [3]. ``joint_type`` forces the
    type (e.g. decided earlier at the classification iteration); else classify by angle."""
    kind = joint_type or classify_joint(T, threshold_deg)
    if kind == "revolute":
        return revolute_from_transform(T, center)
    if kind == "prismatic":
        return prismatic_from_transform(T, center)
    raise ValueError(f"unknown joint type {kind!r}")


def joint_motion(est: JointEstimate, q: float | None = None) -> np.ndarray:
    """[4, 4] rigid motion of the joint at value q (default: the observed amount)."""
    q = est.amount if q is None else q
    T = np.eye(4)
    if est.type == "prismatic":
        T[:3, 3] = q * est.axis
        return T
    R = Rotation.from_rotvec(q * est.axis).as_matrix()
    T[:3, :3] = R
    T[:3, 3] = est.origin - R @ est.origin
    return T


def state_values(est: JointEstimate, canonical: str, other: str) -> dict[str, float]:
    """Joint value per dataset state: 0 at the canonical state, ``amount`` at the other."""
    return {canonical: 0.0, other: float(est.amount)}


def joint_limits(values, margin: float = 0.0) -> tuple[float, float]:
    """(lower, upper) spanning the observed joint values, widened by ``margin`` on each side."""
    v = [float(x) for x in values]
    return (min(v) - margin, max(v) + margin)
