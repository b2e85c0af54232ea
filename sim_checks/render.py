"""Render an MJCF asset (as written by ``twin.export``) with MuJoCo offscreen from our cameras.

``render_asset(mjcf_path, cameras, qpos)`` returns one ``RenderResult`` per camera: RGB, alpha,
z-depth (scene units, 0 on background) and a part-index map. Cameras are ``gear.io.Camera``
(OpenCV c2w, square pixels, principal point at the image centre — MuJoCo's pinhole has no other
intrinsics here, so anything else is refused) expressed in the asset's world frame.

Conventions checked by tests/test_camera_conventions.py: a MuJoCo camera looks down its local -z
with y up (OpenGL axes), so its world orientation is ``c2w_cv @ diag(1, -1, -1)``; ``fovy`` =
2·atan(H / 2fy); MuJoCo's depth readout (mujoco.Renderer, reverse-Z buffer linearised with the
projection's near/far) is eye-space z, i.e. already z-depth, not ray length.

Runs headless: ``MUJOCO_GL`` defaults to ``egl`` (set by the ``sim_checks`` package before mujoco loads).
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from typing import Sequence

import mujoco
import numpy as np

from gear.io.types import Camera

log = logging.getLogger(__name__)
_CAM = "_gear_render_cam"
_LIGHTS = ("_gear_key_light", "_gear_fill_light")
_LIGHT_DIRS = ((-0.4, 0.6, -1.0), (0.6, 0.3, -0.4))
"""World directions of the key light (from above, front-left) and the fill light (other side, lower)."""


@dataclass(frozen=True)
class RenderSettings:
    """Lighting and background of offscreen renders (world-fixed lights, so shading is consistent
    across views; the headlight only adds a little view-dependent fill)."""

    background: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Background RGB in [0, 1] (a flat skybox, so anti-aliased edges blend into it)."""
    ambient: float = 0.35
    """Global ambient light (headlight ambient)."""
    headlight: float = 0.15
    """Headlight diffuse intensity (moves with the camera)."""
    key_light: float = 0.45
    """Diffuse intensity of the main directional light (from above, front-left)."""
    fill_light: float = 0.2
    """Diffuse intensity of the fill directional light (from the other side, lower)."""
    light_gain: float = 1.0
    """Multiplier on every light (a lighting change between states uses != 1)."""
    light_azimuth_deg: float = 0.0
    """Rotation of the directional lights about the world z axis, degrees."""
    specular: float | None = None
    """Override every material's specular (0 = Lambertian); None keeps the asset's materials."""
    shadows: bool = False
    """Cast shadows from the directional lights."""


@dataclass(frozen=True)
class RenderResult:
    """One rendered view."""

    rgb: np.ndarray = field(repr=False)
    """[H, W, 3] float32 in [0, 1]."""
    alpha: np.ndarray = field(repr=False)
    """[H, W] float32, 1 on the object, 0 on background."""
    depth: np.ndarray = field(repr=False)
    """[H, W] float32 z-depth in scene units along the optical axis, 0 on background."""
    part_ids: np.ndarray = field(repr=False)
    """[H, W] int32 part index (order of ``part_names``), -1 on background."""


def check_camera(cam: Camera) -> list[str]:
    """Problems that stop MuJoCo's pinhole from reproducing ``cam`` exactly (empty = fine)."""
    problems = []
    if abs(cam.fx - cam.fy) > 1e-6 * max(cam.fx, cam.fy):
        problems.append(f"non-square pixels (fx={cam.fx}, fy={cam.fy})")
    if abs(cam.cx - cam.width / 2) > 1e-3 or abs(cam.cy - cam.height / 2) > 1e-3:
        problems.append(f"principal point ({cam.cx}, {cam.cy}) is not the image centre ({cam.width / 2}, {cam.height / 2})")
    R = np.asarray(cam.c2w)[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        problems.append("c2w rotation is not a proper rotation")
    return problems


def mujoco_camera_pose(cam: Camera) -> tuple[np.ndarray, np.ndarray, float]:
    """OpenCV camera -> (pos [3], quat [4] (w, x, y, z), fovy degrees) of a MuJoCo camera."""
    R_gl = np.asarray(cam.c2w, np.float64)[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # [3, 3] OpenGL axes
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R_gl).reshape(-1))
    fovy = math.degrees(2.0 * math.atan(0.5 * cam.height / cam.fy))
    return np.asarray(cam.c2w)[:3, 3].copy(), quat, fovy


def load_render_model(mjcf_path: str, settings: RenderSettings, width: int, height: int):
    """Compile the asset with one extra world camera, world-fixed lights, a flat background and an
    offscreen buffer of at least ``width`` x ``height``. Returns (model, the asset's material
    specular values [nmat], which ``apply_lighting`` restores when ``specular`` is None)."""
    if not os.path.isfile(mjcf_path):
        raise FileNotFoundError(f"no MJCF file at {mjcf_path!r}")
    spec = mujoco.MjSpec.from_file(mjcf_path)
    spec.worldbody.add_camera(name=_CAM, pos=[0, 0, 0], quat=[1, 0, 0, 0], fovy=45.0)
    for name in _LIGHTS:
        light = spec.worldbody.add_light(name=name, dir=[0, 0, -1], castshadow=settings.shadows)
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    spec.add_texture(name="_gear_bg", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,
                     rgb1=list(settings.background), rgb2=list(settings.background), width=8, height=8)
    spec.visual.global_.offwidth = max(int(width), spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(int(height), spec.visual.global_.offheight)
    model = spec.compile()
    model_specular = model.mat_specular.copy()  # [nmat] the asset's own values, restored by apply_lighting
    apply_lighting(model, settings, model_specular)
    return model, model_specular


def apply_lighting(model, settings: RenderSettings, model_specular: np.ndarray) -> None:
    """Set headlight, the two world lights and material specular of a model from ``load_render_model``."""
    g = settings.light_gain
    az = math.radians(settings.light_azimuth_deg)
    rot = np.array([[math.cos(az), -math.sin(az), 0.0], [math.sin(az), math.cos(az), 0.0], [0.0, 0.0, 1.0]])
    for name, direction, level in zip(_LIGHTS, _LIGHT_DIRS, (settings.key_light, settings.fill_light)):
        lid = model.light(name).id
        d = rot @ np.asarray(direction)
        model.light_dir[lid] = d / np.linalg.norm(d)
        model.light_diffuse[lid] = level * g
        model.light_specular[lid] = 0.1 * g
    model.vis.headlight.ambient[:] = settings.ambient * g
    model.vis.headlight.diffuse[:] = settings.headlight * g
    model.vis.headlight.specular[:] = 0.0
    model.mat_specular[:] = model_specular if settings.specular is None else settings.specular


def set_joint_values(model, data, qpos: dict[str, float] | str) -> None:
    """Put the asset at a keyframe (by name) or at joint name -> value (others stay at qpos0)."""
    if isinstance(qpos, str):
        kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, qpos)
        if kid < 0:
            names = [model.key(i).name for i in range(model.nkey)]
            raise KeyError(f"no keyframe {qpos!r} in the asset (keyframes: {names})")
        mujoco.mj_resetDataKeyframe(model, data, kid)
    else:
        mujoco.mj_resetData(model, data)
        unknown = [n for n in qpos if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) < 0]
        if unknown:
            raise KeyError(f"joints {unknown} are not in the asset")
        for name, v in qpos.items():
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = float(v)
    mujoco.mj_forward(model, data)


def geom_part_table(model, part_names: Sequence[str] | None) -> np.ndarray:
    """[ngeom] part index of every geom (-1 for geoms of bodies that are not parts, e.g. world).
    Bodies are matched to ``part_names`` by name; None = every non-world body in model order."""
    body_names = [model.body(b).name for b in range(model.nbody)]
    if part_names is None:
        part_names = [n for b, n in enumerate(body_names) if b > 0 and np.any(model.geom_bodyid == b)]
    missing = [n for n in part_names if n not in body_names]
    if missing:
        raise KeyError(f"parts {missing} have no body in the asset (bodies: {body_names[1:]})")
    index = {n: i for i, n in enumerate(part_names)}
    return np.array([index.get(body_names[b], -1) for b in model.geom_bodyid], np.int32)


@dataclass(frozen=True)
class RenderJob:
    """A batch of cameras rendered at one joint configuration under one lighting."""

    cameras: Sequence[Camera]
    """Cameras (asset world frame); resolutions and focal lengths may differ."""
    qpos: dict[str, float] | str
    """Joint name -> value, or a keyframe name such as 'start'."""
    settings: RenderSettings = RenderSettings()
    """Lighting; the background of the first job applies to all (it is compiled into the model)."""


def render_asset(mjcf_path: str, cameras: Sequence[Camera], qpos: dict[str, float] | str,
                 part_names: Sequence[str] | None = None, settings: RenderSettings = RenderSettings(),
                 world_from_capture: np.ndarray | None = None) -> list[RenderResult]:
    """Render ``mjcf_path`` at ``qpos`` (joint name -> value, or a keyframe name such as 'start')
    from every camera; see ``RenderResult``. ``part_names`` gives the part order of ``part_ids``
    (bodies are matched by name); None = bodies in model order. Cameras are in the asset's world
    frame, or in the capture frame when ``world_from_capture`` ([4, 4], e.g. ``twin.export``'s
    ``ExportReport.world_from_capture`` of a recentred asset) is given."""
    return render_jobs(mjcf_path, [RenderJob(cameras, qpos, settings)], part_names, world_from_capture)[0]


def render_jobs(mjcf_path: str, jobs: Sequence[RenderJob], part_names: Sequence[str] | None = None,
                world_from_capture: np.ndarray | None = None) -> list[list[RenderResult]]:
    """Render several jobs with one compiled model and one GL context per resolution (creating a
    context costs about a second with software GL, so batch what you can)."""
    if world_from_capture is not None:
        W = np.asarray(world_from_capture, np.float64)
        jobs = [RenderJob(tuple(_moved(c, W) for c in j.cameras), j.qpos, j.settings) for j in jobs]
    cams = [c for j in jobs for c in j.cameras]
    problems = [f"camera {i}: {p}" for i, c in enumerate(cams) for p in check_camera(c)]
    if len({j.settings.background for j in jobs}) > 1:
        problems.append("jobs differ in background colour (compiled into the model): render them separately")
    if problems:
        raise ValueError("cannot render these cameras with MuJoCo's pinhole:\n  - " + "\n  - ".join(problems))
    if not cams:
        return [[] for _ in jobs]
    W, H = max(c.width for c in cams), max(c.height for c in cams)
    model, model_specular = load_render_model(mjcf_path, jobs[0].settings, W, H)
    data = mujoco.MjData(model)
    _set_clip_planes(model, cams)
    geom_part = geom_part_table(model, part_names)
    cam_id = model.camera(_CAM).id
    out, renderers = [], {}
    try:
        for job in jobs:
            set_joint_values(model, data, job.qpos)
            apply_lighting(model, job.settings, model_specular)
            res = []
            for cam in job.cameras:
                key = (cam.width, cam.height)
                if key not in renderers:
                    renderers[key] = mujoco.Renderer(model, height=cam.height, width=cam.width)
                res.append(_render_one(model, data, renderers[key], cam_id, cam, geom_part))
            out.append(res)
    finally:
        for r in renderers.values():
            r.close()
    return out


def _moved(cam: Camera, W: np.ndarray) -> Camera:
    """The same camera with its pose expressed in another frame (``W`` @ c2w, W rigid)."""
    return Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, W @ np.asarray(cam.c2w, np.float64))


def _set_clip_planes(model, cameras: Sequence[Camera]) -> None:
    """Near / far planes (fractions of the model extent) bracketing the object from every camera."""
    ext = float(model.stat.extent)
    dist = np.array([np.linalg.norm(c.center - model.stat.center) for c in cameras])
    near = max(1e-3 * ext, 0.02 * float(dist.min() - ext)) if dist.min() > ext else 1e-3 * ext
    far = float(dist.max()) + 4.0 * ext
    model.vis.map.znear = near / ext
    model.vis.map.zfar = far / ext


def _render_one(model, data, renderer, cam_id: int, cam: Camera, geom_part: np.ndarray) -> RenderResult:
    pos, quat, fovy = mujoco_camera_pose(cam)
    model.cam_pos[cam_id], model.cam_quat[cam_id], model.cam_fovy[cam_id] = pos, quat, fovy
    mujoco.mj_camlight(model, data)
    renderer.update_scene(data, camera=cam_id)
    rgb = renderer.render().astype(np.float32) / 255.0  # [H, W, 3]
    renderer.enable_segmentation_rendering()
    seg = renderer.render()  # [H, W, 2] (object id, object type)
    renderer.enable_depth_rendering()
    depth = renderer.render().astype(np.float32)  # [H, W] eye-space z
    renderer.disable_depth_rendering()
    is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
    part_ids = np.full(seg.shape[:2], -1, np.int32)
    part_ids[is_geom] = geom_part[seg[..., 0][is_geom]]
    fg = part_ids >= 0
    depth = np.where(fg, depth, 0.0).astype(np.float32)
    return RenderResult(rgb=rgb, alpha=fg.astype(np.float32), depth=depth, part_ids=part_ids)
