"""The seed's render loss plus a foreground (alpha) term — shared by the per-state fit and the EM steps.

    L = w_l1 · |Î − I|₁ + w_dssim · (1 − SSIM(Î, I)) + w_depth · mean log(1 + |D̂ − D| / depth_scale)
        + w_alpha · |α̂ − α|₁

with the seed's w_l1 = 0.8, w_dssim = 0.2, w_depth = 1.0. Colours are compared over a black
background (the observation is premultiplied by its alpha and the render uses background None), so
a silhouette mismatch costs L1 as well. The depth term runs over pixels where the observation has
depth and the render has opacity > ``depth_min_alpha`` (elsewhere the expected depth is undefined).
``depth_scale`` makes the log term scale-free: the seed's unit-size scenes have depth_scale = 1; pass
the object's bounding diagonal for metric captures (``LossSettings.for_scale``).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class LossSettings:
    """Weights of the render loss."""

    w_l1: float = 0.8
    """Colour L1 weight (seed: 1 - λ_DSSIM = 0.8)."""
    w_dssim: float = 0.2
    """D-SSIM weight (seed: λ_DSSIM = 0.2)."""
    w_depth: float = 1.0
    """Depth log-L1 weight (seed: λ_D = 1.0)."""
    w_alpha: float = 0.1
    """Foreground L1 weight |α̂ − α| (prunes floaters outside the silhouette; 0 = the seed's loss)."""
    depth_scale: float = 1.0
    """Depth errors are divided by this (scene units) inside the log; 1.0 = the seed."""
    depth_min_alpha: float = 0.5
    """Rendered opacity needed for a pixel's depth to count."""
    ssim_window: int = 11
    """Gaussian SSIM window size (3DGS / 2DGS: 11, σ = 1.5)."""

    def for_scale(self, diagonal: float) -> "LossSettings":
        """The same weights with depth errors measured relative to ``diagonal``."""
        return replace(self, depth_scale=float(diagonal))


@functools.lru_cache(maxsize=8)
def _gauss1d(size: int, sigma: float, dtype: torch.dtype) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-x * x / (2 * sigma * sigma))
    return (g / g.sum()).to(dtype)


def _blur(x: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
    """Separable Gaussian blur of [1, C, H, W] with zero padding (same result as the 2D window)."""
    c, k = x.shape[1], len(g)
    x = F.conv2d(x, g.view(1, 1, 1, k).expand(c, 1, 1, k), padding=(0, k // 2), groups=c)
    return F.conv2d(x, g.view(1, 1, k, 1).expand(c, 1, k, 1), padding=(k // 2, 0), groups=c)


def ssim(a: torch.Tensor, b: torch.Tensor, size: int = 11, sigma: float = 1.5) -> torch.Tensor:
    """Mean SSIM of two images [H, W, C] in [0, 1] (Gaussian window, zero padding as 3DGS)."""
    c = a.shape[-1]
    x, y = a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None]  # [1, C, H, W]
    stats = _blur(torch.cat([x, y, x * x, y * y, x * y], dim=1), _gauss1d(size, sigma, a.dtype))
    mu_x, mu_y, exx, eyy, exy = stats.split(c, dim=1)
    sxx, syy, sxy = exx - mu_x ** 2, eyy - mu_y ** 2, exy - mu_x * mu_y
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    m = ((2 * mu_x * mu_y + c1) * (2 * sxy + c2)) / ((mu_x ** 2 + mu_y ** 2 + c1) * (sxx + syy + c2))
    return m.mean()


def _hw1(t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """[H, W] or [H, W, 1] -> [H, W, 1] on ``like``'s device / dtype."""
    t = torch.as_tensor(t, device=like.device, dtype=like.dtype)
    return t[..., None] if t.dim() == 2 else t


def render_loss_terms(out, rgb, depth, alpha, settings: LossSettings = LossSettings()) -> dict[str, torch.Tensor]:
    """Every term of the loss and their weighted sum ('total').

    out: gear.render.RenderOutput (rgb [H, W, 3], alpha [H, W, 1], depth [H, W, 1]);
    rgb [H, W, 3] observation in [0, 1]; depth [H, W] or [H, W, 1] z-depth (0 = none);
    alpha [H, W] or [H, W, 1] observed foreground."""
    pred = out.rgb
    rgb = torch.as_tensor(rgb, device=pred.device, dtype=pred.dtype)
    a = _hw1(alpha, pred)
    d = _hw1(depth, pred)
    target = rgb * a  # over black, like the render with background None
    l1 = (pred - target).abs().mean()
    dssim = 1.0 - ssim(pred, target, settings.ssim_window)
    valid = (d > 0) & (out.alpha.detach() > settings.depth_min_alpha)
    if bool(valid.any()):
        ld = torch.log1p((out.depth - d).abs()[valid] / settings.depth_scale).mean()
    else:
        ld = pred.new_zeros(())
    la = (out.alpha - a).abs().mean()
    total = settings.w_l1 * l1 + settings.w_dssim * dssim + settings.w_depth * ld + settings.w_alpha * la
    return {"total": total, "l1": l1, "dssim": dssim, "depth": ld, "alpha": la}


def render_loss(out, rgb, depth, alpha, settings: LossSettings = LossSettings()) -> torch.Tensor:
    """Scalar render loss of one view (see module docstring and ``render_loss_terms``)."""
    return render_loss_terms(out, rgb, depth, alpha, settings)["total"]


def psnr(pred: torch.Tensor, target: torch.Tensor) -> float:
    """PSNR in dB of two images in [0, 1]."""
    mse = float(((pred - target) ** 2).mean())
    return float("inf") if mse <= 0 else -10.0 * float(torch.log10(torch.tensor(mse)))
