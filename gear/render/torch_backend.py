"""Plain-torch 2DGS rasterizer: the reference (parity oracle) and the fallback on any device.

Tile-binned: pixels are processed per 16x16 tile against that tile's depth-sorted surfel list,
a batch of tiles at a time ([B, P, K] tensors with P = tile pixels, K = longest list in the batch),
so memory scales with the real number of pixel-splat pairs, never with pixels x surfels. Large
batches are gradient-checkpointed so the autograd graph stays bounded too. Gradients come from
autograd.
"""
from __future__ import annotations

import math

import torch
from torch.utils.checkpoint import checkpoint

from gear.render.project import Projected, RasterSettings

_BATCH_ELEMS = 1 << 20  # pixel-splat pairs per tile batch
_CHECKPOINT_ABOVE = 1 << 22  # total pairs above which batches are checkpointed


def splat_terms(x, y, M, opac, s: RasterSettings):
    """Per pixel-splat alpha and intersection depth (broadcasting).

    x, y: [..., 1] pixel-centre coordinates; M: [..., K, 3, 3]; opac: [..., K].
    Returns alpha [..., K] (0 where skipped) and z [..., K]."""
    M0, M1, M2 = M[..., 0, :], M[..., 1, :], M[..., 2, :]  # [..., K, 3]
    k = x[..., None] * M2 - M0
    l = y[..., None] * M2 - M1
    p = torch.linalg.cross(k, l, dim=-1)  # [..., K, 3] homogeneous (u, v, 1)
    pz = p[..., 2]
    bad = pz.abs() < 1e-20  # ray parallel to the plane (or a zero-size splat): no 3D hit
    pz = torch.where(bad, torch.ones_like(pz), pz)
    far = torch.full_like(pz, 1e3)
    u = torch.where(bad, far, (p[..., 0] / pz).clamp(-1e3, 1e3))
    v = torch.where(bad, far, (p[..., 1] / pz).clamp(-1e3, 1e3))
    rho3d = u * u + v * v
    zc = M2[..., 2]
    dx = x - M0[..., 2] / zc
    dy = y - M1[..., 2] / zc
    rho2d = s.lowpass_inv_sq * (dx * dx + dy * dy)
    use3d = rho3d <= rho2d
    rho = torch.where(use3d, rho3d, rho2d)
    # depth of the ray-splat intersection, with (u, v) pulled radially onto the splat's own
    # alpha_min disk when the ray misses it (low-pass pixels of sub-pixel or edge-on splats):
    # continuous, exact for splats lying on a surface, and bounded by the splat's depth extent
    # (2DGS falls back to the centre depth whenever the low-pass wins).
    r2max = -2.0 * math.log(s.alpha_min)
    shrink = torch.sqrt(r2max / rho3d.clamp_min(r2max))  # 1 inside the disk
    z = shrink * (u * M2[..., 0] + v * M2[..., 1]) + zc
    alpha = (opac * torch.exp(-0.5 * rho)).clamp(max=s.alpha_max)
    keep = (alpha >= s.alpha_min) & (z > s.near)
    return torch.where(keep, alpha, torch.zeros_like(alpha)), z


def composite(alpha, z, vals, s: RasterSettings):
    """Front-to-back compositing along the last axis of alpha [..., K] (sorted near to far).

    vals: [..., K, D]. Returns (values [..., D], depth_sum [...], alpha [...])."""
    one_minus = 1.0 - alpha
    t_incl = torch.cumprod(one_minus, dim=-1)  # [..., K]
    t_excl = torch.cat([torch.ones_like(t_incl[..., :1]), t_incl[..., :-1]], dim=-1)
    alive = t_incl >= s.transmittance_min  # monotone: False from the terminating splat on
    w = torch.where(alive, alpha * t_excl, torch.zeros_like(alpha))  # [..., K]
    out = torch.einsum("...k,...kd->...d", w, vals)
    return out, (w * z).sum(-1), w.sum(-1)


def _tile_batch(px, py, idx, valid, M, opac, vals, s: RasterSettings):
    """px, py: [B, P, 1]; idx/valid: [B, 1, K]. Returns [B, P, D], [B, P], [B, P]."""
    eye = torch.eye(3, dtype=M.dtype, device=M.device)
    Mg = torch.where(valid[..., None, None], M[idx], eye)  # [B, 1, K, 3, 3]; padding -> harmless
    og = torch.where(valid, opac[idx], torch.zeros_like(opac[idx]))  # [B, 1, K]
    alpha, z = splat_terms(px, py, Mg, og, s)
    return composite(alpha, z, vals[idx], s)


def rasterize(proj: Projected, opac: torch.Tensor, vals: torch.Tensor, width: int, height: int,
              s: RasterSettings):
    """Composite per-surfel values.

    opac: [N]; vals: [N, D] (colour, features, normals...). Returns values [H, W, D],
    depth_sum [H, W] (sum of w_i z_i, z = ray-splat intersection depth), alpha [H, W]."""
    ts, T = s.tile_size, proj.tiles_x * proj.tiles_y
    dev, dt, D = vals.device, vals.dtype, vals.shape[1]
    counts = proj.tile_offsets[1:] - proj.tile_offsets[:-1]  # [T]
    tiles = torch.nonzero(counts > 0)[:, 0]
    tiles = tiles[torch.argsort(counts[tiles])]  # similar list lengths per batch
    P = ts * ts
    loc = torch.arange(P, device=dev)
    out_v = vals.new_zeros(T, P, D)
    out_d = vals.new_zeros(T, P)
    out_a = vals.new_zeros(T, P)
    pieces = []
    use_ckpt = torch.is_grad_enabled() and int(counts.sum()) * P > _CHECKPOINT_ABOVE
    i = 0
    while i < len(tiles):
        kmax = int(counts[tiles[i]])
        nb = max(1, _BATCH_ELEMS // (P * kmax))
        batch = tiles[i:i + nb]
        kmax = int(counts[batch].max())
        ar = torch.arange(kmax, device=dev)
        valid = ar[None, :] < counts[batch][:, None]  # [B, K]
        pos = (proj.tile_offsets[batch][:, None] + ar[None, :]).clamp(max=max(len(proj.flat_ids) - 1, 0))
        idx = torch.where(valid, proj.flat_ids[pos], torch.zeros_like(pos))  # [B, K]
        tx, ty = batch % proj.tiles_x, batch // proj.tiles_x
        px = (tx[:, None] * ts + loc[None] % ts).to(dt) + 0.5  # [B, P]
        py = (ty[:, None] * ts + loc[None] // ts).to(dt) + 0.5
        args = (px[..., None], py[..., None], idx[:, None], valid[:, None], proj.M, opac, vals, s)
        res = checkpoint(_tile_batch, *args, use_reentrant=False) if use_ckpt else _tile_batch(*args)
        pieces.append((batch, res))
        i += len(batch)
    if pieces:
        ids = torch.cat([b for b, _ in pieces])
        out_v = out_v.index_copy(0, ids, torch.cat([r[0] for _, r in pieces]))
        out_d = out_d.index_copy(0, ids, torch.cat([r[1] for _, r in pieces]))
        out_a = out_a.index_copy(0, ids, torch.cat([r[2] for _, r in pieces]))
    return tuple(_untile(o, proj.tiles_x, proj.tiles_y, ts, width, height) for o in (out_v, out_d, out_a))


def _untile(t: torch.Tensor, tiles_x: int, tiles_y: int, ts: int, width: int, height: int) -> torch.Tensor:
    """[T, ts*ts, ...] -> [H, W, ...]."""
    rest = t.shape[2:]
    img = t.reshape(tiles_y, tiles_x, ts, ts, *rest).transpose(1, 2).reshape(tiles_y * ts, tiles_x * ts, *rest)
    return img[:height, :width]
