"""Joint dynamics by one rule, in SI units (metres, kg, s), from the mass and inertia of what each joint
moves (``twin.settings.DynamicsSettings`` states the rule; ``rule_lines`` writes it into the asset README).

For a joint: m = the mass it moves (the child's subtree), I = their moment of inertia about a hinge's axis
(kg·m², about the axis line, parallel-axis included; a slide's I is m), r = the distance of their centre of
mass from the hinge axis, G = the largest gravity load over a turn (m g r |axis × z| for a hinge,
m g |axis · z| for a slide). Then damping = I / τ, frictionloss = max(f m g r, h G) (slide: max(f m g, h G)),
armature = a I, effort = e (m g r + frictionloss) (slide: e (m g + frictionloss)), velocity = v rad/s
(slide: v × the object's diagonal, m/s).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.settings import DynamicsSettings

GRAVITY = 9.81
"""Standard gravity, m/s²."""
UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Moving:
    """What one joint moves, as the rule reads it."""

    mass: float
    """m, kg."""
    inertia: float
    """I about the hinge axis line (kg·m²), or m for a slide."""
    lever: float
    """r: distance of the centre of mass from the hinge axis (m; 0 for a slide)."""
    gravity_load: float
    """G: largest gravity torque (N·m) or force (N) along the joint over a turn."""


@dataclass(frozen=True)
class Dynamics:
    """The joint parameters the writers carry."""

    damping: float
    frictionloss: float
    armature: float
    effort: float
    velocity: float


def moving(kind: str, axis: np.ndarray, origin: np.ndarray, masses: list[float], coms: list[np.ndarray],
           inertias: list[np.ndarray]) -> Moving:
    """Sum of the moved parts: masses [P], centres of mass [P][3] and inertias about them [P][3, 3], all in
    the asset's world frame (orientation = world)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    m = float(sum(masses))
    com = sum(mk * np.asarray(c, float) for mk, c in zip(masses, coms)) / max(m, 1e-12)  # [3]
    if kind == "prismatic":
        return Moving(m, m, 0.0, m * GRAVITY * abs(float(a @ UP)))
    I = 0.0
    for mk, c, Ik in zip(masses, coms, inertias):
        d = np.asarray(c, float) - np.asarray(origin, float)
        perp = d - a * float(d @ a)
        I += float(a @ np.asarray(Ik, float) @ a) + mk * float(perp @ perp)
    d = com - np.asarray(origin, float)
    r = float(np.linalg.norm(d - a * float(d @ a)))
    return Moving(m, I, r, m * GRAVITY * r * float(np.linalg.norm(np.cross(a, UP))))


def joint_dynamics(kind: str, mv: Moving, diagonal: float, s: DynamicsSettings) -> Dynamics:
    """The rule (module doc) for one joint."""
    lift = mv.mass * GRAVITY * (mv.lever if kind == "revolute" else 1.0)  # m g r (hinge) or m g (slide)
    friction = max(s.friction * lift, s.hold * mv.gravity_load)
    velocity = s.velocity if kind == "revolute" else s.velocity * diagonal
    return Dynamics(mv.inertia / s.damping_time_s, friction, s.armature * mv.inertia, s.effort * (lift + friction),
                    velocity)


def rule_lines(s: DynamicsSettings) -> list[str]:
    """The rule with this export's constants, as Markdown bullet lines (the asset README)."""
    return [
        "Units: metres, kilograms, seconds, radians (SI). For each joint, from the parts it moves: m their mass "
        "(kg), I their moment of inertia about a hinge's axis line (kg·m²; I = m for a slide), r the distance of "
        "their centre of mass from the hinge axis (m), G the largest gravity load along the joint over a turn "
        "(m g r × the axis's tilt |axis × z| for a hinge, m g |axis · z| for a slide), g = 9.81 m/s².",
        "",
        f"- damping = I / {s.damping_time_s:g} s (N·m·s/rad, N·s/m): a part set moving slows by e in "
        f"{s.damping_time_s:g} s",
        f"- frictionloss = max({s.friction:g} × m g r, {s.hold:g} × G) (slide: max({s.friction:g} × m g, "
        f"{s.hold:g} × G)): parts that gravity pulls (lids, flaps) stay where they are put",
        f"- armature = {s.armature:g} × I (MuJoCo only; the URDF has no armature)",
        f"- effort = {s.effort:g} × (m g r + frictionloss) (slide: {s.effort:g} × (m g + frictionloss)): URDF "
        "effort and MJCF actuatorfrcrange",
        f"- velocity = {s.velocity:g} rad/s (slide: {s.velocity:g} × the object's diagonal per second)",
    ]
