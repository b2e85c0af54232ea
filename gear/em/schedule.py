"""The EM loop: E/M alternation (or the seed's 'joint' / 'staged' ablations), joint classification at
``classify_at``, coarse-to-fine resolution, opacity maintenance, and model selection by held-out
render loss (never ground truth)."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import torch

from gear.em.blend import hard_motion, knn_indices, move, render_view, view_loss
from gear.em.data import ViewSet
from gear.em.dualquat import dq_from_matrix, dq_to_matrix
from gear.em.estep import connected_cleanup, estep_loss, geometric_relabel, logits_from_labels, run_estep
from gear.em.icp import DepthCloud, orient_normals
from gear.em.merge import merge_duplicates
from gear.em.mstep import classify_parts, icp_warm_start, project_motions, run_mstep, surfel_normals
from gear.em.settings import EMSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EMInputs:
    """Everything the loop reads; ``train_at(factor)`` returns the (state 0, state 1) train ViewSets at a
    resolution factor (cached by the caller)."""

    surfels: object
    """Canonical surfels G0 (gear.render.Surfels, detached)."""
    labels: torch.Tensor
    """[N] long initial part labels (0 = static)."""
    transforms: np.ndarray
    """[K+1, 4, 4] initial part motions canonical -> other state (part 0 = identity)."""
    train_at: Callable[[float], tuple[ViewSet, ViewSet]]
    """Resolution factor -> (canonical, other) train views."""
    test: tuple[ViewSet, ViewSet]
    """Held-out views (canonical, other) for model selection."""
    cloud_other: DepthCloud | None
    """The other state's fused depth (ICP warm start, geometric E-step); None disables both."""
    scale: float
    """Object size (bounding diagonal) in scene units."""
    cloud_canonical: DepthCloud | None = None
    """The canonical state's fused depth: orients surfel normals outwards for ICP."""
    init_types: tuple | None = None
    """Coarse init's guessed type per part (index 0 None): the ICP mode before classification."""


@dataclass
class EMOutput:
    """Result of the loop (the selected iterate)."""

    logits: torch.Tensor
    """[N, K+1] mask logits."""
    dqs: torch.Tensor
    """[K+1, 8] part motions."""
    joint_types: tuple
    """Per part: None (static / unclassified) or 'revolute' / 'prismatic'."""
    rotation_deg: list
    """Rotation angle per part at classification."""
    selection: dict = field(default_factory=dict)
    """Held-out losses per checkpoint and the chosen one."""
    history: list = field(default_factory=list)
    """Per-phase summaries."""
    notes: list = field(default_factory=list)
    """Degradations."""

    @property
    def labels(self) -> torch.Tensor:
        return self.logits.argmax(dim=1)


def _factor_at(it: int, s: EMSettings) -> float:
    stages = tuple(s.coarse_to_fine) + (s.resolution_scale,)
    share = max(1, s.iterations // len(stages))
    return stages[min(it // share, len(stages) - 1)]


def heldout_loss(surfels, labels: torch.Tensor, dqs: torch.Tensor, test: tuple[ViewSet, ViewSet],
                 include_state0: bool) -> float:
    """Mean L_render over the held-out views (state 1 with hard motions; state 0 too when asked)."""
    with torch.no_grad():
        q, t = hard_motion(labels, dqs)
        moved = move(surfels, q, t)
        losses = [float(view_loss(render_view(moved, test[1], i), test[1], i)) for i in range(len(test[1]))]
        if include_state0:
            losses += [float(view_loss(render_view(surfels, test[0], i), test[0], i)) for i in range(len(test[0]))]
    return float(np.mean(losses)) if losses else float("nan")


class _Appearance:
    """Optional trainable colours / opacities of the canonical surfels, with the seed's opacity reset
    that skips parts with fewer than ``opacity_reset_min_surfels`` surfels."""

    def __init__(self, surfels, s: EMSettings):
        self.base, self.s = surfels, s
        self.on = s.train_surfels
        self.colors = surfels.colors.detach().clone().requires_grad_(self.on)
        o = surfels.opacities.detach().clamp(1e-4, 1 - 1e-4)
        self.opacity_logit = torch.log(o / (1 - o)).requires_grad_(self.on)

    def surfels(self):
        if not self.on:
            return self.base
        return replace(self.base, colors=self.colors, opacities=torch.sigmoid(self.opacity_logit))

    def params(self) -> list:
        return [{"params": [self.colors, self.opacity_logit], "lr": 2.5e-3}] if self.on else []

    def maybe_reset(self, it: int, labels: torch.Tensor) -> list[int]:
        """Reset opacities at the interval; returns the parts that were skipped as too small."""
        every = self.s.opacity_reset_every
        if not self.on or every <= 0 or it == 0 or it % every:
            return []
        counts = torch.bincount(labels, minlength=int(labels.max()) + 1)
        small = [k for k in range(len(counts)) if counts[k] < self.s.opacity_reset_min_surfels]
        reset = ~torch.isin(labels, torch.tensor(small, dtype=torch.long))
        with torch.no_grad():
            self.opacity_logit[reset] = torch.minimum(self.opacity_logit[reset], torch.tensor(-4.595))  # 0.01
        return small


def _phases(s: EMSettings) -> list[tuple[str, int, int]]:
    """(kind, start, length) of each phase: 'E', 'M' or 'J' (joint)."""
    out, it, n = [], 0, max(1, s.alternate_every)
    if s.schedule == "staged":
        half = s.iterations // 2
        return [("E", 0, half)] + [("M", half + i, min(n, s.iterations - half - i)) for i in range(0, s.iterations - half, n)]
    kinds = ("J",) if s.schedule == "joint" else (("M", "E") if s.first_step == "M" else ("E", "M"))
    while it < s.iterations:
        for kind in kinds:
            if it >= s.iterations:
                break
            out.append((kind, it, min(n, s.iterations - it)))
            it += n
    return out


def run_em(inp: EMInputs, s: EMSettings, progress: Callable[[str], None] | None = None) -> EMOutput:
    """Run the configured schedule and return the iterate with the lowest held-out render loss."""
    gen = torch.Generator().manual_seed(s.seed)
    k1 = inp.transforms.shape[0]
    app = _Appearance(inp.surfels, s)
    logits = logits_from_labels(inp.labels, k1, s.logit_init)
    dqs = dq_from_matrix(torch.from_numpy(np.asarray(inp.transforms, dtype=np.float64))).float()
    neighbors = knn_indices(inp.surfels.means, s.knn_neighbors)
    spacing = float(np.median((inp.surfels.means - inp.surfels.means[neighbors[:, 0]]).norm(dim=1)))
    means = inp.surfels.means.detach().double().numpy()
    normals = surfel_normals(inp.surfels.quats.detach().double()).numpy()
    if inp.cloud_canonical is not None:
        normals = orient_normals(means, normals, inp.cloud_canonical)
    types: tuple = (None,) * k1
    init_types = inp.init_types
    src = _icp_source(inp, means, normals, s)  # the ICP / depth-test points, fixed for the whole run
    angles: list = []
    best = (float("inf"), None)
    checkpoints, history = [], []
    for kind, start, length in _phases(s):
        if not angles and start >= s.classify_at:
            types, angles = classify_parts(dqs, s.prismatic_threshold_deg)
            dqs = project_motions(dqs, types)
            history.append({"classified_at": start, "types": list(types), "rotation_deg": angles})
        train = inp.train_at(_factor_at(start, s))
        boost = torch.tensor([s.prismatic_vote_boost if t == "prismatic" else 1.0 for t in types])
        labels = logits.argmax(1)
        rec: dict = {"phase": kind, "start": start, "iters": length, "factor": train[0].rgb.shape[1]}
        if kind == "E":
            if s.geometric_estep and inp.cloud_other is not None:
                T = dq_to_matrix(dqs.double()).numpy()
                new, changed = geometric_relabel(means, labels.numpy(), T, inp.cloud_other, inp.scale, s)
                rec["geometric_relabelled"] = changed
                if changed:
                    logits = logits_from_labels(torch.from_numpy(new).long(), k1, s.logit_init)
            hist = run_estep(app.surfels, logits, dqs, train, length, boost, neighbors, s, gen, app.params())
            if s.connected_parts:
                new, changed = connected_cleanup(means, logits.argmax(1).numpy(), spacing * s.connect_radius)
                rec["connectivity_relabelled"] = changed
                if changed:
                    logits = logits_from_labels(torch.from_numpy(new).long(), k1, s.logit_init)
        elif kind == "M":
            if s.icp_warm_start and inp.cloud_other is not None:
                icp_types = types if angles or init_types is None else init_types
                dqs, icp_info = icp_warm_start(src[0], src[1], labels.numpy()[src[2]], dqs.double(), icp_types,
                                               inp.cloud_other, inp.scale, s)
                dqs = dqs.float()
                rec["icp"] = icp_info
                best = _checkpoint(app, logits, dqs, types, inp, s, checkpoints, best, start, "icp")
            dqs, hist = run_mstep(app.surfels, labels, dqs, types, train, length, inp.scale, s, gen, app.params())
            if s.merge_tol > 0 and dqs.shape[0] > 2:
                logits, dqs, types, angles, merges = merge_duplicates(
                    means, logits, dqs, types, angles, inp.scale, s.merge_tol, spacing * s.connect_radius,
                    _depth_explains(inp, src, s))
                if merges:
                    k1 = dqs.shape[0]
                    rec["merged"] = merges
                    init_types, best = _after_merge(merges, init_types, checkpoints)
        else:
            dqs, hist = _run_joint(app, logits, dqs, types, train, length, boost, neighbors, inp.scale, s, gen)
        for it in range(start, start + length):
            skipped = app.maybe_reset(it, logits.argmax(1))
            if skipped:
                rec.setdefault("opacity_reset_skipped_parts", skipped)
        rec["loss_first"], rec["loss_last"] = (hist[0]["loss"], hist[-1]["loss"]) if hist else (None, None)
        history.append(rec)
        if progress:
            progress(f"{kind}-step {start}+{length}: loss {rec['loss_last']}")
        if kind in ("M", "J") or s.select_after_estep:
            best = _checkpoint(app, logits, dqs, types, inp, s, checkpoints, best, start + length, kind)
    if best[1] is None:  # no M-step ran (e.g. zero iterations): the initial iterate
        best = _checkpoint(app, logits, dqs, types, inp, s, checkpoints, best, s.iterations, "final")
    chosen = best[1]
    if not angles or any(t is None for t in chosen["types"][1:]):
        # the chosen iterate precedes the classification (or none ran): classify its own motions
        types, chosen_angles = classify_parts(chosen["dqs"], s.prismatic_threshold_deg)
        chosen["types"] = types
        angles = angles or chosen_angles
    sel = {"criterion": "held-out render loss (test views)", "checkpoints": checkpoints, "chosen": chosen["index"]}
    logits, dqs, types, angles = _select_parts(app, chosen, angles, inp, src, means, spacing, s, sel)
    return EMOutput(logits, dqs, types, angles, sel, history)


def _after_merge(merges: list, init_types, checkpoints: list):
    """Bookkeeping after parts were merged during the EM: the coarse init's types follow the kept parts,
    and earlier iterates (with the duplicates) leave the selection (Occam: fewer parts explain the views
    as well). Returns (init_types, reset best)."""
    for m in merges if init_types is not None else ():
        init_types = tuple(t for k, t in enumerate(init_types) if k != m["removed"])
    for c in checkpoints:
        c["superseded_by_merge"] = True
    log.info("EM merged parts that move alike: %s", merges)
    return init_types, (float("inf"), None)


def _select_parts(app, chosen: dict, angles: list, inp: EMInputs, src: tuple, means, spacing: float,
                  s: EMSettings, sel: dict):
    """Model selection on the chosen iterate, recorded in ``sel``: drop parts the depth does not support,
    align axes with the static frame where the data agree, merge parts that then share a joint.
    Returns (logits, dqs, types, angles)."""
    dqs, logits, types = project_motions(chosen["dqs"], chosen["types"]), chosen["logits"], chosen["types"]
    if inp.cloud_other is None:
        return logits, dqs, types, angles
    if s.min_part_support > 0:
        logits, dqs, types, angles, sel["pruned"] = _prune_unsupported(logits, dqs, types, angles, inp, src, s)
    if s.axis_snap_deg > 0 and inp.cloud_canonical is not None:
        dqs, sel["axis_snap"] = _snap_axes(app, logits, dqs, types, inp, src, s)
        if s.merge_tol > 0 and dqs.shape[0] > 2:  # parts aligned onto the same joint are one part
            logits, dqs, types, angles, sel["merged_after_snap"] = merge_duplicates(
                means, logits, dqs, types, angles, inp.scale, s.merge_tol, spacing * s.connect_radius,
                _depth_explains(inp, src, s))
    return logits, dqs, types, angles


def _snap_axes(app, logits, dqs, types, inp: EMInputs, src: tuple, s: EMSettings):
    """gear.em.snap on the selected iterate: axes aligned with the static frame where the data agree."""
    from gear.em.snap import snap_joints

    labels = logits.argmax(1)

    def heldout(T: np.ndarray) -> float:
        q = dq_from_matrix(torch.from_numpy(T)).to(dqs.dtype)
        return heldout_loss(app.surfels(), labels, q, inp.test, include_state0=s.train_surfels)

    T, rec = snap_joints(src[0], src[1], labels.numpy()[src[2]], dq_to_matrix(dqs.double()).numpy(), types,
                         inp.cloud_other, inp.scale, s, heldout)
    return project_motions(dq_from_matrix(torch.from_numpy(T)).to(dqs.dtype), types), rec


def _prune_unsupported(logits, dqs, types, angles, inp: EMInputs, src: tuple, s: EMSettings):
    """Drop every movable part whose own motion puts under ``min_part_support`` of the canonical depth
    points on the other state's observed surface: nothing shows that it moved (its surfels become static).
    Returns (logits, dqs, types, angles, records)."""
    from gear.em.icp import match_radius, matched_residuals
    from gear.em.merge import drop_part

    src_p, src_n, surf = src
    cloud = inp.cloud_other
    radius = match_radius(cloud, min(s.icp_radii), inp.scale)
    T = dq_to_matrix(dqs.double()).numpy()
    labels = logits.argmax(1).numpy()[surf]
    records = []
    for k in range(T.shape[0] - 1, 0, -1):  # from the last, so earlier indices stay valid
        sel = labels == k
        matched = np.isfinite(matched_residuals(src_p[sel], src_n[sel], cloud, T[k], radius))
        share = int(matched.sum()) / max(len(src_p), 1)
        # the last movable part stays: the coarse init saw motion, and no part at all is no answer
        rec = {"part": k, "matched_share": round(share, 6), "dropped": share < s.min_part_support and dqs.shape[0] > 2}
        records.append(rec)
        if rec["dropped"]:
            log.warning("EM: movable part %d dropped: its motion matches %.4f%% of the depth points", k, 100 * share)
            logits, dqs, types, angles = drop_part(logits, dqs, types, angles, k, 0)
    return logits, dqs, types, angles, records[::-1]


def _depth_explains(inp: EMInputs, src: tuple, s: EMSettings):
    """callable(big, small, transforms [K+1, 4, 4], surfel labels [N]) -> bool: the bigger part's motion
    puts the smaller part's observed depth on the other state's depth as well as its own motion does
    (``gear.em.snap.compare_fits`` within ``merge_rmse_tol`` / ``merge_min_common``); None without depth."""
    if inp.cloud_other is None:
        return None
    from gear.em.icp import match_radius
    from gear.em.snap import compare_fits, fits_as_well

    src_p, src_n, surf = src
    radius = match_radius(inp.cloud_other, min(s.icp_radii), inp.scale)

    def explains(big, small, T, labels) -> bool:
        sel = labels[surf] == small
        if sel.sum() < 10:
            return False
        fit = compare_fits(src_p[sel], src_n[sel], inp.cloud_other, T[small], T[big], radius)
        return fits_as_well(fit, s.merge_rmse_tol, s.merge_min_common)

    return explains


def _icp_source(inp: EMInputs, means, normals, s: EMSettings):
    """ICP source (points [M, 3], normals [M, 3], index of the nearest surfel [M]): the canonical state's
    observed depth (the measurement, not the fitted surfels), or the surfels themselves. A point's part
    is its surfel's: ``labels[index]``."""
    c = inp.cloud_canonical
    if not s.icp_from_depth or c is None:
        return means, normals, np.arange(len(means))
    from scipy.spatial import cKDTree

    d, idx = cKDTree(means).query(c.points)
    near = np.nonzero(d < 3.0 * max(c.spacing, 1e-12) + float(np.median(d)))[0]
    if len(near) > s.icp_max_points:  # evenly strided subset, deterministic
        near = near[np.linspace(0, len(near) - 1, s.icp_max_points).astype(np.int64)]
    return c.points[near], c.normals[near], idx[near]


def _checkpoint(app, logits, dqs, types, inp: EMInputs, s: EMSettings, checkpoints: list, best, it: int, tag: str):
    """Evaluate the held-out loss of the current iterate, record it, keep the best."""
    labels = logits.argmax(1)
    loss = heldout_loss(app.surfels(), labels, project_motions(dqs, types), inp.test, include_state0=s.train_surfels)
    entry = {"index": len(checkpoints), "iteration": it, "after": tag, "heldout_loss": loss}
    checkpoints.append(entry)
    if loss < best[0] or best[1] is None:
        return loss, {"index": entry["index"], "logits": logits.detach().clone(), "dqs": dqs.detach().clone(),
                      "types": types}
    return best


def _run_joint(app, logits, dqs, types, train, iters, boost, neighbors, scale, s: EMSettings, gen):
    """The 'joint' ablation: masks and motions optimized together through the soft blend."""
    logits.requires_grad_(True)
    start = project_motions(dqs, types)
    p_r = start[:, :4].clone().requires_grad_(True)  # [K+1, 4]
    p_d = start[:, 4:].clone().requires_grad_(True)  # [K+1, 4]
    opt = torch.optim.Adam([{"params": [logits], "lr": s.lr_mask}, {"params": [p_r], "lr": s.lr_rotation},
                            {"params": [p_d], "lr": s.lr_translation * scale}] + app.params())
    hist = []
    for _ in range(iters):
        i0 = int(torch.randint(len(train[0]), (1,), generator=gen))
        i1 = int(torch.randint(len(train[1]), (1,), generator=gen))
        opt.zero_grad(set_to_none=True)
        p = torch.cat([p_r, p_d], dim=1)
        loss, info = estep_loss(app.surfels(), logits, p, train, (i0, i1), boost, neighbors, s, detach_motion=False)
        loss.backward()
        p_r.grad[0] = 0.0
        p_d.grad[0] = 0.0
        opt.step()
        with torch.no_grad():
            proj = project_motions(torch.cat([p_r, p_d], dim=1), types)
            p_r.copy_(proj[:, :4])
            p_d.copy_(proj[:, 4:])
        hist.append({"loss": float(loss.detach()), **info})
    logits.requires_grad_(False)
    return torch.cat([p_r, p_d], dim=1).detach(), hist
