"""Surfels initialised from the captured depth instead of random points (our input is RGB-D).

Each train view's foreground depth is back-projected (``Camera.backproject``), normals come from the
depth map's local cross product (oriented towards the camera), colours from the RGB, and the tangent
scale from the pixel footprint (depth / focal length). All views are fused and voxel-downsampled at
a size relative to the object's bounding diagonal, averaging positions, colours and normals.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import torch

from gear.maths import object_scale
from gear.render import Surfels, rotmat_to_quat

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DepthPoints:
    """Fused back-projected points of one state."""

    points: np.ndarray = field(repr=False)
    """[N, 3] world points."""
    normals: np.ndarray = field(repr=False)
    """[N, 3] unit normals facing the camera that saw them."""
    colors: np.ndarray = field(repr=False)
    """[N, 3] RGB in [0, 1]."""
    footprint: np.ndarray = field(repr=False)
    """[N] pixel footprint (scene units per pixel) where the point was seen."""


def _view_points(cam, depth, rgb, alpha, edge_rel: float):
    """Points, normals, colours, footprints of one view's valid pixels (not at depth discontinuities)."""
    P = cam.backproject(depth)  # [H, W, 3]
    valid = (depth > 0) & (alpha > 0.5)
    dx = np.zeros_like(P)
    dy = np.zeros_like(P)
    dx[:, 1:-1] = P[:, 2:] - P[:, :-2]
    dy[1:-1] = P[2:] - P[:-2]
    n = np.cross(dx, dy)  # [H, W, 3]
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    n = n / np.maximum(nn, 1e-12)
    to_cam = cam.center - P
    n = np.where(np.sum(n * to_cam, axis=-1, keepdims=True) < 0, -n, n)
    # drop pixels whose 4-neighbourhood jumps in depth (silhouette / occlusion edges: bad normals)
    d = np.where(valid, depth, 0.0)
    jump = np.zeros_like(valid)
    for ax in (0, 1):
        for sh in (1, -1):
            nb = np.roll(d, sh, axis=ax)
            jump |= (np.abs(nb - d) > edge_rel * np.maximum(d, 1e-9)) | (nb <= 0)
    keep = valid & ~jump & (nn[..., 0] > 0)
    keep[0, :] = keep[-1, :] = keep[:, 0] = keep[:, -1] = False
    foot = depth[keep] / cam.fx
    return P[keep], n[keep], rgb[keep], foot


def depth_points(views, edge_rel: float = 0.02, max_views: int | None = None) -> DepthPoints:
    """All train views of one state back-projected (not yet downsampled)."""
    idx = np.arange(len(views))
    if max_views and len(idx) > max_views:
        idx = np.linspace(0, len(idx) - 1, max_views).round().astype(int)
    out = [_view_points(views.cameras[i], views.depth[i], views.rgb[i], views.alpha[i], edge_rel) for i in idx]
    if not out or sum(len(o[0]) for o in out) == 0:
        raise ValueError("no foreground depth to initialise surfels from (all views empty)")
    return DepthPoints(*(np.concatenate([o[k] for o in out]) for k in range(4)))


def fuse(dp: DepthPoints, voxel: float) -> DepthPoints:
    """Voxel-downsample: one point per ``voxel`` cell (mean position / colour / footprint, mean normal
    with signs aligned to the cell's first normal)."""
    key = np.floor((dp.points - dp.points.min(0)) / voxel).astype(np.int64)
    dims = key.max(0) + 1
    lin = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
    _, first, inv, counts = np.unique(lin, return_index=True, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    m = len(counts)

    def mean(a):
        a2 = a.reshape(len(a), -1)
        s = np.stack([np.bincount(inv, weights=a2[:, c], minlength=m) for c in range(a2.shape[1])], axis=1)
        return (s / counts[:, None]).reshape((m,) + a.shape[1:])

    ref = dp.normals[first][inv]
    n = np.where(np.sum(dp.normals * ref, axis=1, keepdims=True) < 0, -dp.normals, dp.normals)
    n = mean(n)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return DepthPoints(mean(dp.points), n, mean(dp.colors), mean(dp.footprint))


def fused_depth(views, voxel_frac: float) -> DepthPoints:
    """Back-projected depth of ``views`` fused on a voxel of ``voxel_frac`` x the points' bounding diagonal."""
    dp = depth_points(views)
    return fuse(dp, voxel_frac * object_scale(dp.points))


def frame_from_normals(n: torch.Tensor) -> torch.Tensor:
    """[N, 3] unit normals -> [N, 4] quaternions (w, x, y, z) whose rotation's third column is n."""
    a = torch.where((n[:, :1].abs() < 0.9), torch.tensor([1.0, 0.0, 0.0], dtype=n.dtype),
                    torch.tensor([0.0, 1.0, 0.0], dtype=n.dtype))
    tu = torch.linalg.cross(a, n)
    tu = tu / tu.norm(dim=1, keepdim=True)
    tv = torch.linalg.cross(n, tu)
    return rotmat_to_quat(torch.stack([tu, tv, n], dim=-1))


def surfels_from_depth(views, voxel_frac: float, max_surfels: int, scale_mult: float = 0.7,
                       opacity: float = 0.9, seed: int = 0, max_views: int | None = None):
    """Surfels of one state from its train depth (see module docstring).

    ``voxel_frac``: fusion voxel as a fraction of the bounding diagonal; grown until at
    most ``max_surfels`` remain. Tangent std = ``scale_mult`` × max(voxel, footprint).
    Returns (Surfels float32, info dict with voxel size, diagonal and counts)."""
    dp = depth_points(views, max_views=max_views)
    diag = object_scale(dp.points)
    voxel = voxel_frac * diag
    fused = fuse(dp, voxel)
    while len(fused.points) > max_surfels:  # surface samples scale ~ 1 / voxel²
        voxel *= max(1.02, 1.02 * np.sqrt(len(fused.points) / max_surfels))
        fused = fuse(dp, voxel)
    n = torch.as_tensor(fused.normals)
    scale = scale_mult * np.maximum(voxel, fused.footprint)
    surf = Surfels(
        means=torch.as_tensor(fused.points),
        quats=frame_from_normals(n),
        scales=torch.as_tensor(np.stack([scale, scale], axis=1)),
        opacities=torch.full((len(scale),), float(opacity), dtype=torch.float64),
        colors=torch.as_tensor(np.clip(fused.colors, 0.0, 1.0)),
    ).to(torch.float32)
    info = dict(voxel=float(voxel), diagonal=diag, raw_points=int(len(dp.points)), surfels=int(len(surf)))
    return surf, info
