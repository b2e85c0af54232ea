"""The seed's render loss as the EM steps use it:
L_render = (1 - λ_DSSIM)·L1 + λ_DSSIM·(1 - SSIM) + λ_D·mean(log(1 + |D̂ - D|)), λ_DSSIM = 0.2, λ_D = 1.

Colours are compared over a black background (the observation is premultiplied by its alpha), so a
silhouette mismatch costs L1 too; the depth term runs over pixels where both the observation has depth
and the render has opacity > 0.5 (elsewhere the expected depth is undefined)."""
from __future__ import annotations

import functools

import torch
import torch.nn.functional as F


@functools.lru_cache(maxsize=8)
def _window(size: int, sigma: float, dtype: torch.dtype) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-x * x / (2 * sigma * sigma))
    g = g / g.sum()
    return (g[:, None] * g[None, :]).to(dtype)[None, None].expand(3, 1, size, size).contiguous()


def ssim(a: torch.Tensor, b: torch.Tensor, size: int = 11, sigma: float = 1.5) -> torch.Tensor:
    """Mean SSIM of two images [H, W, 3] in [0, 1] (Gaussian window, as 3DGS/2DGS)."""
    x, y = a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None]  # [1, 3, H, W]
    w = _window(size, sigma, a.dtype)
    pad = size // 2
    mu_x, mu_y = F.conv2d(x, w, padding=pad, groups=3), F.conv2d(y, w, padding=pad, groups=3)
    sxx = F.conv2d(x * x, w, padding=pad, groups=3) - mu_x ** 2
    syy = F.conv2d(y * y, w, padding=pad, groups=3) - mu_y ** 2
    sxy = F.conv2d(x * y, w, padding=pad, groups=3) - mu_x * mu_y
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    m = ((2 * mu_x * mu_y + c1) * (2 * sxy + c2)) / ((mu_x ** 2 + mu_y ** 2 + c1) * (sxx + syy + c2))
    return m.mean()


def render_loss(out, rgb: torch.Tensor, depth: torch.Tensor, alpha: torch.Tensor, lambda_dssim: float = 0.2,
                lambda_depth: float = 1.0) -> torch.Tensor:
    """L_render of a RenderOutput against an observation: rgb [H, W, 3], depth [H, W, 1] (0 = none),
    alpha [H, W, 1]."""
    target = rgb * alpha  # over black, like the render (background None)
    pred = out.rgb
    l1 = (pred - target).abs().mean()
    dssim = 1.0 - ssim(pred, target)
    valid = (depth > 0) & (out.alpha.detach() > 0.5)
    if bool(valid.any()):
        ld = torch.log1p((out.depth - depth).abs()[valid]).mean()
    else:
        ld = pred.new_zeros(())
    return (1 - lambda_dssim) * l1 + lambda_dssim * dssim + lambda_depth * ld
