"""How well a rigid motion explains a dynamic cluster (the per-voxel costs the part selection,
gear.init.selection, adds up).

Each canonical dynamic voxel, moved by a hypothesis T into the other state, is
- supported: it lands on the other state's observed surface (near a point, normals agree, RGB
  directions agree — shading scales a colour, so the direction survives a turn towards the light);
- on static surface: supported, but by a voxel observed in both states, which the static body
  already explains (a drawer slid onto the carcass's flat front) — costs as neutral by default;
- violating: it lands in space the other state's cameras see through (free space);
- neutral: otherwise (occluded or unobserved space; e.g. a closed drawer's hidden sides).
Identity (the static part) is the baseline the selection measures every hypothesis against.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gear.init.settings import CostSettings, SupportSettings
from gear.init.voxels import VoxelGrid


@dataclass(frozen=True)
class ClusterPoints:
    """Voxel centroids of (a piece of) a dynamic cluster with their mean normals and colours: what a
    motion is searched for and scored on."""

    points: np.ndarray = field(repr=False)
    """[n, 3] voxel centroids (canonical state)."""
    normals: np.ndarray | None = field(default=None, repr=False)
    """[n, 3] unit mean normals (unoriented) or None."""
    colors: np.ndarray | None = field(default=None, repr=False)
    """[n, 3] mean colours in [0, 1] or None."""

    def take(self, mask: np.ndarray) -> ClusterPoints:
        """The voxels where ``mask`` [n] bool (or an index array) selects."""
        return ClusterPoints(self.points[mask], None if self.normals is None else self.normals[mask],
                             None if self.colors is None else self.colors[mask])


@dataclass(frozen=True)
class OtherState:
    """The other state's observations as the scorer needs them."""

    points: np.ndarray = field(repr=False)
    """[M, 3] representative points (one per fine cell)."""
    normals: np.ndarray | None = field(repr=False)
    """[M, 3] unit normals (unoriented) or None."""
    colors: np.ndarray | None = field(repr=False)
    """[M, 3] colours in [0, 1] or None."""
    dyn_voxel: np.ndarray = field(repr=False)
    """[M] int64 linear voxel id of each point when it lies in a dynamic voxel, else -1."""
    free: np.ndarray = field(repr=False)
    """[X, Y, Z] bool free space."""
    fine: VoxelGrid = field(repr=False)
    """Grid at half the voxel size over the same region."""
    nearest: np.ndarray = field(repr=False)
    """[X', Y', Z'] int64 index of the representative point nearest to each fine cell."""
    on_static: np.ndarray | None = field(default=None, repr=False)
    """[M] bool: the point lies in a voxel occupied in both states (static surface)."""

    def query(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance [n], index [n]) of a near-nearest representative of each point (cell lookup of a
        distance transform; exact up to half a fine cell). Points outside the grid get inf."""
        idx = self.fine.index(y)
        ok = self.fine.inside(idx)
        j = np.zeros(len(y), dtype=np.int64)
        j[ok] = self.nearest[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
        d = np.linalg.norm(y - self.points[j], axis=1)
        d[~ok] = np.inf
        return d, j


@dataclass(frozen=True)
class Hypothesis:
    """One motion hypothesis for one cluster, scored per voxel."""

    cluster: int
    """Index into the cluster list."""
    T: np.ndarray = field(repr=False)
    """[4, 4] canonical -> other."""
    cost: np.ndarray = field(repr=False)
    """[n] cost per cluster voxel."""
    covers: np.ndarray = field(repr=False)
    """[n] linear id of the other-state dynamic voxel each supported voxel lands on, -1 if none."""
    source: str = ""
    """How it was found: the generator ('fft', 'plane') and its polish steps ('+local', '+icp', '+axis',
    '+snap', '+split1', ...)."""


def evaluate(T: np.ndarray, cluster: ClusterPoints, other: OtherState, grid: VoxelGrid, support: SupportSettings,
             costs: CostSettings) -> tuple[np.ndarray, np.ndarray]:
    """Costs [n] and covered dynamic voxel ids [n] (-1: none) of moving ``cluster`` by ``T`` [4, 4]."""
    v = grid.size
    y = cluster.points @ T[:3, :3].T + T[:3, 3]  # [n, 3]
    d, j = other.query(y)
    near = d < support.dist * v
    sup = near.copy()
    if cluster.normals is not None and other.normals is not None:
        n = cluster.normals @ T[:3, :3].T
        sup &= np.abs(np.sum(n * other.normals[j], axis=1)) >= support.normal_cos
    clash = np.zeros(len(y), dtype=bool)
    if cluster.colors is not None and other.colors is not None:
        ok = colour_match(cluster.colors, other.colors[j], support)
        sup &= ok
        clash = near & ~ok
    free = grid.lookup(other.free, y, outside=True).astype(bool)
    cost = np.where(sup, costs.supported, np.where(free, costs.violating, costs.neutral))
    if costs.static is not None and other.on_static is not None:
        cost = np.where(sup & other.on_static[j], costs.static, cost)
    if costs.clash is not None:
        cost = np.where(clash, costs.clash, cost)
    covers = np.where(sup, other.dyn_voxel[j], -1)
    return cost, covers


def colour_match(a: np.ndarray, b: np.ndarray, support: SupportSettings) -> np.ndarray:
    """[n] bool: RGB ``a`` [n, 3] and ``b`` [n, 3] agree (distance and / or direction, see SupportSettings)."""
    ok = np.ones(len(a), dtype=bool)
    if support.color_tol is not None:
        ok &= np.linalg.norm(a - b, axis=1) <= support.color_tol
    if support.color_angle_deg is not None:  # direction of the RGB vector: shading-invariant
        nn = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        ok &= np.sum(a * b, axis=1) >= np.cos(np.radians(support.color_angle_deg)) * np.maximum(nn, 1e-12)
    return ok
