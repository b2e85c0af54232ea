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
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud, match_radius
from gear.em.settings import EMSettings
from gear.em.snap import compare_fits, fits_as_well
from gear.em.state import EMState, drop_part


def motion_gap(means: np.ndarray, Ta: np.ndarray, Tb: np.ndarray) -> float:
    """RMS distance between the two motions' images of points means [N, 3] (scene units)."""
    d = means @ (Ta[:3, :3] - Tb[:3, :3]).T + (Ta[:3, 3] - Tb[:3, 3])  # [N, 3]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(means) else float("inf")


def _touch(a: np.ndarray, b: np.ndarray, radius: float) -> bool:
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


def merge_duplicates(means: np.ndarray, state: EMState, scale: float, tol: float, touch_radius: float,
                     explains=None) -> tuple[EMState, list[dict]]:
    """Merge every pair of parts from ``duplicate_pairs`` (repeatedly, most similar first).

    The merged part keeps the motion of the part with more surfels and its mask logit is the
    log-sum-exp of both (``gear.em.state.drop_part``). Returns (state with one part fewer per merge,
    merges: list of dict(kept, removed, gap_rel, by), in the part numbering before each merge)."""
    merges = []
    while True:
        pairs = duplicate_pairs(means, state.labels.numpy(), state.transforms(), scale, tol, touch_radius, explains)
        if not pairs:
            return state, merges
        keep, drop = pairs[0]["a"], pairs[0]["b"]
        state = drop_part(state, drop, keep)
        merges.append({"kept": keep, "removed": drop, "gap_rel": pairs[0]["gap_rel"], "by": pairs[0]["by"]})


def depth_explains(cloud: DepthCloud | None, src: tuple, scale: float, s: EMSettings):
    """callable(big, small, transforms [K+1, 4, 4], surfel labels [N]) -> bool: the bigger part's motion
    puts the smaller part's observed depth (``src`` = ICP source points [M, 3], normals [M, 3], surfel
    index [M]) on the other state's depth ``cloud`` as well as its own motion does
    (``gear.em.snap.compare_fits`` within ``merge.rmse_tol`` / ``merge.min_common``), when its own motion
    matches at least ``merge.min_inliers`` of those points; None without depth."""
    if cloud is None:
        return None
    src_p, src_n, surf = src
    radius = match_radius(cloud, min(s.icp.radii), scale)

    def explains(big, small, T, labels) -> bool:
        sel = labels[surf] == small
        if sel.sum() < 10:
            return False
        fit = compare_fits(src_p[sel], src_n[sel], cloud, T[small], T[big], radius)
        if fit["inliers_free"] < s.merge.min_inliers:  # its own motion fits too little for the depth to tell
            return False
        return fits_as_well(fit, s.merge.rmse_tol, s.merge.min_common)

    return explains


def merge_alike(state: EMState, means: np.ndarray, spacing: float, src: tuple, cloud: DepthCloud | None,
                scale: float, s: EMSettings) -> tuple[EMState, list[dict]]:
    """``merge_duplicates`` with the settings' tolerance, parts touching within ``connectivity.radius`` x
    the median surfel ``spacing``, and the depth test of ``depth_explains``."""
    return merge_duplicates(means, state, scale, s.merge.tol, spacing * s.connectivity.radius,
                            depth_explains(cloud, src, scale, s))
