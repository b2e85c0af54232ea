"""Revolute pivots fitted again against both states' depth, on the final parts (model selection).

The forward fits (gear.em.icp in the M-step, gear.em.snap after it) move the canonical points onto the other
state's depth. Along a door's own plane that leaves the pivot weakly held: only the door's outline, its
thickness faces and its handle speak, a few percent of its points, and which of those points are the door's
is itself decided from the motion. A pivot a centimetre off along that line fits a shut door's front, and the
motion the EM stops at depends on where it started.

The other state's points where the part lands, carried back by the inverse motion onto the canonical depth,
are a second view of the same outline and handle, seen from the other pose. Points that another part's motion
(or the static body) puts nearer are not the part's own and are left out. Each revolute joint's angle and
pivot, its axis fixed, are fitted on both residual sets together. This runs last, once the relabel passes have
settled which points are the door's: on the labels before them the same fit helps less.

The new joint is kept only when the held-out render loss is no worse than ``PivotSettings.loss_tol``. Every
decision is recorded.
"""
from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud, match_radius
from gear.em.settings import EMSettings
from gear.em.snap import gauss_newton_step, on_axis, plane_rows
from gear.maths import JointFit, joint_from_transform, perpendicular_basis

log = logging.getLogger(__name__)


def own_landing(cloud: DepthCloud, landed: np.ndarray, others: cKDTree | None, radius: float) -> np.ndarray:
    """[M] bool over ``cloud``'s points: within ``radius`` of the part's landed points ``landed`` [N, 3] and
    nearer to them than to any point in ``others`` (the other parts and the static body, each moved by its
    own motion)."""
    d_own, _ = cKDTree(landed).query(cloud.points, distance_upper_bound=radius)
    mine = np.isfinite(d_own)
    if others is not None and mine.any():
        d_other, _ = others.query(cloud.points[mine], distance_upper_bound=radius)
        idx = np.flatnonzero(mine)
        mine[idx[np.isfinite(d_other) & (d_other < d_own[mine])]] = False
    return mine


def fit_both_ways(src: np.ndarray, src_n: np.ndarray, cloud_other: DepthCloud, cloud_canonical: DepthCloud,
                  est: JointFit, others: cKDTree | None, scale: float, radii: tuple[float, ...],
                  iters: int = 15) -> JointFit:
    """Gauss-Newton fit of revolute ``est``'s angle and pivot (axis fixed) on two residual sets: the part's
    canonical points ``src`` [N, 3] (normals [N, 3]) moved onto ``cloud_other``, and the other state's
    points where the part lands (``own_landing``, chosen again at each radius) moved back by the inverse
    motion onto ``cloud_canonical``. Radii are relative to ``scale`` (gear.em.icp.match_radius)."""
    d = est.axis / np.linalg.norm(est.axis)
    basis = np.stack(perpendicular_basis(d))  # [2, 3] perpendicular to the axis
    x = np.array([est.amount, 0.0, 0.0])  # angle, pivot offsets along basis
    steps = np.array([1e-6, 1e-6 * scale, 1e-6 * scale])

    def fwd(xv):
        return on_axis(est, d, xv, basis).transform()

    def back(xv):
        return np.linalg.inv(fwd(xv))

    for rad in radii:
        radius = match_radius(cloud_other, rad, scale)
        T = fwd(x)
        landed = src @ T[:3, :3].T + T[:3, 3]
        keep = cloud_other.visible(landed, radius)
        mine = own_landing(cloud_other, landed, others, radius)
        Q, Qn = cloud_other.points[mine], cloud_other.normals[mine]  # [M, 3] the part in the other state
        for _ in range(iters):
            rows = [plane_rows(src, src_n, cloud_other, fwd, x, steps, radius, keep)]
            if len(Q) >= 6:
                rows.append(plane_rows(Q, Qn, cloud_canonical, back, x, steps, radius, np.ones(len(Q), dtype=bool)))
            rows = [r for r in rows if r is not None]
            if not rows:
                break
            dx = gauss_newton_step(rows)
            x = x + dx
            if np.all(np.abs(dx) < 1e-9 * np.maximum(1.0, np.abs(x))):
                break
    return on_axis(est, d, x, basis)


def refit_pivots(src: np.ndarray, src_n: np.ndarray, src_l: np.ndarray, transforms: np.ndarray, types: tuple,
                 cloud_other: DepthCloud, cloud_canonical: DepthCloud, scale: float, s: EMSettings,
                 heldout) -> tuple[np.ndarray, dict]:
    """Each revolute part's pivot and angle fitted both ways (``fit_both_ways``), kept when the held-out
    render loss (``heldout`` maps [K+1, 4, 4] motions to it) is within ``s.pivot.loss_tol`` of before.

    src / src_n / src_l: the canonical state's depth points [N, 3], normals [N, 3] and part labels [N];
    transforms [K+1, 4, 4] the motions (canonical -> other); types the joint type per part. Returns
    (transforms, record)."""
    out = np.array(transforms, dtype=np.float64)
    loss = heldout(out)
    rec: dict = {"heldout_loss_before": loss, "parts": []}
    moved = [src[src_l == m] @ out[m][:3, :3].T + out[m][:3, 3] for m in range(len(out))]  # each part landed
    for k in range(1, len(out)):
        sel = src_l == k
        if types[k] != "revolute" or sel.sum() < 10:
            continue
        est = joint_from_transform(out[k], src[sel].mean(0), np.radians(s.prismatic_threshold_deg), "revolute")
        rest = [moved[m] for m in range(len(out)) if m != k and len(moved[m])]
        others = cKDTree(np.concatenate(rest)) if rest else None
        fit = fit_both_ways(src[sel], src_n[sel], cloud_other, cloud_canonical, est, others, scale,
                            s.icp.radii, s.icp.iters)
        trial = out.copy()
        trial[k] = fit.transform()
        loss_new = heldout(trial)
        shift = float(np.linalg.norm(np.cross(fit.origin - est.origin, est.axis)))
        ok = loss_new <= loss * (1.0 + s.pivot.loss_tol)
        rec["parts"].append({"part": k, "pivot_shift": round(shift, 6),
                             "angle_change_deg": round(float(np.degrees(fit.amount - est.amount)), 4),
                             "heldout_before": loss, "heldout_after": loss_new, "accepted": bool(ok)})
        log.info("pivot refit part %d: pivot moved %.4g, angle %+.3f°, held-out %.6g -> %.6g: %s", k, shift,
                 np.degrees(fit.amount - est.amount), loss, loss_new, "kept" if ok else "rejected")
        if ok:
            out, loss = trial, loss_new
            moved[k] = src[sel] @ out[k][:3, :3].T + out[k][:3, 3]
    rec["heldout_loss_after"] = loss
    return out, rec
