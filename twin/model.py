"""The one articulated-object model. URDF and MJCF are two writers of it; procedural objects and
reconstruction results both become one.

Kinematics: part 0 is the static base (fixed to the world). Every other part hangs from one joint.
All geometry is stored in the **world frame at joint value q = 0** (the reference configuration).
A joint with value q moves its child part (and everything below it) by
- revolute: rotation by q radians about the line (``origin``, ``axis``), right-hand rule;
- prismatic: translation by q scene units along ``axis``.
``state_values`` holds the observed joint value in each dataset state ('start', 'end').
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from gear.maths import joint_transform, object_scale, robust_bounds

if TYPE_CHECKING:  # trimesh is a core dependency, imported lazily to keep `import twin` light
    import trimesh

JointType = Literal["revolute", "prismatic"]


@dataclass(frozen=True)
class Handle:
    """Where a robot grasps a part: world frame at q = 0 (see gear.io.result.HandleResult)."""

    position: np.ndarray
    """[3] grasp point."""
    approach: np.ndarray
    """[3] unit direction a gripper moves along to reach it (into the part's outer face)."""
    axis: np.ndarray
    """[3] unit direction along which the fingers close; perpendicular to ``approach``."""
    width: float
    """Grasp width across ``axis`` (scene units)."""
    length: float
    """Extent perpendicular to ``axis`` and ``approach`` (scene units)."""
    standoff: float = 0.0
    """How far the handle stands off the outer face (0: no protrusion)."""
    source: str = "protrusion"
    """'protrusion', 'far_edge' or 'model' (known from the model, e.g. a procedural object)."""


@dataclass(frozen=True)
class Part:
    """One rigid part (a URDF link / MJCF body)."""

    name: str
    """Link/body name; unique within the object, [A-Za-z0-9_] only."""
    mesh: "trimesh.Trimesh" = field(repr=False)
    """Visual mesh in world coordinates at q = 0. Colour lives in ``mesh.visual``: a
    ``TextureVisuals`` (uv + image) or per-vertex / per-face colours."""
    density: float | None = None
    """kg / scene-unit^3 used for inertia; None = the exporter's default."""
    handle: Handle | None = None
    """Grasp of a movable part (None: none known)."""


@dataclass(frozen=True)
class Joint:
    """A 1-DoF joint from ``parent`` to ``child`` (indices into ``ArticulatedObject.parts``)."""

    name: str
    """Joint name; unique, [A-Za-z0-9_] only."""
    type: JointType
    """'revolute' or 'prismatic'."""
    parent: int
    """Index of the parent part (0 = base)."""
    child: int
    """Index of the child part (>= 1)."""
    axis: np.ndarray
    """[3] unit axis direction in world coordinates at q = 0."""
    origin: np.ndarray
    """[3] a point on the axis in world coordinates (the pivot; for prismatic joints any point,
    conventionally the child's centre)."""
    limits: tuple[float, float]
    """(lower, upper) joint range in radians / scene units; must contain both state values."""
    state_values: dict[str, float] = field(default_factory=dict)
    """Observed joint value per dataset state, e.g. {'start': 0.0, 'end': 1.2}."""

    def transform(self, q: float) -> np.ndarray:
        """[4, 4] world-frame rigid motion applied to the child at joint value ``q``."""
        return joint_transform(self.type, self.axis, self.origin, q)


@dataclass(frozen=True)
class ArticulatedObject:
    """Parts + joints + provenance. ``parts[0]`` is the static base."""

    name: str
    """Object / asset name."""
    parts: tuple[Part, ...]
    """Rigid parts; parts[0] is the static base."""
    joints: tuple[Joint, ...]
    """One joint per movable part (len(parts) - 1), any order."""
    states: tuple[str, ...] = ("start", "end")
    """Names of the observed states (keys of every joint's ``state_values``)."""
    meta: dict = field(default_factory=dict)
    """Free-form provenance (source capture, settings, generator seed), written to the asset README."""

    def joint_of(self, part: int) -> Joint | None:
        """The joint whose child is ``part`` (None for the base)."""
        for j in self.joints:
            if j.child == part:
                return j
        return None

    def qpos(self, state: str) -> dict[str, float]:
        """Joint name -> value for one observed state."""
        return {j.name: float(j.state_values[state]) for j in self.joints}

    def part_transforms(self, q: dict[str, float] | str) -> list[np.ndarray]:
        """[P] list of [4, 4] world transforms of each part at joint values ``q`` (or a state name),
        composed down the kinematic tree."""
        if isinstance(q, str):
            q = self.qpos(q)
        out: list[np.ndarray | None] = [None] * len(self.parts)
        out[0] = np.eye(4)

        def resolve(i: int) -> np.ndarray:
            if out[i] is None:
                j = self.joint_of(i)
                if j is None:
                    raise ValueError(f"part {i} ({self.parts[i].name}) has no joint")
                out[i] = resolve(j.parent) @ j.transform(q.get(j.name, 0.0))
            return out[i]

        return [resolve(i) for i in range(len(self.parts))]

    def posed_meshes(self, q: dict[str, float] | str) -> list["trimesh.Trimesh"]:
        """Copies of the part meshes moved to joint values ``q`` (or a state name)."""
        Ts = self.part_transforms(q)
        meshes = []
        for part, T in zip(self.parts, Ts):
            m = part.mesh.copy()
            m.apply_transform(T)
            meshes.append(m)
        return meshes

    def bounds(self, state: str | None = None) -> np.ndarray:
        """[2, 3] axis-aligned bounds of the whole object (at q = 0, or at a state)."""
        meshes = self.posed_meshes(state) if state else [p.mesh for p in self.parts]
        return robust_bounds(np.concatenate([m.vertices for m in meshes]), trim=0.0)  # a mesh has no strays

    def diagonal(self) -> float:
        """Length of the bounding-box diagonal at q = 0 (the object's size scale)."""
        return object_scale(np.concatenate([p.mesh.vertices for p in self.parts]), trim=0.0)

    def validate(self) -> None:
        """Raise ValueError listing every structural problem at once."""
        problems = []
        names = [p.name for p in self.parts] + [j.name for j in self.joints]
        if len(set(p.name for p in self.parts)) != len(self.parts):
            problems.append("part names are not unique")
        if len(set(j.name for j in self.joints)) != len(self.joints):
            problems.append("joint names are not unique")
        for n in names:
            if not n.replace("_", "").isalnum():
                problems.append(f"name {n!r} has characters outside [A-Za-z0-9_]")
        children = sorted(j.child for j in self.joints)
        if children != list(range(1, len(self.parts))):
            problems.append(f"every part but the base needs exactly one joint (children {children})")
        for j in self.joints:
            if not 0 <= j.parent < len(self.parts) or j.parent == j.child:
                problems.append(f"joint {j.name}: bad parent {j.parent}")
            if j.type not in ("revolute", "prismatic"):
                problems.append(f"joint {j.name}: unknown type {j.type!r}")
            n = float(np.linalg.norm(j.axis))
            if not np.isfinite(n) or abs(n - 1.0) > 1e-6:
                problems.append(f"joint {j.name}: axis is not unit length ({n})")
            lo, hi = j.limits
            if not lo <= hi:
                problems.append(f"joint {j.name}: limits {j.limits} are reversed")
            for s in self.states:
                if s not in j.state_values:
                    problems.append(f"joint {j.name}: no value for state {s!r}")
                elif not lo - 1e-9 <= j.state_values[s] <= hi + 1e-9:
                    problems.append(f"joint {j.name}: state {s} value {j.state_values[s]} outside limits {j.limits}")
        for p in self.parts:
            if len(p.mesh.faces) == 0:
                problems.append(f"part {p.name}: empty mesh")
        if problems:
            raise ValueError(f"invalid ArticulatedObject {self.name!r}:\n  - " + "\n  - ".join(problems))
