"""Moving canonical surfels into the other state: soft (dual-quaternion blended, E-step) or hard
(argmax part, M-step), plus the renders and losses both steps share and the held-out loss that selects
among the iterates."""
from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from gear.em.data import ViewSet
from gear.em.dualquat import dq_blend, dq_normalize, dq_to_qt
from gear.recon.losses import LossSettings, render_loss
from gear.render import render
from gear.render.surfels import rigid_transform

SEED_LOSS = LossSettings(w_l1=0.8, w_dssim=0.2, w_depth=1.0, w_alpha=0.0, depth_scale=1.0, depth_min_alpha=0.5)
"""The seed's L_render exactly (no foreground term, unit depth scale), as the E- and M-steps use it."""


def blended_motion(weights: torch.Tensor, dqs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-surfel rotation [N, 4] and translation [N, 3] of the softmax-blended part motions:
    weights [N, K+1], dqs [K+1, 8]."""
    return dq_to_qt(dq_blend(weights, dqs))


def hard_motion(labels: torch.Tensor, dqs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-surfel rotation [N, 4] and translation [N, 3] of each surfel's own part: labels [N] long."""
    return dq_to_qt(dq_normalize(dqs)[labels])


def move(surfels, q: torch.Tensor, t: torch.Tensor):
    """Surfels moved by per-surfel rigid motions (q [N, 4], t [N, 3])."""
    return rigid_transform(surfels, q, t)


def render_view(surfels, vs: ViewSet, i: int, features: torch.Tensor | None = None):
    """Render view ``i`` of a ViewSet (features [N, C] composited like colour)."""
    return render(surfels, vs.cameras[i], features=features)


def view_loss(out, vs: ViewSet, i: int) -> torch.Tensor:
    """The seed's L_render (0.8·L1 + 0.2·D-SSIM + 1.0·depth log term, no alpha term) of one rendered
    view against view ``i`` of ``vs`` — the per-state fit's loss (gear.recon.losses) with the seed's weights."""
    return render_loss(out, vs.rgb[i], vs.depth[i], vs.alpha[i], SEED_LOSS)


def knn_loss(probs: torch.Tensor, neighbors: torch.Tensor) -> torch.Tensor:
    """L_KNN = 1/(N|N|) Σ_i Σ_j∈N(i) ||m_i - m_j||²: probs [N, K+1], neighbors [N, k] long."""
    diff = probs[:, None, :] - probs[neighbors]  # [N, k, K+1]
    return (diff * diff).sum(-1).mean()


def knn_indices(means: torch.Tensor, k: int) -> torch.Tensor:
    """[N, k] long indices of each point's k nearest other points (scipy KD-tree)."""
    pts = means.detach().cpu().double().numpy()
    _, idx = cKDTree(pts).query(pts, k=min(k + 1, len(pts)))
    return torch.from_numpy(idx[:, 1:]).long()


def heldout_loss(surfels, labels: torch.Tensor, dqs: torch.Tensor, test: tuple[ViewSet, ViewSet],
                 include_state0: bool) -> float:
    """Mean L_render over the held-out views (state 1 with hard motions; state 0 too when asked):
    labels [N] long, dqs [K+1, 8]."""
    with torch.no_grad():
        q, t = hard_motion(labels, dqs)
        moved = move(surfels, q, t)
        losses = [float(view_loss(render_view(moved, test[1], i), test[1], i)) for i in range(len(test[1]))]
        if include_state0:
            losses += [float(view_loss(render_view(surfels, test[0], i), test[0], i)) for i in range(len(test[0]))]
    return float(np.mean(losses)) if losses else float("nan")
