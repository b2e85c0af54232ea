"""Colour-gated overlap weights for the exhaustive motion search.

The exact scorer (gear.init.scoring) only counts a moved voxel as supported when the other state's
colour there has (nearly) the same RGB direction. The FFT search sees voxels only; without colours
it happily lands a drawer front on a closed door front or another drawer's slot, and the exact
scorer then finds nothing to support. So each search gets weights whose support terms are kept
only at other-state voxels whose colour direction is close to one of the searched points' colours.
Shading scales a colour, its direction survives (see ``SupportSettings.color_angle_deg``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from gear.init.voxels import VoxelGrid, pool


@dataclass(frozen=True)
class ColourSupport:
    """The other state's occupied fine voxels with their support weights and colour directions."""

    keys: np.ndarray = field(repr=False)
    """[M, 3] int64 fine voxel indices."""
    weights: np.ndarray = field(repr=False)
    """[M] support weight of each voxel (saving over neutral, coverage bonus included)."""
    dirs: np.ndarray = field(repr=False)
    """[M, 3] unit RGB directions."""
    clash: float
    """Weight of an other-state voxel of another colour (saving over neutral, <= 0)."""
    free_coarse: np.ndarray = field(repr=False)
    """[X', Y', Z'] pooled, blurred weights of the free-space term alone (the same for every search)."""


def unit(c: np.ndarray) -> np.ndarray:
    """[N, 3] RGB -> unit directions (black stays zero and matches nothing)."""
    n = np.linalg.norm(c, axis=1, keepdims=True)
    return np.where(n > 1e-6, c / np.maximum(n, 1e-12), 0.0)


def prototypes(dirs: np.ndarray, step: float, min_frac: float = 0.005) -> np.ndarray:
    """[P, 3] representative unit directions of ``dirs`` [N, 3]: cells of a ``step`` grid holding at
    least ``min_frac`` of the directions (at least 3), as their mean directions."""
    if len(dirs) == 0:
        return np.zeros((0, 3))
    cells, inv, cnt = np.unique(np.floor(dirs / step).astype(np.int64), axis=0, return_inverse=True,
                                return_counts=True)
    inv = inv.reshape(-1)
    keep = cnt >= max(3, int(min_frac * len(dirs)))
    sums = np.zeros((len(cells), 3))
    np.add.at(sums, inv, dirs)
    return unit(sums[keep])


def gated_weights(support: ColourSupport, colours: np.ndarray, grid_shape: tuple[int, int, int],
                  coarse: VoxelGrid, factor: int, angle_deg: float, blur: float) -> np.ndarray:
    """[X', Y', Z'] coarse weights for searching points with RGB ``colours`` [N, 3]: the free-space
    term everywhere, support terms only where the other state's colour direction is within
    ``angle_deg`` (plus the prototype cell's half diagonal) of one of the points' colours."""
    step = np.radians(angle_deg)
    protos = prototypes(unit(colours), step)
    if len(protos) == 0:
        return support.free_coarse
    cos_min = np.cos(step + 0.5 * np.sqrt(3.0) * step)
    ok = np.zeros(len(support.dirs), dtype=bool)
    for chunk in np.array_split(np.arange(len(protos)), max(1, len(protos) // 16)):
        ok |= (support.dirs @ protos[chunk].T).max(axis=1) >= cos_min
    fine = np.zeros(grid_shape)
    k = support.keys
    fine[k[:, 0], k[:, 1], k[:, 2]] = np.where(ok, support.weights, support.clash)
    return support.free_coarse + ndimage.gaussian_filter(pool(fine, coarse, factor), sigma=blur)
