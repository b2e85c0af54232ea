"""Joint axes aligned with the static body's frame, kept only where the data agree (model selection).

Geometry alone leaves some motion directions weak: a flush drawer front slides freely in its own
plane, a round door turns freely about its own normal. ICP and the render loss let such directions
drift by tenths of a degree. Articulated furniture and appliances are built on the planes of their
body, so a hinge or a slide is nearly always parallel to a face normal or an edge of the static body.

Each estimated joint axis within ``axis_snap.angle_deg`` of such a direction is fitted again with the axis
fixed to it (revolute: angle and pivot free; prismatic: distance free), by the same trimmed
point-to-plane ICP against the other state's depth. The aligned joint replaces the free one only if
it fits that depth as well (RMS) and the held-out views as well (render loss). A joint that is really
oblique keeps its own axis. Every decision is recorded.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

from gear.em.icp import DepthCloud, correspondences, match_radius, matched_residuals
from gear.em.settings import EMSettings
from gear.maths import JointFit, joint_from_transform, perpendicular_basis

log = logging.getLogger(__name__)


TRIAD_TOL_DEG = 5.0
"""A plane normal within this angle of a frame axis votes for it (``orthogonal_triad``) and is not a frame
direction of its own (``static_frame``)."""


def static_frame(points: np.ndarray, spacing: float, normals: np.ndarray | None = None, max_planes: int = 8,
                 min_frac: float = 0.03, seed: int = 0) -> tuple[np.ndarray, list[dict]]:
    """Directions of the static body's frame from its observed points [N, 3] (normals [N, 3] optional).

    Planes are peeled off by RANSAC (inlier distance 2x the point ``spacing``), each with at least
    ``min_frac`` of the points, and their normals refitted by PCA of the inliers (of those whose own
    normal agrees within 20°: the strip of a perpendicular face along the plane's edge would tilt it).
    The frame is then fitted to all perpendicular faces at once (``orthogonal_triad``). Returns
    (directions [M, 3]: the triad's axes, the plane normals, then the edge directions (cross products)
    of nearly perpendicular pairs, without repeats and without those within ``TRIAD_TOL_DEG`` of a triad
    axis; plane records)."""
    import open3d as o3d  # slow: ~2 s import, only the plane RANSAC of the axis snap needs it

    if len(points) < 100:
        return np.zeros((0, 3)), []
    o3d.utility.random.seed(seed)
    rest = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))
    normals_in, keep = normals, np.arange(len(points))  # keep: input index of each point left in ``rest``
    plane_n, records = [], []
    for _ in range(max_planes):
        if len(rest.points) < min_frac * len(points):
            break
        _, inl = rest.segment_plane(2.0 * max(spacing, 1e-12), 3, 300)
        if len(inl) < min_frac * len(points):
            break
        P = np.asarray(rest.points)[inl]  # [n, 3]
        n = _plane_normal(P)
        if normals_in is not None:
            agree = np.abs(normals_in[keep[inl]] @ n) > np.cos(np.radians(20.0))
            if agree.sum() >= 10:
                n = _plane_normal(P[agree])
        plane_n.append(n)
        records.append({"normal": np.round(n, 6).tolist(), "points": len(inl)})
        rest = rest.select_by_index(inl, invert=True)
        keep = np.delete(keep, inl)
    triad = orthogonal_triad(np.array(plane_n).reshape(-1, 3), np.array([r["points"] for r in records], float))
    axes = [] if triad is None else list(triad)
    dirs = list(plane_n)
    for i in range(len(plane_n)):
        for j in range(i + 1, len(plane_n)):
            c = np.cross(plane_n[i], plane_n[j])
            if np.linalg.norm(c) > np.sin(np.radians(60.0)):
                dirs.append(c / np.linalg.norm(c))
    out: list[np.ndarray] = list(axes)
    for d in dirs:
        # a face (or edge) that voted for a triad axis is that axis: the triad is their joint fit, and a plane a
        # degree or two off it (a noisy or warped face) is no direction of its own to snap a joint to
        if any(abs(float(d @ e)) > np.cos(np.radians(TRIAD_TOL_DEG)) for e in axes):
            continue
        if all(abs(float(d @ e)) < np.cos(np.radians(0.5)) for e in out):  # drop repeats, keep the earlier
            out.append(d)
    return np.array(out).reshape(-1, 3), records


def _plane_normal(P: np.ndarray) -> np.ndarray:
    """Unit normal [3] of the least-squares plane through points P [n, 3]."""
    _, V = np.linalg.eigh(np.cov((P - P.mean(0)).T))
    return V[:, 0]


def orthogonal_triad(normals: np.ndarray, weights: np.ndarray, tol_deg: float = TRIAD_TOL_DEG) -> np.ndarray | None:
    """[3, 3] rows: the orthonormal frame that best fits plane normals [P, 3] (weights [P], e.g. inlier
    counts) when the body has at least two perpendicular planes (a box-like body), else None.

    Each normal within ``tol_deg`` of a frame axis votes for it; the frame is the weighted Kabsch fit of
    the votes (twice, re-assigning), so every face of the body sharpens every axis."""
    if len(normals) < 2:
        return None
    order = np.argsort(-weights)
    e1 = normals[order[0]]
    perp = [i for i in order[1:] if abs(float(normals[i] @ e1)) < np.sin(np.radians(tol_deg))]
    if not perp:
        return None
    e2 = normals[perp[0]] - (normals[perp[0]] @ e1) * e1
    e2 /= np.linalg.norm(e2)
    F = np.stack([e1, e2, np.cross(e1, e2)])  # [3, 3] rows = axes
    for _ in range(2):
        cos = normals @ F.T  # [P, 3]
        k = np.argmax(np.abs(cos), axis=1)
        ok = np.abs(cos[np.arange(len(k)), k]) > np.cos(np.radians(tol_deg))
        signed = normals * np.sign(cos[np.arange(len(k)), k])[:, None]
        # Kabsch: rotation R with R @ F[k] ~ signed normals, weighted
        H = ((F[k[ok]] * weights[ok, None]).T @ signed[ok])  # [3, 3]
        U, _, Vt = np.linalg.svd(H)
        R = Vt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))]) @ U.T
        F = F @ R.T
    return F


def nearest_direction(axis: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray | None, float]:
    """The frame direction closest to ``axis`` [3] (signed like it) and the angle between them (°)."""
    if len(dirs) == 0:
        return None, float("inf")
    cos = dirs @ axis
    k = int(np.argmax(np.abs(cos)))
    ang = float(np.degrees(np.arccos(np.clip(abs(cos[k]), -1.0, 1.0))))
    return dirs[k] * np.sign(cos[k]), ang


def on_axis(est: JointFit, d: np.ndarray, x: np.ndarray, basis: np.ndarray) -> JointFit:
    """The joint with axis ``d`` and parameters x: revolute (angle, pivot offsets along basis[0], basis[1]),
    prismatic (distance,)."""
    if est.type == "prismatic":
        return dataclasses.replace(est, axis=d, amount=float(x[0]))
    return dataclasses.replace(est, axis=d, amount=float(x[0]), origin=est.origin + x[1] * basis[0] + x[2] * basis[1])


def compare_fits(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T_free: np.ndarray, T_aligned: np.ndarray,
                 radius: float) -> dict:
    """Both motions of src [N, 3] against ``cloud``, on the same footing: the point-to-plane RMS over the
    points both put on observed surface (a motion that slides a part sideways can land more points on
    some surface, so inlier counts alone reward it), and that common share of the free fit's inliers."""
    res = [matched_residuals(src, src_n, cloud, T, radius) for T in (T_free, T_aligned)]  # [N] each
    masks = [np.isfinite(r) for r in res]
    both = masks[0] & masks[1]
    rms = [float(np.sqrt(np.mean(r[both] ** 2))) if both.any() else float("inf") for r in res]
    own = [float(np.sqrt(np.mean(r[m] ** 2))) if m.any() else float("inf") for r, m in zip(res, masks)]
    return {"inliers_free": float(masks[0].mean()), "inliers_aligned": float(masks[1].mean()),
            "rmse_free": own[0], "rmse_aligned": own[1],
            "common_share": float(both.sum()) / max(int(masks[0].sum()), 1),
            "rmse_common_free": rms[0], "rmse_common_aligned": rms[1]}


def fits_as_well(fit: dict, rmse_tol: float, min_common: float) -> bool:
    """The aligned motion fits as well as the free one: over the points both match (when they share
    enough), or outright (at least as many matches, RMS within the tolerance)."""
    same_points = (fit["common_share"] >= min_common
                   and fit["rmse_common_aligned"] <= fit["rmse_common_free"] * (1.0 + rmse_tol))
    dominates = (fit["inliers_aligned"] >= fit["inliers_free"]
                 and fit["rmse_aligned"] <= fit["rmse_free"] * (1.0 + rmse_tol))
    return same_points or dominates


def plane_rows(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, motion, x: np.ndarray, steps: np.ndarray,
               radius: float, keep: np.ndarray):
    """(Jacobian [M, P], residuals [M], Huber weights [M]) of the point-to-plane residuals of ``src`` [N, 3]
    (normals [N, 3], among ``keep`` [N]) moved by ``motion(x)`` [4, 4] onto ``cloud``: the Jacobian is
    numeric in the parameters ``x`` [P] with ``steps`` [P]. None under 6 pairs."""
    c = correspondences(src, src_n, cloud, motion(x), radius, 0.5, keep)
    if c is None:
        return None
    p, nq, r, w, ok = c
    J = np.empty((len(r), len(x)))
    for j in range(len(x)):
        xj = x.copy()
        xj[j] += steps[j]
        Tj = motion(xj)
        J[:, j] = ((src[ok] @ Tj[:3, :3].T + Tj[:3, 3] - p) * nq).sum(-1) / steps[j]
    return J, r, w


def gauss_newton_step(rows: list) -> np.ndarray:
    """The weighted Gauss-Newton step [P] of stacked ``plane_rows`` results (None entries skipped)."""
    J = np.concatenate([r[0] for r in rows])
    res = np.concatenate([r[1] for r in rows])
    w = np.concatenate([r[2] for r in rows])
    H = (J * w[:, None]).T @ J
    return -np.linalg.lstsq(H, (J * w[:, None]).T @ res, rcond=None)[0]


def fit_on_axis(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, est: JointFit, d: np.ndarray,
                scale: float, radii: tuple[float, ...], iters: int = 15) -> JointFit:
    """Gauss-Newton point-to-plane ICP of the joint's free parameters with its axis fixed to ``d`` [3].
    Radii are relative to ``scale`` (``gear.em.icp.match_radius``)."""
    d = d / np.linalg.norm(d)
    basis = np.stack(perpendicular_basis(d))  # [2, 3] perpendicular to the axis
    x = np.array([est.amount] if est.type == "prismatic" else [est.amount, 0.0, 0.0])
    steps = np.array([1e-6 * scale] if est.type == "prismatic" else [1e-6, 1e-6 * scale, 1e-6 * scale])

    def motion(xv):
        return on_axis(est, d, xv, basis).transform()

    for rad in radii:
        radius = match_radius(cloud, rad, scale)
        T = motion(x)
        keep = cloud.visible(src @ T[:3, :3].T + T[:3, 3], radius)
        for _ in range(iters):
            rows = plane_rows(src, src_n, cloud, motion, x, steps, radius, keep)
            if rows is None:
                break
            dx = gauss_newton_step([rows])
            x = x + dx
            if np.all(np.abs(dx) < 1e-9 * np.maximum(1.0, np.abs(x))):
                break
    return on_axis(est, d, x, basis)


def snap_joints(src: np.ndarray, src_n: np.ndarray, src_l: np.ndarray, transforms: np.ndarray, types: tuple,
                cloud: DepthCloud, scale: float, s: EMSettings, heldout,
                parts: frozenset[int] | None = None) -> tuple[np.ndarray, dict]:
    """Align each movable part's joint axis with the static frame where the data agree.

    src / src_n / src_l: the canonical state's depth points [N, 3], normals [N, 3] and part labels [N]
    (label 0 = static gives the frame); transforms [K+1, 4, 4] the chosen motions (canonical -> other);
    types the joint type per part; ``heldout`` maps [K+1, 4, 4] motions to the held-out render loss.
    ``s`` is the EMSettings (axis_snap, icp.radii, icp.iters, prismatic_threshold_deg); ``parts``: the movable
    parts to test (default all). Returns (transforms, record)."""
    dirs, planes = static_frame(src[src_l == 0], cloud.spacing, src_n[src_l == 0])
    rec: dict = {"frame_planes": planes, "frame_directions": len(dirs), "parts": []}
    out = np.array(transforms, dtype=np.float64)
    loss = heldout(out)
    rec["heldout_loss_before"] = loss
    radius = match_radius(cloud, min(s.icp.radii), scale)
    for k in range(1, len(out)):
        sel = src_l == k
        if types[k] is None or sel.sum() < 10 or (parts is not None and k not in parts):
            continue
        est = joint_from_transform(out[k], src[sel].mean(0), np.radians(s.prismatic_threshold_deg), types[k])
        d, ang = nearest_direction(est.axis, dirs)
        entry = {"part": k, "type": est.type, "angle_to_frame_deg": round(ang, 4), "accepted": False}
        rec["parts"].append(entry)
        if d is None or ang > s.axis_snap.angle_deg or ang < 1e-6:
            entry["reason"] = "no frame direction within the snap angle" if ang > 1e-6 else "already aligned"
            log.info("axis snap part %d (%s): %.3f° from the frame, kept (%s)", k, est.type, ang, entry["reason"])
            continue
        snapped = fit_on_axis(src[sel], src_n[sel], cloud, est, d, scale, s.icp.radii, s.icp.iters)
        T_snap = snapped.transform()
        fit = compare_fits(src[sel], src_n[sel], cloud, out[k], T_snap, radius)
        trial = out.copy()
        trial[k] = T_snap
        loss_snap = heldout(trial)
        entry.update({**fit, "heldout_free": loss, "heldout_aligned": loss_snap})
        ok = (fits_as_well(fit, s.axis_snap.rmse_tol, s.axis_snap.min_common)
              and loss_snap <= loss * (1.0 + s.axis_snap.loss_tol))
        if ok:
            out, loss = trial, loss_snap
            entry["accepted"] = True
        else:
            entry["reason"] = "the aligned joint fits the depth or the held-out views worse"
        log.info("axis snap part %d (%s): %.3f° from the frame, %s", k, est.type, ang,
                 "aligned" if ok else "kept: the aligned joint fits worse")
        log.debug("axis snap part %d: %s", k, entry)
    rec["heldout_loss_after"] = loss
    return out, rec
