"""Per-state 2D Gaussian surfel reconstruction: depth-initialised surfels refined by the render loss
(gear.recon.losses) with densification and pruning.

``fit_state(scene, state, settings) -> Surfels`` (what the pipeline uses) and
``fit_state_report(scene, state, settings) -> (Surfels, FitReport)`` (losses, held-out PSNR and depth
error, time). Deterministic for a seed on CPU.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from gear.recon import densify
from gear.recon.init_from_depth import surfels_from_depth
from gear.recon.losses import LossSettings, psnr, render_loss_terms

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReconSettings:
    """Per-state fit settings (preset table ``[recon]``)."""

    iterations: int = 300
    """Optimisation steps (one train view each). Defaults = the fast preset; paper preset: 30000."""
    resolution_scale: float = 0.5
    """Images and cameras are resized by this factor for fitting (1.0 = full resolution)."""
    init_voxel_frac: float = 0.006
    """Depth fusion voxel as a fraction of the bounding diagonal (grown to respect max_surfels)."""
    max_surfels: int = 20000
    """Upper bound on the surfel count (initial fusion and densification)."""
    init_scale_mult: float = 0.7
    """Initial tangent std = this × max(fusion voxel, pixel footprint)."""
    init_opacity: float = 0.9
    """Initial opacity."""
    max_views: int | None = None
    """Use at most this many train views (evenly spread); None = all."""
    lr_means: float = 2e-4
    """Adam learning rate of centres, × bounding diagonal (decays ×0.1 over the run)."""
    lr_quats: float = 2e-3
    """Adam learning rate of rotations."""
    lr_scales: float = 1e-2
    """Adam learning rate of log tangent scales."""
    lr_opacity: float = 5e-2
    """Adam learning rate of opacity logits."""
    lr_colors: float = 1e-2
    """Adam learning rate of colours."""
    w_l1: float = 0.8
    """Colour L1 weight (seed 0.8)."""
    w_dssim: float = 0.2
    """D-SSIM weight (seed 0.2)."""
    w_depth: float = 1.0
    """Depth log-L1 weight (seed 1.0); depth errors are relative to the bounding diagonal."""
    w_alpha: float = 0.1
    """Foreground L1 weight."""
    densify_every: int = 100
    """Densify / prune every this many steps ..."""
    densify_from: int = 100
    """... starting at this step ..."""
    densify_until_frac: float = 0.6
    """... until this fraction of the run."""
    densify_frac: float = 0.05
    """Fraction of surfels (largest accumulated gradient) split per densification."""
    prune_opacity: float = 0.05
    """Surfels below this opacity are pruned."""
    max_scale_frac: float = 0.05
    """Surfels with a tangent std above this fraction of the diagonal are pruned."""
    eval_views: int | None = None
    """Held-out views evaluated in the report (None = all test views)."""
    backend: str = "auto"
    """Render backend ('auto', 'torch', 'cpp', 'gsplat')."""
    device: str = "cpu"
    """Torch device."""
    seed: int = 0
    """Seed for view order and densification."""
    progress: bool = True
    """Show a rich progress bar with the loss."""

    def loss_settings(self, diagonal: float) -> LossSettings:
        return LossSettings(self.w_l1, self.w_dssim, self.w_depth, self.w_alpha, depth_scale=float(diagonal))


@dataclass(frozen=True)
class FitReport:
    """What one per-state fit did and how well it fits."""

    state: str
    """State name ('start' / 'end')."""
    num_surfels: int
    """Final surfel count."""
    init: dict
    """Initialisation info (fusion voxel, diagonal, counts)."""
    losses: list = field(repr=False)
    """Total train loss every 10 steps."""
    test_psnr: float | None
    """Mean held-out PSNR (dB, whole image over black) at the fit resolution; None without test views."""
    test_psnr_fg: float | None
    """Mean held-out PSNR over the observed foreground only."""
    test_depth_mae: float | None
    """Mean |D̂ − D| over pixels with observed depth and rendered opacity > 0.5 (scene units)."""
    test_depth_rel: float | None
    """``test_depth_mae`` / bounding diagonal."""
    seconds: float
    """Wall time of the fit (including evaluation)."""
    resolution: tuple
    """(width, height) of the fitted images."""


def _views_at(views, scale: float, max_views: int | None = None):
    """(cameras, rgb [N,H,W,3], alpha [N,H,W], depth [N,H,W]) resized by ``scale`` (area for colour and
    alpha; depth by nearest of valid pixels)."""
    import cv2

    idx = np.arange(len(views))
    if max_views and len(idx) > max_views:
        idx = np.linspace(0, len(idx) - 1, max_views).round().astype(int)
    cams, rgbs, alphas, depths = [], [], [], []
    for i in idx:
        cam = views.cameras[i].scaled(scale) if scale != 1.0 else views.cameras[i]
        size = (cam.width, cam.height)
        if scale != 1.0:
            rgb = cv2.resize(views.rgb[i] * views.alpha[i][..., None], size, interpolation=cv2.INTER_AREA)
            a = cv2.resize(views.alpha[i], size, interpolation=cv2.INTER_AREA)
            rgb = np.where(a[..., None] > 1e-6, rgb / np.maximum(a[..., None], 1e-6), 0.0)
            d = cv2.resize(views.depth[i], size, interpolation=cv2.INTER_NEAREST)
            d = np.where(a > 0.5, d, 0.0)
        else:
            rgb, a, d = views.rgb[i], views.alpha[i], views.depth[i]
        cams.append(cam)
        rgbs.append(rgb)
        alphas.append(a)
        depths.append(d)
    to = lambda x: torch.as_tensor(np.stack(x).astype(np.float32))  # noqa: E731
    return cams, to(rgbs), to(alphas), to(depths)


def _progress(enabled: bool, total: int):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                    TextColumn("loss {task.fields[loss]:.4f}"), TextColumn("n {task.fields[n]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), disable=not enabled, transient=False)


def fit_state_report(scene, state: int, settings: ReconSettings = ReconSettings()):
    """Fit surfels to state ``state`` (0 or 1) of ``scene`` (gear.io.Scene). Returns (Surfels, FitReport)."""
    from gear.render import render

    s = settings
    t0 = time.perf_counter()
    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    st = scene.state(state)
    surf, info = surfels_from_depth(st.train, s.init_voxel_frac, s.max_surfels, s.init_scale_mult,
                                    s.init_opacity, s.seed, s.max_views)
    diag = info["diagonal"]
    cams, rgb, alpha, depth = _views_at(st.train, s.resolution_scale, s.max_views)
    lset = s.loss_settings(diag)
    params = densify.to_params(surf.to(s.device))
    opt = densify.make_optimizer(params, s, diag)
    losses: list[float] = []
    until = int(s.densify_until_frac * s.iterations)
    order = np.concatenate([rng.permutation(len(cams)) for _ in range(s.iterations // max(len(cams), 1) + 1)])
    with _progress(s.progress, s.iterations) as bar:
        task = bar.add_task(f"surfels {st.name}", total=s.iterations, loss=float("nan"), n=len(surf))
        for it in range(s.iterations):
            i = int(order[it])
            densify.set_lr(opt, s, diag, it / max(s.iterations - 1, 1))
            out = render(densify.surfels(params), cams[i], backend=s.backend)
            terms = render_loss_terms(out, rgb[i].to(s.device), depth[i].to(s.device), alpha[i].to(s.device), lset)
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            densify.accumulate(params, out.visible)
            opt.step()
            if it % 10 == 0:
                losses.append(float(terms["total"].detach()))
            if s.densify_from <= it < until and (it + 1) % s.densify_every == 0:
                params = densify.densify_and_prune(params, s, diag, rng)
                opt = densify.make_optimizer(params, s, diag)
            bar.update(task, advance=1, loss=float(terms["total"].detach()), n=len(params["means"]))
    params = densify.prune(params, s, diag)
    final = densify.surfels(params).detach()
    report = _evaluate(final, st, s, diag, info, losses, t0)
    log.info("state %s: %d surfels, test PSNR %s dB, depth MAE %s (%.2f%% of diagonal), %.1f s", st.name,
             len(final), report.test_psnr, report.test_depth_mae, 100 * (report.test_depth_rel or 0), report.seconds)
    return final, report


def fit_state(scene, state: int, settings: ReconSettings = ReconSettings()):
    """Surfels of state ``state`` of ``scene`` (see ``fit_state_report`` for the report)."""
    return fit_state_report(scene, state, settings)[0]


@torch.no_grad()
def _evaluate(surf, st, s: ReconSettings, diag: float, info: dict, losses: list, t0: float) -> FitReport:
    from gear.render import render

    res = (st.train.cameras[0].scaled(s.resolution_scale).width, st.train.cameras[0].scaled(s.resolution_scale).height)
    if len(st.test) == 0:
        return FitReport(st.name, len(surf), info, losses, None, None, None, None, time.perf_counter() - t0, res)
    cams, rgb, alpha, depth = _views_at(st.test, s.resolution_scale, s.eval_views)
    ps, pf, err, cnt = [], [], 0.0, 0
    for i, cam in enumerate(cams):
        out = render(surf, cam, backend=s.backend)
        target = rgb[i] * alpha[i][..., None]
        ps.append(psnr(out.rgb.clamp(0, 1), target))
        fg = alpha[i] > 0.5
        if fg.any():
            pf.append(psnr(out.rgb.clamp(0, 1)[fg], target[fg]))
        ok = (depth[i] > 0) & (out.alpha[..., 0] > 0.5)
        err += float((out.depth[..., 0] - depth[i]).abs()[ok].sum())
        cnt += int(ok.sum())
    mae = err / cnt if cnt else None
    return FitReport(st.name, len(surf), info, losses, float(np.mean(ps)), float(np.mean(pf)) if pf else None, mae,
                     None if mae is None else mae / diag, time.perf_counter() - t0, res)
