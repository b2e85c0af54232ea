"""Synthetic two-state captures of articulated objects, written in the ArtGS / GEAR format.

``synthesize(name_or_obj, out_dir, SynthSettings(...))``:
1. the object (a ``benchgen.procedural`` name or an ``ArticulatedObject``) is exported with
   ``twin.export`` (the same asset path a user's twin takes) into ``out_dir/gt/asset``;
2. per state, cameras on a sphere around the object (Fibonacci spiral over an elevation band,
   mostly the upper hemisphere, seeded azimuth offset and jitter; radius so the object's bounding
   sphere fills the field of view) — train and test views are drawn independently, and the two
   states get different cameras, as in real captures;
3. MuJoCo renders each state at its keyframe (``sim_checks.render``); optional capture noise
   (``benchgen.noise``) and GEAR-style region maps (``region_map``);
4. ``gear.io.save_scene`` writes the scene, ``gear.io.gt.save_gt`` the ground truth (trans.json +
   per-part meshes per state + handles.json, the true handles posed per state: ``benchgen.grasps``);
   ``gt/synth.json`` records settings, object provenance and timings.
"""
from __future__ import annotations

import json
import logging
import math
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field

import numpy as np

import trimesh
from scipy import ndimage
from skimage.measure import label

from benchgen import procedural
from benchgen.families import make_random
from benchgen.grasps import gt_handles
from benchgen.noise import noisy_view, perturb_pose, state_render_settings
from benchgen.settings import NoiseSettings, SynthSettings, noise_preset
from gear.io.gt import GTJoint, load_gt, save_gt, save_gt_handles
from gear.io.save import save_scene
from gear.io.types import Camera, Scene, StateData, Views
from sim_checks.render import RenderJob, RenderSettings, render_jobs
from twin.export import export
from twin.settings import ExportSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SynthResult:
    """What ``synthesize`` wrote."""

    out_dir: str
    gt_dir: str
    asset_mjcf: str
    timings: dict[str, float] = field(default_factory=dict)
    info: dict = field(default_factory=dict)


def bounding_sphere(obj) -> tuple[np.ndarray, float]:
    """Centre [3] (of the axis-aligned box over both states) and radius enclosing every vertex."""
    pts = np.concatenate([m.vertices for s in obj.states for m in obj.posed_meshes(s)])  # [N, 3]
    c = 0.5 * (pts.min(0) + pts.max(0))
    return c, float(np.linalg.norm(pts - c, axis=1).max())


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """[4, 4] OpenCV c2w at ``eye`` looking at ``target`` (x right, y down, z forward)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-6:  # looking straight along up: any horizontal right vector
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, eye
    return T


def sphere_cameras(n: int, center: np.ndarray, radius: float, res: int, fov_deg: float,
                   elevation_deg: tuple[float, float], rng: np.random.Generator) -> list[Camera]:
    """``n`` cameras on a Fibonacci spiral (uniform area over the elevation band), seeded azimuth
    offset and small jitter, all looking at ``center``."""
    f = 0.5 * res / math.tan(math.radians(fov_deg) / 2)
    s0, s1 = (math.sin(math.radians(e)) for e in elevation_deg)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    offset = rng.uniform(0, 2 * math.pi)
    cams = []
    for i in range(n):
        sz = s0 + (s1 - s0) * (i + rng.uniform(0.25, 0.75)) / n
        az = offset + i * golden + rng.normal(0, 0.05)
        rxy = math.sqrt(max(0.0, 1 - sz * sz))
        eye = center + radius * np.array([rxy * math.cos(az), rxy * math.sin(az), sz])
        cams.append(Camera(res, res, f, f, res / 2, res / 2, look_at(eye, center)))
    return cams


def region_map(part_ids: np.ndarray, depth: np.ndarray, cam: Camera, min_frac: float,
               rng: np.random.Generator) -> np.ndarray:
    """[H, W] int32 region ids (0 = background) over-segmenting parts: connected pixels of one part
    whose surface normals (from the depth map) point to the same of 6 world axis directions — a face
    or panel, much like SAM's fine regions. Fragments below ``min_frac`` of the image join the
    nearest region of their own part. Ids are shuffled per view (no meaning across views, as SAM)."""
    pts = cam.backproject(depth)  # [H, W, 3] world
    n = np.cross(np.gradient(pts, axis=1), np.gradient(pts, axis=0))  # [H, W, 3]
    dirs = np.concatenate([np.eye(3), -np.eye(3)])  # [6, 3]
    fg = part_ids >= 0
    key = np.where(fg, part_ids * 6 + np.argmax(n @ dirs.T, axis=-1) + 1, 0)  # [H, W] 0 = background
    lab = label(key, background=0, connectivity=1)  # [H, W] connected runs of equal (part, direction)
    sizes = np.bincount(lab.ravel())
    keep = sizes >= max(4, int(min_frac * part_ids.size))
    keep[0] = False
    valid = keep[lab]
    if valid.any():
        _, idx = ndimage.distance_transform_edt(~valid, return_indices=True)
        near = lab[idx[0], idx[1]]  # [H, W] nearest kept region
        same_part = part_ids[idx[0], idx[1]] == part_ids
        lab = np.where(valid, lab, np.where(same_part, near, 0))
    orphan = fg & ~(lab > 0)  # fragments of a part with no kept region nearby: one region per blob
    if orphan.any():
        extra = label(np.where(orphan, part_ids + 1, 0), background=0, connectivity=1)
        lab = np.where(orphan, extra + lab.max(), lab)
    lab = np.where(fg, lab, 0)
    ids, inv = np.unique(lab, return_inverse=True)  # ids[0] == 0 (background) when any background
    dense = inv.reshape(lab.shape) + (0 if ids[0] == 0 else 1)
    count = len(ids) - (1 if ids[0] == 0 else 0)
    perm = np.concatenate([[0], 1 + rng.permutation(count)]).astype(np.int32)
    return perm[dense]


def _object(name_or_obj, s: SynthSettings):
    if isinstance(name_or_obj, str):
        return procedural.make(name_or_obj, seed=s.seed, scale=s.scale, material=s.material)
    return name_or_obj


def _to_views(cams, results, noise: NoiseSettings, s: SynthSettings, diag: float, z_ref: float,
              rng: np.random.Generator) -> Views:
    """Clean renders of one split of one state -> (noisy) Views with (perturbed) written cameras."""
    if not cams:
        r = s.res
        return Views((), np.zeros((0, r, r, 3), np.float32), np.zeros((0, r, r), np.float32),
                     np.zeros((0, r, r), np.float32), np.zeros((0, r, r), np.int32) if s.regions else None)
    rgb, alpha, depth, regions, written = [], [], [], [], []
    for cam, r in zip(cams, results):
        if not noise.is_clean:
            im, a, d = noisy_view(r.rgb, r.alpha, r.depth, noise, diag, z_ref, rng)
        else:
            im, a, d = r.rgb, r.alpha, r.depth
        rgb.append(im)
        alpha.append(a)
        depth.append(d)
        if s.regions:
            regions.append(region_map(r.part_ids, r.depth, cam, s.region_min_frac, rng))
        c2w = cam.c2w
        if noise.pose_rot_deg > 0 or noise.pose_trans > 0:
            c2w = perturb_pose(c2w, noise.pose_rot_deg, noise.pose_trans * diag, rng)
        written.append(Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, c2w))
    return Views(cameras=tuple(written), rgb=np.stack(rgb), alpha=np.stack(alpha), depth=np.stack(depth),
                 regions=np.stack(regions) if s.regions else None, names=tuple(f"{i:04d}" for i in range(len(cams))))


def moving_parts(obj) -> list[int]:
    """Indices of the parts that move between the states (their joint, or one above them, takes different
    values), in part order: the GT's dynamic parts. A movable part that stays put is a joint of the model
    (a real door) but static in gt/: it is not in trans.json and belongs to the static mesh."""
    def moves(i: int) -> bool:
        j = obj.joint_of(i)
        return j is not None and (len({j.state_values[s] for s in obj.states}) > 1 or moves(j.parent))

    return [i for i in range(1, len(obj.parts)) if moves(i)]


def gt_joints(obj) -> list:
    """GTJoint per moving part (``moving_parts``), in part order (GT joint k moves dynamic part k + 1)."""
    out = []
    for i in moving_parts(obj):
        j = obj.joint_of(i)
        out.append(GTJoint(j.type, tuple(float(x) for x in j.axis), tuple(float(x) for x in j.origin),
                           float(j.state_values["start"]), float(j.state_values["end"])))
    return out


def gt_meshes(obj) -> dict[str, list]:
    """State -> [static, dynamic_1..K] plain (merged, untextured) meshes posed in that state; static is the
    base together with every part that does not move (``moving_parts``)."""
    dynamic = moving_parts(obj)
    out = {}
    for state in obj.states:
        meshes = []
        for m in obj.posed_meshes(state):
            g = trimesh.Trimesh(m.vertices, m.faces, process=False)
            g.merge_vertices(merge_tex=True, merge_norm=True)
            meshes.append(g)
        still = [m for i, m in enumerate(meshes) if i not in dynamic]
        static = still[0] if len(still) == 1 else trimesh.util.concatenate(still)
        out[state] = [static] + [meshes[i] for i in dynamic]
    return out


def synthesize(name_or_obj, out_dir: str, settings: SynthSettings = SynthSettings()) -> SynthResult:
    """Render a two-state capture of a procedural object (by name) or an ArticulatedObject into
    ``out_dir`` (ArtGS / GEAR format + gt/). See the module docstring."""
    s = settings
    problems = [f"{k} must be >= {lo}" for k, lo in (("views", 1), ("test_views", 0), ("res", 8)) if getattr(s, k) < lo]
    if problems:
        raise ValueError("invalid SynthSettings:\n  - " + "\n  - ".join(problems))
    noise = noise_preset(s.noise)
    if os.path.exists(os.path.join(out_dir, "transforms_train_start.json")) and not s.overwrite:
        raise FileExistsError(f"{out_dir!r} already holds a scene; pass overwrite")
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    obj = _object(name_or_obj, s)
    obj.validate()
    diag = obj.diagonal()
    center, rad = bounding_sphere(obj)
    cam_dist = s.margin * rad / math.sin(math.radians(s.fov_deg) / 2)
    tmp = tempfile.mkdtemp(prefix="gear_synth_")
    try:
        asset = export(obj, os.path.join(tmp, "asset"), ExportSettings(collision="none"))
        timings["export"] = time.perf_counter() - t0
        rng = np.random.default_rng([s.seed, 7])
        base = RenderSettings(specular=s.specular)
        keys, jobs = [], []
        for k, state in enumerate(obj.states):
            for split, n in (("train", s.views), ("test", s.test_views)):
                cams = sphere_cameras(n, center, cam_dist, s.res, s.fov_deg, s.elevation_deg, rng)
                keys.append((state, split))
                jobs.append(RenderJob(cams, state, state_render_settings(base, k, noise)))
        results = render_jobs(asset.mjcf, jobs, [p.name for p in obj.parts])
        views = {key: _to_views(job.cameras, res, noise, s, diag, cam_dist, rng)
                 for key, job, res in zip(keys, jobs, results)}
        states = [StateData(st, views[(st, "train")], views[(st, "test")]) for st in obj.states]
        timings["render"] = time.perf_counter() - t0 - timings["export"]
        t1 = time.perf_counter()
        save_scene(Scene(root="", states=tuple(states)), out_dir, overwrite=s.overwrite)
        gt_dir = save_gt(out_dir, gt_joints(obj), gt_meshes(obj), overwrite=s.overwrite,
                         handles=gt_handles(obj, moving_parts(obj)))
        shutil.copytree(os.path.dirname(asset.mjcf), os.path.join(gt_dir, "asset"))
        timings["write"] = time.perf_counter() - t1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    timings["total"] = time.perf_counter() - t0
    info = {"object": obj.name, "family": obj.meta.get("family"), "meta": obj.meta, "parts": [p.name for p in obj.parts],
            "gt_dynamic_parts": [obj.parts[i].name for i in moving_parts(obj)],
            "joints": [{"name": j.name, "type": j.type, "child": j.child, "state_values": j.state_values}
                       for j in obj.joints],
            "diagonal": diag, "camera_distance": cam_dist, "center": center.tolist(),
            "settings": {k: (asdict(v) if isinstance(v, NoiseSettings) else v) for k, v in asdict(s).items()},
            "noise": asdict(noise), "timings": timings}
    with open(os.path.join(gt_dir, "synth.json"), "w") as f:
        json.dump(info, f, indent=2, default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x))
    log.info("synthesized %s into %s in %.1f s", obj.name, out_dir, timings["total"])
    return SynthResult(out_dir, gt_dir, os.path.join(gt_dir, "asset", os.path.basename(asset.mjcf)), timings, info)


def regenerate(meta: dict):
    """The generator's object again, from the provenance a capture recorded (``gt/synth.json`` 'meta')."""
    if meta.get("generator") == "benchgen.families":
        return make_random(int(meta["seed"]), family=meta["family"], scale=float(meta["scale"]))
    return procedural.make(meta["object"], seed=int(meta["seed"]), scale=float(meta["scale"]),
                           material=meta.get("material", "textured"), **meta.get("params", {}))


def add_gt_handles(obj_dir: str) -> str:
    """Write ``gt/handles.json`` into a capture made before handles were recorded: the object is rebuilt
    from ``gt/synth.json`` and must match the GT meshes on disk (bounds within 1e-6 of its diagonal;
    ValueError otherwise). Returns the file's path."""
    gt = load_gt(obj_dir)
    with open(os.path.join(gt.root, "synth.json")) as f:
        obj = regenerate(json.load(f)["meta"])
    tol = 1e-6 * obj.diagonal()
    for state, meshes in gt_meshes(obj).items():
        for k, mesh in enumerate(meshes):
            disk = trimesh.load(gt.mesh_path(state, k), process=False, force="mesh")
            if not np.allclose(disk.bounds, mesh.bounds, atol=tol):
                raise ValueError(f"{obj_dir}: the regenerated {obj.name} differs from gt/ ({state}, part {k})")
    return save_gt_handles(gt.root, gt_handles(obj, moving_parts(obj)))
