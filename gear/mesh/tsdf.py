"""Part meshes by TSDF fusion of per-part rendered depth (our own dense volume in torch, with a
free-space-first truncation that keeps thin panels thin; marching cubes from scikit-image).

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
from skimage.measure import marching_cubes

from gear.mesh.handle_settings import HandleSettings
from gear.render import Surfels, render

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeshSettings:
    """TSDF part meshing (table [mesh] of the presets)."""

    voxel_frac: float = 0.004
    """TSDF voxel edge relative to the object's bounding diagonal (the seed: 0.004 at unit scale)."""
    sdf_trunc_frac: float = 0.02
    """Truncation distance relative to the bounding diagonal (the seed: 0.02)."""
    trunc_behind_voxels: float | None = 2.0
    """Writes from at most this many voxels behind a view's surface decide first: where they average to
    outside, deeper writes are dropped (fuse_depth: views of a panel's far side otherwise thicken a panel
    thinner than the truncation by about truncation − thickness on each face). None: the plain symmetric
    TSDF."""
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
               voxel: float, sdf_trunc: float, max_voxels: int, trunc_behind: float | None = None) -> FusedMesh | None:
    """TSDF-fuse depth maps [H, W] (0 = empty) with colours [H, W, 3] seen by ``cameras`` (OpenCV c2w,
    gear.io Camera) inside ``bounds`` [2, 3], then extract the zero level (marching cubes). Returns None
    when nothing was fused.

    Each view writes min(sdf, ``sdf_trunc``) / ``sdf_trunc`` to the voxels in front of the depth it saw
    and down to -1 behind it (sdf = observed depth - voxel depth). Where the writes from views that put a
    voxel at most ``trunc_behind`` behind their surface average to "outside", the deeper writes are
    dropped: they come from views of the far side of a panel thinner than the truncation, and averaging
    them in moves the surface out by about truncation - thickness on both faces (measured: a 25 mm panel
    fused 30 mm thick at a 44 mm truncation). Elsewhere every write counts, so the inside of a panel
    stays inside. ``trunc_behind`` None (or >= ``sdf_trunc``) is the usual symmetric TSDF. Voxels no
    view wrote are left out of the extraction.
    """
    behind = float(sdf_trunc if trunc_behind is None else trunc_behind)
    pad = 2 * sdf_trunc
    lo, hi = bounds[0] - pad, bounds[1] + pad
    shape = np.maximum(np.ceil((hi - lo) / voxel).astype(int), 2)
    if int(np.prod(shape)) > max_voxels:
        voxel = float(voxel * (np.prod(shape) / max_voxels) ** (1 / 3)) * 1.0001
        shape = np.maximum(np.ceil((hi - lo) / voxel).astype(int), 2)
    axes = [torch.arange(n, dtype=torch.float64) * voxel + float(o) for n, o in zip(shape, lo)]
    centres = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)  # [N, 3] voxel centres
    n = len(centres)
    tsdf = torch.zeros(n, dtype=torch.float32)       # sum of truncated distances / sdf_trunc, views that put
    weight = torch.zeros(n, dtype=torch.float32)     # the voxel in front of or within trunc_behind of their surface
    deep = torch.zeros(n, dtype=torch.float32)       # the same from views that put it deeper behind
    deep_w = torch.zeros(n, dtype=torch.float32)
    rgb = torch.zeros(n, 3, dtype=torch.float32)     # colour sums near the surface
    rgb_w = torch.zeros(n, dtype=torch.float32)
    for d, c, cam in zip(depths, colors, cameras):
        if not (d > 0).any():
            continue
        w2c = torch.from_numpy(cam.w2c)
        dimg = torch.from_numpy(np.ascontiguousarray(d, dtype=np.float32)).reshape(-1)     # [H*W]
        cimg = torch.from_numpy(np.ascontiguousarray(np.clip(c, 0, 1), dtype=np.float32)).reshape(-1, 3)
        for s in range(0, n, 1 << 21):
            p = centres[s:s + (1 << 21)] @ w2c[:3, :3].T + w2c[:3, 3]                      # [M, 3] camera frame
            z = p[:, 2]
            zs = z.clamp_min(1e-9)
            u = torch.floor(p[:, 0] / zs * cam.fx + cam.cx)
            v = torch.floor(p[:, 1] / zs * cam.fy + cam.cy)
            ok = (z > 0) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
            idx = torch.where(ok, v * cam.width + u, torch.zeros_like(u)).long()
            obs = dimg[idx]
            sdf = (obs.double() - z).float()
            ok &= (obs > 0) & (sdf >= -sdf_trunc)
            okf = ok.float()
            band = (ok & (sdf >= -behind)).float()  # within trunc_behind of the surface, or in front
            val = (sdf / sdf_trunc).clamp_max(1.0)
            tsdf[s:s + len(p)] += band * val
            weight[s:s + len(p)] += band
            deep[s:s + len(p)] += (okf - band) * val
            deep_w[s:s + len(p)] += okf - band
            surf = okf * (sdf < sdf_trunc).float()  # near the surface: carries its colour
            rgb[s:s + len(p)] += surf[:, None] * cimg[idx]
            rgb_w[s:s + len(p)] += surf
    seen = (weight + deep_w) > 0
    if not seen.any():
        return None
    # outside by the views that saw it near their surface: the deep writes are far-side views pushing
    # through a thin panel
    near_value = tsdf / weight.clamp_min(1.0)
    value = torch.where((weight > 0) & (near_value > 0), near_value, (tsdf + deep) / (weight + deep_w).clamp_min(1.0))
    grid = torch.where(seen, value, torch.ones_like(tsdf)).reshape(*shape).numpy()
    mask = seen.reshape(*shape).numpy()
    if not (grid[mask] < 0).any() or not (grid[mask] > 0).any():
        return None
    verts, faces, _, _ = marching_cubes(grid, level=0.0, spacing=(voxel,) * 3, mask=mask,
                                        gradient_direction="descent", allow_degenerate=False)
    # a cube with any corner no view wrote carries no surface (skimage's mask does not drop those cubes)
    full = np.zeros(tuple(shape - 1), bool)
    full[...] = mask[:-1, :-1, :-1]
    for di in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1), (1, 1, 1)):
        full &= mask[di[0]:shape[0] - 1 + di[0], di[1]:shape[1] - 1 + di[1], di[2]:shape[2] - 1 + di[2]]
    cube = np.clip(np.floor(verts[faces].mean(1) / voxel).astype(int), 0, shape - 2)      # [F, 3]
    faces = faces[full[cube[:, 0], cube[:, 1], cube[:, 2]]]
    if len(faces) == 0:
        return None
    used, faces = np.unique(faces, return_inverse=True)
    verts, faces = verts[used], faces.reshape(-1, 3)
    ijk = np.clip(np.rint(verts / voxel).astype(int), 0, shape - 1)
    flat = torch.from_numpy(np.ravel_multi_index(ijk.T, shape))
    cw = rgb_w[flat]
    cols = torch.where(cw[:, None] > 0, rgb[flat] / cw.clamp_min(1.0)[:, None], torch.full((len(flat), 3), 0.5))
    return FusedMesh(verts.astype(np.float64) + lo, faces.astype(np.int64), cols.numpy().astype(np.float64), voxel)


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
        behind = None if s.trunc_behind_voxels is None else s.trunc_behind_voxels * s.voxel_frac * scale
        fused = fuse_depth(depths, colors, cams, bounds, s.voxel_frac * scale, s.sdf_trunc_frac * scale, s.max_voxels,
                           behind)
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
