"""ArticulationResult: what reconstruction writes and eval / export read.

On disk (RESULT_DIR):
    result.json                       this dataclass (see ``to_json``)
    parts/{state}/static.ply          part 0 mesh in that state (world frame), vertex colours
    parts/{state}/dynamic_{i}.ply     movable part i (i = 1..K) in that state
    surfels.npz                       optional: canonical surfels + part labels
    renders/                          optional: part segmentation renders (png)
``state`` is the dataset name ('start' / 'end'). Joint values follow twin.model.Joint: revolute in
radians about (origin, axis), prismatic in scene units along axis, one value per state; the
canonical state has value 0 unless stated otherwise.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field

import numpy as np

RESULT_VERSION = 2
"""Version of the result.json layout this code writes (``ArticulationResult.version``); bump it when a
field changes meaning or is removed. Version 2 added ``handles`` and ``JointResult.closed_state``."""
READS_VERSIONS = (1, 2)
"""Layouts this code reads: a version 1 result has no handles and no closed state (both left empty)."""


@dataclass(frozen=True)
class JointResult:
    """One movable part's estimated joint."""

    part: int
    """Index of the movable part (1..K); part 0 is static."""
    type: str
    """'revolute' or 'prismatic'."""
    axis: tuple[float, float, float]
    """Unit axis direction, world frame."""
    origin: tuple[float, float, float]
    """Pivot: point on the axis closest to the part's centre (revolute); part centre (prismatic)."""
    state_values: dict[str, float]
    """Joint value per dataset state ('start', 'end'): radians or scene units."""
    transform: tuple[tuple[float, ...], ...]
    """4x4 world rigid motion of the part from the canonical state to the other state."""
    closed_state: str | None = None
    """Dataset state in which the part is closed (nearest the static body, or inside it): the exported
    joint has q = 0 there and opens towards positive q. None when not decided (version 1 results)."""


@dataclass(frozen=True)
class HandleResult:
    """Where a robot grasps one movable part, found from its mesh in the closed state (gear.mesh.handles)
    and given in the canonical state's world frame, like the part meshes."""

    part: int
    """Index of the movable part (1..K)."""
    position: tuple[float, float, float]
    """Grasp point: the handle's centre (a protrusion), or the face point farthest from the hinge."""
    approach: tuple[float, float, float]
    """Unit direction a gripper moves along to reach the grasp point: into the part's outer face."""
    axis: tuple[float, float, float]
    """Unit direction along which the fingers close (across a bar handle); perpendicular to ``approach``."""
    width: float
    """Grasp width across ``axis`` (scene units): the bar's thickness, or a pinch width on a plain edge."""
    length: float
    """Extent of the handle perpendicular to ``axis`` and ``approach`` (scene units)."""
    standoff: float
    """How far the handle stands off the outer face: the height of its outer side (scene units; 0 for no
    protrusion)."""
    source: str
    """'protrusion' (a handle found on the outer face) or 'far_edge' (none: the face region farthest
    from the hinge, or the drawer front's centre)."""


@dataclass(frozen=True)
class PartResult:
    """One part of the segmentation."""

    index: int
    """0 = static, 1..K movable."""
    name: str
    """'static' or 'dynamic_{i}'."""
    num_surfels: int = 0
    """Canonical surfels assigned to this part (hard argmax)."""
    meshes: dict[str, str] = field(default_factory=dict)
    """State name -> mesh path relative to the result folder (may be empty if meshing failed)."""


@dataclass(frozen=True)
class ArticulationResult:
    """Parts and joints estimated from a two-state capture (no ground truth in here)."""

    canonical_state: str
    """Dataset name of the canonical state (the one with more visible dynamic geometry)."""
    parts: tuple[PartResult, ...]
    """K + 1 parts, index order."""
    joints: tuple[JointResult, ...]
    """K joints, one per movable part."""
    num_parts_given: int | None = None
    """K passed by the user, or None when estimated."""
    evidence: dict = field(default_factory=dict)
    """How K / joint types were decided (cluster sizes, residuals, angles...)."""
    region_source: str = "none"
    """Which region proposals the E-step used: 'scene', 'sam', 'builtin' or 'none'."""
    degraded: tuple[str, ...] = ()
    """Human-readable notes for every stage that degraded (never silent)."""
    timings: dict[str, float] = field(default_factory=dict)
    """Stage name -> seconds."""
    settings: dict = field(default_factory=dict)
    """The effective settings, so the run can be repeated."""
    selection: dict = field(default_factory=dict)
    """Model selection record (held-out render loss per checkpoint, chosen iterate)."""
    source: str = ""
    """The capture folder this came from."""
    handles: tuple[HandleResult, ...] = ()
    """One grasp per movable part (version 2; empty when none was found or for version 1 results)."""
    version: int = RESULT_VERSION
    """Layout version of result.json (``RESULT_VERSION`` when written by this code)."""

    @property
    def num_movable(self) -> int:
        return len(self.joints)

    def to_json(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_json(d: dict, where: str = "result.json") -> "ArticulationResult":
        """The result stored in ``d`` (parsed result.json); raises ValueError, naming ``where``, when its
        version is missing, newer than or unknown to this code (``check_version``)."""
        check_version(d, where)
        parts = tuple(PartResult(**p) for p in d["parts"])
        joints = tuple(
            JointResult(
                part=int(j["part"]), type=j["type"], axis=tuple(map(float, j["axis"])),
                origin=tuple(map(float, j["origin"])),
                state_values={k: float(v) for k, v in j["state_values"].items()},
                transform=tuple(tuple(map(float, r)) for r in j["transform"]),
                closed_state=j.get("closed_state"),
            )
            for j in d["joints"]
        )
        handles = tuple(HandleResult(part=int(h["part"]), position=tuple(map(float, h["position"])),
                                     approach=tuple(map(float, h["approach"])), axis=tuple(map(float, h["axis"])),
                                     width=float(h["width"]), length=float(h["length"]),
                                     standoff=float(h["standoff"]), source=str(h["source"]))
                        for h in d.get("handles", ()))
        rest = {k: d[k] for k in ("num_parts_given", "evidence", "region_source", "timings", "settings",
                                   "selection", "source", "version") if k in d}
        rest["degraded"] = tuple(d.get("degraded", ()))
        return ArticulationResult(canonical_state=d["canonical_state"], parts=parts, joints=joints, handles=handles,
                                  **rest)


def save_result(result: ArticulationResult, out_dir: str, meshes: dict[tuple[int, str], "object"] | None = None) -> str:
    """Write result.json (and, optionally, trimesh meshes keyed by (part, state)) into ``out_dir``.
    Returns the path of result.json."""
    os.makedirs(out_dir, exist_ok=True)
    for (k, state), mesh in (meshes or {}).items():
        rel = result.parts[k].meshes.get(state) or mesh_relpath(k, state)
        path = os.path.join(out_dir, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        mesh.export(path)
    path = os.path.join(out_dir, "result.json")
    with open(path, "w") as f:
        json.dump(jsonable(result.to_json()), f, indent=2)
    return path


def load_result(result_dir: str) -> ArticulationResult:
    """Read RESULT_DIR/result.json (mesh paths stay relative; see ``part_mesh_path``)."""
    path = os.path.join(result_dir, "result.json")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no result.json in {result_dir!r}: run `gear-twin reconstruct` first")
    with open(path) as f:
        try:
            d = json.load(f)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: corrupt json ({e})") from e
    return ArticulationResult.from_json(d, path)


def check_version(d: dict, where: str = "result.json") -> int:
    """The layout version of a parsed result.json, or ValueError saying what was found, what this code
    reads and what to do (a missing, newer or unknown version is never read as the current one)."""
    found = d.get("version") if isinstance(d, dict) else None
    reads = f"this gear-twin reads result versions {', '.join(map(str, READS_VERSIONS))}"
    if found is None:
        raise ValueError(f"{where}: no result version ('version' field missing); {reads}. Re-run "
                         "`gear-twin reconstruct` to write a result this code can read.")
    if isinstance(found, bool) or not isinstance(found, int) or found < 1:
        raise ValueError(f"{where}: unknown result version {found!r}; {reads}. The file was not written by "
                         "gear-twin or is damaged: re-run `gear-twin reconstruct`.")
    if found > RESULT_VERSION:
        raise ValueError(f"{where}: result version {found} is newer than this code; {reads}. Upgrade gear-twin "
                         "(pip install -e . in a newer checkout) or re-run `gear-twin reconstruct` with this one.")
    if found not in READS_VERSIONS:
        raise ValueError(f"{where}: result version {found} is older than this code and has no reader; {reads}. "
                         "Re-run `gear-twin reconstruct` to write a current result.")
    return found


UNSEEN_ALPHA = 0
"""Vertex-colour alpha that marks part-mesh geometry no view saw (gear.mesh.complete's sweep of a drawer
box): an exporter puts it into collision and inertia, not into the visual mesh."""


def mesh_relpath(part: int, state: str) -> str:
    """Conventional relative path of a part mesh: parts/{state}/static.ply or dynamic_{i}.ply."""
    return os.path.join("parts", state, "static.ply" if part == 0 else f"dynamic_{part}.ply")


def part_mesh_path(result_dir: str, result: ArticulationResult, part: int, state: str) -> str | None:
    """Absolute path of a part mesh, or None when the result has none for that state."""
    rel = result.parts[part].meshes.get(state)
    return os.path.join(result_dir, rel) if rel else None


def jsonable(x):
    """Plain-JSON copy of nested dicts / lists / numpy values (keys become strings)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x
