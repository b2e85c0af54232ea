"""Part meshes by TSDF fusion of per-part rendered depth (open3d UniformTSDFVolume; the scalable volume
is broken in open3d 0.20).

Each part is meshed once in the canonical frame, from the canonical cameras and from the other state's
cameras carried back by the part's inverse motion (the part is rigid, so both camera sets see the same
body); the other state's mesh is the canonical one moved by the part motion. Only the part's own
surfels are rendered, so other parts never occlude it. Voxel and truncation are relative to the
object's bounding diagonal. The largest connected component is kept; vertices carry colour.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np
import torch
import trimesh

from gear.mesh.handles import HandleSettings
from gear.render import Surfels, render

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeshSettings:
    """TSDF part meshing (table [mesh] of the presets)."""

    voxel_frac: float = 0.004
    """TSDF voxel edge relative to the object's bounding diagonal (the seed: 0.004 at unit scale)."""
    sdf_trunc_frac: float = 0.02
    """Truncation distance relative to the bounding diagonal (the seed: 0.02)."""
    resolution_scale: float = 1.0
    """Part depth is rendered at this fraction of the capture resolution."""
    max_views: int = 0
    """Views per state used for fusion (0 = all train views)."""
    min_alpha: float = 0.5
    """Rendered pixels with less accumulated opacity carry no depth."""
    largest_component: bool = True
    """Keep only the largest connected component of each part mesh."""
    max_voxels: int = 8_000_000
    """Cap on voxels per part volume; the voxel grows (recorded) when a part would exceed it."""
    complete_prismatic: bool = True
    """Sweep each prismatic part's cross-section into space hidden in every view of both states
    (gear.mesh.complete: the back of a drawer box); false keeps the fused surface only."""
    complete_free_frac: float = 0.05
    """A sweep slice whose points are seen through in more than this fraction stops the sweep."""
    complete_free_run: int = 3
    """The sweep stops at the first of this many consecutive seen-through slices (one voxel apart)."""
    complete_free_views: int = 2
    """A point counts as seen through when at least this many views of one state saw past it."""
    complete_margin_frac: float = 0.01
    """Depth margin, relative to the bounding diagonal, before a view counts as seeing past a point."""
    complete_section_frac: float = 0.9
    """The swept cross-section is the first, from the part's end inwards, whose length reaches this
    fraction of the median over the part's outer half (the very end of the seen surface is ragged)."""
    complete_min_voxels: float = 3.0
    """Sweeps shorter than this many TSDF voxels are not added."""
    handles: HandleSettings = field(default_factory=HandleSettings)
    """Closed state and handle of each movable part from its mesh (gear.mesh.handles; [mesh.handles])."""


@dataclass(frozen=True)
class FusedMesh:
    """One fused part mesh (canonical frame) and how it was made."""

    vertices: np.ndarray
    """[V, 3] float64."""
    faces: np.ndarray
    """[F, 3] int64."""
    colors: np.ndarray
    """[V, 3] float in [0, 1]."""
    voxel: float
    """Voxel edge actually used (scene units)."""


def fuse_depth(depths: list[np.ndarray], colors: list[np.ndarray], cameras: list, bounds: np.ndarray,
               voxel: float, sdf_trunc: float, max_voxels: int) -> FusedMesh | None:
    """TSDF-fuse depth maps [H, W] (0 = empty) with colours [H, W, 3] seen by ``cameras`` (OpenCV c2w,
    gear.io Camera) inside ``bounds`` [2, 3]. Returns None when nothing was fused."""
    try:
        import open3d as o3d  # slow: 1-2 s import, only the TSDF fusion needs it
    except ImportError as e:
        raise ImportError(f"TSDF part meshing needs open3d ({e}): pip install 'open3d==0.20.0' "
                          "(or pip install -e . in the gear-twin checkout)") from e

    lo, hi = bounds[0] - 2 * sdf_trunc, bounds[1] + 2 * sdf_trunc
    length = float((hi - lo).max())
    res = int(np.ceil(length / voxel))
    if res ** 3 > max_voxels:
        res = int(max_voxels ** (1 / 3))
        voxel = length / res
    vol = o3d.pipelines.integration.UniformTSDFVolume(length, res, sdf_trunc,
                                                      o3d.pipelines.integration.TSDFVolumeColorType.RGB8,
                                                      lo.astype(np.float64).reshape(3, 1))
    for d, c, cam in zip(depths, colors, cameras):
        if not (d > 0).any():
            continue
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray((np.clip(c, 0, 1) * 255).astype(np.uint8))),
            o3d.geometry.Image(np.ascontiguousarray(d.astype(np.float32))),
            depth_scale=1.0, depth_trunc=float(d.max()) * 1.01 + sdf_trunc, convert_rgb_to_intensity=False)
        intr = o3d.camera.PinholeCameraIntrinsic(cam.width, cam.height, cam.fx, cam.fy, cam.cx - 0.5, cam.cy - 0.5)
        vol.integrate(rgbd, intr, cam.w2c)
    m = vol.extract_triangle_mesh()
    if len(m.triangles) == 0:
        return None
    return FusedMesh(np.asarray(m.vertices).copy(), np.asarray(m.triangles).astype(np.int64),
                     np.asarray(m.vertex_colors).copy(), voxel)


def largest_component(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The connected component of a trimesh with the most faces."""
    parts = mesh.split(only_watertight=False)
    return max(parts, key=lambda p: len(p.faces)) if len(parts) > 1 else mesh


def to_trimesh(fused: FusedMesh, largest: bool) -> trimesh.Trimesh:
    """FusedMesh -> trimesh.Trimesh with vertex colours (largest component when asked)."""
    cols = np.concatenate([np.clip(fused.colors, 0, 1) * 255, np.full((len(fused.colors), 1), 255)], 1)
    mesh = trimesh.Trimesh(fused.vertices, fused.faces, vertex_colors=cols.astype(np.uint8), process=True)
    return largest_component(mesh) if largest else mesh


def moved_camera(cam, T: np.ndarray):
    """The camera that sees a body at its canonical pose as ``cam`` sees it after motion T [4, 4]:
    c2w' = T^-1 c2w."""
    return replace(cam, c2w=np.linalg.inv(T) @ cam.c2w)


def render_part_views(part_surfels: Surfels, cameras: list, min_alpha: float) -> tuple[list, list]:
    """Depth [H, W] and colour [H, W, 3] of ``part_surfels`` from each camera (no other part in view)."""
    depths, colors = [], []
    with torch.no_grad():
        for cam in cameras:
            out = render(part_surfels, cam)
            a = out.alpha[..., 0].numpy()
            d = np.where(a > min_alpha, out.depth[..., 0].numpy(), 0.0)
            c = out.rgb.numpy() / np.maximum(a[..., None], 1e-6)
            depths.append(d.astype(np.float32))
            colors.append(c)
    return depths, colors


def part_meshes(surfels: Surfels, labels: np.ndarray, transforms: np.ndarray, cams_canonical: list, cams_other: list,
                scale: float, s: MeshSettings) -> tuple[dict[int, tuple], list[str]]:
    """Mesh every part: returns ({part: (mesh_canonical, mesh_other)}, notes). ``transforms`` [K+1, 4, 4]
    are the part motions canonical -> other; ``scale`` the object's bounding diagonal."""
    notes: list[str] = []
    out: dict[int, tuple] = {}
    means = surfels.means.detach().numpy()
    for k in range(len(transforms)):
        sel = labels == k
        if sel.sum() < 4:
            notes.append(f"part {k}: {int(sel.sum())} surfels, no mesh")
            continue
        part = surfels.index(torch.from_numpy(sel))
        cams = list(cams_canonical) + [moved_camera(c, transforms[k]) for c in cams_other]
        depths, colors = render_part_views(part, cams, s.min_alpha)
        bounds = np.stack([means[sel].min(0), means[sel].max(0)])
        fused = fuse_depth(depths, colors, cams, bounds, s.voxel_frac * scale, s.sdf_trunc_frac * scale, s.max_voxels)
        if fused is None:
            notes.append(f"part {k}: TSDF fusion produced no surface")
            continue
        if fused.voxel > s.voxel_frac * scale * 1.0001:
            notes.append(f"part {k}: TSDF voxel enlarged to {fused.voxel:.4g} (max_voxels cap)")
        mesh = to_trimesh(fused, s.largest_component)
        other = mesh.copy()
        other.apply_transform(transforms[k])
        out[k] = (mesh, other)
    return out, notes
