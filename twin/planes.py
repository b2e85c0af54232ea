"""Planar patches of a part mesh in the part's own frame: the frame from its dominant plane normals,
refined by the positions of its largest planes (``dominant_frame``, ``refine_frame``), and the faces that
follow each frame axis grouped into planes and in-plane connected pieces (``plane_patches``) with the
rectangle each covers. ``twin.slabs`` pairs them into panels. Lengths are in the mesh's units.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

AXES = ((1, 2), (0, 2), (0, 1))
"""The in-plane axes of a plane normal to axis k."""


RECT_FILL = 0.8
"""A connected patch filling less of its rectangle than this is split into rectangles (an L, a frame)."""


@dataclass(frozen=True)
class Patch:
    """Faces of a part lying on one plane of its frame."""

    axis: int
    """Frame axis the plane is normal to."""
    sign: int
    """+1: the faces' outward normals point along +axis; -1: along -axis."""
    offset: float
    """Plane position along the axis (frame coordinates)."""
    faces: np.ndarray
    """[P] indices of the faces on it."""
    lo: np.ndarray
    """[2] in-plane lower corner (the two other axes in increasing order), stray border faces trimmed."""
    hi: np.ndarray
    """[2] in-plane upper corner."""
    area: float
    """Summed face area."""
    fill: float
    """Share of the rectangle [lo, hi] the faces cover (raster cells of 2 tol)."""


def dominant_frame(normals: np.ndarray, areas: np.ndarray, cone_deg: float = 10.0, candidates: int = 500) -> np.ndarray:
    """[3, 3] rotation whose columns are the part's dominant plane normals: the first the direction (up
    to sign) carrying most face area within ``cone_deg``, the second the same among directions
    perpendicular to it, the third their cross product. normals [F, 3] unit, areas [F]."""
    cos = np.cos(np.radians(cone_deg))
    n1 = _dominant(normals, areas, cos, candidates)
    perp = normals - np.outer(normals @ n1, n1)  # [F, 3]
    ok = np.linalg.norm(perp, axis=1) > np.sin(np.radians(90.0 - cone_deg))
    if ok.sum() < 3:
        e = np.eye(3)[int(np.argmin(np.abs(n1)))]
        n2 = e - (e @ n1) * n1
    else:
        n2 = _dominant(perp[ok] / np.linalg.norm(perp[ok], axis=1, keepdims=True), areas[ok], cos, candidates)
        n2 = n2 - (n2 @ n1) * n1
    n2 /= np.linalg.norm(n2)
    R = np.stack([n1, n2, np.cross(n1, n2)], axis=1)
    # order the columns like the world axes they are nearest to, so frames of similar parts agree
    nearest = [int(np.argmax(np.abs(R[:, k]))) for k in range(3)]  # the world axis each column follows
    if sorted(nearest) == [0, 1, 2]:
        R = R[:, np.argsort(nearest)]
    R = R * np.where(np.diag(R) < 0, -1.0, 1.0)  # each axis along the positive world axis it follows
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1.0
    return R


def _dominant(normals: np.ndarray, areas: np.ndarray, cos: float, candidates: int) -> np.ndarray:
    """Unit direction (sign-free) with the most area of ``normals`` within the cone, area-weighted mean."""
    rng = np.random.default_rng(0)
    p = areas / areas.sum()
    cand = normals[rng.choice(len(normals), size=min(candidates, len(normals)), replace=False, p=p)]
    votes = normals[rng.choice(len(normals), size=min(10000, len(normals)), p=p)]  # [≤10k, 3] area-weighted sample
    score = (np.abs(votes @ cand.T) > cos).sum(0)  # [C]
    c = cand[int(np.argmax(score))]
    for _ in range(3):  # refine: weighted mean of the normals in the cone, signs aligned
        d = normals @ c
        m = np.abs(d) > cos
        c = (areas[m, None] * normals[m] * np.sign(d[m])[:, None]).sum(0)
        c /= np.linalg.norm(c)
    return c


def plane_patches(centres: np.ndarray, verts_of: np.ndarray, areas: np.ndarray, idx: np.ndarray, axis: int,
                  sign: int, tol: float, min_area: float) -> list[Patch]:
    """The planar patches among faces facing ``sign`` × ``axis``: peaks of their area histogram along the
    axis (bins of tol / 2), each the faces within ``tol`` of the peak, split into in-plane connected pieces
    (raster of cell 2 tol). centres [P, 3] and verts_of [P, 3, 3] in frame coordinates; idx [P] face ids."""
    if len(idx) == 0:
        return []
    x = centres[:, axis]
    lo = x.min() - tol
    nb = int(np.ceil((x.max() + tol - lo) / (0.5 * tol))) + 1
    hist = np.bincount(((x - lo) / (0.5 * tol)).astype(int), weights=areas, minlength=nb)
    smooth = np.convolve(hist, np.ones(5), mode="same")  # area within about ±tol of each bin
    free = np.ones(len(idx), bool)
    out = []
    for b in np.argsort(-smooth):
        if smooth[b] < min_area:
            break
        c = lo + (b + 0.5) * 0.5 * tol
        sel = free & (np.abs(x - c) <= tol)
        if areas[sel].sum() < min_area:
            continue
        for _ in range(4):  # the window re-centred on its faces' median until it stays put
            c = _weighted_median(x[sel], areas[sel])
            sel = free & (np.abs(x - c) <= tol)
        free &= ~sel
        out += _split_in_plane(centres[sel], verts_of[sel], areas[sel], idx[sel], axis, sign, float(c), tol, min_area)
    return out


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    o = np.argsort(x)
    cw = np.cumsum(w[o])
    return float(x[o][np.searchsorted(cw, 0.5 * cw[-1])])


def _split_in_plane(centres, verts_of, areas, idx, axis, sign, offset, tol, min_area) -> list[Patch]:
    """Connected in-plane pieces (raster cell 2 tol, 8-connected after one dilation) of one plane's faces."""
    uv = centres[:, AXES[axis]]  # [P, 2]
    cell = 2.0 * tol
    ij = np.floor((uv - uv.min(0)) / cell).astype(int)
    grid = np.zeros(ij.max(0) + 1, bool)
    grid[ij[:, 0], ij[:, 1]] = True
    labels, n = ndimage.label(ndimage.binary_dilation(grid), structure=np.ones((3, 3)))
    lab = labels[ij[:, 0], ij[:, 1]]  # [P]
    out = []
    for k in range(1, n + 1):
        m = lab == k
        if areas[m].sum() < min_area:
            continue
        pts = verts_of[m][:, :, list(AXES[axis])].reshape(-1, 2)  # [3P, 2]
        lo, hi = _trim(pts, pts.min(0), pts.max(0), tol)
        fill = _coverage(pts, lo, hi, tol)
        if fill >= RECT_FILL:
            out.append(Patch(axis, sign, offset, idx[m], lo, hi, float(areas[m].sum()), fill))
            continue
        free = m.copy()  # an L, a U, a frame: one patch per rectangle of it, largest first
        for r0, r1, c0, c1 in rectangles(_raster(pts, lo, hi, tol), min_area / cell ** 2):
            a, b = lo + cell * np.array([r0, c0]), np.minimum(hi, lo + cell * np.array([r1, c1]))
            sub = free & ((uv >= a) & (uv <= b)).all(1)
            if areas[sub].sum() < min_area:
                continue
            free &= ~sub
            q = verts_of[sub][:, :, list(AXES[axis])].reshape(-1, 2)
            a, b = np.maximum(a, q.min(0)), np.minimum(b, q.max(0))
            out.append(Patch(axis, sign, offset, idx[sub], a, b, float(areas[sub].sum()), _coverage(q, a, b, tol)))
    return out


def rectangles(grid: np.ndarray, min_cells: float) -> list[tuple[int, int, int, int]]:
    """(r0, r1, c0, c1) rectangles of True cells covering ``grid`` [n0, n1], greedily largest first, until
    the largest left has fewer than ``min_cells`` cells (maximal rectangle by row histograms)."""
    g = grid.copy()
    out = []
    while g.any():
        best, rect = 0, None
        h = np.zeros(g.shape[1], int)
        for r in range(g.shape[0]):
            h = np.where(g[r], h + 1, 0)
            stack: list[int] = []  # largest rectangle under the histogram h, ending at row r
            for c in range(len(h) + 1):
                cur = h[c] if c < len(h) else 0
                while stack and h[stack[-1]] >= cur:
                    top = stack.pop()
                    left = stack[-1] + 1 if stack else 0
                    if h[top] * (c - left) > best:
                        best, rect = h[top] * (c - left), (r - h[top] + 1, r + 1, left, c)
                stack.append(c)
        if rect is None or best < max(min_cells, 1):
            break
        out.append(rect)
        g[rect[0]:rect[1], rect[2]:rect[3]] = False
    return out


def all_patches(mesh: trimesh.Trimesh, R: np.ndarray, good: np.ndarray, angle_deg: float, tol: float,
                 min_area: float) -> list[Patch]:
    """The planar patches of ``mesh`` along the three axes of frame ``R``, both signs."""
    tri = (np.asarray(mesh.vertices) @ R)[np.asarray(mesh.faces)]  # [F, 3, 3]
    cen, nl, areas = tri.mean(1), np.asarray(mesh.face_normals) @ R, np.asarray(mesh.area_faces)
    cos = np.cos(np.radians(angle_deg))
    out: list[Patch] = []
    for k in range(3):
        for sign in (1, -1):
            sel = np.flatnonzero(good & (sign * nl[:, k] > cos))
            out += plane_patches(cen[sel], tri[sel], areas[sel], sel, k, sign, tol, min_area)
    return out


def refine_frame(R: np.ndarray, patches: list[Patch], centres: np.ndarray, areas: np.ndarray, min_side: float,
                 top: int = 3) -> np.ndarray:
    """[3, 3] the frame re-estimated from the positions of its large planar patches: on each axis the
    area-weighted mean of the normals of planes fitted (least squares) to its ``top`` largest patches at
    least ``min_side`` wide (a narrow edge strip pins no tilt), the axes then made orthonormal in order of
    the area behind them (Gram-Schmidt; an axis with no such patch comes last, or keeps ``R``'s). Over a
    panel's extent the face positions fix its plane far better than the noisy face normals do. centres
    [F, 3] body coordinates, areas [F]."""
    est, weight = [], []
    for k in range(3):
        on = sorted((p for p in patches if p.axis == k and (p.hi - p.lo).min() >= min_side), key=lambda p: -p.area)
        acc = np.zeros(3)
        for p in on[:top]:
            c, w = centres[p.faces], areas[p.faces]
            mu = (w[:, None] * c).sum(0) / w.sum()
            _, _, vt = np.linalg.svd(np.sqrt(w)[:, None] * (c - mu), full_matrices=False)
            acc += p.area * vt[-1] * np.sign(vt[-1] @ R[:, k])
        est.append(acc / np.linalg.norm(acc) if np.linalg.norm(acc) > 0 else R[:, k])
        weight.append(sum(p.area for p in on[:top]))
    order = np.argsort(weight)[::-1]
    out = np.zeros((3, 3))
    a, b, c = order
    out[:, a] = est[a]
    v = est[b] - est[a] * float(est[b] @ est[a])
    out[:, b] = v / np.linalg.norm(v)
    out[:, c] = np.cross(out[:, a], out[:, b]) * np.sign(np.linalg.det(np.stack([out[:, a], out[:, b], R[:, c]], 1)))
    if np.linalg.det(out) < 0:
        out[:, c] *= -1.0
    return out if all(float(out[:, k] @ R[:, k]) > 0.9 for k in range(3)) else R


def _raster(pts: np.ndarray, lo2: np.ndarray, hi2: np.ndarray, tol: float) -> np.ndarray:
    """[n0, n1] bool: cells (side 2 tol) of the in-plane rectangle [lo2, hi2] holding one of ``pts`` [N, 2]
    (face corners), dilated by one cell."""
    cell = 2.0 * tol
    shape = np.maximum(1, np.ceil((hi2 - lo2) / cell).astype(int))
    ij = np.floor((pts - lo2) / cell).astype(int)
    ok = ((ij >= 0) & (ij < shape)).all(1)
    grid = np.zeros(shape, bool)
    grid[ij[ok, 0], ij[ok, 1]] = True
    return ndimage.binary_dilation(grid)


def _coverage(pts: np.ndarray, lo2: np.ndarray, hi2: np.ndarray, tol: float) -> float:
    """Share of the in-plane rectangle [lo2, hi2] the points cover (see ``_raster``)."""
    return float(_raster(pts, lo2, hi2, tol).mean())


def _trim(pts: np.ndarray, lo2: np.ndarray, hi2: np.ndarray, tol: float, fill: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The rectangle with border rows and columns covered less than ``fill`` by ``pts`` [N, 2] cut off
    (stray faces along one stretch of an edge must not widen the whole box)."""
    g = _raster(pts, lo2, hi2, tol)
    cell = 2.0 * tol
    r0, r1, c0, c1 = 0, g.shape[0], 0, g.shape[1]
    while r1 - r0 > 1 and c1 - c0 > 1:
        rows, cols = g[r0:r1, c0:c1].mean(1), g[r0:r1, c0:c1].mean(0)
        worst = min((rows[0], 0), (rows[-1], 1), (cols[0], 2), (cols[-1], 3))
        if worst[0] >= fill:
            break
        r0, r1, c0, c1 = r0 + (worst[1] == 0), r1 - (worst[1] == 1), c0 + (worst[1] == 2), c1 - (worst[1] == 3)
    lo = np.array([lo2[0] + r0 * cell, lo2[1] + c0 * cell])
    hi = np.minimum(hi2, np.array([lo2[0] + r1 * cell, lo2[1] + c1 * cell]))
    return lo, hi
