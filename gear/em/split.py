"""Model selection on the part count, the other way round from gear.em.merge: one movable part that holds
two bodies which moved along the same joint by a little different amounts is two parts.

Two drawers pulled 18.4 and 16.9 cm out of one stack, or two doors on one hinge line opened 83° and 85°,
land within a coarse-init voxel of each other under one shared motion, so the init takes them as one part
and the EM refines one compromise motion. That motion leaves a signature in the part's own observed depth:
moved by it onto the other state's depth, one body overshoots and the other falls short. Around every
depth point, the step along the joint that best fits its neighbourhood says which (its sign) and how
clearly (the residual change it makes, against the residuals' spread about those local fits). The regions
where it is clearly negative and clearly positive seed two pieces (a seed point has no neighbour on the
other side); every other depth point of the part takes the piece it is nearest to along the points'
neighbour graph, which never joins two points facing opposite ways (the two sides of the gap between
bodies). Each piece then refits only its amount along the part's joint (the angle about its hinge line,
the length along its slide): bodies that share a joint line differ in how far they moved, and a 1-DoF
refit cannot absorb a tilt or a bend of one body. Then, for ``split.rounds`` rounds, every point goes to the
piece whose motion fits it decisively better (grown the same way where neither does) and the amounts are
refit: near a hinge line, where the first seeds say nothing, this puts the boundary between two doors at
their gap. The split is kept when

- the pieces' fit is markedly better than the part's own refit amount (``split.improve``, on the mean
  truncated residual of the points matched under either reading),
- the pieces moved apart by more than that fit's typical residual (``split.separation``: the median over
  the points it matches; a drawer's box, hidden closed, matches other surfaces near it only roughly, and
  those few points would set the mean),
- each piece holds a real share of the part (``split.min_share``), and
- the held-out views do not render worse with the split.

The pieces are tested again (three drawers pulled nearly alike are two splits).
Everything is relative to the data: the residuals' own noise, the points' spacing, the object's size.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud, correspondences, match_radius, matched_residuals, point_residuals
from gear.em.merge import motion_gap
from gear.maths import joint_from_transform, rotation_about_line

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Joint:
    """The line a part moves along: a hinge (rotation about ``axis`` through ``origin``) or a slide."""

    revolute: bool
    """True for a hinge, False for a slide."""
    axis: np.ndarray
    """[3] unit direction (hinge axis or slide direction), in the other state's frame."""
    origin: np.ndarray
    """[3] a point on the hinge line (unused for a slide)."""

    def step(self, delta: float) -> np.ndarray:
        """[4, 4] the extra motion by ``delta`` along the joint (radians or scene units)."""
        if self.revolute:
            return rotation_about_line(self.axis, self.origin, delta)
        out = np.eye(4)
        out[:3, 3] = delta * self.axis
        return out

    def jacobian(self, moved: np.ndarray) -> np.ndarray:
        """[M, 3] d(point)/d(delta) of points ``moved`` [M, 3] (already in the other state's frame)."""
        if self.revolute:
            return np.cross(self.axis, moved - self.origin)
        return np.broadcast_to(self.axis, moved.shape)


def part_joint(T: np.ndarray, revolute: bool, center: np.ndarray) -> Joint:
    """The joint line of motion ``T`` [4, 4] of a part centred at ``center`` [3]."""
    g = joint_from_transform(T, center, kind="revolute" if revolute else "prismatic")
    # a hinge line of the canonical frame is also one of the other state's frame (it is fixed by T)
    return Joint(revolute, np.asarray(g.axis, float), np.asarray(g.origin, float))


def refit_amount(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, joint: Joint, radius: float,
                 iters: int = 12, min_normal_dot: float = 0.5) -> np.ndarray:
    """``T`` [4, 4] followed by the step along ``joint`` that puts points src [N, 3] (outward normals
    [N, 3]) best on ``cloud`` (Gauss-Newton on one scalar, Huber-weighted point-to-plane, correspondences
    within ``radius`` on surface the cloud's cameras saw)."""
    out = np.asarray(T, float).copy()
    for _ in range(iters):
        keep = cloud.visible(src @ out[:3, :3].T + out[:3, 3], radius)
        c = correspondences(src, src_n, cloud, out, radius, min_normal_dot, keep)
        if c is None:
            break
        p, nq, r, _, _ = c
        j = (joint.jacobian(p) * nq).sum(-1)  # [M] d(residual)/d(delta)
        # Huber weights scaled by the faces across the motion (the ones that carry the amount): faces
        # along it fit at any amount and would shrink the scale to their noise, stalling the step
        info = np.abs(j) > 0.25 * float(np.abs(j).max())
        sigma = max(1.4826 * float(np.median(np.abs(r[info]))) if info.any() else 0.0, 1e-12)
        w = 1.0 / np.maximum(1.0, np.abs(r) / (2.0 * sigma))
        h = float((w * j * j).sum())
        if h <= 1e-18:
            break
        delta = -float((w * j * r).sum()) / h
        out = joint.step(delta) @ out
        if abs(delta) * (1.0 if not joint.revolute else max(np.abs(p - joint.origin).max(), 1e-12)) < 1e-4 * radius:
            break
    return out


def residuals_and_slopes(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, radius: float,
                         joint: Joint, min_normal_dot: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """([N] signed point-to-plane residual of each point moved by ``T``, as ``gear.em.icp.matched_residuals``,
    [N] its derivative with respect to a step along ``joint``); both NaN where the point has no match."""
    keep = cloud.visible(src @ T[:3, :3].T + T[:3, 3], radius)
    c = correspondences(src, src_n, cloud, T, radius, min_normal_dot, keep)
    r, d = np.full(len(src), np.nan), np.full(len(src), np.nan)
    if c is not None:
        r[c[4]] = c[2]
        d[c[4]] = (joint.jacobian(c[0]) * c[1]).sum(-1)
    return r, d


def neighbour_graph(points: np.ndarray, k: int, normals: np.ndarray | None = None) -> sparse.csr_matrix:
    """Symmetric k-nearest-neighbour graph of points [N, 3], edges weighted by distance. With outward
    ``normals`` [N, 3], no edge joins two points facing opposite ways (dot < -0.5): those are the two sides
    of a gap between bodies (one drawer's top under the next one's bottom), not one surface; a crease
    (a front meeting a side, dot ~ 0) stays joined."""
    k = min(k, len(points) - 1)
    d, idx = cKDTree(points).query(points, k=k + 1)
    rows, cols, w = np.repeat(np.arange(len(points)), k), idx[:, 1:].ravel(), np.maximum(d[:, 1:].ravel(), 1e-12)
    if normals is not None:
        keep = (normals[rows] * normals[cols]).sum(-1) >= -0.5
        rows, cols, w = rows[keep], cols[keep], w[keep]
    g = sparse.csr_matrix((w, (rows, cols)), shape=(len(points), len(points)))
    return g.maximum(g.T).tocsr()


def adjacency(graph: sparse.csr_matrix, self_loops: bool) -> sparse.csr_matrix:
    """[N, N] 0/1 adjacency of ``graph`` (each node also its own neighbour with ``self_loops``)."""
    a = graph.copy()
    a.data[:] = 1.0
    return a + sparse.identity(graph.shape[0], format="csr") if self_loops else a


def local_offsets(r: np.ndarray, d: np.ndarray, graph: sparse.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """The step along the joint that best fits each point's neighbourhood (the point and its ``graph``
    neighbours), from the residuals r [N] and their derivatives d [N] (NaN: unmatched): ([N] the step,
    NaN where the neighbourhood has under 3 matches or no face across the motion; [N] the RMS residual
    change that step makes over the neighbourhood, its visible effect)."""
    ok = np.isfinite(r) & np.isfinite(d)
    a = adjacency(graph, True)
    jr = a @ np.where(ok, d * r, 0.0)
    jj = a @ np.where(ok, d * d, 0.0)
    cnt = a @ ok.astype(float)
    good = (cnt >= 3) & (jj > 1e-12 * max(float(jj.max()), 1e-300))
    step = np.where(good, -jr / np.where(good, jj, 1.0), np.nan)
    effect = np.abs(step) * np.sqrt(jj / np.maximum(cnt, 1.0))
    return step, np.where(good, effect, np.nan)


def _regions(mask: np.ndarray, graph: sparse.csr_matrix, least: float) -> np.ndarray:
    """[N] bool: the connected regions of ``mask`` [N] bool on ``graph`` with at least ``least`` points."""
    idx = np.flatnonzero(mask)
    out = np.zeros(len(mask), dtype=bool)
    if len(idx) == 0:
        return out
    n, lab = csgraph.connected_components(graph[idx][:, idx], directed=False)
    big = np.flatnonzero(np.bincount(lab, minlength=n) >= max(least, 1.0))
    out[idx[np.isin(lab, big)]] = True
    return out


def seed_pair(a: np.ndarray, b: np.ndarray, graph: sparse.csr_matrix, least: float) -> list[np.ndarray]:
    """The two seed sets from candidate points ``a`` / ``b`` [N] bool: a seed point has no ``graph`` neighbour
    among the other side's candidates (where two bodies' faces meet across a narrow gap their neighbourhoods
    mix, and one stray point would seed the wrong piece deep inside the other body), in a connected region
    of at least ``least`` such points (every such region: a drawer's front and its back are both seeds)."""
    touch = adjacency(graph, False)
    return [_regions(x & ((touch @ y.astype(float)) == 0), graph, least) for x, y in ((a, b), (b, a))]


def grow(seeds: list[np.ndarray], points: np.ndarray, graph: sparse.csr_matrix) -> np.ndarray:
    """[N] int: the index of the seed set (``seeds``: disjoint [N] bool each) every point of points [N, 3] is
    nearest to along ``graph``; a point the graph does not connect to any seed takes the Euclidean nearest
    seed point's."""
    seed_of = np.full(len(points), -1, dtype=np.int64)
    for i, sel in enumerate(seeds):
        seed_of[sel] = i
    src = np.flatnonzero(seed_of >= 0)
    dist, _, nearest = csgraph.dijkstra(graph, directed=False, indices=src, min_only=True,
                                        return_predecessors=True)
    out = np.full(len(points), -1, dtype=np.int64)
    reach = np.isfinite(dist) & (nearest >= 0)
    out[reach] = seed_of[nearest[reach]]
    if (~reach).any():
        _, j = cKDTree(points[src]).query(points[~reach])
        out[~reach] = seed_of[src[j]]
    return out


@dataclass(frozen=True)
class Proposal:
    """One part split in two pieces along its joint, with the numbers its acceptance rests on."""

    piece: np.ndarray
    """[N] bool over the part's points: True = the new part, False = stays."""
    T_stay: np.ndarray
    """[4, 4] motion of the piece that keeps the part's index."""
    T_new: np.ndarray
    """[4, 4] motion of the new part."""
    record: dict
    """JSON-able numbers: costs, separation, shares, and why it was rejected (``rejected_for``)."""

    @property
    def ok(self) -> bool:
        return not self.record["rejected_for"]


def propose_split(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, revolute: bool,
                  scale: float, s) -> Proposal | None:
    """The best split of one part whose depth points are src [N, 3] (outward normals [N, 3]) and whose
    motion is ``T`` [4, 4] along a hinge (``revolute``) or a slide; ``s`` is ``EMSettings.split``.
    Seeds: the regions whose neighbourhoods fit clearly short of and clearly beyond the part's refit amount;
    failing those, the scan along the joint (``_scan``: the part's motion fits one body, and another fits
    at another step). None when neither seeds two pieces of ``split.min_seed`` of the points."""
    n = len(src)
    if n < 4 * s.neighbors:
        return None
    radius = match_radius(cloud, s.radius, scale)
    try:
        joint = part_joint(T, revolute, src.mean(0))
    except ValueError:  # a hinge whose motion has no rotation left has no line to move along
        return None
    T_all = refit_amount(src, src_n, cloud, T, joint, radius)
    r, d = residuals_and_slopes(src, src_n, cloud, T_all, radius, joint)  # [N], [N]
    graph = neighbour_graph(src, s.neighbors, src_n)
    step, effect = local_offsets(r, d, graph)
    ok = np.isfinite(r) & np.isfinite(step)
    if ok.sum() < 4 * s.neighbors:
        return None
    noise = 1.4826 * float(np.median(np.abs(r[ok] + step[ok] * d[ok])))  # residual spread about the local fits
    strong = ok & (effect > s.seed_sigma * noise)
    need = s.min_share * n
    # one body moved farther than the shared motion, the other less
    seeds = seed_pair(strong & (step < 0), strong & (step > 0), graph, s.min_seed * n)
    starts, how = [T_all, T_all], "opposite offsets"
    if min(int(x.sum()) for x in seeds) < s.min_seed * n:
        # no two opposite offsets: the part's motion may fit one body while another is off along the joint
        scan = _scan(src, src_n, cloud, T_all, joint, radius, graph, s.seed_sigma * noise, scale, s)
        if scan is None:
            return None
        seeds, starts, how = seed_pair(*scan[0], graph, s.min_seed * n), [T_all, scan[1]], "scan"
        if min(int(x.sum()) for x in seeds) < s.min_seed * n:
            return None
    piece = grow(seeds, src, graph) == 1  # [N] True: the body that moved farther (or the one the scan found)
    Ts = [refit_amount(src[sel], src_n[sel], cloud, T0, joint, radius) for sel, T0 in zip((~piece, piece), starts)]
    for _ in range(s.rounds):  # each point to the motion that decisively fits it better, the rest grown
        fit = [np.abs(matched_residuals(src, src_n, cloud, Tk, radius)) for Tk in Ts]
        fit = [np.where(np.isfinite(f), f, radius) for f in fit]
        better = [fit[0] + s.seed_sigma * noise < fit[1], fit[1] + s.seed_sigma * noise < fit[0]]
        seeds = seed_pair(better[0], better[1], graph, s.min_seed * n)
        if min(int(x.sum()) for x in seeds) < s.min_seed * n:
            break
        piece = grow(seeds, src, graph) == 1
        Ts = [refit_amount(src[sel], src_n[sel], cloud, T0, joint, radius) for sel, T0 in zip((~piece, piece), Ts)]
    r_two = _piece_residuals(src, src_n, cloud, Ts, [~piece, piece], radius)
    among = np.isfinite(r) | np.isfinite(r_two)  # matched under one reading or the other
    cost_all, cost_two = _cost(r, among, radius), _cost(r_two, among, radius)
    apart = motion_gap(src, Ts[0], Ts[1])
    matched = np.isfinite(r_two)
    fit_two = float(np.median(np.abs(r_two[matched]))) if matched.any() else float("inf")  # matched points only
    why = [w for w, bad in (("share", min(int(piece.sum()), int((~piece).sum())) < need),
                            ("improve", cost_two > (1.0 - s.improve) * cost_all),
                            ("separation", apart < s.separation * fit_two)) if bad]
    rec = dict(points=n, seeded_by=how, new_share=round(float(piece.mean()), 3), noise_rel=round(noise / scale, 6),
               cost_rel=round(cost_all / scale, 6), split_cost_rel=round(cost_two / scale, 6),
               split_fit_rel=round(fit_two / scale, 6), separation_rel=round(apart / scale, 6), rejected_for=why)
    return Proposal(piece, Ts[0], Ts[1], rec)


def _scan(src: np.ndarray, src_n: np.ndarray, cloud: DepthCloud, T: np.ndarray, joint: Joint, radius: float,
          graph: sparse.csr_matrix, margin: float, scale: float, s) -> tuple[list[np.ndarray], np.ndarray] | None:
    """Steps along ``joint`` from ``T`` [4, 4] (up to ``split.scan`` x ``scale`` of displacement at the
    part's farthest point, ``2 x split.scan_steps + 1`` of them), scored per point by its neighbourhood's
    (the point and its ``graph`` neighbours) mean point-to-plane residual, truncated at ``radius``. Points
    whose best step beats no step by more than ``margin`` vote; the most voted step is the other body's.
    Returns ([the points decisively better at no step [N] bool, the points that chose that step], the other
    body's starting motion [4, 4]), or None when too few points vote."""
    reach = float(np.linalg.norm(np.cross(src - joint.origin, joint.axis), axis=1).max()) if joint.revolute else 1.0
    deltas = np.linspace(-1.0, 1.0, 2 * s.scan_steps + 1) * s.scan * scale / max(reach, 1e-12)
    adj = adjacency(graph, True)
    cnt = np.asarray(adj.sum(1)).ravel()
    steps = np.stack([joint.step(float(dl)) @ T for dl in deltas])  # [J, 4, 4]
    cost = (adj @ point_residuals(src, steps, cloud, radius, src_n)).T / cnt  # [J, N]
    zero = s.scan_steps
    best = cost.argmin(0)
    vote = (cost[zero] - cost[best, np.arange(len(src))] > margin) & (np.abs(best - zero) > 1)
    if vote.sum() < s.min_seed * len(src):
        return None
    jb = int(np.argmax(np.bincount(best[vote], minlength=len(deltas))))
    other = vote & (np.abs(best - jb) <= 1)
    stay = cost[jb] - cost[zero] > margin
    return [stay, other], joint.step(float(deltas[jb])) @ T


def _piece_residuals(src, src_n, cloud, Ts: list[np.ndarray], sels: list[np.ndarray], radius: float) -> np.ndarray:
    """[N] signed residual of every point under its piece's motion (``sels`` [N] bool each), NaN unmatched."""
    r = np.full(len(src), np.nan)
    for T, sel in zip(Ts, sels):
        if sel.any():
            r[sel] = matched_residuals(src[sel], src_n[sel], cloud, T, radius)
    return r


def _cost(r: np.ndarray, among: np.ndarray, radius: float) -> float:
    """Mean absolute residual over points ``among`` [N] bool, an unmatched one (NaN) counting ``radius``."""
    return float(np.where(np.isfinite(r[among]), np.minimum(np.abs(r[among]), radius), radius).mean()) \
        if among.any() else float("inf")


def split_parts(means: np.ndarray, labels: np.ndarray, transforms: np.ndarray, types: tuple, src: tuple,
                cloud: DepthCloud, scale: float, s, heldout=None) -> tuple[np.ndarray, np.ndarray, tuple, list[dict]]:
    """Split every movable part that ``propose_split`` finds two bodies in, the new pieces tested again,
    at most ``s.max_new`` times.

    ``means`` [N, 3] surfel centres, ``labels`` [N] their parts, ``transforms`` [K+1, 4, 4], ``types``
    [K+1] ('revolute' / 'prismatic' / None), ``src`` the ICP source (depth points [M, 3], outward normals
    [M, 3], nearest surfel [M]); ``heldout(labels, transforms)`` -> the held-out render loss, or None to
    skip that test. A surfel of a split part takes the piece of its nearest depth point of that part.
    Returns (labels [N], transforms [K'+1, 4, 4], types [K'+1], one record per part tested)."""
    src_p, src_n, surf = src
    labels, Ts, types = np.asarray(labels).copy(), np.asarray(transforms, float).copy(), tuple(types)
    queue = [k for k in range(1, len(Ts)) if types[k] in ("revolute", "prismatic")]
    records: list[dict] = []
    added = 0
    while queue and added < s.max_new:
        k = queue.pop(0)
        on = labels[surf] == k  # [M] this part's depth points
        p = propose_split(src_p[on], src_n[on], cloud, Ts[k], types[k] == "revolute", scale, s)
        if p is None:
            records.append(dict(part=int(k), split=False, points=int(on.sum()), rejected_for=["no seeds"]))
            continue
        rec = dict(part=int(k), split=False, **p.record)
        if p.ok:
            mine = np.flatnonzero(labels == k)
            _, j = cKDTree(src_p[on]).query(means[mine])
            new_labels = labels.copy()
            new_labels[mine[p.piece[j]]] = len(Ts)
            new_Ts = np.concatenate([Ts, p.T_new[None]])
            new_Ts[k] = p.T_stay
            if heldout is not None:
                before, after = heldout(labels, Ts), heldout(new_labels, new_Ts)
                rec.update(heldout_before=round(before, 6), heldout_after=round(after, 6))
                if after > before:
                    rec["rejected_for"] = ["heldout"]
            if not rec["rejected_for"]:
                rec.update(split=True, new_part=int(len(Ts)))
                log.info("EM: part %d split in two along its joint (new part %d)", k, len(Ts))
                labels, Ts, types = new_labels, new_Ts, types + (types[k],)
                queue += [k, len(Ts) - 1]
                added += 1
        records.append(rec)
    return labels, Ts, types, records
