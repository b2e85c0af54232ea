"""gsplat CUDA backend: ``gsplat.rasterization_2dgs`` mapped onto our outputs.

Install with ``pip install -e '.[cuda]'`` (gsplat >= 1.4, needs a CUDA toolchain on first use).
Differences from the CPU backends (see docs/BENCHMARKS.md for measured parity): gsplat composites
the *centre* depth of each splat (``render_mode="RGB+ED"``) where ours uses the ray-splat
intersection depth, and bounds splats by 3.33 sigma boxes instead of our exact alpha_min boxes.
"""
from __future__ import annotations

import torch

from gear.render.project import RasterSettings, TorchCamera
from gear.render.surfels import Surfels


def available() -> tuple[bool, str]:
    """(usable, reason) for gsplat on this machine."""
    if not torch.cuda.is_available():
        return False, "no CUDA device"
    try:
        import gsplat  # noqa: F401  # optional: the CUDA backend, pip install -e '.[cuda]'
    except ImportError as e:
        return False, (f"gsplat not importable ({e}); install with: pip install -e '.[cuda]' "
                       "(from the gear-twin checkout)")
    return True, ""


def render(surfels: Surfels, cam: TorchCamera, features: torch.Tensor | None, settings: RasterSettings):
    """Returns (rgb_no_bg [H,W,3], alpha [H,W,1], depth_sum [H,W,1], normal [H,W,3], features, visible [N])."""
    try:
        from gsplat import rasterization_2dgs  # optional: the CUDA backend, pip install -e '.[cuda]'
    except ImportError as e:
        raise ImportError("render backend 'gsplat' needs gsplat: pip install -e '.[cuda]' "
                          "(from the gear-twin checkout)") from e
    N = len(surfels)
    dt = surfels.dtype
    f32 = surfels.to(dtype=torch.float32)  # gsplat kernels are float32
    # third scale only scales the (unused) normal column; 1 keeps gsplat's normals unit length
    scales3 = torch.cat([f32.scales, torch.ones_like(f32.scales[:, :1])], dim=1)  # [N, 3]
    C = 0 if features is None else features.shape[1]
    colors = f32.colors if features is None else torch.cat([f32.colors, features.float()], 1)  # [N, 3 + C]
    out = rasterization_2dgs(
        f32.means, f32.quats, scales3, f32.opacities, colors,
        cam.w2c[None].float(), cam.K[None].float(), cam.width, cam.height,
        near_plane=settings.near, tile_size=settings.tile_size, render_mode="RGB+ED", packed=False)
    render_colors, render_alphas, render_normals = (o[0].to(dt) for o in out[:3])
    meta = out[-1]
    alpha = render_alphas  # [H, W, 1]
    dsum = render_colors[..., -1:] * alpha  # gsplat divides by alpha for "ED"
    rgb = render_colors[..., :3]
    feats = render_colors[..., 3:3 + C] if features is not None else None
    radii = meta["radii"]
    visible = (radii.reshape(N, -1) > 0).any(dim=1) if radii.numel() else torch.zeros(N, dtype=torch.bool)
    return rgb, alpha, dsum, render_normals, feats, visible
