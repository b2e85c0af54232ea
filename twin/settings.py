"""``ExportSettings``: how an ArticulatedObject becomes URDF + MJCF (preset table ``[export]``, sub-tables
``[export.coacd]``, ``[export.dynamics]`` and ``[export.limits]``). Light on purpose (no trimesh, no
writers): the collision code, the README writer and the application read settings without importing the
exporter.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass
from typing import Literal

COLLISION_METHODS = ("coacd", "components", "convex_hull", "none")


@dataclass(frozen=True)
class CoacdSettings:
    """CoACD decomposition of one part (``collision = "coacd"``; table ``[export.coacd]``)."""

    threshold: float = 0.05
    """Concavity threshold (smaller = more, tighter hulls; slower)."""
    preprocess_mode: Literal["off", "auto", "on"] = "auto"
    """CoACD's manifold pre-processing: 'auto' re-meshes a non-manifold input on a voxel grid (which
    inflates thin panels by about a voxel) and leaves a manifold one as it is; 'on' always, 'off' never
    (CoACD can stall on non-manifold input then). With slab boxes on, CoACD only sees closed leftover
    pieces, which 'auto' leaves alone."""
    preprocess_resolution: int = 30
    """Manifold pre-processing voxel resolution (``preprocess_mode`` 'auto' / 'on')."""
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
    piece_time_limit_s: float = 5.0
    """Wall-clock limit per leftover piece (what the slab boxes do not explain); beyond it the piece is
    bisected into hulls instead (noted). CoACD can stall on small open pieces."""
    max_faces: int = 4000
    """Part meshes with more faces are decimated to this many before CoACD (speed; the hulls are
    coarse anyway)."""
    workers: int = 1
    """CoACD processes run at once (one part each); raise it on machines with spare cores (the time
    limit is wall-clock, so oversubscribed cores make fallbacks likelier)."""
    threads: int = 1
    """OpenMP threads given to each CoACD process."""


@dataclass(frozen=True)
class SlabSettings:
    """Boxes fitted to a part's thin planar panels before CoACD sees the rest (``twin.slabs``; table
    ``[export.slabs]``). Lengths are fractions of the part's bounding diagonal."""

    enabled: bool = True
    """Fit slab boxes (``collision = "coacd"`` only); off: CoACD decomposes the whole part."""
    plane_tol: float = 0.004
    """Faces within this distance of a plane belong to it, and a face within it of a box is explained by
    the box (the TSDF surface's ripple is about a voxel)."""
    angle_deg: float = 20.0
    """A face belongs to a plane when its normal is within this angle of the plane's normal."""
    min_thickness: float = 0.002
    """Thinnest two-sided slab (a drawer's swept wall is a sheet a voxel thick); also the thinnest one-sided
    slab (a panel seen from one side only gets the part's median panel thickness, at least this)."""
    max_thickness: float = 0.08
    """Thickest slab: farther apart, two parallel faces are the sides of a box, not of a panel."""
    min_area: float = 0.002
    """Smallest planar patch (fraction of the diagonal squared)."""
    coverage: float = 0.8
    """A planar patch makes a slab face only if its faces cover at least this share of its rectangle (a
    frame of narrow edges around an opening does not become a solid plate)."""
    one_sided_area: float = 0.2
    """A patch with no opposite face becomes a one-sided slab only if its area is at least this share of
    the part's largest patch (a panel seen from one side; smaller ones are bumps, left to hulls)."""
    min_piece: float = 0.0005
    """Leftover surface pieces (what no box explains) smaller than this fraction of the diagonal squared
    get no collision geometry (ripples and unseen stubs along the panels' edges)."""


@dataclass(frozen=True)
class MassSettings:
    """Part masses (table ``[export.mass]``; see ``twin.mass``): each part's closed solid (its visual mesh
    when watertight, else the union of its collision pieces) × its density; inertia from the same solid.
    Scene units are metres, so densities are kg/m³."""

    density: float = 600.0
    """Default density (kg/m³) of parts with no override and no ``Part.density``: wood-like furniture
    (particle board and plywood are 550–750, pine about 500)."""
    part_density: str = ""
    """Per-part densities, ``part:kg_per_m3`` separated by commas (``door_left:450,base:700``); a part by
    its asset name or the reconstruction's (``dynamic_1``)."""
    part_mass: str = ""
    """Per-part masses in kg, same form (``door_left:6.5``): the part weighs this whatever its volume (its
    inertia scales with it)."""
    total_mass: float | None = None
    """The object's total mass (kg): the parts not in ``part_mass`` are scaled together to what is left."""


@dataclass(frozen=True)
class DynamicsSettings:
    """Joint dynamics by one rule, in SI units (metres, kg, s; table ``[export.dynamics]``). For each joint,
    from the parts it moves: m their mass (kg), I their moment of inertia about a hinge's axis (kg·m²; for a
    slide I = m), r the distance of their centre of mass from the hinge axis (m), G the largest gravity load
    on the joint over a turn (m g r × the axis's tilt from vertical for a hinge, m g × the slide's tilt from
    horizontal for a slide; 0 for a door on a vertical axis or a horizontal drawer). The asset README states
    the rule with the numbers the model carries."""

    damping_time_s: float = 0.5
    """damping = I / damping_time_s (N·m·s/rad, N·s/m): a part set moving slows down by a factor e in this
    time."""
    friction: float = 0.02
    """frictionloss = friction × m g r (hinge, N·m) or friction × m g (slide, N), at least ``hold`` × G."""
    hold: float = 1.25
    """Joints that gravity pulls (a lid, a flap, an oven door) get a dry friction of at least this × G, so
    the part stays where it is put (a friction hinge)."""
    armature: float = 0.01
    """armature = armature × I (MuJoCo only; PyBullet has none, so keep it small)."""
    effort: float = 3.0
    """Effort limit (URDF effort, MJCF actuatorfrcrange) = effort × (m g r + frictionloss) for a hinge,
    effort × (m g + frictionloss) for a slide: a motor can lift the part and overcome the friction."""
    velocity: float = 3.0
    """Velocity limit: rad/s (hinge) or object diagonals / s (slide, so m/s = velocity × diagonal)."""
    limit_timeconst: float = 0.02
    """MuJoCo joint-limit softness (solreflimit time constant, s) for a part of size 1 m; scaled by
    sqrt(size) so the relative limit overshoot under gravity is the same at every size."""


@dataclass(frozen=True)
class OverlapSettings:
    """Collision overlaps between parts that are not parent and child (table ``[export.overlaps]``): two
    drawers whose completed boxes run into each other, stacked doors whose hulls meet. At each observed state
    the exported asset is compiled in MuJoCo with its contact excludes removed; every contact between two
    such parts deeper than ``depth`` cuts both hulls at the contact's mid-plane (a convex hull clipped by a
    half-space stays convex), ``gap`` apart. The observed states are free space for the real object, so
    collision that overlaps there is a completion error, not geometry."""

    enabled: bool = True
    """Cut overlapping hulls (off: the asset keeps them; ``gear-twin check`` fails its penetration rows)."""
    depth: float = 0.001
    """Contacts deeper than this fraction of the bounding diagonal are cut (rel)."""
    gap: float = 0.001
    """Clearance left between the two cut hulls (rel to the bounding diagonal)."""
    rounds: int = 4
    """Compile-and-cut passes (a cut can bring another hull pair into contact, or leave a thinner one)."""


@dataclass(frozen=True)
class LimitSettings:
    """Joint ranges (table ``[export.limits]``): q = 0 is the closed state; a range that is only the
    observed span ``[0, open]`` gets headroom above ``open`` where free space allows."""

    headroom: bool = True
    """Extend the upper limit of joints whose range is exactly the observed span (reconstructions; a
    model that states its own range, such as a procedural object, keeps it)."""
    sweep_step_deg: float = 1.0
    """Step of the MuJoCo sweep that opens a hinge beyond its observed value until its collision geometry
    first touches the base or a neighbour (the others closed)."""
    max_angle_deg: float = 180.0
    """Largest hinge range (degrees from closed) the sweep may reach."""
    margin_deg: float = 3.0
    """The hinge limit is set this far short of the first contact."""
    contact_tol: float = 0.002
    """A contact counts when it is deeper than the deepest one over the observed span by this fraction of
    the object's diagonal."""
    hinge_zone: float = 0.03
    """Contacts within this fraction of the diagonal from the hinge axis do not stop the sweep (the hulls of
    the hinge edge overlap the carcass's there at every angle)."""
    drawer_keep: float = 0.15
    """A drawer opens until only this fraction of its depth along the slide is left inside the base's box
    (it would leave the carcass beyond); a slider until its leading edge reaches the base's side."""


@dataclass(frozen=True)
class ExportSettings:
    """How an ArticulatedObject becomes URDF + MJCF (preset table ``[export]``)."""

    collision: Literal["coacd", "components", "convex_hull", "none"] = "coacd"
    """Collision geometry per part: CoACD decomposition, one hull per closed piece (exact for parts
    built from convex primitives), one convex hull, or none."""
    coacd: CoacdSettings = field(default_factory=CoacdSettings)
    """CoACD parameters (used when ``collision`` is 'coacd')."""
    slabs: SlabSettings = field(default_factory=SlabSettings)
    """Boxes for thin planar panels, fitted before CoACD (used when ``collision`` is 'coacd')."""
    max_convex_hull: int = 32
    """Hull cap per part, whatever the collision method, slab boxes and handle hulls included (CoACD merges
    down to it; the smallest leftover pieces get none; the smallest hulls of 'components' are merged into
    one; -1 = no cap)."""
    max_ch_vertex: int = 64
    """Vertex cap per hull, whatever the collision method (MuJoCo / PyBullet collide faster with small
    hulls)."""
    seed: int = 0
    """Seed for CoACD and anything else random."""
    mass: MassSettings = field(default_factory=MassSettings)
    """Part densities and masses: a default density, per-part overrides, a total mass."""
    max_visual_faces: int = 40000
    """Face budget per part's visual mesh; larger meshes are decimated."""
    max_materials: int = 8
    """A part with at most this many flat colours gets one OBJ + material per colour; more colours
    (or smooth vertex colours) are baked into a texture atlas."""
    bake_cell_px: int = 4
    """Texture-atlas cell size (pixels per face side) when baking vertex colours."""
    dynamics: DynamicsSettings = field(default_factory=DynamicsSettings)
    """Joint damping, friction, armature, effort / velocity limits and limit softness."""
    overlaps: OverlapSettings = field(default_factory=OverlapSettings)
    """Hulls of parts that run into each other at an observed state are cut apart (``twin.overlaps``)."""
    limits: LimitSettings = field(default_factory=LimitSettings)
    """Joint ranges: headroom beyond the observed span (a MuJoCo sweep for hinges, the carcass for drawers)."""
    names: str = ""
    """Renames, ``old:new`` separated by commas (``dynamic_1:door_left,drawer_1:top_drawer``); ``old`` is a
    part's name by role (``door_left``) or the reconstruction's (``dynamic_1``). Joints follow
    (``<link>_joint``)."""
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
    c, d, lim = s.coacd, s.dynamics, s.limits
    positive = {"mass.density": s.mass.density, "coacd.time_limit_s": c.time_limit_s, "coacd.threshold": c.threshold,
                "coacd.piece_time_limit_s": c.piece_time_limit_s, "slabs.plane_tol": s.slabs.plane_tol,
                "slabs.max_thickness": s.slabs.max_thickness,
                "dynamics.limit_timeconst": d.limit_timeconst, "dynamics.velocity": d.velocity,
                "dynamics.damping_time_s": d.damping_time_s, "dynamics.effort": d.effort,
                "limits.sweep_step_deg": lim.sweep_step_deg, "limits.max_angle_deg": lim.max_angle_deg}
    p += [f"{k}={v!r} must be > 0" for k, v in positive.items() if not v > 0]
    non_negative = {"dynamics.friction": d.friction, "dynamics.hold": d.hold, "dynamics.armature": d.armature,
                    "limits.margin_deg": lim.margin_deg, "limits.contact_tol": lim.contact_tol,
                    "limits.hinge_zone": lim.hinge_zone,
                    "limits.drawer_keep": lim.drawer_keep}
    p += [f"{k}={v!r} must be >= 0" for k, v in non_negative.items() if not v >= 0]
    if not lim.drawer_keep < 1:
        p.append(f"limits.drawer_keep={lim.drawer_keep!r} must be < 1 (a fraction of the drawer's depth)")
    if s.mass.total_mass is not None and not s.mass.total_mass > 0:
        p.append(f"mass.total_mass={s.mass.total_mass!r} must be > 0 (or None)")
    if not 0 <= s.slabs.min_thickness < s.slabs.max_thickness:
        p.append(f"slabs.min_thickness={s.slabs.min_thickness!r} must be >= 0 and below slabs.max_thickness")
    if not 0 < s.slabs.coverage <= 1:
        p.append(f"slabs.coverage={s.slabs.coverage!r} must be in (0, 1]")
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
