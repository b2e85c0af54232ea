"""Depth-based shortcuts for the M-step: the observed depth of a state as an oriented point cloud, and
a trimmed point-to-plane ICP (full rigid or translation-only) of a part's surfels against it.

All distances are given relative to the object's bounding diagonal by the caller (see ``icp_refine``'s
``scale``), never as absolute units. numpy / scipy only (depth edges: gear.em.regions).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from gear.em.regions import depth_edges


@dataclass(frozen=True)
class DepthCloud:
    """Fused back-projected depth of one state's train views."""

    points: np.ndarray
    """[M, 3] world points (voxel-averaged)."""
    normals: np.ndarray
    """[M, 3] unit normals facing the cameras that saw them."""
    tree: cKDTree
    """KD-tree over ``points``."""
    spacing: float = 0.0
    """Median distance between neighbouring points (the data's resolution, scene units)."""
    views: tuple | None = None
    """(w2c [V, 4, 4], K [V, 3, 3], depth [V, H, W]) of the views fused, for visibility tests."""

    def visible(self, points: np.ndarray, tol: float) -> np.ndarray:
        """[N] bool: the point lies on the observed surface (|z - D| < tol) in at least one view; a point
        hidden behind observed surfaces in every view can have no correspondence in this cloud."""
        if self.views is None:
            return np.ones(len(points), dtype=bool)
        w2c, K, depth = self.views
        out = np.zeros(len(points), dtype=bool)
        h, w = depth.shape[1:]
        for v in range(len(w2c)):
            pc = points @ w2c[v, :3, :3].T + w2c[v, :3, 3]
            z = pc[:, 2]
            zs = np.where(z > 1e-9, z, 1.0)
            u = np.floor(K[v, 0, 0] * pc[:, 0] / zs + K[v, 0, 2]).astype(np.int64)
            r = np.floor(K[v, 1, 1] * pc[:, 1] / zs + K[v, 1, 2]).astype(np.int64)
            ok = (z > 1e-9) & (u >= 0) & (u < w) & (r >= 0) & (r < h)
            d = np.zeros(len(points))
            d[ok] = depth[v, r[ok], u[ok]]
            out |= ok & (d > 0) & (np.abs(d - z) < tol)
        return out


def depth_normals(pts: np.ndarray, valid: np.ndarray, cam_center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normals of a back-projected depth map: pts [H, W, 3], valid [H, W] -> ([H, W, 3], valid [H, W]);
    central differences, only where all four neighbours are valid, oriented towards the camera."""
    n = np.zeros_like(pts)
    ok = np.zeros_like(valid)
    dx = pts[1:-1, 2:] - pts[1:-1, :-2]
    dy = pts[2:, 1:-1] - pts[:-2, 1:-1]
    c = np.cross(dx, dy)
    norm = np.linalg.norm(c, axis=-1, keepdims=True)
    inner = valid[1:-1, 1:-1] & valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    c = c / np.maximum(norm, 1e-12)
    flip = ((cam_center - pts[1:-1, 1:-1]) * c).sum(-1) < 0
    c[flip] *= -1
    n[1:-1, 1:-1] = c
    ok[1:-1, 1:-1] = inner & (norm[..., 0] > 0)
    return n, ok


def depth_cloud(cameras, depth: np.ndarray, alpha: np.ndarray, voxel: float, edge_rel_jump: float = 0.02) -> DepthCloud:
    """Oriented cloud of N depth maps [N, H, W] (with alpha [N, H, W]), voxel-averaged at ``voxel``.
    Pixels next to a relative depth jump > ``edge_rel_jump`` are dropped (mixed / silhouette depth)."""
    P, N = [], []
    for cam, d, a in zip(cameras, depth, alpha):
        valid = (d > 0) & (a > 0.5) & ~depth_edges(d, edge_rel_jump)
        pts = cam.backproject(d)
        nrm, ok = depth_normals(pts, valid, cam.center)
        P.append(pts[ok])
        N.append(nrm[ok])
    pts, nrm = np.concatenate(P), np.concatenate(N)
    key = np.floor(pts / voxel).astype(np.int64)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    ps = np.zeros((len(cnt), 3))
    ns = np.zeros((len(cnt), 3))
    np.add.at(ps, inv, pts)
    np.add.at(ns, inv, nrm)
    ps /= cnt[:, None]
    ns /= np.maximum(np.linalg.norm(ns, axis=1, keepdims=True), 1e-12)
    tree = cKDTree(ps)
    d, _ = tree.query(ps[:: max(1, len(ps) // 5000)], k=2)
    views = (np.stack([c.w2c for c in cameras]), np.stack([c.K for c in cameras]), np.asarray(depth))
    return DepthCloud(ps, ns, tree, float(np.median(d[:, 1])), views)


@dataclass(frozen=True)
class ICPResult:
    """Outcome of one ICP run."""

    transform: np.ndarray
    """[4, 4] refined motion."""
    rmse: float
    """Point-to-plane RMS residual of the final inliers (scene units)."""
    inlier_fraction: float
    """Share of source points with an accepted correspondence at the final radius."""


def correspondences(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, radius: float,
                    min_normal_dot: float, keep: np.ndarray):
    """Point-to-plane correspondences of src [N, 3] (normals [N, 3]) moved by T [4, 4]: nearest cloud
    point within ``radius`` with agreeing normals, among ``keep`` [N] bool. Returns (moved points [M, 3],
    target normals [M, 3], signed residuals [M], Huber weights [M], mask [N]) or None under 6 pairs."""
    p = src @ T[:3, :3].T + T[:3, 3]  # [N, 3]
    n_src = src_n @ T[:3, :3].T
    dist, idx = cloud.tree.query(p, distance_upper_bound=radius)
    ok = np.isfinite(dist) & keep
    idx_ok = np.where(ok, idx, 0)
    q, nq = cloud.points[idx_ok], cloud.normals[idx_ok]
    # source normals are oriented outwards (see ``orient_normals``): front never matches back
    ok &= (n_src * nq).sum(-1) > min_normal_dot
    if ok.sum() < 6:
        return None
    p, q, nq = p[ok], q[ok], nq[ok]
    r = ((p - q) * nq).sum(-1)  # [M]
    sigma = max(np.median(np.abs(r)) * 1.4826, 1e-9)
    w = 1.0 / np.maximum(1.0, np.abs(r) / (2.0 * sigma))  # Huber weights
    return p, nq, r, w, ok


def match_radius(cloud: DepthCloud, rel: float, scale: float) -> float:
    """A correspondence radius of ``rel`` x ``scale`` (the object's bounding diagonal), never below 3x the
    cloud's point spacing (the data's resolution)."""
    return max(rel * scale, 3.0 * cloud.spacing)


def matched_residuals(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, radius: float,
                      min_normal_dot: float = 0.5) -> np.ndarray:
    """[N] signed point-to-plane residual of each src point moved by T, NaN where it has no
    correspondence (not on a surface the cloud's cameras saw, nothing within ``radius``, normals disagree)."""
    keep = cloud.visible(src @ T[:3, :3].T + T[:3, 3], radius)
    c = correspondences(src, src_n, cloud, T, radius, min_normal_dot, keep)
    r = np.full(len(src), np.nan)
    if c is not None:
        r[c[4]] = c[2]
    return r


def _step(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, radius: float,
          translation_only: bool, min_normal_dot: float, keep: np.ndarray, degenerate: float = 0.0):
    """One Gauss-Newton point-to-plane update over source points ``keep`` [N] bool; returns
    (T_new, residuals, inlier count)."""
    c = correspondences(src, src_n, cloud, T, radius, min_normal_dot, keep)
    if c is None:
        return T, np.zeros(0), 0
    p, nq, r, w, ok = c
    J = nq if translation_only else np.concatenate([np.cross(p, nq), nq], axis=1)  # [M, 3|6]
    H = (J * w[:, None]).T @ J
    g = (J * w[:, None]).T @ r
    # degeneracy-aware update: directions the data barely constrains (eigenvalue below ``degenerate``
    # x the largest, e.g. sliding a flush drawer front in its own plane) keep their current value
    evals, evecs = np.linalg.eigh(H)
    strong = evals > degenerate * evals.max()
    x = -(evecs[:, strong] @ ((evecs[:, strong].T @ g) / evals[strong]))
    dT = np.eye(4)
    if translation_only:
        dT[:3, 3] = x
    else:
        dT[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
        dT[:3, 3] = x[3:]
    return dT @ T, r, int(ok.sum())


def icp_refine(src: np.ndarray, src_normals: np.ndarray, cloud: DepthCloud, T0: np.ndarray, scale: float,
               radii: tuple[float, ...] = (0.05, 0.02, 0.01, 0.005), iters_per_radius: int = 10,
               translation_only: bool = False, min_normal_dot: float = 0.5, degenerate: float = 0.0) -> ICPResult:
    """Trimmed point-to-plane ICP of points src [N, 3] (normals [N, 3]) onto ``cloud`` from T0 [4, 4].
    ``radii`` are correspondence radii relative to ``scale`` (the object's bounding diagonal), coarse to
    fine, never below 3x the cloud's point spacing (the data's resolution). With ``translation_only`` the
    rotation of T0 is kept (prismatic parts)."""
    T = np.asarray(T0, dtype=np.float64).copy()
    r, n_in = np.zeros(0), 0
    for rad in radii:
        radius = match_radius(cloud, rad, scale)
        # only points that the current motion puts on a surface the other state's cameras saw
        keep = cloud.visible(src @ T[:3, :3].T + T[:3, 3], radius)
        for _ in range(iters_per_radius):
            T_new, r, n_in = _step(src, src_normals, cloud, T, radius, translation_only, min_normal_dot, keep,
                                   degenerate)
            delta = np.abs(T_new - T).max()
            T = T_new
            if delta < 1e-9 * max(scale, 1e-9) + 1e-12:
                break
    rmse = float(np.sqrt(np.mean(r ** 2))) if len(r) else float("inf")
    return ICPResult(T, rmse, n_in / max(len(src), 1))


def orient_normals(points: np.ndarray, normals: np.ndarray, cloud: DepthCloud) -> np.ndarray:
    """Flip normals [N, 3] of points [N, 3] to agree with the nearest observed (camera-facing, hence
    outward) normal of the same state's depth cloud."""
    _, idx = cloud.tree.query(points)
    flip = (normals * cloud.normals[idx]).sum(-1) < 0
    out = normals.copy()
    out[flip] *= -1
    return out


def point_residuals(points: np.ndarray, transforms: np.ndarray, cloud: DepthCloud, radius: float,
                    normals: np.ndarray | None = None, min_normal_dot: float = 0.5,
                    point_to_point: bool = False) -> np.ndarray:
    """Point-to-plane distance of each point [N, 3] moved by each part's motion (transforms [K+1, 4, 4])
    to its nearest cloud point; ``radius`` where no cloud point lies within ``radius`` -> [N, K+1]
    (the geometric E-step evidence). With the points' outward ``normals`` [N, 3], a cloud point whose
    normal, after the motion, disagrees (dot <= ``min_normal_dot``) is no match either: a panel's hidden
    back face moved a little short of its true pose lands within reach of its own seen front, and without
    the normals that reads as support for the wrong motion. ``point_to_point``: the distance to the
    nearest cloud point itself, not to its tangent plane (a face across a hinge's axis, such as a door's
    top, stays in its plane under any turn about that axis, so only this tells the turns apart)."""
    out = np.empty((len(points), len(transforms)))
    for k, T in enumerate(transforms):
        p = points @ T[:3, :3].T + T[:3, 3]
        d, idx = cloud.tree.query(p, distance_upper_bound=radius)
        ok = np.isfinite(d)
        j = np.where(ok, idx, 0)
        if normals is not None:
            ok &= ((normals @ T[:3, :3].T) * cloud.normals[j]).sum(-1) > min_normal_dot
        dist = d if point_to_point else np.abs(((p - cloud.points[j]) * cloud.normals[j]).sum(-1))
        out[:, k] = np.where(ok, np.minimum(dist, radius), radius)
    return out
