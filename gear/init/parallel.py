"""Parallel slides: one dynamic cluster re-read as several parts sliding along one axis by their own lengths.

Drawers pulled out of a stack touch and make one dynamic component. The greedy selection
(gear.init.selection) scores one motion at a time on the whole component, so a single motion that puts
most of the component in unobserved space (a quarter turn of all the pulled drawers into the carcass)
beats each drawer's own pull, which lands only that drawer's front on observed surface; and a split
inside an explained component must then gain ``split.min_gain`` per voxel over that motion, which a
pull that turns neutral landings into supported ones cannot.

Here the comparison is made between whole explanations of the component instead. Along the object's axis
that the component's best slide hypothesis runs along, the component is cut into columns along the axis (a
rigid body sliding along it moves every column it holds by the same length); each column's cost is scanned
over slide lengths one voxel apart, and lengths are added greedily (facility location over columns: each
column takes the cheapest chosen length), each only when the columns it takes save ``parallel.min_gain``
per voxel, then refined by alternating assignment and per-group best length; columns no chosen length tells
apart take the length of the nearest decided column. Each length's voxels are cut into connected bodies,
and a body that does not earn its own length joins a touching one. The reading replaces the component's
parts when it has more parts and a lower total cost (voxel costs minus the coverage bonus per landing on
other-state dynamic surface) than the selection's by ``parallel.margin`` of the selection's gain.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from gear.init import hypotheses as hyp, scoring
from gear.init.hypotheses import SearchContext, nearest_axis, on_axes
from gear.init.selection import DynamicCluster, Part, Selection
from gear.maths import classify_motion, joint_transform

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Reading:
    """One component read as parallel slides."""

    axis: np.ndarray = field(repr=False)
    """[3] unit slide direction (canonical -> other)."""
    lengths: tuple[float, ...]
    """Slide length of each body (scene units; a turned body's translation length), one per body."""
    body: np.ndarray = field(repr=False)
    """[n] int64 body of each voxel of the component (0-based)."""
    cost: np.ndarray = field(repr=False)
    """[n] voxel cost under its body's slide (gear.init.scoring.evaluate)."""
    total: float
    """Summed voxel cost minus the coverage bonus of every supported landing on other-state dynamic surface."""


def effective(cost: np.ndarray, covers: np.ndarray, bonus: float) -> np.ndarray:
    """[n] voxel cost minus ``bonus`` where the voxel lands on other-state dynamic surface (``covers`` >= 0)."""
    return cost - bonus * (covers >= 0)


def columns(points: np.ndarray, axis: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Column of each point ``points`` [n, 3]: cells of edge ``size`` in the plane normal to ``axis``.
    Returns ([n] int64 column, [C, 2] int64 cell of each column)."""
    a = np.argsort(np.abs(axis))[:2]  # the two world axes farthest from it span the plane with it
    W = np.eye(3)[a] - np.outer(np.eye(3)[a] @ axis, axis)  # [2, 3]
    W /= np.linalg.norm(W, axis=1, keepdims=True)
    cells, col = np.unique(np.floor(points @ W.T / size).astype(np.int64), axis=0, return_inverse=True)
    return col.reshape(-1), cells


def untie(Cm: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """[C] group of each column given ``Cm`` [K, C] its cost under each chosen length and ``cells`` [C, 2] its
    cell: the cheapest length, and where several tie (no landing tells them apart: a front's edge that
    lands out of sight either way, a side wall), the length of the nearest column that is decided among
    the tied ones; a rigid body holds its columns together."""
    best = Cm.min(0)
    tied = Cm <= best[None] + 1e-9  # [K, C]
    grp = np.argmin(Cm, 0)
    sure = tied.sum(0) == 1
    if sure.all() or not sure.any():
        return grp
    tree = cKDTree(cells[sure])
    k = min(16, int(sure.sum()))
    _, nn = tree.query(cells[~sure], k=k)
    nn = np.asarray(nn).reshape(int((~sure).sum()), k)
    sure_grp = grp[sure]
    for i, c in enumerate(np.flatnonzero(~sure)):
        for j in nn[i]:
            if tied[sure_grp[j], c]:
                grp[c] = sure_grp[j]
                break
    return grp


def _refined(Cc: np.ndarray, chosen: list[int], iters: int, min_sep: int) -> list[int] | None:
    """``chosen`` lengths refined by alternating column assignment and per-group best length; None when the
    refinement runs two of them within ``min_sep`` - 1 steps of each other (no new body)."""
    for _ in range(iters):
        grp = np.argmin(Cc[chosen], 0)
        new = [int(np.argmin(Cc[:, grp == j].sum(1))) if (grp == j).any() else chosen[j] for j in range(len(chosen))]
        if new == chosen:
            break
        chosen = new
    ok = all(abs(a - b) >= min_sep for i, a in enumerate(chosen) for b in chosen[i + 1:])
    return chosen if ok else None


def choose_lengths(Cc: np.ndarray, nv: np.ndarray, min_gain: float, min_voxels: int, max_lengths: int,
                   iters: int, min_sep: int = 2, tries: int = 8) -> tuple[list[int], np.ndarray]:
    """Greedy facility location over columns. ``Cc`` [T, C] the cost of column c slid by the t-th length (the
    lengths one voxel apart), ``nv`` [C] the voxels per column. Starts from the best single length; adds the
    length whose columns (those it makes cheaper) save the most, while they save ``min_gain`` per voxel and
    hold ``min_voxels``; refines by alternating assignment and per-group best length. Lengths the
    refinement leaves within ``min_sep`` - 1 steps of each other are one length (a body's landing aliased
    onto two voxel layers): such a candidate is passed over for the next (``tries`` per step); one next to
    a compromise length can still part it (the compromise moves to its own body's length). Returns (chosen
    length indices, [C] group of each column)."""
    chosen = [int(np.argmin(Cc.sum(1)))]
    while len(chosen) < max_lengths:
        cur = Cc[chosen].min(0)  # [C]
        save = np.maximum(cur[None] - Cc, 0.0)  # [T, C]
        added = None
        for k in np.argsort(-save.sum(1), kind="stable")[:tries]:
            took = save[k] > 0
            n = int(nv[took].sum())
            if n < min_voxels or save[k].sum() < min_gain * n:
                break  # candidates come by saving: the search stops at the first that fails the test
            added = _refined(Cc, chosen + [int(k)], iters, min_sep)
            if added is not None:
                break
        if added is None:
            break
        chosen = added
    grp = np.argmin(Cc[chosen], 0)
    keep = [j for j in range(len(chosen)) if nv[grp == j].sum() > 0]
    chosen = [chosen[j] for j in keep]
    return chosen, np.argmin(Cc[chosen], 0)


def bodies(idx: np.ndarray, group: np.ndarray, min_voxels: int) -> np.ndarray:
    """[n] int64 body of each voxel: the 26-connected pieces of each ``group`` [n] on voxel indices ``idx``
    [n, 3]; pieces under ``min_voxels`` join the nearest larger piece (of any group). Numbered 0..B-1."""
    lo = idx.min(0)
    shape = tuple(idx.max(0) - lo + 1)
    body = np.full(len(idx), -1, dtype=np.int64)
    nb = 0
    for g in np.unique(group):
        m = group == g
        vol = np.zeros(shape, dtype=bool)
        q = idx[m] - lo
        vol[q[:, 0], q[:, 1], q[:, 2]] = True
        lab, n = ndimage.label(vol, structure=np.ones((3, 3, 3), dtype=bool))
        body[m] = lab[q[:, 0], q[:, 1], q[:, 2]] - 1 + nb
        nb += n
    sizes = np.bincount(body, minlength=nb)
    big = sizes >= min_voxels
    if not big.any():
        return np.zeros(len(idx), dtype=np.int64)
    small = ~big[body]
    if small.any():
        _, j = cKDTree(idx[~small]).query(idx[small], k=1)
        body[small] = body[~small][j]
    _, body = np.unique(body, return_inverse=True)
    return body.reshape(-1)


def join_indifferent(idx: np.ndarray, body: np.ndarray, length: np.ndarray, eff: np.ndarray,
                     min_gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Bodies that do not earn their own length join a touching body. ``idx`` [n, 3] voxel indices,
    ``body`` [n] body of each voxel, ``length`` [B] each body's length index into ``eff`` [T, n] (voxel
    costs per scanned length). Smallest first, a body that would cost less than ``min_gain`` more per voxel
    that the two lengths tell apart under a touching body's length joins the cheapest such neighbour
    (columns that no length tells apart, e.g. a drawer's inside seen through its open top, fall to
    whichever length came first). Returns (body [n] renumbered 0..B'-1, length [B'])."""
    tree = cKDTree(idx)
    body, length = body.copy(), list(length)
    while True:
        nb = int(body.max()) + 1
        sizes = np.bincount(body, minlength=nb)
        joined = False
        for b in np.argsort(sizes, kind="stable"):
            m = body == b
            if not m.any():
                continue
            near = np.unique(body[np.concatenate(tree.query_ball_point(idx[m], r=1.75)).astype(np.int64)])
            mine = eff[length[b], m]  # [m]
            extra = []
            for q in near:
                if q != b:
                    other = eff[length[q], m]
                    # the saving per voxel that tells the two lengths apart
                    extra.append((float((other - mine).sum()), int(np.sum(np.abs(other - mine) > 1e-9)), int(q)))
            if extra:
                d, n_diff, q = min(extra)
                if d < min_gain * max(n_diff, 1):
                    body[m] = q
                    joined = True
                    break
        if not joined:
            break
    used, body = np.unique(body, return_inverse=True)
    return body.reshape(-1), np.array([length[u] for u in used])


def slide_direction(hyps: list[scoring.Hypothesis], ci: int, ctx: SearchContext) -> np.ndarray | None:
    """[3] the direction of cluster ``ci``'s best slide hypothesis (lowest summed cost), on the object's
    axis it runs along; None when it has none along an axis. The bodies slide the way the cluster's own
    motion search found something sliding (not along any other of the object's directions)."""
    s = ctx.settings
    below = np.radians(s.prismatic_below_deg)
    slides = [h for h in hyps if h.cluster == ci and classify_motion(h.T, below) == "prismatic"
              and np.linalg.norm(h.T[:3, 3]) > ctx.grid.size and on_axes(h.T[:3, 3], ctx.axes, s.search.axis_snap_deg)]
    if not slides:
        return None
    t = min(slides, key=lambda h: float(h.cost.sum())).T[:3, 3]
    u = nearest_axis(t / np.linalg.norm(t), [np.asarray(a, dtype=np.float64) for a in ctx.axes])
    return u / np.linalg.norm(u)


def read(ctx: SearchContext, cl: DynamicCluster, min_voxels: int, u: np.ndarray) -> Reading | None:
    """The parallel-slide reading of cluster ``cl`` along direction ``u`` [3] (canonical -> other), or None
    when the cluster is too small, it gives fewer than two bodies, or it needs ``parallel.max_lengths``
    lengths (a turning door fits better the more strips it is cut into, each slid a little further: graded
    lengths up to the cap are no set of bodies)."""
    s, g = ctx.settings, ctx.grid
    p = s.parallel
    pts = cl.voxels.points  # [n, 3]
    if len(pts) < 2 * min_voxels:
        return None
    diag = g.size / s.grid.voxel_frac
    ts = np.arange(1, int(p.reach * diag / g.size) + 1) * g.size  # [T] lengths scanned
    raw, eff = [], []
    for t in ts:
        T = np.eye(4)
        T[:3, 3] = t * u
        c, cov = scoring.evaluate(T, cl.voxels, ctx.other, g, s.support, s.costs)
        raw.append(c)
        eff.append(effective(c, cov, s.costs.coverage_bonus))
    raw, eff = np.array(raw), np.array(eff)  # [T, n]
    col, cells = columns(pts, u, g.size)  # [n], [C, 2]
    nc = len(cells)
    Cc = np.stack([np.bincount(col, e, nc) for e in eff])  # [T, C]
    nv = np.bincount(col, minlength=nc)
    chosen, _ = choose_lengths(Cc, nv, p.min_gain, min_voxels, p.max_lengths, p.refine_iters,
                               p.min_separation)
    if len(chosen) < 2 or len(chosen) >= p.max_lengths:
        return None  # one body, or lengths graded up to the cap: a turning panel cut into strips, not bodies
    grp = untie(Cc[chosen], cells)
    group = grp[col]  # [n] length group of each voxel
    idx = g.index(pts)  # [n, 3] voxel indices
    body = bodies(idx, group, min_voxels)
    nb = int(body.max()) + 1
    # each body keeps the length its voxels' columns chose most (small pieces joined a neighbour)
    major = np.array([np.bincount(group[body == b], minlength=len(chosen)).argmax() for b in range(nb)])
    body, t_of = join_indifferent(idx, body, np.array(chosen)[major], eff, p.min_gain)  # t_of [B]
    nb = int(body.max()) + 1
    t_idx = t_of[body]  # [n] scanned-length index of each voxel
    cost = raw[t_idx, np.arange(len(pts))]
    total = float(eff[t_idx, np.arange(len(pts))].sum())
    if nb < 2:
        return None
    return Reading(u, tuple(float(ts[k]) for k in t_of), body, cost, total)


def turn_bodies(ctx: SearchContext, ci: int, cl: DynamicCluster, r: Reading, raw_of,
                kept: list[np.ndarray]) -> tuple[list, list, Reading]:
    """Each body of reading ``r`` searched again on its own (gear.init.hypotheses, rotations included): a
    door beside a pulled drawer is one component with it, and the slide scan can only give the door a slide.
    A body keeps its slide unless one of the motions ``kept`` (the selection's for this cluster) or of the
    earlier turned bodies saves ``parallel.min_gain`` per voxel over it (the selection's compromise for a
    stack of drawers fits a body a little better than its slide when the slide is a voxel off), and takes
    its own turn only when that saves as much over all of them (as a split must: a strip of one door fits
    its own turn a little better than the door's). Bodies that take the same motion are one body.
    ``raw_of(mask)``: the input points of the cluster's voxels in ``mask`` [n]. Returns (motion [4, 4] per
    body, source per body, the reading with the new bodies, voxel costs and total)."""
    s = ctx.settings
    bonus, cost, body = s.costs.coverage_bonus, r.cost.copy(), r.body.copy()
    eff = np.zeros(len(cost))  # [n] effective voxel cost under each voxel's motion

    def evaluate(T, vox):  # (effective costs, raw costs) of the voxels ``vox`` moved by ``T``
        c, cov = scoring.evaluate(T, vox, ctx.other, ctx.grid, s.support, s.costs)
        return effective(c, cov, bonus), c

    pool = [(T, "parallel-kept") for T in kept]  # motions a body may share: [4, 4] and its source
    owner = [None] * len(pool)  # the body that holds each pool motion (None: none yet)
    chosen = []  # per body: (motion [4, 4], source), or None when it joined an earlier body
    for b, t in enumerate(r.lengths):
        m = body == b
        vox = cl.voxels.take(m)
        T = joint_transform("prismatic", r.axis, r.axis, t)
        e_s, c_s = evaluate(T, vox)
        shared = [evaluate(Tp, vox) for Tp, _ in pool]
        k = int(np.argmin([e.sum() for e, _ in shared])) if shared else -1
        best = min([e_s.sum()] + [e.sum() for e, _ in shared])
        turns = [(effective(h.cost, h.covers, bonus), h) for h in hyp.hypotheses(
            ctx, ci, vox, vox, raw_of(m)[: s.icp.points])
            if classify_motion(h.T, np.radians(s.prismatic_below_deg)) == "revolute"]
        turn = min(turns, key=lambda x: float(x[0].sum()), default=None)
        if turn is not None and turn[0].sum() < best - s.parallel.min_gain * m.sum():
            log.info("coarse init: parallel body %d of cluster %d turns (cost %.1f -> %.1f)", b, ci, best, turn[0].sum())
            eff[m], cost[m] = turn[0], turn[1].cost
            chosen.append((turn[1].T, "parallel-turn"))
            pool.append(chosen[-1])
            owner.append(b)
        elif k >= 0 and shared[k][0].sum() < e_s.sum() - s.parallel.min_gain * m.sum():
            eff[m], cost[m] = shared[k]
            if owner[k] is None:
                owner[k] = b
                chosen.append(pool[k])
            else:  # the motion an earlier body holds: one body
                body[m] = owner[k]
                chosen.append(None)
        else:
            eff[m], cost[m] = e_s, c_s
            chosen.append((T, "parallel-slide"))
    keep = [b for b, c in enumerate(chosen) if c is not None]
    new_id = np.full(len(chosen), -1, dtype=np.int64)
    new_id[keep] = np.arange(len(keep))
    lengths = tuple(float(np.linalg.norm(chosen[b][0][:3, 3])) for b in keep)
    return [chosen[b][0] for b in keep], [chosen[b][1] for b in keep], dataclasses.replace(
        r, lengths=lengths, body=new_id[body], cost=cost, total=float(eff.sum()))


def current_total(cl: DynamicCluster, lab: np.ndarray, parts: tuple[Part, ...], ctx: SearchContext) -> float:
    """The selection's total cost of cluster ``cl`` (labels ``lab`` [n], 0 = static), as ``Reading.total``."""
    s = ctx.settings
    out = cl.identity.astype(np.float64).copy()
    for k in np.unique(lab[lab > 0]):
        m = lab == k
        c, cov = scoring.evaluate(parts[k - 1].T, cl.voxels.take(m), ctx.other, ctx.grid, s.support, s.costs)
        out[m] = effective(c, cov, s.costs.coverage_bonus)
    return float(out.sum())


def prefer_parallel(ctx: SearchContext, sel: Selection, clusters: list[DynamicCluster], hyps: list[scoring.Hypothesis],
                    min_voxels: int, max_parts: int | None = None, raw_of=None) -> Selection:
    """``sel`` with each explained cluster whose parallel-slide reading has more parts and costs less (by
    ``parallel.margin`` of the selection's gain there) re-read that way, never to more than ``max_parts``
    parts in all (a given K); ``min_voxels`` the smallest body. With ``raw_of(cluster, mask)`` (the input
    points of a cluster's voxels) each body may also turn (``turn_bodies``). The decision log gets one
    record per cluster tried."""
    p = ctx.settings.parallel
    if not p.enabled:
        return sel
    parts, labels, costs = list(sel.parts), list(sel.labels), list(sel.costs)
    decisions = list(sel.decisions)
    for ci, cl in enumerate(clusters):
        lab = labels[ci]
        if not lab.any():
            continue
        u = slide_direction(hyps, ci, ctx)
        r = None if u is None else read(ctx, cl, min_voxels, u)
        if r is None:
            continue
        if raw_of is not None and p.turn_bodies:
            held_T = [parts[k - 1].T for k in np.unique(lab[lab > 0])]
            motions, sources, r = turn_bodies(ctx, ci, cl, r, lambda m, c=cl: raw_of(c, m), held_T)
        else:
            motions = [joint_transform("prismatic", r.axis, r.axis, t) for t in r.lengths]
            sources = ["parallel-slide"] * len(r.lengths)
        before = current_total(cl, lab, tuple(parts), ctx)
        gain = float(cl.identity.sum()) - before
        n_before = len(np.unique(lab[lab > 0]))
        fits = max_parts is None or len(parts) - n_before + len(r.lengths) <= max_parts
        ok = fits and len(r.lengths) > n_before and r.total < before - p.margin * max(gain, 0.0)
        decisions.append(dict(parallel=True, cluster=ci, axis=np.round(r.axis, 4).tolist(),
                              lengths=[round(t, 4) for t in r.lengths], sources=sources, parts_before=n_before,
                              total_before=round(before, 1), total_after=round(r.total, 1), replaced=bool(ok)))
        if not ok:
            continue
        log.info("coarse init: cluster %d re-read as %d parallel slides along %s (cost %.1f -> %.1f)",
                 ci, len(r.lengths), np.round(r.axis, 3), before, r.total)
        # parts that live only in this cluster go; parts that also hold other clusters keep those
        held = [int(k) for k in np.unique(lab[lab > 0])]
        only_here = [k for k in held if parts[k - 1].clusters == (ci,)]
        for k in held:
            kept = tuple(c for c in parts[k - 1].clusters if c != ci)
            parts[k - 1] = dataclasses.replace(parts[k - 1], clusters=kept)
        new_lab = np.zeros_like(lab)
        base = len(parts)
        for b, (T, src) in enumerate(zip(motions, sources)):
            parts.append(Part(T, round(float((cl.identity - r.cost)[r.body == b].sum()), 2), (ci,), src))
            new_lab[r.body == b] = base + b + 1
        labels[ci], costs[ci] = new_lab, r.cost.copy()
        parts, labels = _drop(parts, labels, only_here)
    return dataclasses.replace(sel, parts=tuple(parts), labels=tuple(labels), costs=tuple(costs), decisions=decisions)


def _drop(parts: list[Part], labels: list[np.ndarray], gone: list[int]) -> tuple[list[Part], list[np.ndarray]]:
    """Remove the 1-based parts ``gone``, renumbering the rest in every cluster's labels."""
    keep = [k for k in range(1, len(parts) + 1) if k not in gone]
    new_id = np.zeros(len(parts) + 1, dtype=np.int64)
    new_id[keep] = np.arange(1, len(keep) + 1)
    return [parts[k - 1] for k in keep], [new_id[lab] for lab in labels]
