"""Free-space evidence from the observed depth (numpy): would a camera have seen past a point?

A point is seen through by a view when it projects inside the image, in front of the camera, and the
depth observed at its pixel lies beyond it by more than a margin; a background pixel (alpha < 0.5)
lies beyond everything; an invalid depth on the object (0) is no evidence. With ``edge_px`` > 0 the
observed depth is the nearest within that many pixels, so depth edges do not count. Used by the
coarse init's free-space voxels (gear.init.voxels), the free-space relabel (gear.em.relabel) and the
completion of prismatic parts (gear.mesh.complete).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter


@dataclass(frozen=True)
class DepthViews:
    """The observed depth of one state's train views, prepared for free-space queries."""

    cameras: tuple
    """gear.io Camera per view (OpenCV c2w)."""
    beyond: np.ndarray
    """[N, H, W] float32 observed depth (nearest within ``edge_px`` pixels when built with it): +inf for
    background, -inf where no pixel could be measured (no evidence)."""

    @staticmethod
    def from_views(cameras, depth: np.ndarray, alpha: np.ndarray, edge_px: int = 1) -> "DepthViews":
        """``depth`` [N, H, W] (0 = no measurement), ``alpha`` [N, H, W] foreground; ``edge_px`` the
        neighbourhood radius of the minimum (0 = the pixel itself)."""
        d = np.where(alpha < 0.5, np.inf, np.where(depth > 0, depth, -np.inf)).astype(np.float32)
        if edge_px > 0:
            k = 2 * int(edge_px) + 1
            d = minimum_filter(d, size=(1, k, k), mode="nearest")
        return DepthViews(tuple(cameras), d)


def seen_through(points: np.ndarray, views: DepthViews, margin: float) -> np.ndarray:
    """[P] number of views whose observed depth lies more than ``margin`` beyond each point [P, 3]
    (computed in the points' float dtype)."""
    count = np.zeros(len(points), dtype=np.int32)
    for cam, beyond in zip(views.cameras, views.beyond):
        w2c = cam.w2c.astype(points.dtype, copy=False)
        pc = points @ w2c[:3, :3].T + w2c[:3, 3]  # [P, 3] camera frame
        z = pc[:, 2]
        front = z > 1e-9
        zs = np.where(front, z, 1.0)
        u = np.floor(pc[:, 0] / zs * cam.fx + cam.cx).astype(np.int64)
        v = np.floor(pc[:, 1] / zs * cam.fy + cam.cy).astype(np.int64)
        inside = front & (u >= 0) & (u < beyond.shape[1]) & (v >= 0) & (v < beyond.shape[0])
        obs = beyond[v[inside], u[inside]].astype(points.dtype, copy=False)
        count[np.flatnonzero(inside)[z[inside] < obs - margin]] += 1
    return count
