"""M-step (motion modeling): masks fixed (hard argmax), optimize one dual quaternion per part.

Loss (the seed): L_render(0) + L_render(1), state 1 rendered from the canonical surfels each moved by
its own part's rigid motion. With frozen surfels L_render(0) does not depend on the motions and is
skipped (an exact shortcut). Part 0 stays the identity; a part classified prismatic keeps the identity
rotation and only its translation is optimized.

CPU shortcut (``icp_warm_start``): before the render-loss iterations, each part's motion is refined by
point-to-plane ICP of its surfels against the other state's back-projected depth. ICP sees only matched
points: a surface the other state hides (a drawer's inside, seen pulled out, hidden closed) is free to
land on any observed surface, e.g. a top drawer's bottom lifted onto the carcass top. Such a motion puts
the part's seen surface into space the other state's cameras see through, which the start did not: the
refinement is then refused (``icp.free_space_guard``).
"""
from __future__ import annotations

import numpy as np
import torch

from gear.em.blend import hard_motion, move, render_view, view_loss
from gear.em.data import ViewSet
from gear.em.dualquat import dq_from_matrix, dq_identity, dq_normalize, dq_to_matrix, quat_angle, quat_to_matrix
from gear.em.icp import DepthCloud, icp_refine
from gear.em.settings import EMSettings
from gear.freespace import DepthViews, seen_through


def surfel_normals(quats: torch.Tensor) -> torch.Tensor:
    """[N, 4] surfel rotations -> [N, 3] normals (third column of the rotation)."""
    return quat_to_matrix(quats)[..., :, 2]


def project_motions(dqs: torch.Tensor, joint_types: tuple) -> torch.Tensor:
    """Unit dual quaternions with part 0 = identity and prismatic parts' rotation = identity."""
    out = dq_normalize(dqs.detach()).clone()
    out[0] = dq_identity(dtype=out.dtype)
    for k, jt in enumerate(joint_types):
        if k > 0 and jt == "prismatic":
            T = dq_to_matrix(out[k])
            T[:3, :3] = torch.eye(3, dtype=T.dtype)
            out[k] = dq_from_matrix(T)
    return out


def _seen_through_count(points: np.ndarray, T: np.ndarray, views: DepthViews, margin: float, min_views: int) -> int:
    """How many points [P, 3], moved by T [4, 4], lie where at least ``min_views`` views see through."""
    return int((seen_through(points @ T[:3, :3].T + T[:3, 3], views, margin) >= min_views).sum())


def icp_warm_start(means: np.ndarray, normals: np.ndarray, labels: np.ndarray, dqs: torch.Tensor,
                   joint_types: tuple, cloud: DepthCloud, scale: float, s: EMSettings,
                   free_space: DepthViews | None = None) -> tuple[torch.Tensor, list]:
    """Refine every movable part's motion by trimmed point-to-plane ICP; returns (dqs, per-part info).

    With ``free_space`` (the other state's train depth) and ``icp.free_space_guard`` > 0, a part keeps its
    start motion when the refined one puts more than that share of its points [``means`` of the part]
    into space seen through by ``free_space.views`` views (margin ``free_space.margin`` x ``scale``) than
    the start motion does; the info row says so (``refused``)."""
    out = dqs.detach().clone()
    info = []
    guard = s.icp.free_space_guard if free_space is not None else 0.0
    margin, min_views = s.free_space.margin * scale, s.free_space.views
    for k in range(1, dqs.shape[0]):
        sel = labels == k
        if sel.sum() < 10:
            info.append({"part": k, "skipped": "fewer than 10 surfels"})
            continue
        T0 = dq_to_matrix(out[k].double()).numpy()
        prismatic = joint_types[k] == "prismatic"
        r = icp_refine(means[sel], normals[sel], cloud, T0, scale, radii=s.icp.radii, iters_per_radius=s.icp.iters,
                       translation_only=prismatic,
                       degenerate=s.icp.degenerate_prismatic if prismatic else s.icp.degenerate)
        row = {"part": k, "rmse_rel": r.rmse / scale, "inliers": r.inlier_fraction}
        if guard > 0:
            before = _seen_through_count(means[sel], T0, free_space, margin, min_views)
            after = _seen_through_count(means[sel], r.transform, free_space, margin, min_views)
            row.update(seen_through_start=before, seen_through_icp=after, points=int(sel.sum()))
            if after - before > guard * sel.sum():
                row["refused"] = "free space"
                info.append(row)
                continue
        out[k] = dq_from_matrix(torch.from_numpy(r.transform)).to(out.dtype)
        info.append(row)
    return out, info


def mstep_loss(surfels, labels: torch.Tensor, dqs: torch.Tensor, train1: ViewSet, i1: int) -> torch.Tensor:
    """L_render(1) of view ``i1`` with every surfel moved by its part's motion."""
    q, t = hard_motion(labels, dqs)
    return view_loss(render_view(move(surfels, q, t), train1, i1), train1, i1)


def run_mstep(surfels_fn, labels: torch.Tensor, dqs: torch.Tensor, joint_types: tuple, train: tuple[ViewSet, ViewSet],
              iters: int, scale: float, s: EMSettings, gen: torch.Generator, extra_params: list | None = None,
              on_iter=None) -> tuple[torch.Tensor, list[dict]]:
    """Adam on the part dual quaternions for ``iters`` iterations; returns (dqs, loss records).
    The translation (dual) part's learning rate is relative to ``scale``."""
    start = project_motions(dqs, joint_types)
    p_r = start[:, :4].clone().requires_grad_(True)  # [K+1, 4] real (rotation) parts
    p_d = start[:, 4:].clone().requires_grad_(True)  # [K+1, 4] dual (translation) parts
    opt = torch.optim.Adam([{"params": [p_r], "lr": s.lr.rotation},
                            {"params": [p_d], "lr": s.lr.translation * scale}] + (extra_params or []))
    frozen_r = torch.zeros_like(p_r, dtype=torch.bool)
    frozen_r[0] = True
    for k, jt in enumerate(joint_types):
        if k > 0 and jt == "prismatic":
            frozen_r[k] = True
    hist = []
    for it in range(iters):
        i1 = int(torch.randint(len(train[1]), (1,), generator=gen))
        opt.zero_grad(set_to_none=True)
        loss = mstep_loss(surfels_fn(), labels, torch.cat([p_r, p_d], dim=1), train[1], i1)
        if extra_params:  # appearance trains too: the canonical state's own render loss counts then
            i0 = int(torch.randint(len(train[0]), (1,), generator=gen))
            loss = loss + view_loss(render_view(surfels_fn(), train[0], i0), train[0], i0)
        loss.backward()
        with torch.no_grad():
            p_r.grad.masked_fill_(frozen_r, 0.0)  # static part / prismatic rotations stay fixed
            p_d.grad[0] = 0.0
        opt.step()
        with torch.no_grad():
            proj = project_motions(torch.cat([p_r, p_d], dim=1), joint_types)
            p_r.copy_(proj[:, :4])
            p_d.copy_(proj[:, 4:])
        hist.append({"loss": float(loss.detach())})
        if on_iter is not None:
            on_iter(it)
    return torch.cat([p_r, p_d], dim=1).detach(), hist


def classify_parts(dqs: torch.Tensor, threshold_deg: float) -> tuple[tuple, list[float]]:
    """Joint type per part (None for part 0) from each motion's rotation angle; returns (types, angles°)."""
    angles = [float(torch.rad2deg(quat_angle(dqs[k, :4]))) for k in range(dqs.shape[0])]
    types = (None,) + tuple("prismatic" if a < threshold_deg else "revolute" for a in angles[1:])
    return types, angles
