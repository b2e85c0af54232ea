"""Model selection on the part count: a movable part that a touching part (or the static body) explains as
well is not a part of its own.

Two states show a surface only where the cameras see it. A surface that one state hides (a drawer's side
wall inside the carcass, a shelf behind a closed door) is free to follow any motion that lands it on some
observed surface or out of sight, and the EM can give it a motion of its own: a part that nothing needs.
The test is in the other state's views (all held-out ones and a few train ones), on the pixels where the two
models' renders differ: the part joins its best neighbour (a touching movable part, or the static body) when
that model's error there is at most ``1 + tolerance`` times the current model's. A real part moved with the
wrong motion leaves its observed surface uncovered or lands in seen free space, so its error there is far
higher; a part that no view sees differently is kept (no view tells).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from scipy.spatial import cKDTree

from gear.em.blend import hard_motion, move, render_view
from gear.em.data import ViewSet

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PixelTolerances:
    """When two renders of one view differ at a pixel, and the per-pixel error against the observation."""

    rgb: float
    """Mean absolute colour difference (0-1) above which a pixel differs."""
    alpha: float
    """Opacity difference above which a pixel differs."""
    depth: float
    """Depth difference (scene units) above which a pixel differs; also the depth error that counts as one
    full miss."""


def pixel_error(out, vs: ViewSet, i: int, tol: PixelTolerances) -> torch.Tensor:
    """[H, W] error of one render against view ``i``: colour L1 (over black where the view sees nothing),
    opacity miss and depth miss (capped at 1 per pixel, where both see a surface)."""
    a = torch.as_tensor(vs.alpha[i], dtype=out.rgb.dtype).reshape(out.alpha.shape)  # [H, W, 1]
    rgb = torch.as_tensor(vs.rgb[i], dtype=out.rgb.dtype) * a  # [H, W, 3]
    d = torch.as_tensor(vs.depth[i], dtype=out.rgb.dtype).reshape(out.depth.shape)  # [H, W, 1]
    e = (out.rgb - rgb).abs().mean(-1) + (out.alpha - a).abs()[..., 0]
    both = (d > 0) & (out.alpha > 0.5)
    dz = torch.where(both, ((out.depth - d).abs() / tol.depth).clamp(max=1.0), torch.zeros_like(d))
    return e + dz[..., 0]


def differ(a, b, tol: PixelTolerances) -> torch.Tensor:
    """[H, W] bool: pixels where two renders of one view differ."""
    da = (a.alpha - b.alpha).abs()[..., 0] > tol.alpha
    dc = (a.rgb - b.rgb).abs().mean(-1) > tol.rgb
    seen = (a.alpha > 0.5) & (b.alpha > 0.5)
    dz = (seen & ((a.depth - b.depth).abs() > tol.depth))[..., 0]
    return da | dc | dz


class LocalComparer:
    """Errors of two models on the pixels where their renders differ, over a set of views of the other state.
    The current model's renders are kept until its labels change (each part tests several neighbours)."""

    def __init__(self, surfels, dqs: torch.Tensor, views: list[tuple[ViewSet, int]], tol: PixelTolerances):
        """``dqs`` [K+1, 8] part motions; ``views``: (ViewSet, view index) pairs."""
        self.surfels, self.dqs, self.views, self.tol = surfels, dqs, views, tol
        self._key: bytes | None = None
        self._renders: list = []

    def _render(self, labels: torch.Tensor) -> list:
        moved = move(self.surfels, *hard_motion(labels, self.dqs))
        return [render_view(moved, vs, i) for vs, i in self.views]

    def __call__(self, labels_a: np.ndarray, labels_b: np.ndarray) -> tuple[float, float, int]:
        """(error of model a, error of model b, pixels) summed over the differing pixels: labels [N] int64."""
        with torch.no_grad():
            key = labels_a.tobytes()
            if key != self._key:
                self._key, self._renders = key, self._render(torch.from_numpy(labels_a).long())
            ea = eb = 0.0
            n = 0
            for oa, ob, (vs, i) in zip(self._renders, self._render(torch.from_numpy(labels_b).long()), self.views):
                m = differ(oa, ob, self.tol)
                k = int(m.sum())
                if k:
                    ea += float(pixel_error(oa, vs, i, self.tol)[m].sum())
                    eb += float(pixel_error(ob, vs, i, self.tol)[m].sum())
                    n += k
        return ea, eb, n


def decision_views(test: ViewSet, train: ViewSet | None, n_train: int) -> list[tuple[ViewSet, int]]:
    """Every held-out view and ``n_train`` evenly spaced train views of the other state."""
    out = [(test, i) for i in range(len(test))]
    if train is not None and n_train > 0 and len(train):
        out += [(train, int(i)) for i in np.unique(np.linspace(0, len(train) - 1, min(n_train, len(train))).round())]
    return out


def neighbours(means: np.ndarray, labels: np.ndarray, k: int, radius: float) -> list[int]:
    """Parts (0 = static included) with a surfel within ``radius`` of one of part ``k``'s surfels."""
    mine = means[labels == k]
    if len(mine) == 0:
        return []
    d, j = cKDTree(means[labels != k]).query(mine, k=1, distance_upper_bound=radius)
    others = labels[labels != k]
    return sorted({int(x) for x in others[j[np.isfinite(d)]]})


def absorb_parts(means: np.ndarray, labels: np.ndarray, touch_radius: float, num_parts: int,
                 errors: Callable[[np.ndarray, np.ndarray], tuple[float, float, int]], tolerance: float,
                 keep_at_least: int = 1) -> tuple[np.ndarray, list[dict], list[int]]:
    """Absorb movable parts into their best touching neighbour, smallest part first, one at a time.

    ``labels`` [N] int64 surfel parts (0 static, 1..K movable; ``num_parts`` = K + 1); ``errors(labels_a,
    labels_b)`` -> (error a, error b, pixels) on the differing pixels. Returns (new labels [N] with the
    absorbed parts' surfels relabelled (part numbers unchanged; absorbed parts left empty), one record per
    part tested, the absorbed parts)."""
    labels = labels.copy()
    counts = np.bincount(labels, minlength=num_parts)
    records, gone = [], []
    for k in sorted(range(1, num_parts), key=lambda p: counts[p]):
        if num_parts - 1 - len(gone) <= keep_at_least:
            break
        rec: dict = {"part": k, "surfels": int(counts[k])}
        best = None
        for j in neighbours(means, labels, k, touch_radius):
            cand = labels.copy()
            cand[labels == k] = j
            ea, eb, n = errors(labels, cand)
            rec.setdefault("candidates", []).append(
                {"into": j, "pixels": n, "error": round(ea, 3), "error_absorbed": round(eb, 3)})
            if n > 0 and eb <= (1.0 + tolerance) * ea and (best is None or eb / max(ea, 1e-12) < best[1]):
                best = (j, eb / max(ea, 1e-12), cand)
        if best is None:
            rec["absorbed"] = False
            cands = rec.get("candidates", [])
            rec["reason"] = ("no neighbour" if not cands else "no view tells" if all(c["pixels"] == 0 for c in cands)
                             else "own motion needed")
        else:
            labels = best[2]
            gone.append(k)
            rec.update(absorbed=True, into=best[0], ratio=round(best[1], 4))
            log.info("EM: part %d (%d surfels) absorbed into part %d: its held-out error there %.3fx",
                     k, counts[k], best[0], best[1])
        records.append(rec)
    return labels, records, gone
