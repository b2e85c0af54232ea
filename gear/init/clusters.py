"""Connected components of the dynamic voxel set (the seed's Cluster(V_d,s)) and their statistics."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Cluster:
    """One 26-connected component of dynamic voxels."""

    id: int
    """Component id (1-based, ordered by size, largest first)."""
    voxels: np.ndarray = field(repr=False)
    """[M, 3] int voxel indices of the component."""
    size_frac: float
    """Voxel count relative to all dynamic voxels of the state."""


def components(mask: np.ndarray, min_voxels: int) -> tuple[np.ndarray, list[Cluster]]:
    """Label 26-connected components of ``mask`` [X, Y, Z]; drop those under ``min_voxels``.

    Returns (labels [X, Y, Z] int32 with 0 = none and 1..C by decreasing size, clusters).
    """
    lab, n = ndimage.label(mask, structure=np.ones((3, 3, 3), dtype=bool))
    if n == 0:
        return np.zeros(mask.shape, dtype=np.int32), []
    sizes = np.bincount(lab.reshape(-1), minlength=n + 1)[1:]
    order = np.argsort(-sizes, kind="stable")
    total = float(sizes.sum())
    relabel = np.zeros(n + 1, dtype=np.int32)
    clusters = []
    for new, old in enumerate(order, start=1):
        if sizes[old] < min_voxels:
            break
        relabel[old + 1] = new
        clusters.append(Cluster(new, np.argwhere(lab == old + 1), sizes[old] / total))
    return relabel[lab], clusters


def voxel_lookup(keys: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """[X, Y, Z] int64 map from voxel to its row in ``keys`` [M, 3] (-1 where none)."""
    out = np.full(shape, -1, dtype=np.int64)
    out[keys[:, 0], keys[:, 1], keys[:, 2]] = np.arange(len(keys))
    return out


def min_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between point sets ``a`` [N, 3] and ``b`` [M, 3]."""
    if len(a) == 0 or len(b) == 0:
        return float("inf")
    return float(cKDTree(b).query(a, k=1)[0].min())
