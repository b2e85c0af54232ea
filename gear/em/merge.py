"""Model selection on the part count: two movable parts that touch and move alike are one part.

Two observed states cannot tell apart two adjacent bodies that made the same rigid motion, so keeping
both only splits one real part in two (e.g. a laptop lid cut along a texture edge by the coarse init).
After an M-step, parts are merged when their motions, applied to the surfels of both, differ by less
than a fraction of the object's size (RMS), and their surfels touch. Parts that moved differently, or
that are separated by static surfels (two drawers opened by the same amount), are kept apart.
"""
from __future__ import annotations

import numpy as np
import torch

from gear.em.dualquat import dq_to_matrix


def motion_gap(means: np.ndarray, Ta: np.ndarray, Tb: np.ndarray) -> float:
    """RMS distance between the two motions' images of points means [N, 3] (scene units)."""
    d = means @ (Ta[:3, :3] - Tb[:3, :3]).T + (Ta[:3, 3] - Tb[:3, 3])  # [N, 3]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(means) else float("inf")


def _touch(a: np.ndarray, b: np.ndarray, radius: float) -> bool:
    from scipy.spatial import cKDTree

    if len(a) == 0 or len(b) == 0:
        return False
    d, _ = cKDTree(a).query(b, k=1, distance_upper_bound=radius)
    return bool(np.isfinite(d).any())


def duplicate_pairs(means: np.ndarray, labels: np.ndarray, transforms: np.ndarray, scale: float, tol: float,
                    touch_radius: float) -> list[dict]:
    """Pairs (a < b) of movable parts that move alike (gap < ``tol`` x ``scale``) and touch (surfels within
    ``touch_radius``), most similar first; each as dict(a, b, gap_rel)."""
    out = []
    K = transforms.shape[0] - 1
    for a in range(1, K + 1):
        for b in range(a + 1, K + 1):
            pts = means[(labels == a) | (labels == b)]
            gap = motion_gap(pts, transforms[a], transforms[b]) / max(scale, 1e-12)
            if gap < tol and _touch(means[labels == a], means[labels == b], touch_radius):
                out.append({"a": a, "b": b, "gap_rel": round(gap, 6)})
    return sorted(out, key=lambda p: p["gap_rel"])


def merge_duplicates(means: np.ndarray, logits: torch.Tensor, dqs: torch.Tensor, types: tuple, angles: list,
                     scale: float, tol: float, touch_radius: float):
    """Merge every pair of parts from ``duplicate_pairs`` (repeatedly, most similar first).

    logits [N, K+1], dqs [K+1, 8]; the merged part keeps the motion of the part with more surfels and
    its mask logit is the log-sum-exp of both. Returns (logits, dqs, types, angles, merges: list of
    dict(kept, removed, gap_rel), in the part numbering before each merge)."""
    merges = []
    while True:
        labels = logits.argmax(1).numpy()
        T = dq_to_matrix(dqs.double()).numpy()
        pairs = duplicate_pairs(means, labels, T, scale, tol, touch_radius)
        if not pairs:
            return logits, dqs, types, angles, merges
        a, b = pairs[0]["a"], pairs[0]["b"]
        keep, drop = (a, b) if (labels == a).sum() >= (labels == b).sum() else (b, a)
        merged = torch.logsumexp(torch.stack([logits[:, keep], logits[:, drop]]), dim=0)
        logits = logits.clone()
        logits[:, keep] = merged
        cols = [k for k in range(logits.shape[1]) if k != drop]
        logits, dqs = logits[:, cols].contiguous(), dqs[cols].contiguous()
        types = tuple(types[k] for k in cols) if len(types) > max(cols) else types
        angles = [angles[k] for k in cols] if len(angles) > max(cols) else angles
        merges.append({"kept": keep, "removed": drop, "gap_rel": pairs[0]["gap_rel"]})
