"""Voxel occupancy of point sets in one grid shared by both states, static/dynamic sets, free space.

All lengths are in scene units; the voxel size is chosen by the caller relative to the object's
bounding diagonal (see ``gear.init.settings.GridSettings.voxel_frac``). The coarse grid of the motion
search (``coarse_grid``, ``pool``) lives here too: the search and the colour gating both pool onto it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.fft import next_fast_len

from gear.freespace import DepthViews, seen_through
from gear.maths import robust_bounds


@dataclass(frozen=True)
class VoxelGrid:
    """An axis-aligned voxel grid."""

    origin: np.ndarray = field(repr=False)
    """[3] world position of the corner of voxel (0, 0, 0)."""
    size: float
    """Edge length of one voxel (scene units)."""
    shape: tuple[int, int, int]
    """Number of voxels along x, y, z."""

    def index(self, points: np.ndarray) -> np.ndarray:
        """[N, 3] points -> [N, 3] int64 voxel indices (may lie outside the grid)."""
        return np.floor((np.asarray(points, dtype=np.float64) - self.origin) / self.size).astype(np.int64)

    def inside(self, idx: np.ndarray) -> np.ndarray:
        """[N, 3] indices -> [N] bool, True where the index lies in the grid."""
        return np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=1)

    def centers(self) -> np.ndarray:
        """[X, Y, Z, 3] world positions of all voxel centres."""
        axes = [self.origin[d] + (np.arange(self.shape[d]) + 0.5) * self.size for d in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def lookup(self, grid: np.ndarray, points: np.ndarray, outside=0):
        """Values of ``grid`` [X, Y, Z] at the voxels of ``points`` [N, 3]; ``outside`` beyond the grid."""
        idx = self.index(points)
        ok = self.inside(idx)
        out = np.full(len(points), outside, dtype=grid.dtype)
        out[ok] = grid[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
        return out


def make_grid(point_sets: list[np.ndarray], voxel_size: float, pad_frac: float, trim: float = 0.002) -> VoxelGrid:
    """A grid covering the robust bounds (``gear.maths.robust_bounds`` with ``trim``) of all ``point_sets``,
    padded by ``pad_frac`` × diagonal per side."""
    b = np.stack([robust_bounds(p, trim) for p in point_sets])  # [S, 2, 3]
    lo, hi = b[:, 0].min(0), b[:, 1].max(0)
    pad = pad_frac * float(np.linalg.norm(hi - lo))
    lo, hi = lo - pad, hi + pad
    # FFT-friendly sizes (the registration correlates whole grids)
    shape = tuple(int(next_fast_len(int(s), real=True)) for s in np.maximum(np.ceil((hi - lo) / voxel_size), 1))
    return VoxelGrid(origin=lo, size=float(voxel_size), shape=shape)  # type: ignore[arg-type]


def coarse_grid(grid: VoxelGrid, factor: int) -> VoxelGrid:
    """Same origin, voxels ``factor`` times larger, FFT-friendly shape."""
    shape = tuple(int(next_fast_len(-(-n // factor), real=True)) for n in grid.shape)
    return VoxelGrid(grid.origin, grid.size * factor, shape)  # type: ignore[arg-type]


def pool(fine: np.ndarray, coarse: VoxelGrid, factor: int) -> np.ndarray:
    """Block mean of a fine [X, Y, Z] array onto ``coarse`` [X', Y', Z'] (zero padded)."""
    out = np.zeros(tuple(n * factor for n in coarse.shape), dtype=np.float64)
    out[: fine.shape[0], : fine.shape[1], : fine.shape[2]] = fine
    X, Y, Z = coarse.shape
    return out.reshape(X, factor, Y, factor, Z, factor).mean(axis=(1, 3, 5))


def occupancy(grid: VoxelGrid, points: np.ndarray) -> np.ndarray:
    """[X, Y, Z] bool: voxels holding at least one point."""
    idx = grid.index(points)
    idx = idx[grid.inside(idx)]
    occ = np.zeros(grid.shape, dtype=bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return occ


def ball(radius: int) -> np.ndarray:
    """Cubic (26-connected) structuring element of the given voxel radius."""
    return np.ones((2 * radius + 1,) * 3, dtype=bool)


def dynamic_sets(occ0: np.ndarray, occ1: np.ndarray, dilation: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seed's voxel difference: static = D(V0 ∩ V1), dynamic_s = V_s minus static.

    Returns (static [X,Y,Z], dyn0, dyn1), all bool.
    """
    static = occ0 & occ1
    if dilation > 0:
        static = ndimage.binary_dilation(static, structure=ball(1), iterations=dilation)
    return static, occ0 & ~static, occ1 & ~static


def voxel_downsample(grid: VoxelGrid, points: np.ndarray, *attrs: np.ndarray | None):
    """Per occupied voxel: centroid of its points and the mean of each attribute.

    Returns (keys [M, 3] int voxel indices, centroids [M, 3], [attr means [M, C] or None...],
    inverse [N] index of each input point's voxel row; -1 for points outside the grid).
    """
    idx = grid.index(points)
    ok = grid.inside(idx)
    inverse = np.full(len(points), -1, dtype=np.int64)
    keys, inv = np.unique(idx[ok], axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    inverse[ok] = inv
    counts = np.bincount(inv, minlength=len(keys)).astype(np.float64)[:, None]

    def mean(a):
        out = np.zeros((len(keys), a.shape[1]))
        np.add.at(out, inv, a[ok])
        return out / counts

    means = [None if a is None else mean(np.asarray(a, dtype=np.float64).reshape(len(points), -1)) for a in attrs]
    return keys, mean(points), means, inverse


def free_space(grid: VoxelGrid, views, margin: float, min_views: int, bounds: np.ndarray) -> np.ndarray:
    """[X, Y, Z] bool: voxel centres that cameras of ``views`` (gear.io.Views) see through.

    A centre is seen through by a view when it projects inside the image, in front of the camera, and
    the pixel is background (alpha < 0.5) or its measured depth lies more than ``margin`` behind it.
    Pixels in the foreground without depth are unknown. Free needs ``min_views`` such views.
    Only centres inside ``bounds`` [2, 3] (where both states' points lie) are tested; everything
    outside holds no observed surface of either state and is free.
    """
    lo = np.clip(np.floor((bounds[0] - grid.origin) / grid.size).astype(int) - 1, 0, None)
    hi = np.minimum(np.ceil((bounds[1] - grid.origin) / grid.size).astype(int) + 1, grid.shape)
    sub = VoxelGrid(grid.origin + lo * grid.size, grid.size, tuple(int(x) for x in hi - lo))  # type: ignore[arg-type]
    out = np.ones(grid.shape, dtype=bool)
    out[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = _free_votes(sub, views, margin) >= min_views
    return out


def _free_votes(grid: VoxelGrid, views, margin: float) -> np.ndarray:
    """[X, Y, Z] int32 number of views seeing through each voxel centre (gear.freespace, pixel depth)."""
    centers = grid.centers().reshape(-1, 3).astype(np.float32)  # [P, 3]
    observed = DepthViews.from_views(views.cameras, views.depth, views.alpha, edge_px=0)
    return seen_through(centers, observed, margin).reshape(grid.shape)
