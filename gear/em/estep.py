"""E-step (geometry modeling): motions fixed, optimize per-surfel part-mask logits.

Loss (the seed): L_render(0) + L_render(1) + λ_SAM·CE(M, F) + λ_KNN·L_KNN, where state 1 is rendered
from the canonical surfels moved by the softmax-blended dual quaternion of the part motions, M are the
rendered soft part masks and F the region-aggregation targets (gear.em.regions). With frozen surfels
L_render(0) does not depend on the masks and only its CE term is kept (an exact shortcut).

A geometric warm start (``geometric_relabel``) may first move hard labels to the part whose motion
brings a surfel onto the other state's observed depth; the render-loss iterations follow it.
"""
from __future__ import annotations

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from gear.em.blend import blended_motion, knn_loss, move, render_view, view_loss
from gear.em.data import ViewSet
from gear.em.icp import DepthCloud, match_radius, point_residuals
from gear.em.regions import aggregate_regions, mask_cross_entropy
from gear.em.settings import EMSettings


def estep_loss(surfels, logits: torch.Tensor, dqs: torch.Tensor, train: tuple[ViewSet, ViewSet],
               views: tuple[int, int], boost: torch.Tensor, neighbors: torch.Tensor, s: EMSettings,
               render_state0: bool = True, detach_motion: bool = True) -> tuple[torch.Tensor, dict]:
    """Loss of one E-step iteration on view ``views[0]`` of state 0 and ``views[1]`` of state 1
    (``detach_motion=False``: the motions get gradients too, the 'joint' ablation)."""
    probs = torch.softmax(logits, dim=-1)  # [N, K+1]
    q, t = blended_motion(probs, dqs.detach() if detach_motion else dqs)
    moved = move(surfels, q, t)
    total = probs.new_zeros(())
    info = {}
    for st, (g, vs, i) in enumerate(((surfels, train[0], views[0]), (moved, train[1], views[1]))):
        if st == 0 and not render_state0:
            continue
        out = render_view(g, vs, i, features=probs)
        masks = out.features.permute(2, 0, 1)  # [K+1, H, W]
        ce = masks.new_zeros(())
        if vs.regions and s.regions.weight > 0:
            target = aggregate_regions(vs.regions[i], masks, boost)
            ce = mask_cross_entropy(masks, target)
        lr = view_loss(out, vs, i)
        if st == 0 and not surfels.colors.requires_grad:
            lr = lr.detach()  # constant w.r.t. the masks
        total = total + lr + s.regions.weight * ce
        info[f"render{st}"], info[f"ce{st}"] = float(lr.detach()), float(ce.detach())  # records, not gradients
    kl = knn_loss(probs, neighbors)
    info["knn"] = float(kl.detach())
    return total + s.knn.weight * kl, info


def run_estep(surfels_fn, logits: torch.Tensor, dqs: torch.Tensor, train: tuple[ViewSet, ViewSet], iters: int,
              boost: torch.Tensor, neighbors: torch.Tensor, s: EMSettings, gen: torch.Generator,
              extra_params: list | None = None, on_iter=None) -> list[dict]:
    """Optimize ``logits`` in place for ``iters`` iterations (Adam); ``surfels_fn()`` builds the current
    canonical surfels (so appearance parameters in ``extra_params`` may train too). Returns per-iteration
    loss records."""
    logits.requires_grad_(True)
    groups = [{"params": [logits], "lr": s.lr.mask}] + (extra_params or [])
    opt = torch.optim.Adam(groups)
    hist = []
    for it in range(iters):
        i0 = int(torch.randint(len(train[0]), (1,), generator=gen))
        i1 = int(torch.randint(len(train[1]), (1,), generator=gen))
        opt.zero_grad(set_to_none=True)
        loss, info = estep_loss(surfels_fn(), logits, dqs, train, (i0, i1), boost, neighbors, s)
        loss.backward()
        opt.step()
        hist.append({"loss": float(loss.detach()), **info})
        if on_iter is not None:
            on_iter(it)
    logits.requires_grad_(False)
    return hist


def geometric_relabel(means: np.ndarray, labels: np.ndarray, transforms: np.ndarray, cloud: DepthCloud,
                      scale: float, s: EMSettings, normals: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Hard labels [N] moved to the part whose motion (transforms [K+1, 4, 4]) brings a surfel (means
    [N, 3], outward ``normals`` [N, 3] when known) closest to the other state's depth, facing the same
    way, when that part is within ``geometric.radius`` and beats the current part by
    ``geometric.margin`` (both relative to ``scale``). Returns (labels, changed)."""
    radius = match_radius(cloud, s.geometric.radius, scale)  # never below the data's resolution
    margin = max(s.geometric.margin * scale, 0.5 * cloud.spacing)
    res = point_residuals(means, transforms, cloud, radius, normals)  # [N, K+1]
    best = res.argmin(axis=1)
    cur = res[np.arange(len(labels)), labels]
    ok = (res.min(1) < 0.5 * radius) & (cur - res.min(1) > margin)
    out = np.where(ok, best, labels)
    return out, int((out != labels).sum())


def connected_cleanup(means: np.ndarray, labels: np.ndarray, radius: float) -> tuple[np.ndarray, int]:
    """A rigid part is one connected body: for every movable part keep the largest connected piece of its
    surfels (neighbours within ``radius``); every other piece goes to the part most of its neighbours
    belong to (static when none). Returns (labels, changed)."""
    out = labels.copy()
    tree = cKDTree(means)
    for k in range(1, int(labels.max()) + 1):
        idx = np.nonzero(out == k)[0]
        if len(idx) < 2:
            continue
        pairs = cKDTree(means[idx]).query_pairs(radius, output_type="ndarray")
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(idx), len(idx)))
        n, comp = connected_components(g, directed=False)
        if n < 2:
            continue
        keep = np.bincount(comp).argmax()
        for c in range(n):
            if c == keep:
                continue
            piece = idx[comp == c]
            nb = tree.query_ball_point(means[piece], radius * 2)
            votes = np.concatenate([out[np.asarray(j, dtype=np.int64)] for j in nb])
            votes = votes[votes != k]
            out[piece] = np.bincount(votes).argmax() if len(votes) else 0
    return out, int((out != labels).sum())

