"""Optimisable surfel parameters, their optimiser, and adaptive density control (split / prune).

Parameters (leaf tensors): means [N, 3], quats [N, 4], log_scales [N, 2], opacity logits [N],
colors [N, 3]. Densification follows 3DGS in spirit: surfels whose centre gradient, averaged over
the steps they were visible, is in the top ``split_frac`` are split into two smaller ones offset
along their tangent axes; low-opacity and oversized surfels are pruned.
"""
from __future__ import annotations

import numpy as np
import torch

from gear.recon.settings import DensifySettings, LearningRates
from gear.render import Surfels, quat_to_rotmat

_KEYS = ("means", "quats", "log_scales", "opacity_logit", "colors")


def to_params(s: Surfels) -> dict:
    """Surfels -> dict of leaf tensors requiring grad (plus gradient statistics)."""
    op = s.opacities.clamp(1e-4, 1 - 1e-4)
    p = {
        "means": s.means.detach().clone(),
        "quats": s.quats.detach().clone(),
        "log_scales": s.scales.detach().clamp_min(1e-12).log(),
        "opacity_logit": torch.log(op / (1 - op)).detach(),
        "colors": s.colors.detach().clone(),
    }
    for k in _KEYS:
        p[k].requires_grad_(True)
    n = len(s)
    p["grad_acc"] = torch.zeros(n, dtype=s.dtype, device=s.device)
    p["grad_cnt"] = torch.zeros(n, dtype=s.dtype, device=s.device)
    return p


def surfels(p: dict) -> Surfels:
    """Differentiable Surfels view of the parameters."""
    return Surfels(p["means"], p["quats"], p["log_scales"].exp(), torch.sigmoid(p["opacity_logit"]),
                   p["colors"].clamp(0.0, 1.0))


def make_optimizer(p: dict, lr: LearningRates, diag: float) -> torch.optim.Adam:
    """Adam over the parameter groups of ``p``; the centre rate is relative to the bounding diagonal."""
    groups = [{"params": [p["means"]], "name": "means", "lr": lr.means * diag},
              {"params": [p["quats"]], "name": "quats", "lr": lr.quats},
              {"params": [p["log_scales"]], "name": "log_scales", "lr": lr.scales},
              {"params": [p["opacity_logit"]], "name": "opacity_logit", "lr": lr.opacity},
              {"params": [p["colors"]], "name": "colors", "lr": lr.colors}]
    return torch.optim.Adam(groups, eps=1e-15, foreach=True)


def set_lr(opt: torch.optim.Adam, lr: LearningRates, diag: float, frac: float) -> None:
    """Exponential decay of the centre learning rate to 10% over the run (3DGS schedule shape)."""
    for g in opt.param_groups:
        if g["name"] == "means":
            g["lr"] = lr.means * diag * (0.1 ** frac)


@torch.no_grad()
def accumulate(p: dict, visible: torch.Tensor) -> None:
    """Add this step's centre-gradient norms of the visible surfels to the statistics."""
    g = p["means"].grad
    if g is None:
        return
    vis = visible.to(p["grad_acc"].device)
    p["grad_acc"][vis] += g[vis].norm(dim=-1)
    p["grad_cnt"][vis] += 1


def _select(p: dict, keep: torch.Tensor, extra: dict | None = None) -> dict:
    out = {}
    for k in _KEYS:
        t = p[k].detach()[keep]
        if extra is not None:
            t = torch.cat([t, extra[k]])
        out[k] = t.requires_grad_(True)
    n = len(out["means"])
    out["grad_acc"] = torch.zeros(n, dtype=out["means"].dtype, device=out["means"].device)
    out["grad_cnt"] = torch.zeros_like(out["grad_acc"])
    return out


@torch.no_grad()
def prune(p: dict, s: DensifySettings, diag: float) -> dict:
    """Drop transparent (opacity < prune_opacity) and oversized surfels."""
    op = torch.sigmoid(p["opacity_logit"])
    big = p["log_scales"].exp().max(dim=1).values > s.max_scale_frac * diag
    keep = (op >= s.prune_opacity) & ~big
    return p if bool(keep.all()) else _select(p, keep)


@torch.no_grad()
def densify_and_prune(p: dict, s: DensifySettings, max_surfels: int, diag: float, rng: np.random.Generator) -> dict:
    """Split the surfels with the largest mean centre gradient (within the budget: ``split_frac`` of them,
    never above ``max_surfels`` in all), then prune."""
    n = len(p["means"])
    avg = p["grad_acc"] / p["grad_cnt"].clamp_min(1)
    budget = max(0, min(int(s.split_frac * n), max_surfels - n))
    if budget > 0:
        idx = torch.topk(avg, budget).indices
        idx = idx[avg[idx] > 0]
    else:
        idx = torch.zeros(0, dtype=torch.long)
    if len(idx):
        R = quat_to_rotmat(p["quats"][idx])  # [M, 3, 3]
        sc = p["log_scales"][idx].exp()  # [M, 2]
        g = torch.Generator().manual_seed(int(rng.integers(2 ** 31)))
        u = torch.randn(len(idx), 2, generator=g, dtype=sc.dtype).to(sc.device) * sc  # sample on the disk
        off = R[:, :, 0] * u[:, :1] + R[:, :, 1] * u[:, 1:]
        new = {
            "means": p["means"][idx] + off,
            "quats": p["quats"][idx].clone(),
            "log_scales": (sc / 1.6).log(),
            "opacity_logit": p["opacity_logit"][idx].clone(),
            "colors": p["colors"][idx].clone(),
        }
        p["means"].data[idx] -= off  # the parent moves the other way, and shrinks too
        p["log_scales"].data[idx] = (sc / 1.6).log()
        p = _select(p, torch.ones(n, dtype=torch.bool, device=p["means"].device), new)
    return prune(p, s, diag)
