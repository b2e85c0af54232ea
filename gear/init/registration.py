"""Rigid registration of a part's voxels onto the other state: exhaustive voxel-overlap search
(rotations from a candidate set × all translations by FFT cross-correlation), then ICP refinement.

Transforms are [4, 4] float64 mapping canonical-state points to the other state.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy import fft

from gear.init.voxels import VoxelGrid
from gear.maths import rotation_matrix

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Candidate:
    """One registration hypothesis."""

    T: np.ndarray
    """[4, 4] canonical -> other transform."""
    score: float
    """Voxel-overlap score it was found with (higher is better)."""


def unique_directions(dirs: list[np.ndarray], min_angle_deg: float) -> list[np.ndarray]:
    """Unit directions with near-duplicates (up to sign) removed, first occurrence kept."""
    out: list[np.ndarray] = []
    cos_min = np.cos(np.radians(min_angle_deg))
    for d in dirs:
        n = float(np.linalg.norm(d))
        if not np.isfinite(n) or n < 1e-9:
            continue
        d = np.asarray(d, dtype=np.float64) / n
        if all(abs(float(d @ e)) < cos_min for e in out):
            out.append(d)
    return out


def rotation_set(axes: list[np.ndarray], step_deg: float) -> list[np.ndarray]:
    """Identity plus rotations about each axis by every multiple of ``step_deg`` in (-180, 180]."""
    Rs = [np.eye(3)]
    n = int(round(360.0 / step_deg))
    for a in axes:
        for k in range(1, n):
            ang = np.radians(k * 360.0 / n)
            if ang > np.pi + 1e-9:
                ang -= 2 * np.pi
            Rs.append(rotation_matrix(a, ang))
    return Rs


def _peaks(corr: np.ndarray, num: int, min_sep: int) -> list[tuple[float, np.ndarray]]:
    """Top ``num`` local maxima of a (circular) correlation volume, ``min_sep`` voxels apart."""
    flat = corr.reshape(-1)
    order = np.argpartition(-flat, min(len(flat) - 1, num * 50))[: num * 50]
    order = order[np.argsort(-flat[order])]
    picked: list[tuple[float, np.ndarray]] = []
    shape = np.asarray(corr.shape)
    for i in order:
        idx = np.asarray(np.unravel_index(i, corr.shape))
        ok = True
        for _, j in picked:
            d = np.abs(idx - j)
            d = np.minimum(d, shape - d)
            if d.max() < min_sep:
                ok = False
                break
        if ok:
            picked.append((float(flat[i]), idx))
            if len(picked) >= num:
                break
    return picked


def fft_search(points: np.ndarray, weights: np.ndarray, grid: VoxelGrid, rotations: list[np.ndarray],
               peaks_per_rotation: int = 2, min_sep: int = 2) -> list[Candidate]:
    """Score every rotation in ``rotations`` × every voxel translation of ``points`` [N, 3] against
    ``weights`` [X, Y, Z] (score = Σ over points of the weight of the voxel it lands in).

    Returns the best translations per rotation as candidates, best first.
    """
    shape = np.asarray(grid.shape)
    half = shape // 2
    c = points.mean(0)
    F_w = fft.rfftn(weights.astype(np.float32))
    out: list[Candidate] = []
    for R in rotations:
        q = (points - c) @ R.T  # [N, 3] rotated about the centroid
        idx = np.floor(q / grid.size).astype(np.int64) + half
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        src = np.zeros(grid.shape, dtype=np.float32)
        idx = idx[ok]
        src[idx[:, 0], idx[:, 1], idx[:, 2]] = 1.0  # one vote per voxel: overlap counts voxels
        corr = fft.irfftn(np.conj(fft.rfftn(src)) * F_w, s=grid.shape)  # corr[τ] = Σ src(x) w(x+τ)
        for score, tau in _peaks(corr, peaks_per_rotation, min_sep):
            tau = np.where(tau > half, tau - shape, tau)  # circular shift -> signed
            # src voxel i holds q ≈ (i - half + 0.5) v; it lands on voxel i + τ whose centre is
            # origin + (i + τ + 0.5) v, so T(p) = R (p - c) + origin + (τ + half) v.
            t = grid.origin + (tau + half) * grid.size - R @ c
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, t
            out.append(Candidate(T=T, score=score))
    out.sort(key=lambda cnd: -cnd.score)
    return out


def transform_distance(Ta: np.ndarray, Tb: np.ndarray, points: np.ndarray) -> float:
    """Mean displacement between applying ``Ta`` and ``Tb`` to ``points`` [N, 3]."""
    pa = points @ Ta[:3, :3].T + Ta[:3, 3]
    pb = points @ Tb[:3, :3].T + Tb[:3, 3]
    return float(np.linalg.norm(pa - pb, axis=1).mean())


def distinct(cands: list[Candidate], points: np.ndarray, min_dist: float, num: int) -> list[Candidate]:
    """Greedy non-maximum suppression in transform space (``min_dist`` mean displacement on ``points``)."""
    out: list[Candidate] = []
    for cnd in cands:
        if all(transform_distance(cnd.T, o.T, points) >= min_dist for o in out):
            out.append(cnd)
            if len(out) >= num:
                break
    return out


def icp_refine(src: np.ndarray, target, T0: np.ndarray, max_dist: float, iterations: int = 20) -> np.ndarray:
    """Point-to-plane ICP (open3d) of ``src`` [N, 3] onto ``target`` (an open3d PointCloud with normals),
    starting at ``T0``; correspondences farther than ``max_dist`` are ignored (trimmed), so points the
    other state cannot see do not pull the fit. Returns the refined [4, 4]."""
    import open3d as o3d  # slow: 1-2 s import, only the ICP polish needs it

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(src, dtype=np.float64)))
    est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
    crit = o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=iterations)
    T = np.asarray(T0, dtype=np.float64)
    for scale in (2.0, 1.0):
        res = o3d.pipelines.registration.registration_icp(pc, target, max_dist * scale, T, est, crit)
        if len(res.correspondence_set) < 6:
            return T
        T = np.asarray(res.transformation)
    return T


def target_cloud(points: np.ndarray, normals: np.ndarray | None, radius: float):
    """open3d PointCloud of the other state, with normals (estimated within ``radius`` when not given)."""
    import open3d as o3d  # slow: 1-2 s import, only the ICP target needs it

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64)))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    else:
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    return pc


def translation_icp(pts: np.ndarray, query, target_pts: np.ndarray, target_nrm: np.ndarray | None,
                    t0: np.ndarray, max_dist: float, iterations: int = 15) -> np.ndarray:
    """Translation-only ICP (point-to-plane when target normals are given) of ``pts`` [N, 3] from
    ``t0`` [3]; ``query(y) -> (dist, index)`` finds target neighbours. Pairs beyond ``max_dist`` are
    ignored. Returns the refined [3] translation."""
    t = np.asarray(t0, dtype=np.float64).copy()
    for _ in range(iterations):
        y = pts + t
        d, j = query(y)
        ok = d < max_dist
        if ok.sum() < 6:
            break
        r = target_pts[j[ok]] - y[ok]  # [M, 3] residual vectors
        if target_nrm is not None:
            n = target_nrm[j[ok]]
            A = n.T @ n + 1e-6 * np.eye(3) * len(n)
            b = n.T @ np.sum(r * n, axis=1)
            dt = np.linalg.solve(A, b)
        else:
            dt = r.mean(0)
        t += dt
        if np.linalg.norm(dt) < 1e-3 * max_dist:
            break
    return t
