"""``ExportSettings``: how an ArticulatedObject becomes URDF + MJCF (preset table ``[export]``, sub-tables
``[export.coacd]`` and ``[export.dynamics]``). Light on purpose (no trimesh, no writers): the collision
code, the README writer and the application read settings without importing the exporter.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass
from typing import Literal

COLLISION_METHODS = ("coacd", "components", "convex_hull", "none")


@dataclass(frozen=True)
class CoacdSettings:
    """CoACD decomposition of one part (``collision = "coacd"``; table ``[export.coacd]``)."""

    threshold: float = 0.08
    """Concavity threshold (smaller = more, tighter hulls; slower)."""
    preprocess_resolution: int = 30
    """Manifold pre-processing voxel resolution."""
    resolution: int = 500
    """Surface sampling resolution for the concavity metric."""
    mcts_iterations: int = 20
    """MCTS iterations per cut (150 is CoACD's default; lower is faster)."""
    mcts_nodes: int = 10
    """MCTS child nodes per search step."""
    mcts_max_depth: int = 2
    """MCTS search depth."""
    time_limit_s: float = 60.0
    """Wall-clock limit per part; beyond it the CoACD process is killed and the convex hull is used
    (recorded in the export report's ``degraded``)."""
    max_faces: int = 4000
    """Part meshes with more faces are decimated to this many before CoACD (speed; the hulls are
    coarse anyway)."""
    workers: int = 1
    """CoACD processes run at once (one part each); raise it on machines with spare cores (the time
    limit is wall-clock, so oversubscribed cores make fallbacks likelier)."""
    threads: int = 1
    """OpenMP threads given to each CoACD process."""


@dataclass(frozen=True)
class DynamicsSettings:
    """Joint dynamics, scaled by each joint's child mass and size so every object size behaves alike
    (table ``[export.dynamics]``)."""

    damping: float = 0.5
    """Joint damping per child mass × size² (revolute, N·m·s/rad) or per mass (prismatic, N·s/m), 1/s."""
    frictionloss: float = 0.02
    """Dry joint friction per child mass × g × size (revolute) or per mass × g (prismatic)."""
    armature: float = 0.01
    """Rotor inertia per child mass × size² (revolute) or per mass (prismatic)."""
    effort: float = 20.0
    """URDF effort limit per child mass × g × size (revolute) or per mass × g (prismatic)."""
    velocity: float = 3.0
    """URDF velocity limit: rad/s (revolute) or object diagonals / s (prismatic)."""
    limit_timeconst: float = 0.02
    """MuJoCo joint-limit softness (solreflimit time constant, s) for a part of size 1; scaled by
    sqrt(size) so the relative limit overshoot under gravity is the same at every size."""


@dataclass(frozen=True)
class ExportSettings:
    """How an ArticulatedObject becomes URDF + MJCF (preset table ``[export]``)."""

    collision: Literal["coacd", "components", "convex_hull", "none"] = "coacd"
    """Collision geometry per part: CoACD decomposition, one hull per closed piece (exact for parts
    built from convex primitives), one convex hull, or none."""
    coacd: CoacdSettings = field(default_factory=CoacdSettings)
    """CoACD parameters (used when ``collision`` is 'coacd')."""
    max_convex_hull: int = 16
    """Hull cap per part, whatever the collision method (CoACD merges down to it; the smallest hulls
    of the other methods are merged into one; -1 = no cap)."""
    max_ch_vertex: int = 64
    """Vertex cap per hull, whatever the collision method (MuJoCo / PyBullet collide faster with small
    hulls)."""
    seed: int = 0
    """Seed for CoACD and anything else random."""
    density: float = 300.0
    """Default density (kg / scene-unit^3) for parts whose ``Part.density`` is None."""
    total_mass: float | None = None
    """If set, the object's total mass; parts get shares proportional to their volume × density."""
    max_visual_faces: int = 40000
    """Face budget per part's visual mesh; larger meshes are decimated."""
    max_materials: int = 8
    """A part with at most this many flat colours gets one OBJ + material per colour; more colours
    (or smooth vertex colours) are baked into a texture atlas."""
    bake_cell_px: int = 4
    """Texture-atlas cell size (pixels per face side) when baking vertex colours."""
    dynamics: DynamicsSettings = field(default_factory=DynamicsSettings)
    """Joint damping, friction, armature, effort / velocity limits and limit softness."""
    limit_margin: float = 0.0
    """Fraction of the observed range added on each side of joint limits (from_result only)."""
    recenter: bool = False
    """Put the base on the floor (z = 0) centred at the origin instead of keeping the capture frame."""
    self_collision: bool = False
    """Collide parts of the object with each other (besides parent-child pairs, never collided)."""
    name: str | None = None
    """Asset name (default: the object's name)."""


def validate_settings(s: ExportSettings) -> None:
    """Raise ValueError listing every unusable setting at once (dotted names, as ``--set export.`` takes them)."""
    p = []
    if s.collision not in COLLISION_METHODS:
        p.append(f"collision={s.collision!r}: use coacd | components | convex_hull | none")
    c, d = s.coacd, s.dynamics
    positive = {"density": s.density, "coacd.time_limit_s": c.time_limit_s, "coacd.threshold": c.threshold,
                "dynamics.limit_timeconst": d.limit_timeconst, "dynamics.velocity": d.velocity}
    p += [f"{k}={v!r} must be > 0" for k, v in positive.items() if not v > 0]
    non_negative = {"dynamics.damping": d.damping, "dynamics.frictionloss": d.frictionloss,
                    "dynamics.armature": d.armature, "dynamics.effort": d.effort, "limit_margin": s.limit_margin}
    p += [f"{k}={v!r} must be >= 0" for k, v in non_negative.items() if not v >= 0]
    if s.total_mass is not None and not s.total_mass > 0:
        p.append(f"total_mass={s.total_mass!r} must be > 0 (or None)")
    if c.workers < 1 or c.threads < 1:
        p.append("coacd.workers and coacd.threads must be >= 1")
    if s.max_visual_faces < 4 or c.max_faces < 4:
        p.append("max_visual_faces and coacd.max_faces must be >= 4")
    if s.max_ch_vertex != -1 and s.max_ch_vertex < 4:
        p.append(f"max_ch_vertex={s.max_ch_vertex} must be >= 4 (or -1 for no cap)")
    if s.max_convex_hull == 0 or s.max_convex_hull < -1:
        p.append(f"max_convex_hull={s.max_convex_hull} must be >= 1 (or -1 for no cap)")
    if p:
        raise ValueError("invalid ExportSettings:\n  - " + "\n  - ".join(p))


def flat_items(settings, prefix: str = "") -> list[tuple[str, object]]:
    """(dotted name, value) of every leaf field, nested settings flattened (``coacd.threshold``): the
    names ``--set export.<name>=...`` takes."""
    out: list[tuple[str, object]] = []
    for f in fields(settings):
        v = getattr(settings, f.name)
        out += flat_items(v, f"{prefix}{f.name}.") if is_dataclass(v) else [(f"{prefix}{f.name}", v)]
    return out
