"""How well a rigid motion explains a dynamic cluster, and the greedy choice of the set of motions
(movable parts) that explains all clusters — which is how K is estimated and merged flush parts split.

Each canonical dynamic voxel, moved by a hypothesis T into the other state, is
- supported: it lands on the other state's observed surface (near a point, normals agree, RGB
  directions agree — shading scales a colour, so the direction survives a turn towards the light);
- on static surface: supported, but by a voxel observed in both states, which the static body
  already explains (a drawer slid onto the carcass's flat front) — costs as neutral by default;
- violating: it lands in space the other state's cameras see through (free space);
- neutral: otherwise (occluded or unobserved space; e.g. a closed drawer's hidden sides).
Identity (the static part) is the baseline; a hypothesis is accepted as a movable part when the
voxels it takes over improve by at least ``min_gain`` on average (``split_min_gain`` inside an
already explained cluster), enough of them were violating at identity (the part really moved), it
is at least ``min_part_frac`` of the object, and it newly covers other-state dynamic voxels
numbering ``min_coverage_frac`` of its voxels (a part seen in one state is seen in the other; a
motion that only hides voxels explains nothing). A split inside an explained cluster must not land
where that cluster's part already puts its remaining voxels (``split_colocate_frac``: two bodies cannot
be in one place). Covering other-state dynamic voxels that no part has covered yet earns
``coverage_bonus`` per voxel. The decision log holds every acceptance and,
where the search stopped, the best rejected candidates with the failed criteria.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
    fine: object = field(repr=False)
    """VoxelGrid at half the voxel size over the same region."""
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
class Evaluation:
    """Per-voxel costs of one hypothesis on one cluster."""

    cluster: int
    """Index into the cluster list."""
    T: np.ndarray = field(repr=False)
    """[4, 4] canonical -> other."""
    cost: np.ndarray = field(repr=False)
    """[n] cost per cluster voxel."""
    covers: np.ndarray = field(repr=False)
    """[n] linear id of the other-state dynamic voxel each supported voxel lands on, -1 if none."""
    source: str = ""
    """Which generator proposed it ('fft', 'plane', 'snap')."""


def evaluate(T, pts, normals, colors, other: OtherState, grid, settings) -> tuple[np.ndarray, np.ndarray]:
    """Costs [n] and covered dynamic voxel ids [n] of moving ``pts`` [n, 3] by ``T``."""
    v = grid.size
    y = pts @ T[:3, :3].T + T[:3, 3]  # [n, 3]
    d, j = other.query(y)
    near = d < settings.support_dist * v
    sup = near.copy()
    if normals is not None and other.normals is not None:
        n = normals @ T[:3, :3].T
        sup &= np.abs(np.sum(n * other.normals[j], axis=1)) >= settings.normal_cos
    clash = np.zeros(len(y), dtype=bool)
    if colors is not None and other.colors is not None:
        ok = colour_match(colors, other.colors[j], settings)
        sup &= ok
        clash = near & ~ok
    free = grid.lookup(other.free, y, outside=True).astype(bool)
    cost = np.where(sup, settings.cost_supported, np.where(free, settings.cost_violating, settings.cost_neutral))
    if settings.cost_static is not None and other.on_static is not None:
        cost = np.where(sup & other.on_static[j], settings.cost_static, cost)
    if settings.cost_clash is not None:
        cost = np.where(clash, settings.cost_clash, cost)
    covers = np.where(sup, other.dyn_voxel[j], -1)
    return cost, covers


def colour_match(a: np.ndarray, b: np.ndarray, settings) -> np.ndarray:
    """[n] bool: RGB ``a`` [n, 3] and ``b`` [n, 3] agree (distance and / or direction, see InitSettings)."""
    ok = np.ones(len(a), dtype=bool)
    if settings.color_tol is not None:
        ok &= np.linalg.norm(a - b, axis=1) <= settings.color_tol
    if settings.color_angle_deg is not None:  # direction of the RGB vector: shading-invariant
        nn = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        ok &= np.sum(a * b, axis=1) >= np.cos(np.radians(settings.color_angle_deg)) * np.maximum(nn, 1e-12)
    return ok


@dataclass
class _Part:
    T: np.ndarray
    gain: float
    clusters: list[int]
    source: str


def select_parts(evals: list[Evaluation], identity: list[np.ndarray], centers: list[np.ndarray], grid,
                 settings, relax: float = 1.0, max_parts: int | None = None):
    """Greedy set of movable parts explaining the clusters.

    ``identity[c]`` [n_c] are the identity costs of cluster c, ``centers[c]`` [n_c, 3] its voxel
    centroids. Returns (parts: list of dict(T, gain, clusters, source), labels: list of [n_c] int
    arrays with 0 = static and 1..K = part, log: list of dicts of every acceptance decision,
    final costs: list of [n_c] arrays).
    """
    cur = [c.copy() for c in identity]
    labels = [np.zeros(len(c), dtype=np.int64) for c in identity]
    covered: set[int] = set()
    parts: list[_Part] = []
    total = sum(len(c) for c in identity)
    min_vox = max(settings.min_part_voxels, int(settings.min_part_frac * relax * total))
    decisions: list[dict] = []
    used: set[int] = set()
    while max_parts is None or len(parts) < max_parts:
        recs = [r for e_i, e in enumerate(evals) if e_i not in used
                for r in [_candidate(e_i, e, cur, labels, identity, covered, settings, relax, min_vox)] if r]
        for r in recs:
            if r["ok"] and labels[r["cluster"]].any() and _colocated(evals[r["eval"]], r["sw"], parts, labels, cur,
                                                                       centers, grid, settings):
                r["ok"], r["rejected_for"] = False, r["rejected_for"] + ["colocated"]
        acc = [r for r in recs if r["ok"]]
        if not acc:
            best_rej = sorted(recs, key=lambda r: -r["gain"])[:3]  # evidence: why the search stopped
            decisions.append(dict(stop=True, best_rejected=[{k: v for k, v in r.items() if k not in ("sw", "new_cov")}
                                                            for r in best_rej]))
            break
        r = max(acc, key=lambda r: r["gain"])
        e, sw = evals[r["eval"]], r["sw"]
        used.add(r["eval"])
        k = _merge_target(parts, e, labels, centers, grid, settings)
        if k is None:
            parts.append(_Part(e.T, r["gain"], [e.cluster], e.source))
            k = len(parts)
        else:
            parts[k - 1].gain += r["gain"]
            parts[k - 1].clusters.append(e.cluster)
        cur[e.cluster][sw] = e.cost[sw]
        labels[e.cluster][sw] = k
        covered |= r["new_cov"]
        decisions.append(dict(part=int(k), **{k_: v for k_, v in r.items() if k_ not in ("sw", "new_cov", "ok", "eval")}))
    return [p.__dict__ for p in parts], labels, decisions, cur


def _candidate(e_i, e: Evaluation, cur, labels, identity, covered, settings, relax, min_vox) -> dict | None:
    """The acceptance record of hypothesis ``e`` against the current explanation (None when it takes
    over too few voxels to be considered)."""
    c = e.cluster
    sw = e.cost < cur[c] - 1e-9  # [n] voxels it would take over
    n_sw = int(sw.sum())
    split = bool(labels[c].any())
    if n_sw < min_vox or (split and n_sw < settings.split_min_frac * relax * len(cur[c])):
        return None
    new_cov = set(np.unique(e.covers[sw & (e.covers >= 0)]).tolist()) - covered
    gain = float((cur[c] - e.cost)[sw].sum()) + settings.coverage_bonus * len(new_cov)
    moved = float(np.mean(identity[c][sw] >= settings.cost_violating))
    g_min = settings.split_min_gain if split else settings.min_gain
    why = [w for w, bad in (("gain", gain / n_sw < g_min * relax), ("moved", moved < settings.min_moved_frac * relax),
                            ("coverage", len(new_cov) < settings.min_coverage_frac * relax * n_sw)) if bad]
    return dict(eval=e_i, ok=not why, sw=sw, new_cov=new_cov, cluster=int(c), gain=round(gain, 2), voxels=n_sw,
                gain_per_voxel=round(gain / n_sw, 3), moved_frac=round(moved, 3), new_coverage=len(new_cov),
                source=e.source, rejected_for=why)


def _colocated(e: Evaluation, sw: np.ndarray, parts, labels, cur, centers, grid, settings) -> bool:
    """A split candidate lands where the part it splits from already puts other voxels: at least
    ``split_colocate_frac`` of the voxels it takes over are voxels that part's motion did not contradict
    and that the candidate lands on observed surface within 1.5 voxels of where the part lands the
    supported voxels it keeps and the candidate cannot support (``cur`` [n] the current costs)."""
    if settings.split_colocate_frac <= 0 or not sw.any():
        return False
    from scipy.spatial import cKDTree

    c = e.cluster
    lab = labels[c]
    pts = centers[c]  # [n, 3]
    # [n] what the existing parts keep, land on observed surface, and the candidate cannot land there too
    # (a drawer's long side slid by a neighbour's pull still lands on itself: one body, not two)
    held = ~sw & (cur[c] <= settings.cost_supported) & (e.cost > settings.cost_supported)
    mine = [pts[(lab == k) & held] @ parts[k - 1].T[:3, :3].T + parts[k - 1].T[:3, 3]
            for k in np.unique(lab[lab > 0])]
    mine = np.concatenate(mine) if mine else np.zeros((0, 3))
    # what the candidate newly lands on surface although the part's motion did not contradict it (a
    # voxel violating under the part's motion needs another motion: that is a real split)
    claimed = sw & (e.cost <= settings.cost_supported) & (cur[c] < settings.cost_violating)
    if len(mine) == 0 or not claimed.any():
        return False
    moved = pts[claimed] @ e.T[:3, :3].T + e.T[:3, 3]
    d, _ = cKDTree(mine).query(moved, k=1, distance_upper_bound=1.5 * grid.size)
    return float(np.isfinite(d).sum()) / float(sw.sum()) >= settings.split_colocate_frac


def _merge_target(parts, e: Evaluation, labels, centers, grid, settings) -> int | None:
    """1-based index of an existing part with (nearly) the same motion adjacent to ``e``'s voxels."""
    from gear.init.clusters import min_distance
    from gear.init.registration import transform_distance

    pts = centers[e.cluster]
    for k, p in enumerate(parts, start=1):
        if transform_distance(p.T, e.T, pts) > settings.merge_motion * grid.size:
            continue
        mine = np.concatenate([centers[c][labels[c] == k] for c in p.clusters] + [np.zeros((0, 3))])
        if min_distance(pts, mine) <= settings.merge_gap * grid.size:
            return k
    return None
