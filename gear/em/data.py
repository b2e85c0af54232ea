"""Per-view data the EM steps read every iteration, prepared once per resolution (cached)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from gear.em.regions import CompactRegions, compact_regions
from gear.io.types import Camera, Views


@dataclass(frozen=True)
class ViewSet:
    """One split of one state at one render resolution."""

    cameras: tuple[Camera, ...]
    """Cameras scaled to the render resolution."""
    rgb: torch.Tensor
    """[N, H, W, 3] float."""
    alpha: torch.Tensor
    """[N, H, W, 1] float foreground."""
    depth: torch.Tensor
    """[N, H, W, 1] float z-depth, 0 = none."""
    regions: tuple[CompactRegions, ...] = ()
    """Per view compact region maps (train split only; empty when unused)."""

    def __len__(self) -> int:
        return len(self.cameras)


def resize_views(rgb: np.ndarray, alpha: np.ndarray, depth: np.ndarray, factor: float):
    """Area-resample [N, H, W, 3] / [N, H, W] / [N, H, W] by ``factor``; depth is averaged over valid
    pixels only (0 stays 'no measurement')."""
    t_rgb = torch.from_numpy(np.ascontiguousarray(rgb)).float().permute(0, 3, 1, 2)
    t_a = torch.from_numpy(np.ascontiguousarray(alpha)).float()[:, None]
    t_d = torch.from_numpy(np.ascontiguousarray(depth)).float()[:, None]
    if abs(factor - 1.0) < 1e-9:
        return t_rgb.permute(0, 2, 3, 1), t_a.permute(0, 2, 3, 1), t_d.permute(0, 2, 3, 1)
    h, w = max(1, round(rgb.shape[1] * factor)), max(1, round(rgb.shape[2] * factor))
    area = dict(size=(h, w), mode="area")
    valid = (t_d > 0).float()
    d = F.interpolate(t_d * valid, **area) / F.interpolate(valid, **area).clamp_min(1e-6)
    v = F.interpolate(valid, **area)
    d = torch.where(v > 0.5, d, torch.zeros_like(d))
    return (F.interpolate(t_rgb, **area).permute(0, 2, 3, 1), F.interpolate(t_a, **area).permute(0, 2, 3, 1),
            d.permute(0, 2, 3, 1))


def make_viewset(views: Views, factor: float, region_maps: np.ndarray | None = None,
                 max_views: int = 0) -> ViewSet:
    """ViewSet of ``views`` at ``factor`` of their resolution; ``region_maps`` [N, H, W] (full res) are
    resampled by nearest neighbour. ``max_views`` > 0 keeps an evenly spaced subset."""
    idx = np.arange(len(views))
    if max_views and len(idx) > max_views:
        idx = np.linspace(0, len(idx) - 1, max_views).round().astype(int)
    rgb, a, d = resize_views(views.rgb[idx], views.alpha[idx], views.depth[idx], factor)
    cams = tuple(views.cameras[i].scaled(factor) for i in idx)
    regions: tuple[CompactRegions, ...] = ()
    if region_maps is not None:
        h, w = rgb.shape[1:3]
        ys = np.minimum(((np.arange(h) + 0.5) * region_maps.shape[1] / h).astype(int), region_maps.shape[1] - 1)
        xs = np.minimum(((np.arange(w) + 0.5) * region_maps.shape[2] / w).astype(int), region_maps.shape[2] - 1)
        regions = tuple(compact_regions(region_maps[i][ys][:, xs]) for i in idx)
    return ViewSet(cams, rgb, a, d, regions)
