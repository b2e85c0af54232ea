"""Model selection on the part count: two movable parts that touch and move alike are one part.

Two observed states cannot tell apart two adjacent bodies that made the same rigid motion, so keeping
both only splits one real part in two (e.g. a laptop lid cut along a texture edge by the coarse init).
After an M-step, touching parts are merged when their motions, applied to the surfels of both, differ
by less than a fraction of the object's size (RMS), or when the smaller part's observed depth lands on
the other state's depth as well under the larger part's motion as under its own (a rotationally
symmetric piece, e.g. a round porthole, can spin under ICP to a different motion that fits equally
well). Parts that moved differently, or that are separated by static surfels (two drawers opened by the
same amount), are kept apart.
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
                    touch_radius: float, explains=None) -> list[dict]:
    """Pairs of touching movable parts (surfels within ``touch_radius``) that are one part: they move
    alike (gap < ``tol`` x ``scale``), or ``explains(big, small, transforms, labels)`` says the bigger part's
    motion fits the smaller one's data as well as its own. Most similar first; each as dict(a, b,
    gap_rel, by) with a the part with more surfels."""
    out = []
    K = transforms.shape[0] - 1
    counts = np.bincount(labels, minlength=K + 1)
    for a in range(1, K + 1):
        for b in range(a + 1, K + 1):
            if not _touch(means[labels == a], means[labels == b], touch_radius):
                continue
            big, small = (a, b) if counts[a] >= counts[b] else (b, a)
            pts = means[(labels == a) | (labels == b)]
            gap = motion_gap(pts, transforms[a], transforms[b]) / max(scale, 1e-12)
            if gap < tol:
                out.append({"a": big, "b": small, "gap_rel": round(gap, 6), "by": "motion"})
            elif explains is not None and explains(big, small, transforms, labels):
                out.append({"a": big, "b": small, "gap_rel": round(gap, 6), "by": "depth"})
    return sorted(out, key=lambda p: p["gap_rel"])


def merge_duplicates(means: np.ndarray, logits: torch.Tensor, dqs: torch.Tensor, types: tuple, angles: list,
                     scale: float, tol: float, touch_radius: float, explains=None):
    """Merge every pair of parts from ``duplicate_pairs`` (repeatedly, most similar first).

    logits [N, K+1], dqs [K+1, 8]; the merged part keeps the motion of the part with more surfels and
    its mask logit is the log-sum-exp of both. Returns (logits, dqs, types, angles, merges: list of
    dict(kept, removed, gap_rel), in the part numbering before each merge)."""
    merges = []
    while True:
        labels = logits.argmax(1).numpy()
        T = dq_to_matrix(dqs.double()).numpy()
        pairs = duplicate_pairs(means, labels, T, scale, tol, touch_radius, explains)
        if not pairs:
            return logits, dqs, types, angles, merges
        keep, drop = pairs[0]["a"], pairs[0]["b"]
        logits, dqs, types, angles = drop_part(logits, dqs, types, angles, drop, keep)
        merges.append({"kept": keep, "removed": drop, "gap_rel": pairs[0]["gap_rel"], "by": pairs[0]["by"]})


def drop_part(logits: torch.Tensor, dqs: torch.Tensor, types: tuple, angles: list, drop: int, into: int):
    """Remove part ``drop`` (>= 1); its surfels join part ``into`` (mask logit = log-sum-exp of both).
    logits [N, K+1], dqs [K+1, 8] -> [N, K], [K, 8]; types / angles lose the entry when they have one."""
    logits = logits.clone()
    logits[:, into] = torch.logsumexp(torch.stack([logits[:, into], logits[:, drop]]), dim=0)
    cols = [k for k in range(logits.shape[1]) if k != drop]
    logits, dqs = logits[:, cols].contiguous(), dqs[cols].contiguous()
    types = tuple(types[k] for k in cols) if len(types) > max(cols) else types
    angles = [angles[k] for k in cols] if len(angles) > max(cols) else angles
    return logits, dqs, types, angles
