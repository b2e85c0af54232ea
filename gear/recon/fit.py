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

import cv2
import numpy as np
import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gear.recon import densify
from gear.recon.init_from_depth import surfels_from_depth
from gear.recon.losses import psnr, render_loss_terms
from gear.recon.settings import ReconSettings
from gear.render import Surfels, render

log = logging.getLogger(__name__)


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


def _progress(enabled: bool, total: int) -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                    TextColumn("loss {task.fields[loss]:.4f}"), TextColumn("n {task.fields[n]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), disable=not enabled, transient=False)


def fit_state_report(scene, state: int, settings: ReconSettings = ReconSettings()):
    """Fit surfels to state ``state`` (0 or 1) of ``scene`` (gear.io.Scene). Returns (Surfels, FitReport)."""
    s = settings
    t0 = time.perf_counter()
    torch.manual_seed(s.seed)
    rng = np.random.default_rng(s.seed)
    st = scene.state(state)
    surf, info = surfels_from_depth(st.train, s.init.voxel_frac, s.max_surfels, s.init.scale_mult,
                                    s.init.opacity, s.seed, s.max_views)
    diag = info["diagonal"]
    cams, rgb, alpha, depth = _views_at(st.train, s.resolution_scale, s.max_views)
    lset = s.loss.loss_settings(diag)
    params = densify.to_params(surf.to(s.device))
    opt = densify.make_optimizer(params, s.lr, diag)
    losses: list[float] = []
    until = int(s.densify.until_frac * s.iterations)
    order = np.concatenate([rng.permutation(len(cams)) for _ in range(s.iterations // max(len(cams), 1) + 1)])
    with _progress(s.progress, s.iterations) as bar:
        task = bar.add_task(f"surfels {st.name}", total=s.iterations, loss=float("nan"), n=len(surf))
        for it in range(s.iterations):
            i = int(order[it])
            densify.set_lr(opt, s.lr, diag, it / max(s.iterations - 1, 1))
            out = render(densify.surfels(params), cams[i], backend=s.backend)
            terms = render_loss_terms(out, rgb[i].to(s.device), depth[i].to(s.device), alpha[i].to(s.device), lset)
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            densify.accumulate(params, out.visible)
            opt.step()
            if it % 10 == 0:
                losses.append(float(terms["total"].detach()))
            if s.densify.start <= it < until and (it + 1) % s.densify.every == 0:
                params = densify.densify_and_prune(params, s.densify, s.max_surfels, diag, rng)
                opt = densify.make_optimizer(params, s.lr, diag)
            bar.update(task, advance=1, loss=float(terms["total"].detach()), n=len(params["means"]))
    params = densify.prune(params, s.densify, diag)
    final = densify.surfels(params).detach()
    report = _evaluate(final, st, s, diag, info, losses, t0)
    log.info("state %s: %d surfels, test PSNR %s dB, depth MAE %s (%.2f%% of diagonal), %.1f s", st.name,
             len(final), report.test_psnr, report.test_depth_mae, 100 * (report.test_depth_rel or 0), report.seconds)
    return final, report


def fit_state(scene, state: int, settings: ReconSettings = ReconSettings()):
    """Surfels of state ``state`` of ``scene`` (see ``fit_state_report`` for the report)."""
    return fit_state_report(scene, state, settings)[0]


@torch.no_grad()
def _evaluate(surf: Surfels, st, s: ReconSettings, diag: float, info: dict, losses: list, t0: float) -> FitReport:
    """The report of the fitted surfels ``surf``: held-out PSNR (whole image, foreground) and depth error of
    state ``st`` (gear.io.StateData) at the fit resolution."""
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
