"""The reconstruction pipeline: per-state surfels -> coarse init -> EM -> joints -> part meshes.

``reconstruct(scene, settings, num_parts=None) -> (ArticulationResult, meshes)`` composes the stages;
each stage stays runnable alone and returns its result (the EM its selected parts, the joint stage the
joints with the final labels and motions, the mesh stage the meshes), which the next one takes. Ground
truth is never read here. Model selection uses the held-out (test-view) render loss only
(gear.em.selection).
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.spatial import cKDTree

from gear.em.dualquat import dq_to_matrix, quat_to_matrix
from gear.em.prepare import EMPrep, prepare_em
from gear.em.renders import write_segmentation
from gear.em.schedule import EMOutput, run_em
from gear.em.settings import EMSettings
from gear.em.state import EMInputs
from gear.errors import NoMotionError, NumPartsError
from gear.freespace import DepthViews
from gear.init import coarse_init
from gear.init.settings import InitSettings
from gear.io.result import ArticulationResult, JointResult, PartResult, mesh_relpath
from gear.maths import half_turn_path, joint_from_transform, object_scale
from gear.mesh.complete import complete_prismatic
from gear.mesh.handles import HandleSettings, find_handles
from gear.mesh.tsdf import MeshSettings, part_meshes
from gear.recon import fit_state
from gear.recon.init_from_depth import fused_depth
from gear.recon.settings import ReconSettings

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
    out = []
    for i, st in enumerate(scene.states):
        say(f"fitting surfels of state {st.name!r}")
        out.append(fit_state(scene, i, recon_settings).to("cpu"))  # later stages run on the CPU
    return out


def surfel_normals_np(g) -> np.ndarray:
    """[N, 3] surfel normals (third rotation column)."""
    return quat_to_matrix(g.quats.detach().double())[..., :, 2].numpy()


def _init_on(scene, clouds: list[tuple], num_parts: int | None, init_settings):
    """coarse_init on two (points, normals, colours) clouds, free space from the train views."""
    return coarse_init(clouds[0][0], clouds[1][0], num_parts, init_settings, views0=scene.states[0].train,
                       views1=scene.states[1].train, normals0=clouds[0][1], normals1=clouds[1][1],
                       colors0=clouds[0][2], colors1=clouds[1][2])


def depth_init(scene, num_parts: int | None, init_settings):
    """(CoarseInit with labels per fused point [N], the two states' fused clouds as (points, normals,
    colours)): the coarse init on each state's fused train depth, as the pipeline runs it by default
    (``gear-twin bench init`` runs it alone)."""
    fused = [fused_depth(st.train, init_settings.depth_voxel_frac) for st in scene.states]
    clouds = [(f.points, f.normals, f.colors) for f in fused]
    init = _init_on(scene, clouds, num_parts, init_settings)
    init.evidence["input"] = "depth"
    return init, clouds


def init_stage(scene, g: list, num_parts: int | None, init_settings):
    """Coarse init on the two states' fused depth (or surfels, ``init_settings.points``); free space from
    the train views. Labels are returned per canonical surfel either way."""
    if init_settings.points == "surfels":
        clouds = [(x, surfel_normals_np(x), x.colors.detach().numpy()) for x in g]
        init = _init_on(scene, clouds, num_parts, init_settings)
        init.evidence["input"] = "surfels"
        return init
    if init_settings.points != "depth":
        raise ValueError(f"init.points must be 'depth' or 'surfels', got {init_settings.points!r}")
    init, clouds = depth_init(scene, num_parts, init_settings)
    pts = np.asarray(clouds[init.canonical][0], dtype=np.float64)
    _, idx = cKDTree(pts).query(g[init.canonical].means.detach().double().numpy())
    return dataclasses.replace(init, labels=np.asarray(init.labels)[idx])  # [N_surfels] part per surfel


def depth_views(scene, init) -> tuple[DepthViews, DepthViews]:
    """Free-space queries (gear.freespace.DepthViews) on the train depth of (canonical, other) state."""
    c = init.canonical
    return tuple(DepthViews.from_views(st.train.cameras, st.train.depth, st.train.alpha)
                 for st in (scene.states[c], scene.states[1 - c]))


def em_stage(scene, g: list, init, s: EMSettings, say, views: tuple | None = None,
             num_parts: int | None = None) -> tuple[EMOutput, EMPrep]:
    """Prepare views/regions/depth and run the EM schedule and the selection passes on the canonical
    surfels; ``views`` (``depth_views``) enable the free-space relabel; ``num_parts`` (K when given) caps
    the parts the split pass may add. Returns (EM output, its prepared inputs); the degradations are
    ``prep.notes`` then ``em.notes``."""
    c = init.canonical
    surf = g[c].detach()
    scale = object_scale(surf.means.numpy())
    prep = prepare_em(scene, c, scale, s)
    T = np.concatenate([np.eye(4)[None], np.asarray(init.transforms, dtype=np.float64).reshape(-1, 4, 4)])
    inp = EMInputs(surf, torch.as_tensor(np.asarray(init.labels), dtype=torch.long), T, prep.train_at, prep.test,
                   prep.cloud_other, scale, prep.cloud_canonical, (None,) + tuple(init.joint_types),
                   views[1] if views is not None else None, num_parts)
    say(f"EM ({s.schedule}) on {len(surf)} canonical surfels, {T.shape[0] - 1} movable part(s)")
    return run_em(inp, s, progress=say), prep


@dataclass(frozen=True)
class Joints:
    """The joint stage's result: what the result file says about parts and joints, and the final part
    labels and motions that the mesh stage and the renders read."""

    joints: list[JointResult]
    """One 1-DoF joint per movable part."""
    parts: list[PartResult]
    """Static body and movable parts (meshes not yet attached)."""
    evidence: dict
    """coarse_init, num_parts_estimated, em, joint_residuals (and free_space_relabel / unseen_relabel when
    they ran)."""
    labels: np.ndarray
    """[N] part of each canonical surfel."""
    transforms: np.ndarray
    """[K+1, 4, 4] each part's joint motion canonical -> other state (part 0 = identity)."""


def joints_stage(scene, g: list, init, em: EMOutput, s: EMSettings) -> Joints:
    """1-DoF joints of the EM's final parts (after the selection passes, gear.em.selection)."""
    state = em.state
    labels = state.labels.numpy()
    means = g[init.canonical].means.detach().double().numpy()
    canon, other = scene.states[init.canonical].name, scene.states[1 - init.canonical].name
    joints, transforms, residuals = [], [np.eye(4)], {}
    for k in range(1, state.num_parts):
        T_raw = dq_to_matrix(state.dqs[k].double()).numpy()
        est = joint_from_transform(T_raw, means[labels == k].mean(0), np.radians(s.prismatic_threshold_deg),
                                   state.types[k])
        est, turn = half_turn_path(est, means[labels == k], means[labels == 0])
        # The result claims a 1-DoF joint: its motion is the joint's own (a revolute joint cannot slide
        # along its axis, a prismatic one cannot turn). What the raw EM motion had beyond that is evidence.
        T = est.transform()
        residuals[f"dynamic_{k}"] = {"screw": float(est.screw), "raw_rotation_deg": float(np.degrees(est.rotation)),
                                     "raw_transform": T_raw.tolist()}
        if turn is not None:
            residuals[f"dynamic_{k}"]["half_turn"] = turn
        joints.append(JointResult(part=k, type=est.type, axis=tuple(map(float, est.axis)),
                                  origin=tuple(map(float, est.origin)),
                                  state_values={canon: 0.0, other: float(est.amount)},
                                  transform=tuple(tuple(map(float, r)) for r in T)))
        transforms.append(T)
    parts = [PartResult(index=i, name="static" if i == 0 else f"dynamic_{i}", num_surfels=int((labels == i).sum()))
             for i in range(state.num_parts)]
    evidence = {"coarse_init": init.evidence, "num_parts_estimated": state.num_parts - 1,
                "em": {**em.evidence["em"], "history": em.history}, "joint_residuals": residuals}
    for key in ("free_space_relabel", "unseen_relabel"):
        if key in em.evidence:
            evidence[key] = em.evidence[key]
    return Joints(joints, parts, evidence, labels, np.stack(transforms))


@dataclass(frozen=True)
class Meshes:
    """The mesh stage's result."""

    meshes: dict
    """{(part, state name): trimesh.Trimesh}."""
    parts: list[PartResult]
    """The joint stage's parts with their mesh paths."""
    completion: dict
    """{part name: sweep record} of the prismatic parts completed into hidden space."""
    notes: list[str]
    """Degradations."""


def mesh_stage(scene, g: list, init, scale: float, jt: Joints, s: MeshSettings, views=None) -> Meshes:
    """TSDF meshes of every part of ``jt`` (labels, motions) in both states, prismatic parts completed
    into hidden space."""
    c = init.canonical

    def cams(st):
        v = st.train.cameras
        if s.max_views and len(v) > s.max_views:
            v = [v[i] for i in np.linspace(0, len(v) - 1, s.max_views).round().astype(int)]
        return [cam.scaled(s.resolution_scale) for cam in v]

    fused, notes = part_meshes(g[c].detach(), jt.labels, jt.transforms, cams(scene.states[c]),
                               cams(scene.states[1 - c]), scale, s)
    completion = {}
    if s.complete_prismatic:
        fused, completion = complete_stage(scene, g, init, jt, fused, scale, s, views)
    names = (scene.states[c].name, scene.states[1 - c].name)
    meshes, out_parts = {}, []
    for p in jt.parts:
        rel = {}
        if p.index in fused:
            for state, mesh in zip(names, fused[p.index]):
                meshes[(p.index, state)] = mesh
                rel[state] = mesh_relpath(p.index, state)
        out_parts.append(PartResult(p.index, p.name, p.num_surfels, rel))
    return Meshes(meshes, out_parts, completion, list(notes))


def complete_stage(scene, g: list, init, jt: Joints, fused: dict, scale: float, s: MeshSettings,
                   views=None) -> tuple[dict, dict]:
    """Sweep-complete every prismatic part's mesh into hidden space (gear.mesh.complete). ``fused``
    {part: (canonical mesh, other mesh)}; returns (fused with the completed parts, {part name: sweep
    record})."""
    prismatic = [j for j in jt.joints if j.type == "prismatic" and j.part in fused]
    if not prismatic:
        return fused, {}
    c = init.canonical
    views = views if views is not None else depth_views(scene, init)
    static = g[c].means.detach().double().numpy()[jt.labels == 0]  # [S, 3] canonical static surfels
    fused, out = dict(fused), {}
    for j in prismatic:
        canon, _ = fused[j.part]
        voxel = s.voxel_frac * scale
        mesh, record = complete_prismatic(canon, np.asarray(j.axis), jt.transforms[j.part], views, static, scale,
                                          voxel, s)
        other = mesh.copy()
        other.apply_transform(jt.transforms[j.part])
        fused[j.part] = (mesh, other)
        out[f"dynamic_{j.part}"] = record
    return fused, out


def handles_stage(jt: Joints, ms: Meshes, canonical: str, scale: float, s: HandleSettings, surfels=None):
    """Closed state and handle of every movable part from its meshes and its canonical ``surfels``
    (gear.mesh.handles). Returns (joints with ``closed_state``, HandleResults in the canonical frame,
    evidence); nothing when disabled."""
    if not s.enabled:
        return list(jt.joints), (), {}
    evidence = None
    if surfels is not None and s.surfel_evidence:
        means = surfels.means.detach().double().numpy()  # [N, 3]
        sc = surfels.scales.detach().double().numpy()  # [N, 2] tangent extents
        weight = np.pi * sc[:, 0] * sc[:, 1] * surfels.opacities.detach().double().numpy().reshape(-1)  # [N]
        evidence = {j.part: (means[jt.labels == j.part], weight[jt.labels == j.part]) for j in jt.joints}
    return find_handles(jt.joints, ms.meshes, canonical, scale, s, evidence)


def check_motion(init, num_parts: int | None) -> None:
    """Stop before EM when the coarse init finds no moving part (NoMotionError) or fewer moving parts
    than ``num_parts`` even with its relaxed thresholds (NumPartsError)."""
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
    need_views = settings.em.free_space.enabled or settings.mesh.complete_prismatic
    views = depth_views(scene, init) if need_views else None
    with timer("em"):
        em, prep = em_stage(scene, g, init, settings.em, say, views, num_parts)
    degraded += prep.notes + em.notes
    jt = joints_stage(scene, g, init, em, settings.em)
    with timer("meshes"):
        ms = mesh_stage(scene, g, init, prep.scale, jt, settings.mesh, views)
    degraded += ms.notes
    canonical = scene.states[init.canonical].name
    with timer("handles"):
        joints, handles, grasp = handles_stage(jt, ms, canonical, prep.scale, settings.mesh.handles,
                                               g[init.canonical])
    evidence = dict(jt.evidence, mesh_completion=ms.completion) if ms.completion else dict(jt.evidence)
    if grasp:
        evidence["handles"] = grasp
    if out_dir:
        with timer("renders"):
            write_segmentation(out_dir, scene, g[init.canonical].detach(), init.canonical, jt.labels, jt.transforms)
    result = ArticulationResult(
        canonical_state=canonical, parts=tuple(ms.parts), joints=tuple(joints), handles=handles,
        num_parts_given=num_parts, evidence=evidence, region_source=prep.region_source,
        degraded=tuple(dict.fromkeys(degraded)), timings=dict(timer.t), settings=settings.to_dict(),
        selection=em.selection, source=getattr(scene, "root", ""))
    return result, ms.meshes
