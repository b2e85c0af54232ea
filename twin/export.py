"""``export(obj, out_dir, settings) -> AssetPaths``: one ArticulatedObject -> a simulator asset folder
laid out like mujoco_menagerie::

    out_dir/asset.urdf   out_dir/asset.xml (MJCF, the URDF's stem)   out_dir/scene.xml (floor, light, includes asset.xml)
    out_dir/assets/      {part}_visual*.obj/.mtl/.png, {part}_collision_{k}.obj
    out_dir/README.md    how the asset was derived (source, settings, joint table, frame transform)
    out_dir/export_report.json   the ``twin.report.ExportReport`` (per part / joint numbers, degradations)

Frames: each body / link frame sits at its joint's origin (the pivot) with the world orientation;
the base link's frame is the world origin (or, with ``recenter``, the base's floor centre moved to
the origin — recorded as ``ExportReport.world_from_capture``). Meshes are written in their body frame.

Naming (so a renderer can map geoms back to parts): see ``twin.layout``; ``ExportReport.geom_part`` maps
every geom name to its part name.
"""
from __future__ import annotations

import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from twin.collision import CollisionResult, part_collision
from twin.inertia import part_inertial
from twin.joints import add_headroom, handle_record, handle_site, joint_asset
from twin.layout import AssetLayout, AssetPaths, PartAsset, geom_names, handle_name
from twin.mass import MassPlan, mass_factors, mass_plan
from twin.meshes import clean_mesh, decimate, seen_faces, write_obj_plain, write_visual
from twin.mjcf import write_mjcf, write_scene
from twin.model import ArticulatedObject, Handle
from twin.naming import apply_names
from twin.overlaps import clear_overlaps
from twin.readme import write_readme
from twin.report import ExportReport, PartRecord
from twin.settings import ExportSettings, validate_settings
from twin.urdf import write_urdf

log = logging.getLogger(__name__)


def export(obj: ArticulatedObject, out_dir: str, settings: ExportSettings = ExportSettings(),
           urdf_name: str = "asset.urdf") -> AssetPaths:
    """Write URDF + MJCF + scene + meshes + README + export_report.json for ``obj`` into ``out_dir``
    (created). The MJCF takes the URDF's stem (``asset.urdf`` -> ``asset.xml``)."""
    if not urdf_name.endswith(".urdf") or os.sep in urdf_name:
        raise ValueError(f"urdf_name must be a file name ending in .urdf, got {urdf_name!r}")
    stem = urdf_name[: -len(".urdf")]
    obj.validate()
    validate_settings(settings)
    obj = apply_names(obj, settings.names)
    assets = os.path.join(out_dir, "assets")
    os.makedirs(assets, exist_ok=True)
    layout, report, points = build_layout(obj, assets, settings)
    paths = AssetPaths(
        urdf=os.path.join(out_dir, urdf_name), mjcf=os.path.join(out_dir, f"{stem}.xml"),
        scene_xml=os.path.join(out_dir, "scene.xml"), readme=os.path.join(out_dir, "README.md"),
        assets_dir=assets, report=report,
    )
    write_mjcf(layout, paths.mjcf)  # the overlap cuts and the hinge sweep compile it; rewritten at the end
    if settings.overlaps.enabled:
        layout, report = _clear_overlaps(layout, report, paths.mjcf, assets, settings)
        paths = replace(paths, report=report)
    layout, joints = add_headroom(layout, report.joints, points, paths.mjcf, settings)
    paths = replace(paths, report=replace(report, joints=joints))
    report = paths.report
    write_urdf(layout, paths.urdf)
    write_mjcf(layout, paths.mjcf)
    write_scene(layout, paths.scene_xml, os.path.basename(paths.mjcf))
    write_readme(obj, layout, settings, report, paths)
    report.save(os.path.join(out_dir, "export_report.json"))
    if report.degraded:
        log.warning("export of %s degraded: %s", layout.name, "; ".join(report.degraded))
    return paths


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


def _body_mesh(obj: ArticulatedObject, i: int, pos: np.ndarray, T: np.ndarray) -> trimesh.Trimesh:
    """Part i's mesh in its body frame (world -> asset world ``T`` -> minus the body origin ``pos``)."""
    M = np.eye(4)
    M[:3, 3] = -pos
    mesh = obj.parts[i].mesh.copy()
    mesh.apply_transform(M @ T)
    return mesh


def _collisions(obj: ArticulatedObject, meshes: dict, pos: dict, T: np.ndarray,
                settings: ExportSettings) -> dict[int, CollisionResult]:
    """part index -> CollisionResult (a part's handle, moved into its body frame, keeps hulls of its own);
    CoACD parts run concurrently (``coacd.workers`` processes), each with its own time limit."""
    workers = max(1, int(settings.coacd.workers)) if settings.collision == "coacd" else 1
    with ThreadPoolExecutor(max_workers=workers) as pool:  # threads only wait on the CoACD processes
        futures = {i: pool.submit(part_collision, m, settings, obj.parts[i].name,
                                  _body_handle(obj.parts[i].handle, pos[i], T)) for i, m in meshes.items()}
        return {i: f.result() for i, f in futures.items()}


def _body_handle(h: Handle | None, pos: np.ndarray, T: np.ndarray) -> Handle | None:
    """A model handle (world frame at q = 0) in the body frame at ``pos`` of the asset world ``T`` [4, 4]."""
    if h is None:
        return None
    R = T[:3, :3]
    return replace(h, position=R @ np.asarray(h.position, float) + T[:3, 3] - pos,
                   approach=R @ np.asarray(h.approach, float), axis=R @ np.asarray(h.axis, float))


@dataclass(frozen=True)
class _BuiltPart:
    """One part's meshes written: what the layout and the report take from it."""

    asset: PartAsset
    mesh: trimesh.Trimesh
    """The part's mesh in its body frame (all faces, seen or not)."""
    record: PartRecord
    degraded: tuple[str, ...]
    notes: tuple[str, ...]


def _part_asset(obj: ArticulatedObject, i: int, pos: np.ndarray, mesh: trimesh.Trimesh, col: CollisionResult,
                assets: str, settings: ExportSettings, plan: MassPlan) -> _BuiltPart:
    """Write one part's visual and collision meshes; its PartAsset (mass = closed volume × the plan's
    density; ``_fix_masses`` applies given masses) and report record."""
    t0 = time.perf_counter()
    part = obj.parts[i]
    degraded, notes = [], []
    n_in = len(mesh.faces)
    seen = seen_faces(mesh)
    if not seen.all():  # geometry no view saw (a swept drawer box): collision and inertia only
        notes.append(f"{part.name}: {int((~seen).sum())} of {n_in} faces were never seen (completed behind the "
                     "observed surface): in the collision hulls and inertia, not in the visual mesh")
        log.info(notes[-1])
    vis = decimate(clean_mesh(mesh.submesh([np.flatnonzero(seen)], append=True) if not seen.all() else mesh),
                   settings.max_visual_faces, settings.seed)
    pieces = write_visual(vis, assets, f"{part.name}_visual", settings.max_materials, settings.bake_cell_px)
    if len(vis.faces) > settings.max_visual_faces:
        degraded.append(f"{part.name}: visual mesh kept {len(vis.faces)} faces, over the budget of "
                        f"{settings.max_visual_faces} (too few shared vertices to decimate)")
        log.warning(degraded[-1])
    files = []
    for k, h in enumerate(col.hulls):
        files.append(f"{part.name}_collision_{k}.obj")
        write_obj_plain(os.path.join(assets, files[-1]), h)
    inert = part_inertial(clean_mesh(mesh), col.hulls, plan.density[i])
    degraded.extend(col.notes)
    notes.extend(col.info)
    if inert.source != "mesh":
        notes.append(f"{part.name}: visual mesh not watertight, mass from {inert.source}")
        log.info(notes[-1])
    record = PartRecord(
        input_faces=n_in, visual_faces=sum(p.num_faces for p in pieces), visual_files=tuple(p.mesh_file for p in pieces),
        textured=any(p.texture_file for p in pieces), collision=col.method, hulls=len(col.hulls), mass=inert.mass,
        volume=inert.volume, mass_source=inert.source, body_pos=tuple(pos.tolist()),
        seconds=round(time.perf_counter() - t0, 3), collision_seconds=round(col.seconds, 3), boxes=col.boxes,
        handle_hulls=col.handle_hulls, density=plan.density[i], mass_rule=plan.source[i])
    parent = obj.joint_of(i)
    pa = PartAsset(part.name, None if parent is None else obj.parts[parent.parent].name, pos, tuple(pieces),
                   tuple(files), inert.mass, inert.com, inert.inertia)
    return _BuiltPart(pa, mesh, record, tuple(degraded), tuple(notes))


def _fix_masses(built: dict[int, _BuiltPart], plan: MassPlan) -> dict[int, _BuiltPart]:
    """Parts named in ``mass.part_mass`` set to their mass, the others scaled to ``mass.total_mass`` (when
    given); each part's inertia scales with its mass."""
    factors = mass_factors({i: b.asset.mass for i, b in built.items()}, plan)
    out = {}
    for i, b in built.items():
        f, pa = factors[i], b.asset
        rule = b.record.mass_rule + ("+total_mass" if plan.total is not None and i not in plan.fixed else "")
        out[i] = replace(b, asset=replace(pa, mass=pa.mass * f, inertia=pa.inertia * f),
                         record=replace(b.record, mass=pa.mass * f, mass_rule=rule))
    return out


def _clear_overlaps(layout: AssetLayout, report: ExportReport, mjcf: str, assets: str,
                    settings: ExportSettings) -> tuple[AssetLayout, ExportReport]:
    """``twin.overlaps.clear_overlaps`` on the written asset, recorded in the report (a note when the cuts
    cleared every overlap, a degradation when one is left)."""
    layout, rep = clear_overlaps(layout, mjcf, assets, settings.overlaps)
    notes, degraded = list(report.notes), list(report.degraded)
    if rep.pairs:
        notes.append(f"collision overlaps between parts at the observed states cut apart ({rep.cuts} hull clips"
                     f"{f', {len(rep.dropped)} hulls clipped away' if rep.dropped else ''}): " + "; ".join(rep.pairs))
    if rep.left > 0:
        degraded.append(f"collision overlap of {rep.left:.4g} m left between parts after "
                        f"{settings.overlaps.rounds} rounds of cuts")
        log.warning(degraded[-1])
    gone = {f[: -len(".obj")] for f in rep.dropped}
    written = {pa.name: len(pa.collisions) for pa in layout.parts}
    return layout, replace(report, notes=tuple(notes), degraded=tuple(degraded),
                           geom_part={g: p for g, p in report.geom_part.items() if g not in gone},
                           parts={k: replace(r, hulls=written.get(k, r.hulls)) for k, r in report.parts.items()})


def build_layout(obj: ArticulatedObject, assets: str,
                 settings: ExportSettings) -> tuple[AssetLayout, ExportReport, dict[str, np.ndarray]]:
    """Write every part's meshes into ``assets`` and compute bodies, inertials, joint parameters (limits before
    headroom) and handle sites; also each part's mesh vertices in its body frame (name -> [V, 3])."""
    T = recenter_transform(obj, settings.recenter)
    order = _dfs_order(obj)
    pos = {0: np.zeros(3)}
    for j in obj.joints:
        pos[j.child] = (T @ np.append(np.asarray(j.origin, np.float64), 1.0))[:3]
    meshes = {i: _body_mesh(obj, i, pos[i], T) for i in order}
    cols = _collisions(obj, meshes, pos, T, settings)
    plan = mass_plan(obj, settings.mass)
    built = _fix_masses({i: _part_asset(obj, i, pos[i], meshes[i], cols[i], assets, settings, plan) for i in order},
                        plan)
    degraded = list((obj.meta or {}).get("conversion_degraded", [])) + [d for b in built.values() for d in b.degraded]
    for i in order:  # grasp sites ride on their part's body
        if obj.parts[i].handle is not None:
            b = built[i]
            built[i] = replace(b, asset=replace(b.asset, handle=handle_site(obj.parts[i].handle, pos[i], T)))
    assets_of = {i: built[i].asset for i in order}
    diag = obj.diagonal()
    joints, records = [], {}
    for i in order[1:]:
        j = obj.joint_of(i)
        size = float(np.linalg.norm(built[i].mesh.extents))
        ja, rec, widened = joint_asset(obj, j, assets_of, size, diag, settings)
        joints.append(ja)
        degraded += widened
        records[j.name] = rec
    parts = tuple(built[i].asset for i in order)
    report = ExportReport(
        meta=dict(obj.meta or {}), degraded=tuple(degraded), notes=tuple(n for b in built.values() for n in b.notes),
        parts={b.asset.name: b.record for b in built.values()}, joints=records, world_from_capture=T,
        geom_part={g: pa.name for pa in parts for g in geom_names(pa)},
        handles={handle_name(pa.name): handle_record(pa, handle_name(pa.name))
                 for pa in parts if pa.handle is not None})
    floor = min(float((obj.bounds(s)[0] + T[:3, 3])[2]) for s in obj.states)
    layout = AssetLayout(settings.name or obj.name, parts, tuple(joints), tuple(obj.states), settings.self_collision,
                         diag, floor)
    return layout, report, {built[i].asset.name: np.asarray(built[i].mesh.vertices, float) for i in order}
