"""Free-space evidence from the observed depth (numpy): would a camera have seen past a point?

A point is seen through by a view when the depth observed at its pixel (the nearest within 3x3, so
depth edges do not count) lies beyond it by more than a margin; a background pixel (alpha < 0.5) lies
beyond everything; an invalid depth on the object (0) is no evidence. Used by the free-space relabel
(gear.em.relabel) and the completion of prismatic parts (gear.mesh.complete).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthViews:
    """The observed depth of one state's train views, prepared for free-space queries."""

    cameras: tuple
    """gear.io Camera per view (OpenCV c2w)."""
    beyond: np.ndarray
    """[N, H, W] float32 nearest observed depth in the 3x3 neighbourhood: +inf for background,
    -inf where no pixel of the neighbourhood could be measured (no evidence)."""

    @staticmethod
    def from_views(cameras, depth: np.ndarray, alpha: np.ndarray) -> "DepthViews":
        """``depth`` [N, H, W] (0 = no measurement), ``alpha`` [N, H, W] foreground."""
        from scipy.ndimage import minimum_filter

        d = np.where(depth > 0, depth, np.where(alpha < 0.5, np.inf, -np.inf)).astype(np.float32)
        return DepthViews(tuple(cameras), minimum_filter(d, size=(1, 3, 3), mode="nearest"))


def seen_through(points: np.ndarray, views: DepthViews, margin: float) -> np.ndarray:
    """[P] number of views whose observed depth lies more than ``margin`` beyond each point [P, 3]."""
    count = np.zeros(len(points), dtype=np.int32)
    for cam, beyond in zip(views.cameras, views.beyond):
        w2c = cam.w2c
        pc = points @ w2c[:3, :3].T + w2c[:3, 3]  # [P, 3] camera frame
        z = pc[:, 2]
        front = z > 1e-9
        u = np.floor(cam.fx * pc[:, 0] / np.where(front, z, 1.0) + cam.cx).astype(np.int64)
        v = np.floor(cam.fy * pc[:, 1] / np.where(front, z, 1.0) + cam.cy).astype(np.int64)
        inside = front & (u >= 0) & (u < beyond.shape[1]) & (v >= 0) & (v < beyond.shape[0])
        obs = np.full(len(points), -np.inf, dtype=np.float64)
        obs[inside] = beyond[v[inside], u[inside]]
        count += obs > z + margin
    return count
