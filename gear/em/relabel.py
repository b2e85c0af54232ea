"""Free-space relabel of the selected iterate's surfels (numpy + scipy).

A surfel whose part's motion puts it, in the other state, where that state's cameras see through
(gear.freespace) cannot belong to that part. Surfaces that one state hides get no render or depth
evidence for their label, so the E-step's smoothness can carry a neighbour's label onto them: the body
of drawers_flush's top drawer took the middle drawer's (its 0.09 m pull put 70% of those surfels in
seen-through space; the top drawer's own 0.137 m put none there). Such a surfel moves to the part,
among those whose motion leaves it out of seen-through space, that has surfels nearest to it in the
canonical state. Motions are not changed; part meshes, surfel counts and pivots use the new labels.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gear.freespace import DepthViews, seen_through


def free_space_relabel(means: np.ndarray, labels: np.ndarray, transforms: np.ndarray, other: DepthViews,
                       margin: float, min_views: int) -> tuple[np.ndarray, dict]:
    """Labels [N] of canonical surfels ``means`` [N, 3] after moving every surfel that its part's motion
    (``transforms`` [K+1, 4, 4], canonical -> other) puts in space seen through by at least
    ``min_views`` views of the other state (``margin`` scene units of depth) to the nearest part whose
    motion puts it in none. Returns (labels, record with the counts per transition)."""
    K1 = len(transforms)
    seen = np.stack([seen_through(means @ T[:3, :3].T + T[:3, 3], other, margin) for T in transforms], 1)  # [N, K+1]
    bad = np.flatnonzero(seen[np.arange(len(labels)), labels] >= min_views)
    out = labels.copy()
    if len(bad):
        dist = np.full((len(bad), K1), np.inf)  # [B, K+1] to each part's nearest surfel
        for k in range(K1):
            if (labels == k).any():
                dist[:, k] = cKDTree(means[labels == k]).query(means[bad])[0]
        dist[seen[bad] > 0] = np.inf  # only parts whose motion leaves the surfel out of seen-through space
        best = dist.argmin(1)
        ok = np.isfinite(dist[np.arange(len(bad)), best])
        out[bad[ok]] = best[ok]
    moves = {f"{a}->{b}": int(((labels == a) & (out == b)).sum()) for a in range(K1) for b in range(K1)
             if a != b and ((labels == a) & (out == b)).any()}
    return out, {"seen_through": int(len(bad)), "relabelled": int((out != labels).sum()), "moves": moves}
