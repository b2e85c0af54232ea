"""The greedy choice of the set of motions (movable parts) that explains all dynamic clusters — which is
how K is estimated — and the re-search on the residual of explained clusters that splits merged flush
parts.

A hypothesis (gear.init.scoring) is accepted as a movable part when the voxels it takes over improve
by at least ``accept.min_gain`` on average (``split.min_gain`` inside an already explained cluster),
enough of them were violating at identity (the part really moved), it is at least
``accept.min_part_frac`` of the object, and it newly covers other-state dynamic voxels numbering
``accept.min_coverage_frac`` of its voxels (a part seen in one state is seen in the other; a motion
that only hides voxels explains nothing). A split inside an explained cluster must not land where that
cluster's part already puts its remaining voxels (``split.colocate_frac``: two bodies cannot be in one
place). Covering other-state dynamic voxels that no part has covered yet earns ``costs.coverage_bonus``
per voxel. The decision log holds every acceptance and, where the search stopped, the best rejected
candidates with the failed criteria.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from gear.init import hypotheses as hyp
from gear.init.clusters import min_distance
from gear.init.registration import transform_distance
from gear.init.scoring import ClusterPoints, Hypothesis
from gear.init.settings import InitSettings
from gear.init.voxels import VoxelGrid
from gear.maths import classify_motion

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DynamicCluster:
    """One dynamic component of the canonical state as the search and the selection see it."""

    rows: np.ndarray = field(repr=False)
    """[n] int64 rows of the component's voxels among the canonical state's occupied voxels."""
    voxels: ClusterPoints = field(repr=False)
    """The voxels' centroids [n, 3], normals and colours."""
    identity: np.ndarray = field(repr=False)
    """[n] cost of each voxel left static (the baseline every hypothesis must beat)."""


@dataclass(frozen=True)
class Part:
    """One accepted movable part."""

    T: np.ndarray = field(repr=False)
    """[4, 4] canonical -> other motion (of the first hypothesis accepted for it)."""
    gain: float
    """Summed gain of the hypotheses merged into it (each rounded to 0.01, as logged and compared)."""
    clusters: tuple[int, ...]
    """Clusters (indices) it takes voxels from, in the order they were added."""
    source: str
    """How its first hypothesis was found (gear.init.scoring.Hypothesis.source)."""


@dataclass(frozen=True)
class Verdict:
    """The acceptance record of one hypothesis against the current explanation."""

    index: int
    """Index of the hypothesis in the list searched."""
    takes: np.ndarray = field(repr=False)
    """[n] bool: the cluster's voxels it would take over (lower cost than now)."""
    new_cov: frozenset[int] = field(repr=False)
    """Linear ids of other-state dynamic voxels it covers that no part covers yet."""
    cluster: int
    """Index of its cluster."""
    gain: float
    """Cost saving on the voxels it takes over plus the coverage bonus, rounded to 0.01."""
    voxels: int
    """Number of voxels it takes over."""
    gain_per_voxel: float
    """``gain / voxels``, rounded to 0.001."""
    moved_frac: float
    """Share of the voxels it takes over that violate free space when left static, rounded to 0.001."""
    new_coverage: int
    """``len(new_cov)``."""
    source: str
    """The hypothesis's source."""
    rejected_for: tuple[str, ...]
    """Failed criteria ('gain', 'moved', 'coverage', 'colocated'); empty when acceptable."""
    displacement: float = 0.0
    """Mean displacement of the voxels it takes over, as a fraction of the object's diagonal (rounded to
    0.001): the shorter of two tied slides is the part (``accept.slide_tie``)."""

    @property
    def ok(self) -> bool:
        return not self.rejected_for

    def record(self) -> dict:
        """The JSON-able log entry (without the voxel masks)."""
        return dict(eval=self.index, ok=self.ok, **self._fields())

    def accepted(self, part: int) -> dict:
        """The log entry of its acceptance as (or into) ``part`` (1-based)."""
        return dict(part=int(part), **self._fields())

    def _fields(self) -> dict:
        return dict(cluster=self.cluster, gain=self.gain, voxels=self.voxels, gain_per_voxel=self.gain_per_voxel,
                    moved_frac=self.moved_frac, new_coverage=self.new_coverage, source=self.source,
                    rejected_for=list(self.rejected_for), displacement=self.displacement)


@dataclass(frozen=True)
class Selection:
    """The chosen parts and what they leave of every cluster."""

    parts: tuple[Part, ...]
    """Accepted parts; part k (1-based) is ``parts[k - 1]``."""
    labels: tuple[np.ndarray, ...] = field(repr=False)
    """Per cluster [n_c] int64: 0 = static, 1..K = part."""
    decisions: list[dict]
    """Log of every acceptance and, where the search stopped, the best rejected candidates."""
    costs: tuple[np.ndarray, ...] = field(repr=False)
    """Per cluster [n_c] final voxel costs under the chosen parts."""


def select_parts(hyps: list[Hypothesis], identity: list[np.ndarray], centers: list[np.ndarray], grid: VoxelGrid,
                 settings: InitSettings, relax: float = 1.0, max_parts: int | None = None) -> Selection:
    """Greedy set of movable parts explaining the clusters.

    ``identity[c]`` [n_c] are the identity costs of cluster c, ``centers[c]`` [n_c, 3] its voxel
    centroids; ``relax`` scales the acceptance thresholds (< 1: easier).
    """
    a = settings.accept
    cur = [c.copy() for c in identity]
    labels = [np.zeros(len(c), dtype=np.int64) for c in identity]
    covered: set[int] = set()
    parts: list[Part] = []
    total = sum(len(c) for c in identity)
    min_vox = max(a.min_part_voxels, int(a.min_part_frac * relax * total))
    decisions: list[dict] = []
    used: set[int] = set()
    diag = grid.size / settings.grid.voxel_frac  # the object's diagonal
    while max_parts is None or len(parts) < max_parts:
        recs = [r for e_i, e in enumerate(hyps) if e_i not in used
                for r in [_verdict(e_i, e, cur, labels, identity, covered, settings, relax, min_vox, centers,
                                   diag)] if r]
        recs = [dataclasses.replace(r, rejected_for=r.rejected_for + ("colocated",))
                if r.ok and labels[r.cluster].any()
                and _colocated(hyps[r.index], r.takes, parts, labels, cur, centers, grid, settings) else r
                for r in recs]
        acc = [r for r in recs if r.ok]
        if not acc:
            best_rej = sorted(recs, key=lambda r: -r.gain)[:3]  # evidence: why the search stopped
            decisions.append(dict(stop=True, best_rejected=[r.record() for r in best_rej]))
            break
        r = _shortest_tied_slide(max(acc, key=lambda r: r.gain), acc, hyps, settings)
        e, sw = hyps[r.index], r.takes
        used.add(r.index)
        k = _merge_target(parts, e, labels, centers, grid, settings)
        if k is None:
            parts.append(Part(e.T, r.gain, (e.cluster,), e.source))
            k = len(parts)
        else:
            p = parts[k - 1]
            parts[k - 1] = dataclasses.replace(p, gain=p.gain + r.gain, clusters=p.clusters + (e.cluster,))
        cur[e.cluster][sw] = e.cost[sw]
        labels[e.cluster][sw] = k
        covered |= r.new_cov
        decisions.append(r.accepted(k))
    return Selection(tuple(parts), tuple(labels), decisions, tuple(cur))


def _jaccard(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


def _shortest_tied_slide(best: Verdict, acc: list[Verdict], hyps: list[Hypothesis],
                         settings: InitSettings) -> Verdict:
    """``best``, or, when it is a slide (``gear.maths.classify_motion``), the shortest slide of the same
    cluster at most half as long that takes over mostly the same voxels (Jaccard >= 0.8) with a gain within
    ``accept.slide_tie`` of it. Two identical fronts side by side both explain a pulled drawer: its own short
    pull and a long slide onto its neighbour's front tie, and the pull is the part (a neighbour that moved
    the same way makes the long slide look a shade better)."""
    tie, below = settings.accept.slide_tie, np.radians(settings.prismatic_below_deg)

    def slide(v: Verdict) -> bool:
        return classify_motion(hyps[v.index].T, below) == "prismatic"

    if tie <= 0 or not slide(best):
        return best
    tied = [q for q in acc if q.cluster == best.cluster and slide(q)
            and q.displacement <= 0.5 * best.displacement  # another motion, not a polish of the same one
            and q.gain >= (1.0 - tie) * best.gain and _jaccard(q.takes, best.takes) >= 0.8]
    return min(tied, key=lambda q: (q.displacement, -q.gain)) if tied else best


def _verdict(e_i: int, e: Hypothesis, cur, labels, identity, covered: set[int], settings: InitSettings,
             relax: float, min_vox: int, centers, diag: float) -> Verdict | None:
    """The acceptance record of hypothesis ``e`` against the current explanation (None when it takes
    over too few voxels to be considered); ``centers[c]`` [n_c, 3] voxel centres, ``diag`` the object's
    diagonal (the grid's voxel size over its fraction)."""
    a, sp = settings.accept, settings.split
    c = e.cluster
    sw = e.cost < cur[c] - 1e-9  # [n] voxels it would take over
    n_sw = int(sw.sum())
    split = bool(labels[c].any())
    if n_sw < min_vox or (split and n_sw < sp.min_frac * relax * len(cur[c])):
        return None
    new_cov = frozenset(np.unique(e.covers[sw & (e.covers >= 0)]).tolist()) - covered
    gain = float((cur[c] - e.cost)[sw].sum()) + settings.costs.coverage_bonus * len(new_cov)
    moved = float(np.mean(identity[c][sw] >= settings.costs.violating))
    g_min = sp.min_gain if split else a.min_gain
    why = tuple(w for w, bad in (("gain", gain / n_sw < g_min * relax), ("moved", moved < a.min_moved_frac * relax),
                                 ("coverage", len(new_cov) < a.min_coverage_frac * relax * n_sw)) if bad)
    pts = centers[c][sw]  # [n_sw, 3]
    disp = float(np.linalg.norm(pts @ e.T[:3, :3].T + e.T[:3, 3] - pts, axis=1).mean()) / max(diag, 1e-12)
    return Verdict(e_i, sw, new_cov, int(c), round(gain, 2), n_sw, round(gain / n_sw, 3), round(moved, 3),
                   len(new_cov), e.source, why, round(disp, 3))


def _colocated(e: Hypothesis, sw: np.ndarray, parts: list[Part], labels, cur, centers, grid: VoxelGrid,
               settings: InitSettings) -> bool:
    """A split candidate lands where the part it splits from already puts other voxels: at least
    ``split.colocate_frac`` of the voxels it takes over are voxels that part's motion did not contradict
    and that the candidate lands on observed surface within 1.5 voxels of where the part lands the
    supported voxels it keeps and the candidate cannot support (``cur`` [n] the current costs)."""
    costs = settings.costs
    if settings.split.colocate_frac <= 0 or not sw.any():
        return False
    c = e.cluster
    lab = labels[c]
    pts = centers[c]  # [n, 3]
    # [n] what the existing parts keep, land on observed surface, and the candidate cannot land there too
    # (a drawer's long side slid by a neighbour's pull still lands on itself: one body, not two)
    held = ~sw & (cur[c] <= costs.supported) & (e.cost > costs.supported)
    mine = [pts[(lab == k) & held] @ parts[k - 1].T[:3, :3].T + parts[k - 1].T[:3, 3]
            for k in np.unique(lab[lab > 0])]
    mine = np.concatenate(mine) if mine else np.zeros((0, 3))
    # what the candidate newly lands on surface although the part's motion did not contradict it (a
    # voxel violating under the part's motion needs another motion: that is a real split)
    claimed = sw & (e.cost <= costs.supported) & (cur[c] < costs.violating)
    if len(mine) == 0 or not claimed.any():
        return False
    moved = pts[claimed] @ e.T[:3, :3].T + e.T[:3, 3]
    d, _ = cKDTree(mine).query(moved, k=1, distance_upper_bound=1.5 * grid.size)
    return float(np.isfinite(d).sum()) / float(sw.sum()) >= settings.split.colocate_frac


def _merge_target(parts: list[Part], e: Hypothesis, labels, centers, grid: VoxelGrid,
                  settings: InitSettings) -> int | None:
    """1-based index of an existing part with (nearly) the same motion adjacent to ``e``'s voxels."""
    pts = centers[e.cluster]
    for k, p in enumerate(parts, start=1):
        if transform_distance(p.T, e.T, pts) > settings.accept.merge_motion * grid.size:
            continue
        mine = np.concatenate([centers[c][labels[c] == k] for c in p.clusters] + [np.zeros((0, 3))])
        if min_distance(pts, mine) <= settings.accept.merge_gap * grid.size:
            return k
    return None


def select_with_splits(ctx: hyp.SearchContext, hyps: list[Hypothesis], clusters: list[DynamicCluster],
                       canon_pts: np.ndarray, inverse: np.ndarray, num_parts: int | None,
                       degraded: list[str]) -> Selection:
    """Greedy part selection, re-searching motions on the residual of explained clusters (flush parts).

    ``canon_pts`` [N, 3] the canonical input points, ``inverse`` [N] each one's voxel row (-1: none);
    a relaxed selection when fewer than the requested ``num_parts`` pass is noted in ``degraded``."""
    s = ctx.settings
    identity = [c.identity for c in clusters]
    centers = [c.voxels.points for c in clusters]
    for rnd in range(s.split.rounds + 1):
        sel = select_parts(hyps, identity, centers, ctx.grid, s, max_parts=num_parts)
        if rnd == s.split.rounds:
            break
        new = []
        for ci, (lab, c) in enumerate(zip(sel.labels, sel.costs)):
            if lab.any():
                new += _split_hypotheses(ctx, ci, clusters[ci], c, canon_pts, inverse, rnd)
        if not new:
            break
        hyps = hyps + new
    if num_parts is not None and len(sel.parts) < num_parts:
        msg = f"only {len(sel.parts)} of the requested {num_parts} parts pass the thresholds; relaxed them 4x"
        log.warning(msg)
        degraded.append(msg)
        sel = select_parts(hyps, identity, centers, ctx.grid, s, relax=0.25, max_parts=num_parts)
    return sel


def _split_hypotheses(ctx: hyp.SearchContext, ci: int, cl: DynamicCluster, cost: np.ndarray, canon_pts: np.ndarray,
                      inverse: np.ndarray, rnd: int) -> list[Hypothesis]:
    """Hypotheses searched on the residual of explained cluster ``ci`` (``cost`` [n] its current voxel
    costs), evaluated on the whole cluster; none when the residual is too small."""
    s = ctx.settings
    # moved voxels no accepted motion lands on observed surface (still violating, or only hidden:
    # e.g. a second door on the same hinge side, over-rotated into the body by the first's motion)
    resid = (cost > s.costs.supported) & (cl.identity >= s.costs.violating)
    n_min = max(s.accept.min_part_voxels, s.split.min_frac * len(cost))
    if resid.sum() < n_min:
        return []
    far = _away_from_support(cl.voxels.points, resid, cost <= s.costs.supported, s.split.clearance * ctx.grid.size)
    if far.sum() >= n_min:  # the unsupported far side of an explained part is not a new part
        resid = far
    raw = canon_pts[np.isin(inverse, cl.rows[resid])]
    return [dataclasses.replace(e, source=e.source + f"+split{rnd + 1}")
            for e in hyp.hypotheses(ctx, ci, cl.voxels.take(resid), cl.voxels, raw[: s.icp.points])]


def _away_from_support(pts: np.ndarray, resid: np.ndarray, supported: np.ndarray, dist: float) -> np.ndarray:
    """[n] bool: residual voxels farther than ``dist`` from every supported voxel of the cluster."""
    if not supported.any() or dist <= 0:
        return resid
    out = resid.copy()
    out[resid] = cKDTree(pts[supported]).query(pts[resid], k=1)[0] > dist
    return out
