"""gear.em.mstep.icp_warm_start's free-space guard: ICP matches only what lands on observed surface, so a
surface the other state hides can pull a part onto the wrong one; a refinement that puts the part's points
where the other state's cameras see through is refused."""
from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.spatial import cKDTree

from _surfel_helpers import ring_cameras
from gear.em.dualquat import dq_from_matrix, dq_to_matrix
from gear.em.icp import DepthCloud
from gear.em.mstep import icp_warm_start
from gear.em.settings import EMSettings, ICPSettings
from gear.freespace import DepthViews

H = 0.01  # sample spacing (m)
PULL = 0.3  # the drawer's true slide (m) from the canonical (pulled) state to the other (closed) one


def _grid(axis: int, value: float, lo, hi, normal_sign: float):
    """Points [N, 3] on the plane x[axis] = value over the box lo..hi of the other two axes, normals [N, 3]."""
    u, v = [a for a in range(3) if a != axis]
    U, V = np.meshgrid(np.arange(lo[0] + H / 2, hi[0], H), np.arange(lo[1] + H / 2, hi[1], H), indexing="ij")
    p = np.zeros((U.size, 3))
    p[:, u], p[:, v], p[:, axis] = U.ravel(), V.ravel(), value
    n = np.zeros_like(p)
    n[:, axis] = normal_sign
    return p, n


def _box_depth(boxes, cams) -> np.ndarray:
    """Z-depth [V, H, W] (0 = background) of the union of axis-aligned boxes (lo [3], hi [3]) from each
    camera (slab ray-box intersection; plain numpy)."""
    out = []
    for cam in cams:
        u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        d = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones_like(u)], -1) @ cam.c2w[:3, :3].T
        o = cam.c2w[:3, 3]
        t = np.full(u.shape, np.inf)
        for lo, hi in boxes:  # along a z = 1 ray the hit parameter is the z-depth
            with np.errstate(divide="ignore", invalid="ignore"):
                a, b = (np.asarray(lo) - o) / d, (np.asarray(hi) - o) / d  # [H, W, 3]
            near = np.nanmax(np.minimum(a, b), -1)
            far = np.nanmin(np.maximum(a, b), -1)
            hit = (near <= far) & (near > 0)
            t = np.where(hit & (near < t), near, t)
        out.append(np.where(np.isfinite(t), t, 0.0).astype(np.float32))
    return np.stack(out)


def _top_drawer():
    """A top drawer pulled out by PULL along -y (canonical) and closed (other): its front (facing -y) and
    the inside of its bottom (facing up, 6 cm under the carcass top). Closed, the bottom is hidden inside
    the carcass, and the nearest upward surface is the carcass top. Returns (part points, normals, other
    state's DepthCloud, other state's DepthViews, scale)."""
    front = _grid(1, -0.27 - PULL, (-0.25, 0.22), (0.25, 0.38), -1.0)
    bottom = _grid(2, 0.35, (-0.24, -0.55), (0.24, -0.30), 1.0)
    src = np.concatenate([front[0], bottom[0]])
    src_n = np.concatenate([front[1], bottom[1]])
    carcass = ([-0.3, -0.25, 0.0], [0.3, 0.25, 0.41])
    closed_front = ([-0.25, -0.27, 0.22], [0.25, -0.25, 0.38])
    top = _grid(2, 0.41, (-0.3, -0.25), (0.3, 0.25), 1.0)
    face = _grid(1, -0.27, (-0.25, 0.22), (0.25, 0.38), -1.0)
    pts, nrm = np.concatenate([top[0], face[0]]), np.concatenate([top[1], face[1]])
    cloud = DepthCloud(pts, nrm, cKDTree(pts), H)
    cams = [c for el in (35, -5) for c in ring_cameras([0.0, 0.0, 0.25], 2.0, 12, 96, elev_deg=el)]
    depth = _box_depth([carcass, closed_front], cams)
    views = DepthViews.from_views(cams, depth, (depth > 0).astype(np.float32))
    scale = float(np.linalg.norm([0.6, 0.5 + PULL, 0.41]))
    return src, src_n, cloud, views, scale


def _run(free_space, guard: float):
    src, src_n, cloud, views, scale = _top_drawer()
    s = dataclasses.replace(EMSettings(), icp=dataclasses.replace(ICPSettings(), free_space_guard=guard))
    T0 = np.eye(4)
    T0[1, 3] = PULL
    dqs = torch.stack([dq_from_matrix(torch.eye(4, dtype=torch.float64)), dq_from_matrix(torch.from_numpy(T0))])
    labels = np.ones(len(src), dtype=np.int64)
    out, info = icp_warm_start(src, src_n, labels, dqs, (None, "prismatic"), cloud, scale, s,
                               views if free_space else None)
    return dq_to_matrix(out[1].double()).numpy(), info[0]


def test_icp_lifting_a_drawer_onto_the_carcass_top_is_refused():
    T, row = _run(True, ICPSettings().free_space_guard)
    assert row.get("refused") == "free space", row
    assert row["seen_through_icp"] > row["seen_through_start"], row
    assert abs(T[2, 3]) < 1e-6 and abs(T[1, 3] - PULL) < 1e-6  # the start motion kept


def test_without_the_guard_icp_lifts_the_drawer():
    """The failure the guard exists for: the hidden bottom lands on the carcass top, 6 cm up."""
    for free_space, guard in ((True, 0.0), (False, ICPSettings().free_space_guard)):
        T, row = _run(free_space, guard)
        assert "refused" not in row and T[2, 3] > 0.04, (T[:3, 3], row)
