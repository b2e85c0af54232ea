"""The reconstruction pipeline: per-state surfels -> coarse init -> EM -> joints -> part meshes.

``reconstruct(scene, settings, num_parts=None) -> (ArticulationResult, meshes)`` composes the stages;
each stage stays runnable alone. Ground truth is never read here. Model selection uses the held-out
(test-view) render loss only.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from gear.em.settings import EMSettings
from gear.init.settings import InitSettings
from gear.maths import joint_from_transform, object_scale
from gear.mesh.tsdf import MeshSettings
from gear.recon.fit import ReconSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineSettings:
    """All stage settings of one reconstruction (presets fill them: gear_twin.config)."""

    recon: ReconSettings = field(default_factory=ReconSettings)
    """gear.recon.ReconSettings (per-state surfel fit)."""
    init: InitSettings = field(default_factory=InitSettings)
    """gear.init.InitSettings (coarse init)."""
    em: EMSettings = field(default_factory=EMSettings)
    """gear.em.EMSettings."""
    mesh: MeshSettings = field(default_factory=MeshSettings)
    """gear.mesh.MeshSettings."""

    def to_dict(self) -> dict:
        return {k: dataclasses.asdict(getattr(self, k)) for k in ("recon", "init", "em", "mesh")}


class _Timer:
    def __init__(self):
        self.t: dict[str, float] = {}

    def __call__(self, name: str):
        timer = self

        class _Ctx:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.t[name] = timer.t.get(name, 0.0) + time.perf_counter() - self.t0

        return _Ctx()


def fit_states(scene, recon_settings, say) -> list:
    """Per-state surfels G_start, G_end (gear.recon.fit_state)."""
    from gear.recon import fit_state

    out = []
    for i, st in enumerate(scene.states):
        say(f"fitting surfels of state {st.name!r}")
        out.append(fit_state(scene, i, recon_settings).to("cpu"))  # later stages run on the CPU
    return out


def surfel_normals_np(g) -> np.ndarray:
    """[N, 3] surfel normals (third rotation column)."""
    from gear.em.dualquat import quat_to_matrix

    return quat_to_matrix(g.quats.detach().double())[..., :, 2].numpy()


def init_stage(scene, g: list, num_parts: int | None, init_settings):
    """Coarse init on the two states' fused depth (or surfels, ``init_settings.points``); free space from
    the train views. Labels are returned per canonical surfel either way."""
    from gear.init import coarse_init

    if init_settings.points == "surfels":
        clouds = [(x, surfel_normals_np(x), x.colors.detach().numpy()) for x in g]
    elif init_settings.points == "depth":
        from gear.recon.init_from_depth import fused_depth

        fused = [fused_depth(st.train, init_settings.depth_voxel_frac) for st in scene.states]
        clouds = [(f.points, f.normals, f.colors) for f in fused]
    else:
        raise ValueError(f"init.points must be 'depth' or 'surfels', got {init_settings.points!r}")
    init = coarse_init(clouds[0][0], clouds[1][0], num_parts, init_settings, views0=scene.states[0].train,
                       views1=scene.states[1].train, normals0=clouds[0][1], normals1=clouds[1][1],
                       colors0=clouds[0][2], colors1=clouds[1][2])
    init.evidence["input"] = init_settings.points
    if init_settings.points == "surfels":
        return init
    from scipy.spatial import cKDTree

    pts = np.asarray(clouds[init.canonical][0], dtype=np.float64)
    _, idx = cKDTree(pts).query(g[init.canonical].means.detach().double().numpy())
    return dataclasses.replace(init, labels=np.asarray(init.labels)[idx])  # [N_surfels] part per surfel


def em_stage(scene, g: list, init, s: EMSettings, degraded: list, say):
    """Prepare views/regions/depth and run the EM schedule on the canonical surfels."""
    from gear.em.prepare import prepare_em
    from gear.em.schedule import EMInputs, run_em

    c = init.canonical
    surf = g[c].detach()
    scale = object_scale(surf.means.numpy())
    prep = prepare_em(scene, c, scale, s)
    degraded += prep.notes
    T = np.concatenate([np.eye(4)[None], np.asarray(init.transforms, dtype=np.float64).reshape(-1, 4, 4)])
    inp = EMInputs(surf, torch.as_tensor(np.asarray(init.labels), dtype=torch.long), T, prep.train_at, prep.test,
                   prep.cloud_other, scale, prep.cloud_canonical, (None,) + tuple(init.joint_types))
    say(f"EM ({s.schedule}) on {len(surf)} canonical surfels, {T.shape[0] - 1} movable part(s)")
    return run_em(inp, s, progress=say), prep


def depth_views(scene, init) -> tuple:
    """Free-space queries (gear.freespace.DepthViews) on the train depth of (canonical, other) state."""
    from gear.freespace import DepthViews

    c = init.canonical
    return tuple(DepthViews.from_views(st.train.cameras, st.train.depth, st.train.alpha)
                 for st in (scene.states[c], scene.states[1 - c]))


def joints_stage(scene, g: list, init, em, prep, s: EMSettings, degraded: list, views=None):
    """Joints of the selected iterate; parts with too few surfels are dropped (recorded). With ``views``
    (``depth_views``) the labels first get the free-space relabel (gear.em.relabel)."""
    from gear.em.dualquat import dq_to_matrix
    from gear.io.result import JointResult, PartResult

    labels = em.labels.numpy()
    means = g[init.canonical].means.detach().double().numpy()
    relabel = None
    if s.free_space_relabel and views is not None:
        from gear.em.relabel import free_space_relabel

        labels, relabel = free_space_relabel(means, labels, dq_to_matrix(em.dqs.double()).numpy(), views[1],
                                             s.free_space_margin * prep.scale, s.free_space_views)
    canon, other = scene.states[init.canonical].name, scene.states[1 - init.canonical].name
    keep = [0]
    for k in range(1, em.dqs.shape[0]):
        n = int((labels == k).sum())
        if n < s.min_part_surfels:
            degraded.append(f"movable part {k} dropped: {n} surfels after EM (< {s.min_part_surfels})")
            continue
        keep.append(k)
    remap = np.zeros(em.dqs.shape[0], dtype=np.int64)  # dropped parts fall back to static
    remap[keep] = np.arange(len(keep))
    new_labels = remap[labels]
    joints, transforms, residuals = [], [np.eye(4)], {}
    for new_k, k in enumerate(keep[1:], start=1):
        T_raw = dq_to_matrix(em.dqs[k].double()).numpy()
        est = joint_from_transform(T_raw, means[new_labels == new_k].mean(0), np.radians(s.prismatic_threshold_deg),
                                   em.joint_types[k])
        # The result claims a 1-DoF joint: its motion is the joint's own (a revolute joint cannot slide
        # along its axis, a prismatic one cannot turn). What the raw EM motion had beyond that is evidence.
        T = est.transform()
        residuals[f"dynamic_{new_k}"] = {"screw": float(est.screw), "raw_rotation_deg": float(np.degrees(est.rotation)),
                                         "raw_transform": T_raw.tolist()}
        joints.append(JointResult(part=new_k, type=est.type, axis=tuple(map(float, est.axis)),
                                  origin=tuple(map(float, est.origin)), state_values={canon: 0.0, other: float(est.amount)},
                                  transform=tuple(tuple(map(float, r)) for r in T)))
        transforms.append(T)
    parts = [PartResult(index=i, name="static" if i == 0 else f"dynamic_{i}", num_surfels=int((new_labels == i).sum()))
             for i in range(len(keep))]
    evidence = {"coarse_init": init.evidence, "num_parts_estimated": len(keep) - 1,
                "em": {"rotation_deg": em.rotation_deg, "joint_types": list(em.joint_types), "history": em.history},
                "joint_residuals": residuals}
    if relabel is not None:
        evidence["free_space_relabel"] = relabel
    prep.final = (new_labels, np.stack(transforms))
    return joints, parts, evidence


def mesh_stage(scene, g: list, init, prep, parts: list, joints: list, s: MeshSettings, degraded: list, views=None):
    """TSDF meshes of every part in both states, prismatic parts completed into hidden space; returns
    (meshes {(part, state): trimesh}, parts, completion records)."""
    from gear.io.result import PartResult, mesh_relpath
    from gear.mesh.tsdf import part_meshes

    labels, transforms = prep.final
    c = init.canonical

    def cams(st):
        v = st.train.cameras
        if s.max_views and len(v) > s.max_views:
            v = [v[i] for i in np.linspace(0, len(v) - 1, s.max_views).round().astype(int)]
        return [cam.scaled(s.resolution_scale) for cam in v]

    fused, notes = part_meshes(g[c].detach(), labels, transforms, cams(scene.states[c]), cams(scene.states[1 - c]),
                               prep.scale, s)
    degraded += notes
    completion = (complete_stage(scene, g, init, labels, transforms, joints, fused, prep.scale, s, views)
                  if s.complete_prismatic else {})
    names = (scene.states[c].name, scene.states[1 - c].name)
    meshes, out_parts = {}, []
    for p in parts:
        rel = {}
        if p.index in fused:
            for state, mesh in zip(names, fused[p.index]):
                meshes[(p.index, state)] = mesh
                rel[state] = mesh_relpath(p.index, state)
        out_parts.append(PartResult(p.index, p.name, p.num_surfels, rel))
    return meshes, out_parts, completion


def complete_stage(scene, g: list, init, labels: np.ndarray, transforms: np.ndarray, joints: list, fused: dict,
                   scale: float, s: MeshSettings, views=None) -> dict:
    """Sweep-complete every prismatic part's mesh into hidden space (gear.mesh.complete), in place in
    ``fused`` {part: (canonical mesh, other mesh)}; returns {part name: sweep record}."""
    from gear.mesh.complete import complete_prismatic

    prismatic = [j for j in joints if j.type == "prismatic" and j.part in fused]
    if not prismatic:
        return {}
    c = init.canonical
    views = views if views is not None else depth_views(scene, init)
    static = g[c].means.detach().double().numpy()[labels == 0]  # [S, 3] canonical static surfels
    out = {}
    for j in prismatic:
        canon, _ = fused[j.part]
        voxel = s.voxel_frac * scale
        mesh, record = complete_prismatic(canon, np.asarray(j.axis), transforms[j.part], views, static, scale, voxel, s)
        other = mesh.copy()
        other.apply_transform(transforms[j.part])
        fused[j.part] = (mesh, other)
        out[f"dynamic_{j.part}"] = record
    return out


def check_motion(init, num_parts: int | None) -> None:
    """Stop before EM when the coarse init finds no moving part (NoMotionError) or fewer moving parts
    than ``num_parts`` even with its relaxed thresholds (NumPartsError)."""
    from gear.errors import NoMotionError, NumPartsError

    if init.num_parts == 0:
        raise NoMotionError("no part moves between the two states: the coarse init found no moving cluster "
                            f"(dynamic voxels per state: {init.evidence.get('dynamic')})")
    if num_parts is not None and init.num_parts < num_parts:
        raise NumPartsError(f"--num-parts {num_parts}, but only {init.num_parts} part(s) move between the states "
                            "(even with relaxed thresholds); pass a smaller --num-parts or omit it to estimate K")


def reconstruct(scene, settings: PipelineSettings, num_parts: int | None = None, out_dir: str | None = None,
                progress=None):
    """Parts, joints and part meshes of a two-state ``scene`` (gear.io.Scene).

    Returns (ArticulationResult, meshes) with meshes {(part, state name): trimesh.Trimesh}. When
    ``out_dir`` is given, part-segmentation renders (renders/*.png) and surfels.npz are written there
    (the caller writes result.json and the meshes with gear.io.result.save_result)."""
    from gear.io.result import ArticulationResult

    say = progress or (lambda msg: log.info(msg))
    timer = _Timer()
    degraded: list[str] = list(getattr(scene, "notes", ()) or ())
    torch.manual_seed(settings.em.seed)
    with timer("fit_states"):
        g = fit_states(scene, settings.recon, say)
    with timer("coarse_init"):
        init = init_stage(scene, g, num_parts, settings.init)
    check_motion(init, num_parts)
    degraded += list(init.evidence.get("degraded", []) if isinstance(init.evidence, dict) else [])
    with timer("em"):
        em, prep = em_stage(scene, g, init, settings.em, degraded, say)
    views = depth_views(scene, init) if settings.em.free_space_relabel or settings.mesh.complete_prismatic else None
    joints, parts, evidence = joints_stage(scene, g, init, em, prep, settings.em, degraded, views)
    with timer("meshes"):
        meshes, parts, completion = mesh_stage(scene, g, init, prep, parts, joints, settings.mesh, degraded, views)
    if completion:
        evidence["mesh_completion"] = completion
    if out_dir:
        from gear.em.renders import write_segmentation

        with timer("renders"):
            write_segmentation(out_dir, scene, g[init.canonical].detach(), prep)
    result = ArticulationResult(
        canonical_state=scene.states[init.canonical].name, parts=tuple(parts), joints=tuple(joints),
        num_parts_given=num_parts, evidence=evidence, region_source=prep.region_source,
        degraded=tuple(dict.fromkeys(degraded)), timings=dict(timer.t), settings=settings.to_dict(),
        selection=em.selection, source=getattr(scene, "root", ""))
    return result, meshes
