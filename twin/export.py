"""``export(obj, out_dir, settings) -> AssetPaths``: one ArticulatedObject -> a simulator asset folder
laid out like mujoco_menagerie::

    out_dir/asset.urdf   out_dir/asset.xml (MJCF, the URDF's stem)   out_dir/scene.xml (floor, light, includes asset.xml)
    out_dir/assets/      {part}_visual*.obj/.mtl/.png, {part}_collision_{k}.obj
    out_dir/README.md    how the asset was derived (source, settings, joint table, frame transform)

Frames: each body / link frame sits at its joint's origin (the pivot) with the world orientation;
the base link's frame is the world origin (or, with ``recenter``, the base's floor centre moved to
the origin — recorded as ``report['world_from_capture']``). Meshes are written in their body frame.

Naming (so a renderer can map geoms back to parts): body / link name == part name; visual geoms
``{part}_visual`` (``{part}_visual_{k}`` when a part has several materials); collision geoms
``{part}_collision_{k}``; ``report['geom_part']`` maps every geom name to its part name.
"""
from __future__ import annotations

import json
import logging
import os
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from gear.io.result import jsonable
from twin.model import ArticulatedObject

log = logging.getLogger(__name__)
GRAVITY = 9.81


@dataclass(frozen=True)
class ExportSettings:
    """How an ArticulatedObject becomes URDF + MJCF (preset table ``[export]``)."""

    collision: Literal["coacd", "components", "convex_hull", "none"] = "coacd"
    """Collision geometry per part: CoACD decomposition, one hull per closed piece (exact for parts
    built from convex primitives), one convex hull, or none."""
    coacd_threshold: float = 0.08
    """CoACD concavity threshold (smaller = more, tighter hulls; slower)."""
    max_convex_hull: int = 16
    """Hull cap per part (CoACD merges down to it; -1 = no cap)."""
    max_ch_vertex: int = 64
    """Vertex cap per hull (MuJoCo / PyBullet collide faster with small hulls)."""
    coacd_preprocess_resolution: int = 30
    """CoACD manifold pre-processing voxel resolution."""
    coacd_resolution: int = 500
    """CoACD surface sampling resolution for the concavity metric."""
    coacd_mcts_iterations: int = 20
    """CoACD MCTS iterations per cut (150 is CoACD's default; lower is faster)."""
    coacd_mcts_nodes: int = 10
    """CoACD MCTS child nodes per search step."""
    coacd_mcts_max_depth: int = 2
    """CoACD MCTS search depth."""
    coacd_time_limit_s: float = 60.0
    """Wall-clock limit per part; beyond it the CoACD process is killed and the convex hull is used
    (recorded in report['degraded'])."""
    coacd_max_faces: int = 4000
    """Part meshes with more faces are decimated to this many before CoACD (speed; the hulls are
    coarse anyway)."""
    coacd_workers: int = 1
    """CoACD processes run at once (one part each); raise it on machines with spare cores (the time
    limit is wall-clock, so oversubscribed cores make fallbacks likelier)."""
    coacd_threads: int = 1
    """OpenMP threads given to each CoACD process."""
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
    damping: float = 0.5
    """Joint damping per child mass × size² (revolute, N·m·s/rad) or per mass (prismatic, N·s/m), 1/s."""
    frictionloss: float = 0.02
    """Dry joint friction per child mass × g × size (revolute) or per mass × g (prismatic)."""
    armature: float = 0.01
    """Rotor inertia per child mass × size² (revolute) or per mass (prismatic)."""
    effort: float = 20.0
    """URDF effort limit per child mass × g × size (revolute) or per mass × g (prismatic)."""
    limit_timeconst: float = 0.02
    """MuJoCo joint-limit softness (solreflimit time constant, s) for a part of size 1; scaled by
    sqrt(size) so the relative limit overshoot under gravity is the same at every size."""
    velocity: float = 3.0
    """URDF velocity limit: rad/s (revolute) or object diagonals / s (prismatic)."""
    limit_margin: float = 0.0
    """Fraction of the observed range added on each side of joint limits (from_result only)."""
    recenter: bool = False
    """Put the base on the floor (z = 0) centred at the origin instead of keeping the capture frame."""
    self_collision: bool = False
    """Collide parts of the object with each other (besides parent-child pairs, never collided)."""
    name: str | None = None
    """Asset name (default: the object's name)."""


@dataclass(frozen=True)
class AssetPaths:
    """Files written by ``export`` and what happened on the way."""

    urdf: str
    mjcf: str
    scene_xml: str
    readme: str
    assets_dir: str
    report: dict = field(default_factory=dict)
    """Per part (visual faces, hulls, mass, inertia source), joints, 'degraded' notes, 'geom_part',
    'world_from_capture' (4x4), timings."""


@dataclass(frozen=True)
class PartAsset:
    """One body / link as written."""

    name: str
    parent: str | None
    """Parent body name (None for the base)."""
    pos: np.ndarray
    """[3] body frame origin in the asset's world frame at q = 0 (orientation = world)."""
    visuals: tuple
    """``twin.meshes.VisualPiece`` per visual file."""
    collisions: tuple[str, ...]
    """Collision hull OBJ file names (assets folder)."""
    mass: float
    com: np.ndarray
    """[3] centre of mass in the body frame."""
    inertia: np.ndarray
    """[3, 3] inertia about the centre of mass (body axes)."""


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


def export(obj: ArticulatedObject, out_dir: str, settings: ExportSettings = ExportSettings(),
           urdf_name: str = "asset.urdf") -> AssetPaths:
    """Write URDF + MJCF + scene + meshes + README for ``obj`` into ``out_dir`` (created). The MJCF
    takes the URDF's stem (``asset.urdf`` -> ``asset.xml``)."""
    if not urdf_name.endswith(".urdf") or os.sep in urdf_name:
        raise ValueError(f"urdf_name must be a file name ending in .urdf, got {urdf_name!r}")
    stem = urdf_name[: -len(".urdf")]
    from twin.mjcf import write_mjcf, write_scene
    from twin.readme import write_readme
    from twin.urdf import write_urdf

    obj.validate()
    validate_settings(settings)
    assets = os.path.join(out_dir, "assets")
    os.makedirs(assets, exist_ok=True)
    layout, report = build_layout(obj, assets, settings)
    paths = AssetPaths(
        urdf=os.path.join(out_dir, urdf_name), mjcf=os.path.join(out_dir, f"{stem}.xml"),
        scene_xml=os.path.join(out_dir, "scene.xml"), readme=os.path.join(out_dir, "README.md"),
        assets_dir=assets, report=report,
    )
    write_urdf(layout, paths.urdf)
    write_mjcf(layout, paths.mjcf)
    write_scene(layout, paths.scene_xml, os.path.basename(paths.mjcf))
    write_readme(obj, layout, settings, report, paths)
    with open(os.path.join(out_dir, "export_report.json"), "w") as f:
        json.dump(jsonable({"settings": asdict(settings), "meta": dict(obj.meta or {}), **report}), f, indent=2)
    if report["degraded"]:
        log.warning("export of %s degraded: %s", layout.name, "; ".join(report["degraded"]))
    return paths


def validate_settings(s: ExportSettings) -> None:
    """Raise ValueError listing every unusable setting at once."""
    p = []
    if s.collision not in ("coacd", "components", "convex_hull", "none"):
        p.append(f"collision={s.collision!r}: use coacd | components | convex_hull | none")
    for name in ("density", "coacd_time_limit_s", "coacd_threshold", "limit_timeconst", "velocity"):
        if not getattr(s, name) > 0:
            p.append(f"{name}={getattr(s, name)!r} must be > 0")
    for name in ("damping", "frictionloss", "armature", "effort", "limit_margin"):
        if not getattr(s, name) >= 0:
            p.append(f"{name}={getattr(s, name)!r} must be >= 0")
    if s.total_mass is not None and not s.total_mass > 0:
        p.append(f"total_mass={s.total_mass!r} must be > 0 (or None)")
    if s.coacd_workers < 1 or s.coacd_threads < 1:
        p.append("coacd_workers and coacd_threads must be >= 1")
    if s.max_visual_faces < 4 or s.coacd_max_faces < 4:
        p.append("max_visual_faces and coacd_max_faces must be >= 4")
    if s.max_ch_vertex != -1 and s.max_ch_vertex < 4:
        p.append(f"max_ch_vertex={s.max_ch_vertex} must be >= 4 (or -1 for no cap)")
    if s.max_convex_hull == 0 or s.max_convex_hull < -1:
        p.append(f"max_convex_hull={s.max_convex_hull} must be >= 1 (or -1 for no cap)")
    if p:
        raise ValueError("invalid ExportSettings:\n  - " + "\n  - ".join(p))


def recenter_transform(obj: ArticulatedObject, recenter: bool) -> np.ndarray:
    """[4, 4] asset-world-from-capture transform: identity, or a translation putting the base's
    bounding-box bottom centre at the origin."""
    T = np.eye(4)
    if recenter:
        lo, hi = np.asarray(obj.parts[0].mesh.bounds)
        T[:3, 3] = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return T


def _dfs_order(obj: ArticulatedObject) -> list[int]:
    """Part indices base first, each child right after its parent's subtree starts."""
    kids: dict[int, list[int]] = {}
    for j in obj.joints:
        kids.setdefault(j.parent, []).append(j.child)
    order, stack = [], [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(kids.get(i, [])))
    return order


def _body_mesh(obj: ArticulatedObject, i: int, pos: np.ndarray, T: np.ndarray):
    """Part i's mesh in its body frame (world -> asset world ``T`` -> minus the body origin ``pos``)."""
    M = np.eye(4)
    M[:3, 3] = -pos
    mesh = obj.parts[i].mesh.copy()
    mesh.apply_transform(M @ T)
    return mesh


def _collisions(obj: ArticulatedObject, meshes: dict, settings: ExportSettings) -> dict:
    """part index -> CollisionResult; CoACD parts run concurrently (``coacd_workers`` processes), each
    with its own time limit."""
    from concurrent.futures import ThreadPoolExecutor

    from twin.collision import part_collision

    workers = max(1, int(settings.coacd_workers)) if settings.collision == "coacd" else 1
    with ThreadPoolExecutor(max_workers=workers) as pool:  # threads only wait on the CoACD processes
        futures = {i: pool.submit(part_collision, m, settings, obj.parts[i].name) for i, m in meshes.items()}
        return {i: f.result() for i, f in futures.items()}


def _part_asset(obj, i, pos, mesh, col, assets, settings, report) -> tuple[PartAsset, object]:
    """Write one part's meshes; returns its PartAsset (mass from density) and its body-frame mesh."""
    import time

    from twin.inertia import part_inertial
    from twin.meshes import clean_mesh, decimate, seen_faces, write_obj_plain, write_visual

    t0 = time.perf_counter()
    part = obj.parts[i]
    n_in = len(mesh.faces)
    seen = seen_faces(mesh)
    if not seen.all():  # geometry no view saw (a swept drawer box): collision and inertia only
        note = (f"{part.name}: {int((~seen).sum())} of {n_in} faces were never seen (completed behind the "
                "observed surface): in the collision hulls and inertia, not in the visual mesh")
        log.info(note)
        report["notes"].append(note)
    vis = decimate(clean_mesh(mesh.submesh([np.flatnonzero(seen)], append=True) if not seen.all() else mesh),
                   settings.max_visual_faces, settings.seed)
    pieces = write_visual(vis, assets, f"{part.name}_visual", settings.max_materials, settings.bake_cell_px)
    if len(vis.faces) > settings.max_visual_faces:
        report["degraded"].append(f"{part.name}: visual mesh kept {len(vis.faces)} faces, over the budget of "
                                  f"{settings.max_visual_faces} (too few shared vertices to decimate)")
        log.warning(report["degraded"][-1])
    files = []
    for k, h in enumerate(col.hulls):
        files.append(f"{part.name}_collision_{k}.obj")
        write_obj_plain(os.path.join(assets, files[-1]), h)
    density = part.density if part.density is not None else settings.density
    inert = part_inertial(clean_mesh(mesh), col.hulls, density)
    report["degraded"].extend(col.notes)
    if inert.source != "mesh":
        note = f"{part.name}: visual mesh not watertight, mass from {inert.source}"
        log.info(note)
        report["notes"].append(note)
    report["parts"][part.name] = {
        "input_faces": n_in, "visual_faces": sum(p.num_faces for p in pieces), "visual_files": [p.mesh_file for p in pieces],
        "textured": any(p.texture_file for p in pieces), "collision": col.method, "hulls": len(col.hulls),
        "mass": inert.mass, "volume": inert.volume, "mass_source": inert.source,
        "body_pos": pos.tolist(), "seconds": round(time.perf_counter() - t0, 3),
        "collision_seconds": round(col.seconds, 3),
    }
    parent = obj.joint_of(i)
    pa = PartAsset(part.name, None if parent is None else obj.parts[parent.parent].name, pos, tuple(pieces),
                   tuple(files), inert.mass, inert.com, inert.inertia)
    return pa, mesh


def _joint_asset(obj, j, mass: float, size: float, diag: float, report) -> JointAsset:
    s = report["_settings"]
    lo, hi = (float(v) for v in j.limits)
    min_span = 1e-4 if j.type == "revolute" else 1e-4 * diag
    if hi - lo < min_span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - min_span / 2, mid + min_span / 2
        report["degraded"].append(f"{j.name}: zero-width limits widened to {hi - lo:.3g}")
    if j.type == "revolute":
        k2, k1, vel = mass * size * size, mass * GRAVITY * size, s.velocity
    else:
        k2, k1, vel = mass, mass * GRAVITY, s.velocity * diag
    return JointAsset(j.name, j.type, obj.parts[j.parent].name, obj.parts[j.child].name,
                      np.asarray(j.axis, np.float64) / np.linalg.norm(j.axis), (lo, hi),
                      s.damping * k2, s.frictionloss * k1, s.armature * k2, s.effort * k1, vel,
                      {k: float(v) for k, v in j.state_values.items()},
                      max(0.004, s.limit_timeconst * float(np.sqrt(size))))


def build_layout(obj: ArticulatedObject, assets: str, settings: ExportSettings) -> tuple[AssetLayout, dict]:
    """Write every part's meshes into ``assets`` and compute bodies, inertials and joint parameters."""
    T = recenter_transform(obj, settings.recenter)
    report = {"degraded": list((obj.meta or {}).get("conversion_degraded", [])), "notes": [], "parts": {},
              "joints": {}, "world_from_capture": T.tolist(), "_settings": settings}
    order = _dfs_order(obj)
    pos = {0: np.zeros(3)}
    for j in obj.joints:
        pos[j.child] = (T @ np.append(np.asarray(j.origin, np.float64), 1.0))[:3]
    meshes = {i: _body_mesh(obj, i, pos[i], T) for i in order}
    cols = _collisions(obj, meshes, settings)
    built = {i: _part_asset(obj, i, pos[i], meshes[i], cols[i], assets, settings, report) for i in order}
    masses = {i: built[i][0].mass for i in order}
    if settings.total_mass is not None:
        scale = float(settings.total_mass) / sum(masses.values())
        for i in order:
            pa = built[i][0]
            built[i] = (PartAsset(pa.name, pa.parent, pa.pos, pa.visuals, pa.collisions, pa.mass * scale, pa.com,
                                  pa.inertia * scale), built[i][1])
            masses[i] *= scale
            report["parts"][pa.name]["mass"] = pa.mass * scale
    diag = obj.diagonal()
    joints = []
    for i in order[1:]:
        j = obj.joint_of(i)
        sub = _subtree(obj, i)
        size = float(np.linalg.norm(built[i][1].extents))
        ja = _joint_asset(obj, j, sum(masses[k] for k in sub), size, diag, report)
        joints.append(ja)
        report["joints"][j.name] = {"type": ja.type, "parent": ja.parent, "child": ja.child, "axis": ja.axis.tolist(),
                                    "origin": pos[i].tolist(), "limits": list(ja.limits), "damping": ja.damping,
                                    "frictionloss": ja.frictionloss, "armature": ja.armature, "state_values": ja.state_values}
    report["geom_part"] = {g: pa.name for pa, _ in built.values() for g in geom_names(pa)}
    floor = min(float((obj.bounds(s)[0] + T[:3, 3])[2]) for s in obj.states)
    del report["_settings"]
    layout = AssetLayout(settings.name or obj.name, tuple(built[i][0] for i in order), tuple(joints), tuple(obj.states),
                         settings.self_collision, diag, floor)
    return layout, report


def _subtree(obj: ArticulatedObject, i: int) -> list[int]:
    out = [i]
    for j in obj.joints:
        if j.parent == i:
            out += _subtree(obj, j.child)
    return out


def geom_names(pa: PartAsset) -> list[str]:
    """Visual geom names then collision geom names of one part (shared by both writers)."""
    vis = [f"{pa.name}_visual"] if len(pa.visuals) == 1 else [f"{pa.name}_visual_{k}" for k in range(len(pa.visuals))]
    return vis + [f"{pa.name}_collision_{k}" for k in range(len(pa.collisions))]
