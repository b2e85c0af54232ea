"""Camera conversion, surfel projection (2DGS ray transforms) and tile binning.

Shared by every backend (settings, camera, ``Projected``) and the torch reference (projection,
binning); the compiled twin (gear.render.cpp_backend.project) builds on this module, never the other
way round. Differentiable outputs (ray transforms ``M``, normals) come from plain torch ops, so
autograd carries rasterizer gradients back to means / quats / scales.

Ray transform (gsplat's ``ray_transforms``, the transpose of the 2DGS paper's (WH)^T):
``M = K @ [s_u t_u^c | s_v t_v^c | p^c]`` maps surfel-plane coordinates (u, v, 1) to homogeneous
pixel coordinates; for pixel (x, y) the ray hits the plane at
``(u, v, 1) ∝ (x M[2] - M[0]) × (y M[2] - M[1])`` (homogeneous plane intersection, rows M[i]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from gear.render.surfels import Surfels, quat_to_rotmat


@dataclass(frozen=True)
class RasterSettings:
    """Rasterizer constants (the 2DGS / 3DGS values by default)."""

    near: float
    """Near plane (scene units, z along the optical axis): surfels / intersections closer are dropped."""
    tile_size: int = 16
    """Tile edge in pixels for binning."""
    alpha_min: float = 1.0 / 255.0
    """Per-splat alphas below this are skipped (also bounds each splat's screen footprint)."""
    alpha_max: float = 0.99
    """Per-splat alpha clamp (keeps 1 - alpha invertible for the backward pass)."""
    transmittance_min: float = 1e-4
    """Early termination: a pixel stops before the splat that would bring T below this."""
    lowpass_inv_sq: float = 2.0
    """Screen-space low-pass: G2d = exp(-0.5 * lowpass_inv_sq * |x - c|^2) (2DGS: sigma^2 = 1/2 px^2)."""


@dataclass(frozen=True)
class TorchCamera:
    """A gear.io Camera as tensors (OpenCV axes)."""

    width: int
    height: int
    K: torch.Tensor
    """[3, 3] intrinsics."""
    w2c: torch.Tensor
    """[4, 4] world-to-camera."""
    center: torch.Tensor
    """[3] camera centre in world coordinates."""


def to_torch_camera(camera, dtype, device) -> TorchCamera:
    """gear.io.types.Camera (numpy, OpenCV c2w) -> TorchCamera."""
    K = torch.as_tensor(camera.K, dtype=dtype, device=device)
    w2c = torch.as_tensor(camera.w2c, dtype=dtype, device=device)
    center = torch.as_tensor(camera.center, dtype=dtype, device=device)
    return TorchCamera(int(camera.width), int(camera.height), K, w2c, center)


@dataclass(frozen=True)
class Projected:
    """Per-surfel screen-space quantities for one camera plus the tile bins."""

    M: torch.Tensor
    """[N, 3, 3] ray transforms (differentiable)."""
    normals: torch.Tensor
    """[N, 3] world-frame unit normals flipped to face the camera (differentiable)."""
    depth: torch.Tensor
    """[N] camera z of the centres (sort key; no grad)."""
    visible: torch.Tensor
    """[N] bool: touches at least one tile."""
    pix_bbox: torch.Tensor
    """[N, 4] int32 inclusive pixel ranges (x0, x1, y0, y1) outside which alpha < alpha_min."""
    tile_offsets: torch.Tensor
    """[T + 1] int64: tile t owns flat_ids[tile_offsets[t]:tile_offsets[t+1]], front to back."""
    flat_ids: torch.Tensor
    """[I] int64 surfel ids of all (tile, surfel) intersections."""
    tiles_x: int
    tiles_y: int


def ray_transforms(surfels: Surfels, cam: TorchCamera):
    """Differentiable per-surfel camera quantities.

    Returns M [N, 3, 3] ray transforms, camera-facing world normals [N, 3], centre z [N] (no grad)."""
    N = len(surfels)
    R = quat_to_rotmat(surfels.quats)  # [N, 3, 3] columns t_u, t_v, n
    KR = cam.K @ cam.w2c[:3, :3]  # [3, 3]
    Kt = cam.K @ cam.w2c[:3, 3]  # [3]
    A = R[:, :, :2] * surfels.scales[:, None, :]  # [N, 3, 2] scaled tangents, world
    cols = (KR @ A.permute(1, 0, 2).reshape(3, 2 * N)).reshape(3, N, 2).permute(1, 0, 2)  # [N, 3, 2]
    centre = surfels.means @ KR.T + Kt  # [N, 3] homogeneous pixel of the centre
    M = torch.cat([cols, centre[:, :, None]], dim=2)  # [N, 3, 3]
    n_w = R[:, :, 2]  # [N, 3]
    facing = ((n_w * (surfels.means - cam.center)).sum(-1, keepdim=True) > 0).detach()
    normals = torch.where(facing, -n_w, n_w)
    return M, normals, centre[:, 2].detach()


def project(surfels: Surfels, cam: TorchCamera, settings: RasterSettings) -> Projected:
    """Ray transforms + tile bins in plain torch (the reference; ``cpp_backend.project`` is its compiled
    twin)."""
    M, normals, depth = ray_transforms(surfels, cam)
    with torch.no_grad():
        pix = _pixel_ranges(M.detach(), surfels.opacities.detach(), cam, settings)
        offsets, flat_ids, visible, tx, ty = _bin_tiles(pix // settings.tile_size, depth, cam, settings.tile_size)
    return Projected(M, normals, depth, visible, pix.to(torch.int32), offsets, flat_ids, tx, ty)


def _pixel_ranges(M: torch.Tensor, opac: torch.Tensor, cam: TorchCamera, s: RasterSettings) -> torch.Tensor:
    """[N, 4] int64 inclusive pixel ranges (x0, x1, y0, y1); x0 > x1 marks a culled surfel.

    Exact bound: outside the box every pixel has alpha < alpha_min (disk where opacity*G3d >=
    alpha_min projected via its bounding square's corners, united with the low-pass circle)."""
    W, H, ts = cam.width, cam.height, s.tile_size
    zc = M[:, 2, 2]  # [N]
    ratio = (opac / s.alpha_min).clamp_min(1.0)
    r3 = torch.sqrt(2.0 * torch.log(ratio))  # [N] disk radius in sigma units
    r2 = torch.sqrt(2.0 * torch.log(ratio) / s.lowpass_inv_sq)  # [N] low-pass radius in pixels
    sgn = torch.tensor([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]], dtype=M.dtype, device=M.device)
    uv1 = torch.cat([sgn[None] * r3[:, None, None], torch.ones_like(sgn[None, :, :1]).expand(len(M), 4, 1)], -1)
    corners = torch.einsum("nij,nkj->nki", M, uv1)  # [N, 4, 3] homogeneous pixels
    cz = corners[..., 2]
    behind = (cz <= s.near).any(dim=1)  # [N] disk crosses the near plane: use the whole image
    cxy = corners[..., :2] / cz.clamp_min(s.near)[..., None]
    centre = M[:, :2, 2] / zc.clamp_min(s.near)[:, None]  # [N, 2]
    lo = torch.minimum(cxy.min(dim=1).values, centre - r2[:, None]) - 1e-3  # [N, 2]
    hi = torch.maximum(cxy.max(dim=1).values, centre + r2[:, None]) + 1e-3
    big = torch.tensor([W + ts, H + ts], dtype=M.dtype, device=M.device)
    lo = torch.where(behind[:, None], torch.zeros_like(lo), lo).clamp(-1.0, float(max(W, H) + ts))
    hi = torch.where(behind[:, None], big.expand_as(hi), hi).clamp(-1.0, float(max(W, H) + ts))
    # pixel centres j + 0.5 inside [lo, hi]
    p0 = torch.ceil(lo - 0.5).long()
    p1 = torch.floor(hi - 0.5).long()
    p0x, p0y = p0[:, 0].clamp(0, W - 1), p0[:, 1].clamp(0, H - 1)
    p1x, p1y = p1[:, 0].clamp(0, W - 1), p1[:, 1].clamp(0, H - 1)
    ok = (zc > s.near) & (opac >= s.alpha_min) & torch.isfinite(M).flatten(1).all(1)
    ok &= (p1[:, 0] >= 0) & (p0[:, 0] <= W - 1) & (p1[:, 1] >= 0) & (p0[:, 1] <= H - 1)
    ok &= (p0[:, 0] <= p1[:, 0]) & (p0[:, 1] <= p1[:, 1])
    rng = torch.stack([p0x, p1x, p0y, p1y], dim=1)  # [N, 4]
    rng[~ok] = torch.tensor([ts, 0, ts, 0], device=rng.device)  # culled: empty, also after // tile_size
    return rng


def _bin_tiles(rng: torch.Tensor, depth: torch.Tensor, cam: TorchCamera, ts: int):
    """Tile lists sorted front to back by centre depth (stable, so ties keep surfel order)."""
    N = rng.shape[0]
    tiles_x, tiles_y = math.ceil(cam.width / ts), math.ceil(cam.height / ts)
    ntx = (rng[:, 1] - rng[:, 0] + 1).clamp_min(0)
    nty = (rng[:, 3] - rng[:, 2] + 1).clamp_min(0)
    cnt = ntx * nty  # [N]
    visible = cnt > 0
    sid = torch.repeat_interleave(torch.arange(N, device=rng.device), cnt)  # [I]
    start = torch.cumsum(cnt, 0) - cnt
    local = torch.arange(sid.numel(), device=rng.device) - start[sid]
    tx = rng[sid, 0] + local % ntx[sid]
    ty = rng[sid, 2] + local // ntx[sid]
    tile = ty * tiles_x + tx  # [I]
    order = torch.argsort(depth, stable=True)
    rank = torch.empty_like(order)
    rank[order] = torch.arange(N, device=rng.device)
    key = tile * N + rank[sid]
    perm = torch.argsort(key)
    flat_ids = sid[perm]
    counts = torch.bincount(tile, minlength=tiles_x * tiles_y)
    offsets = torch.cat([counts.new_zeros(1), torch.cumsum(counts, 0)])
    return offsets, flat_ids, visible, tiles_x, tiles_y
