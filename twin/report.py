"""``ExportReport``: what ``twin.export`` did, per part and per joint, written beside the asset as
``export_report.json`` and read back by validation (``sim_checks``) and the application.

It holds numbers and notes only, never the settings (the asset's README.md records those): per part the
faces kept, visual files, collision method and hull count, mass and where it came from, the body origin
and the seconds spent; per joint the frame, limits, scaled dynamics and the observed state values; the
degradations, informational notes, the geom -> part map and the asset-from-capture transform.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from gear.io.result import jsonable


@dataclass(frozen=True)
class PartRecord:
    """One part as exported."""

    input_faces: int
    """Faces of the part's mesh as given."""
    visual_faces: int
    """Faces written into its visual OBJ files."""
    visual_files: tuple[str, ...]
    """Visual OBJ file names (assets folder)."""
    textured: bool
    """Whether a visual file carries a texture PNG."""
    collision: str
    """Collision method used: 'slabs' (boxes + hulls + CoACD on the rest), 'coacd', 'components',
    'convex_hull' or 'none' (after any fallback)."""
    hulls: int
    """Collision hulls written (slab boxes and handle hulls included)."""
    mass: float
    """Mass in kg (after any ``part_mass`` / ``total_mass``)."""
    volume: float
    """Volume the mass was derived from."""
    mass_source: str
    """'mesh', 'hulls' or 'convex_hull' (see ``twin.inertia``)."""
    body_pos: tuple[float, float, float]
    """Body frame origin in the asset's world frame at q = 0."""
    seconds: float
    """Wall time writing the part (visual, hulls, inertia), rounded to ms."""
    collision_seconds: float
    """Wall time making its collision hulls, rounded to ms."""
    boxes: int = 0
    """How many of the hulls are slab boxes (thin panels)."""
    handle_hulls: int = 0
    """How many of the hulls hold the handle (after the boxes)."""
    density: float = 0.0
    """Density the volume was multiplied by (kg/m³), before any ``part_mass`` / ``total_mass``."""
    mass_rule: str = ""
    """Where the density or mass came from: 'default', 'model' (``Part.density``), 'part_density',
    'part_mass'; '+total_mass' when scaled to the total."""


@dataclass(frozen=True)
class JointRecord:
    """One joint as exported (the exported model's joint table)."""

    type: str
    """'revolute' or 'prismatic'."""
    parent: str
    """Parent body / link name."""
    child: str
    """Child body / link name."""
    axis: tuple[float, float, float]
    """Unit axis (asset world frame = joint frame orientation)."""
    origin: tuple[float, float, float]
    """Pivot in the asset's world frame at q = 0 (the child body origin)."""
    limits: tuple[float, float]
    """(lower, upper) in radians / scene units."""
    damping: float
    """Joint damping as written."""
    frictionloss: float
    """Dry friction as written."""
    armature: float
    """Armature as written (MJCF only)."""
    state_values: dict[str, float]
    """Observed joint value per state (0 at the closed state, opening positive)."""
    effort: float = 0.0
    """Effort limit as written (N·m or N)."""
    velocity: float = 0.0
    """Velocity limit as written (rad/s or m/s)."""
    moving_mass: float = 0.0
    """m of the dynamics rule: the mass the joint moves (kg)."""
    moving_inertia: float = 0.0
    """I of the dynamics rule: moment of inertia about the hinge axis (kg·m²), or the mass for a slide."""
    gravity_load: float = 0.0
    """G of the dynamics rule: largest gravity torque / force along the joint (N·m or N)."""
    headroom: float = 0.0
    """Upper limit minus the largest observed value (rad / m): the room added beyond the observation."""
    headroom_source: str = ""
    """What set the upper limit: the MuJoCo sweep's first contact, the carcass, a cap, or the model's own
    range ('model')."""


@dataclass(frozen=True)
class HandleRecord:
    """One part's grasp site as exported (asset world frame at q = 0)."""

    part: str
    """The part (body / link) it belongs to."""
    site: str
    """MJCF site name and URDF fixed-link name (``<part>_handle``)."""
    position: tuple[float, float, float]
    """Grasp point."""
    approach: tuple[float, float, float]
    """Unit approach direction (into the outer face)."""
    axis: tuple[float, float, float]
    """Unit direction the fingers close along."""
    width: float
    """Grasp width (m)."""
    length: float
    """Handle length (m)."""
    standoff: float
    """Standoff from the face (m)."""
    source: str
    """'protrusion', 'far_edge' or 'model'."""


@dataclass(frozen=True)
class ExportReport:
    """Everything ``export`` reports; ``save`` / ``load`` keep it as ``export_report.json``."""

    meta: dict = field(default_factory=dict)
    """The object's provenance (``ArticulatedObject.meta``: source capture, result folder, ...)."""
    degraded: tuple[str, ...] = ()
    """Degradations: conversion fallbacks, CoACD fallbacks, budgets not met, widened limits."""
    notes: tuple[str, ...] = ()
    """Informational notes (unseen faces left out of the visual mesh, mass source)."""
    parts: dict[str, PartRecord] = field(default_factory=dict)
    """Part name -> record, base first (depth-first body order)."""
    joints: dict[str, JointRecord] = field(default_factory=dict)
    """Joint name -> record, in body order."""
    world_from_capture: np.ndarray = field(default_factory=lambda: np.eye(4))
    """[4, 4] asset world frame from the capture frame (identity unless recentred)."""
    geom_part: dict[str, str] = field(default_factory=dict)
    """Every geom name (visual and collision) -> its part name."""
    handles: dict[str, HandleRecord] = field(default_factory=dict)
    """Handle site name -> record, one per movable part with a known grasp."""

    def states(self) -> dict[str, dict[str, float]]:
        """State name -> {joint name: observed value}."""
        out: dict[str, dict[str, float]] = {}
        for name, j in self.joints.items():
            for s, v in j.state_values.items():
                out.setdefault(s, {})[name] = float(v)
        return out

    def to_json(self) -> dict:
        """Plain-JSON dict (the content of export_report.json)."""
        return jsonable(asdict(self))

    @classmethod
    def from_json(cls, d: dict) -> "ExportReport":
        """The report from a ``to_json`` dict; top-level keys it does not know (such as the settings that
        older exports wrote) are ignored."""
        parts = {n: PartRecord(**{**p, "visual_files": tuple(p["visual_files"]), "body_pos": tuple(p["body_pos"])})
                 for n, p in d.get("parts", {}).items()}
        joints = {n: JointRecord(**{**j, "axis": tuple(j["axis"]), "origin": tuple(j["origin"]),
                                    "limits": tuple(j["limits"]), "state_values": dict(j["state_values"])})
                  for n, j in d.get("joints", {}).items()}
        handles = {n: HandleRecord(**{**h, **{k: tuple(h[k]) for k in ("position", "approach", "axis")}})
                   for n, h in d.get("handles", {}).items()}
        return cls(dict(d.get("meta") or {}), tuple(d.get("degraded", ())), tuple(d.get("notes", ())), parts, joints,
                   np.asarray(d.get("world_from_capture", np.eye(4)), np.float64), dict(d.get("geom_part", {})),
                   handles=handles)

    def save(self, path: str) -> str:
        """Write ``path`` (json, indented); returns it."""
        with open(path, "w") as f:
            json.dump(self.to_json(), f, indent=2)
        return path

    @classmethod
    def load(cls, path: str) -> "ExportReport":
        """Read an export_report.json."""
        with open(path) as f:
            return cls.from_json(json.load(f))
