"""The asset as the writers see it: bodies, joints and files of one exported asset folder, and the geom
naming both writers share. ``twin.export`` builds an ``AssetLayout``; ``twin.urdf``, ``twin.mjcf`` and
``twin.readme`` only read it.

Frames: each body / link frame sits at its joint's origin (the pivot) with the world orientation; the
base's frame is the asset world origin. Naming: body / link name == part name; visual geoms
``{part}_visual`` (``{part}_visual_{k}`` when a part has several materials); collision geoms
``{part}_collision_{k}``; a part's grasp site / fixed link ``{part}_handle``. Joints: q = 0 closed, opening
positive; keyframes ``closed`` (all 0), ``open`` (every joint at its largest observed value) and the observed
states (``start``, ``end``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twin.report import ExportReport


@dataclass(frozen=True)
class VisualPiece:
    """One visual mesh file of a part (a part may have several, one per material)."""

    mesh_file: str
    """OBJ file name inside the assets folder."""
    texture_file: str | None
    """PNG file name inside the assets folder, or None for a plain colour."""
    rgba: tuple[float, float, float, float]
    """Material colour (white when textured, so the texture is not tinted)."""
    num_faces: int
    """Triangles written."""


@dataclass(frozen=True)
class HandleSite:
    """Where a robot grasps a part, as written: MJCF site ``<part>_handle``, URDF fixed link ``<part>_handle``."""

    pos: np.ndarray
    """[3] grasp point in the part's body frame."""
    frame: np.ndarray
    """[3, 3] grasp frame, columns in the body frame: x = the direction the fingers close along (across the
    bar), y = along the handle, z = the approach direction (into the part's outer face)."""
    width: float
    """Grasp width along x (m)."""
    length: float
    """Handle extent along y (m)."""
    standoff: float
    """How far the handle stands off the face (m; 0: no protrusion)."""
    source: str
    """'protrusion', 'far_edge' or 'model' (see twin.model.Handle)."""


@dataclass(frozen=True)
class PartAsset:
    """One body / link as written."""

    name: str
    parent: str | None
    """Parent body name (None for the base)."""
    pos: np.ndarray
    """[3] body frame origin in the asset's world frame at q = 0 (orientation = world)."""
    visuals: tuple[VisualPiece, ...]
    """One piece per visual file."""
    collisions: tuple[str, ...]
    """Collision hull OBJ file names (assets folder)."""
    mass: float
    com: np.ndarray
    """[3] centre of mass in the body frame."""
    inertia: np.ndarray
    """[3, 3] inertia about the centre of mass (body axes)."""
    handle: HandleSite | None = None
    """Grasp site of a movable part (None: none known)."""


@dataclass(frozen=True)
class JointAsset:
    """One joint as written (frames: see module doc)."""

    name: str
    type: str
    """'revolute' or 'prismatic'."""
    parent: str
    child: str
    axis: np.ndarray
    """[3] unit axis in the joint (= child body) frame."""
    limits: tuple[float, float]
    damping: float
    frictionloss: float
    armature: float
    effort: float
    velocity: float
    state_values: dict
    limit_timeconst: float = 0.02
    """MuJoCo solreflimit time constant (s)."""
    open_value: float = 0.0
    """The largest observed value (q = 0 is closed): the ``open`` keyframe."""


@dataclass(frozen=True)
class AssetLayout:
    """Everything the URDF and MJCF writers need (bodies in depth-first order, base first)."""

    name: str
    parts: tuple[PartAsset, ...]
    joints: tuple[JointAsset, ...]
    states: tuple[str, ...]
    self_collision: bool
    diagonal: float
    floor_z: float


@dataclass(frozen=True)
class AssetPaths:
    """Files written by ``twin.export.export`` and what happened on the way."""

    urdf: str
    mjcf: str
    scene_xml: str
    readme: str
    assets_dir: str
    report: ExportReport = field(default_factory=ExportReport)
    """Per part and joint numbers, degradations, geom -> part map, asset-from-capture transform (also
    written as export_report.json)."""


def geom_names(pa: PartAsset) -> list[str]:
    """Visual geom names then collision geom names of one part (shared by both writers)."""
    vis = [f"{pa.name}_visual"] if len(pa.visuals) == 1 else [f"{pa.name}_visual_{k}" for k in range(len(pa.visuals))]
    return vis + [f"{pa.name}_collision_{k}" for k in range(len(pa.collisions))]


def handle_name(part: str) -> str:
    """The grasp site (MJCF) / fixed link (URDF) of ``part``."""
    return f"{part}_handle"
