"""Motion hypotheses for one dynamic cluster: exhaustive voxel-overlap search on a coarse grid, plane
hinges for planar parts, turns about the part's own outline corners (edge turns), each polished by an
exact local translation search, ICP and a prismatic snap, and filtered by the hinge prior (a revolute axis
passes next to the object it belongs to)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from gear.init import colour, planes, registration, scoring
from gear.init.scoring import ClusterPoints, Hypothesis
from gear.init.settings import CostSettings, InitSettings, SweepSettings
from gear.init.voxels import VoxelGrid
from gear.maths import joint_from_transform, joint_transform, perpendicular_basis, rotation_about_line, rotation_angle


@dataclass(frozen=True)
class SearchContext:
    """Everything hypothesis generation needs besides the cluster."""

    grid: VoxelGrid
    """Fine grid (labels, scoring)."""
    coarse: VoxelGrid
    """Coarse grid of the FFT search."""
    weights: np.ndarray = field(repr=False)
    """[X', Y', Z'] coarse overlap weights."""
    rotations: list[np.ndarray] = field(repr=False)
    """[3, 3] rotations searched (the identity first)."""
    other: scoring.OtherState = field(repr=False)
    """The other state's observations."""
    target_pc: object = field(repr=False)
    """open3d PointCloud of the other state (ICP target)."""
    near_object: np.ndarray = field(repr=False)
    """[X, Y, Z] bool: fine voxels within the hinge distance of any observed point (either state)."""
    settings: InitSettings = field(repr=False)
    """The coarse-init settings."""
    static_tree: cKDTree | None = field(default=None, repr=False)
    """Tree of the static body's points (voxels occupied in both states), for sweep checks."""
    axes: list[np.ndarray] = field(default_factory=list, repr=False)
    """[3] candidate joint axis directions (world + the static body's principal axes)."""
    colour_support: colour.ColourSupport | None = field(default=None, repr=False)
    """The other state's colour-gated support when both states have colours."""
    near_static: np.ndarray | None = field(default=None, repr=False)
    """[X, Y, Z] bool: fine voxels within the hinge distance of the static body (occupied in both states)."""


@dataclass(frozen=True)
class Motion:
    """A motion proposed for a cluster before it is scored on the whole cluster."""

    T: np.ndarray = field(repr=False)
    """[4, 4] canonical -> other."""
    source: str
    """How it was found ('fft', 'plane', with polish steps: '+local', '+icp', '+axis', '+snap')."""


def _degrees(T: np.ndarray) -> float:
    """Rotation angle of a motion in degrees (the unit of the InitSettings thresholds)."""
    return float(np.degrees(rotation_angle(T)))


def overlap_weights(occ_o: np.ndarray, dyn_o: np.ndarray, both: np.ndarray, free_o: np.ndarray,
                    costs: CostSettings) -> np.ndarray:
    """[X, Y, Z] fine weights: the per-voxel cost saving over 'neutral' (see gear.init.scoring) of
    landing in the other state's occupied ``occ_o`` / dynamic ``dyn_o`` / free ``free_o`` voxels;
    ``both`` [X, Y, Z]: voxels occupied in both states (static surface)."""
    w = np.zeros(occ_o.shape)
    w[free_o] = costs.neutral - costs.violating
    w[occ_o] = costs.neutral - costs.supported
    if costs.static is not None:
        w[occ_o & both] = costs.neutral - costs.static
    w[dyn_o] += costs.coverage_bonus
    return w


def hinge_ok(ctx: SearchContext, T: np.ndarray, pts: np.ndarray | None = None) -> bool:
    """False for a revolute motion whose axis line passes nowhere near the observed object; with the part's
    points ``pts`` [n, 3], the line must pass near the static body (voxels occupied in both states, grown
    by ``search.hinge_max_dist``) where it runs alongside the part: a hinge joins the part to the body.
    (A bottom-hinged door also fits the depth as a turn of 180° minus its angle about a line in front of
    the body, which lays the slab onto the same plane flipped; that line runs through free space.)"""
    s = ctx.settings
    if _degrees(T) < s.prismatic_below_deg:
        return True
    g = joint_from_transform(T, ctx.grid.origin + 0.5 * ctx.grid.size * np.asarray(ctx.grid.shape), 0.0)
    step = 0.5 * ctx.grid.size
    if pts is None or ctx.near_static is None:
        n = int(np.linalg.norm(np.asarray(ctx.grid.shape))) * 2
        samples = g.origin + ((np.arange(-n, n + 1) * step)[:, None]) * g.axis
        return bool(ctx.grid.lookup(ctx.near_object, samples, outside=False).any())
    t = (pts - g.origin) @ g.axis  # [n] positions of the part along the axis
    lo, hi = float(t.min()) - 2.0 * ctx.grid.size, float(t.max()) + 2.0 * ctx.grid.size
    samples = g.origin + np.arange(lo, hi + step, step)[:, None] * g.axis
    return bool(ctx.grid.lookup(ctx.near_static, samples, outside=False).any())


def hinge_on_part(ctx: SearchContext, T: np.ndarray, pts: np.ndarray, slack: float = 0.0) -> bool:
    """False for a revolute motion whose axis passes farther from the part's points ``pts`` [n, 3] than
    ``search.hinge_max_dist`` voxels plus the band around a hinge that stays static: a hinge is at the
    part's edge, but the part's voxels within about (dilation + 1) / sin(angle) voxels of it (angle capped
    at 90°) overlap themselves across the states and count as static. Two identical doors side by side
    also fit as one door turned onto its neighbour's closed place, about a line out in front of both.
    ``slack`` (scene units) widens the bound for a coarse search result."""
    s = ctx.settings
    deg = _degrees(T)
    if not s.search.hinge_on_part or deg < s.prismatic_below_deg or len(pts) == 0:
        return True
    g = joint_from_transform(T, pts.mean(0), 0.0)
    d = pts - g.origin
    dist = np.linalg.norm(d - np.outer(d @ g.axis, g.axis), axis=1)  # [n] distance of each point from the axis
    band = (s.grid.dilation + 1) / np.sin(np.radians(min(deg, 90.0)))
    return bool(dist.min() <= (s.search.hinge_max_dist + band) * ctx.grid.size + slack)


def near_object(occ_any: np.ndarray, radius: int) -> np.ndarray:
    """Dilation of the union occupancy by ``radius`` voxels."""
    return ndimage.binary_dilation(occ_any, structure=np.ones((3, 3, 3), bool), iterations=max(radius, 1))


def hypotheses(ctx: SearchContext, ci: int, search: ClusterPoints, full: ClusterPoints,
               raw: np.ndarray) -> list[Hypothesis]:
    """Scored hypotheses for cluster ``ci``.

    ``search``: the voxels the motion is searched for (the cluster, or a residual piece of it);
    ``full``: the whole cluster, which each result is evaluated on; ``raw`` [R, 3] input points of
    ``search`` for ICP."""
    s, v = ctx.settings, ctx.grid.size
    sr, pts = s.search, search.points
    # translations (prismatic family) and rotations (revolute family) each get their own quota, so
    # neither family crowds the other out of the candidate list
    w = ctx.weights
    if ctx.colour_support is not None and search.colors is not None:
        w = colour.gated_weights(ctx.colour_support, search.colors, ctx.grid.shape, ctx.coarse, sr.factor,
                                 s.support.color_angle_deg, sr.weight_blur)
    slides = registration.fft_search(pts, w, ctx.coarse, ctx.rotations[:1], sr.translation_peaks)
    turns = registration.fft_search(pts, w, ctx.coarse, ctx.rotations[1:], sr.peaks_per_rotation)
    # turns about a line away from the part go before the peaks are thinned, or they can crowd out the right one
    turns = [c for c in turns if hinge_on_part(ctx, c.T, pts, ctx.coarse.size)]
    cands = registration.distinct(slides, pts, 1.0 * ctx.coarse.size, sr.translation_peaks)
    cands += registration.distinct(turns, pts, 1.0 * ctx.coarse.size, sr.candidates_per_cluster)
    found = [Motion(c.T, "fft") for c in cands]
    plane = planes.fit_plane(pts) if len(pts) >= 10 else None
    if plane is not None and plane.aspect > sr.planar_aspect and cands:
        y = pts @ cands[0].T[:3, :3].T + cands[0].T[:3, 3]
        d, j = ctx.other.query(y)
        dst = ctx.other.points[j[d < s.support.dist * v]]
        if len(dst) >= 10 and planes.fit_plane(dst).aspect > sr.planar_aspect:
            found += [Motion(T, "plane") for T in planes.plane_hinge_candidates(pts, dst)]

    def score(T):
        cost, covers = scoring.evaluate(T, search, ctx.other, ctx.grid, s.support, s.costs)
        return float(cost.sum()) - s.costs.coverage_bonus * len(np.unique(covers[covers >= 0]))

    found += [Motion(T, "axis-slide") for T in axis_slides(ctx, score, sr.axis_slides)]
    found += [Motion(T, "edge") for T in edge_turns(ctx, search, sr.edge_turns)]
    out = []
    for m in found:
        variants = _variants(ctx, m, score, pts, raw)
        if not variants:
            continue
        best = min(variants, key=lambda x: score(x.T))
        if s.search.slides_on_axes and _degrees(best.T) == 0.0:
            best = Motion(slide_on_axis(best.T, ctx.axes, score, v), best.source)
        cost, covers = scoring.evaluate(best.T, full, ctx.other, ctx.grid, s.support, s.costs)
        if s.sweep.enabled:
            hit = sweep_collisions(best.T, full.points, ctx.static_tree, v, s.sweep, s.prismatic_below_deg)
            cost = np.where(hit, np.maximum(cost, s.costs.violating), cost)
            covers = np.where(hit, -1, covers)
        out.append(Hypothesis(ci, best.T, cost, covers, best.source))
    return out


def axis_slides(ctx: SearchContext, score, n: int) -> list[np.ndarray]:
    """The ``n`` best pure translations along the object's own axes (``ctx.axes``, both senses), by an
    exhaustive 1-D scan of the exact score in half-voxel steps up to the object's size. Furniture slides
    along its body's axes; the coarse FFT search, over all translations at once and on colour-gated,
    blurred weights, can prefer landing a drawer front on a neighbour's identical front (static surface)
    to its own slide, which then never gets polished."""
    if n <= 0 or not ctx.axes:
        return []
    v = ctx.grid.size
    reach = float(np.linalg.norm(np.asarray(ctx.grid.shape))) * v / (1.0 + 2.0 * ctx.settings.grid.pad_frac)
    ts = np.arange(1, int(reach / (0.5 * v)) + 1) * 0.5 * v  # [m] slide lengths
    best = []
    for a in ctx.axes:
        for sign in (1.0, -1.0):
            sc = np.array([score(joint_transform("prismatic", a, a, sign * t)) for t in ts])  # [m]
            k = int(np.argmin(sc))
            best.append((float(sc[k]), joint_transform("prismatic", a, a, sign * ts[k])))
    best.sort(key=lambda x: x[0])
    return [T for _, T in best[:n]]


def edge_pivots(pts: np.ndarray, axis: np.ndarray, k: int, reach: np.ndarray) -> np.ndarray:
    """[m, 3] pivots for turns about ``axis`` [3]: the points of ``pts`` [n, 3] farthest out along ``k``
    directions across the axis (the outline's corners seen along it), each also moved out by every distance
    in ``reach`` [r] (scene units): a part's voxels near its hinge count as static, so it ends short of it."""
    e1, e2 = perpendicular_basis(axis / np.linalg.norm(axis))
    q = np.stack([pts @ e1, pts @ e2], axis=1)  # [n, 2]
    ang = np.arange(k) * 2.0 * np.pi / k
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # [k, 2]
    far, first = np.unique(np.argmax(q @ dirs.T, axis=0), return_index=True)
    out3 = dirs[first] @ np.stack([e1, e2])  # [m, 3] outward direction of each corner
    return (pts[far][None] + np.asarray(reach)[:, None, None] * out3[None]).reshape(-1, 3)


def edge_turns(ctx: SearchContext, search: ClusterPoints, n: int) -> list[np.ndarray]:
    """The ``n`` best turns (distinct by a coarse voxel) of every searched rotation about lines through the
    part's outline corners (``edge_pivots``), scored on a subsample of ``search``: a hinge is at a part's
    edge, and the FFT's peaks can all land a door turned flat on other fronts in the same plane."""
    s, v, pts = ctx.settings, ctx.grid.size, search.points
    sr = s.search
    if n <= 0 or len(pts) < 10:
        return []
    sub = search.take(np.arange(0, len(pts), max(1, len(pts) // sr.edge_sample)))

    def score(T):  # (exact score on the subsample, share of it landing on the other state's dynamic voxels)
        cost, covers = scoring.evaluate(T, sub, ctx.other, ctx.grid, s.support, s.costs)
        return (float(cost.sum()) - s.costs.coverage_bonus * len(np.unique(covers[covers >= 0])),
                float(np.mean(covers >= 0)))

    scored = []
    for R in ctx.rotations[1:]:
        T = np.eye(4)
        T[:3, :3] = R
        axis = joint_from_transform(T, np.zeros(3), 0.0).axis
        band = (s.grid.dilation + 1) / np.sin(np.radians(min(_degrees(T), 90.0)))
        reach = np.arange(0.0, sr.hinge_max_dist + band + 1e-9) * v  # [r] whole voxels up to the hinge bound
        for p in edge_pivots(pts, axis, sr.edge_pivots, reach):
            Tp = T.copy()
            Tp[:3, 3] = p - R @ p
            sc, cov = score(Tp)
            if cov >= sr.edge_min_cover:
                scored.append((sc, Tp))
    scored.sort(key=lambda x: x[0])
    out: list[np.ndarray] = []
    for _, T in scored:
        if all(registration.transform_distance(T, U, pts) > ctx.coarse.size for U in out):
            out.append(T)
            if len(out) >= n:
                break
    return out


def _variants(ctx: SearchContext, m: Motion, score, pts: np.ndarray, raw: np.ndarray) -> list[Motion]:
    """Polished versions of one search result ``m``: local search, ICP, snaps to the object's axes and
    to pure translations; only 1-DoF joint motions that pass the hinge prior."""
    s, v = ctx.settings, ctx.grid.size
    T = revolute_projection(m.T, s.prismatic_below_deg)
    variants = [Motion(local_search(T, score, v), m.source + "+local")]
    if s.icp.enabled:
        Ti = registration.icp_refine(raw, ctx.target_pc, T, 1.5 * v)
        # ICP is a local polish: a jump means a degenerate (sliding) fit, e.g. a drawer whose sides
        # the other state never saw; keep the search result then
        if registration.transform_distance(Ti, T, pts) <= s.icp.max_jump * v:
            Ti = revolute_projection(Ti, s.prismatic_below_deg)
            variants.append(Motion(local_search(Ti, score, v), m.source + "+icp+local"))
    for mv in list(variants):  # the object's own axes are the likeliest joint axes: try them
        Ta = snap_to_axes(mv.T, ctx.axes, s.search.axis_snap_deg, pts.mean(0), s.prismatic_below_deg)
        if Ta is not None:
            variants.append(Motion(local_search(Ta, score, v), mv.source + "+axis"))
    for mv in list(variants):
        if not 0 < _degrees(mv.T) < s.prismatic_below_deg:
            continue
        snap = np.eye(4)  # same mean displacement, no rotation, then translation-only ICP
        t0 = (pts @ mv.T[:3, :3].T + mv.T[:3, 3] - pts).mean(0)
        snap[:3, 3] = registration.translation_icp(pts, ctx.other.query, ctx.other.points, ctx.other.normals,
                                                   t0, 1.5 * v)
        variants.append(Motion(local_search(snap, score, v), mv.source + "+snap"))
    # a small rotation is read as a prismatic joint, so it competes as the slide it will become
    # (a few-degree tilt can lay two flush fronts at different depths onto one plane)
    return [mv for mv in variants if hinge_ok(ctx, mv.T, pts) and hinge_on_part(ctx, mv.T, pts)
            and not 0 < _degrees(mv.T) < s.prismatic_below_deg
            and (not s.search.slides_on_axes or _degrees(mv.T) > 0 or on_axes(mv.T[:3, 3], ctx.axes, s.search.axis_snap_deg))]


def slide_on_axis(T: np.ndarray, axes: list, score, v: float) -> np.ndarray:
    """Slide ``T`` [4, 4] laid onto the nearest of ``axes``, its length re-fitted by ``score`` within a voxel
    (``v``) in quarter-voxel steps: the search's direction wanders a few degrees with the voxel noise."""
    t = T[:3, 3]
    if not axes or not np.any(t):
        return T
    a = nearest_axis(t, axes)
    best, best_sc = T, np.inf
    for L in float(a @ t) + np.arange(-4, 5) * 0.25 * v:
        Ta = np.eye(4)
        Ta[:3, 3] = L * a
        sc = score(Ta)
        if sc < best_sc:
            best, best_sc = Ta, sc
    return best


def nearest_axis(d: np.ndarray, axes: list) -> np.ndarray:
    """The one of ``axes`` (non-empty) nearest in direction to ``d`` [3], with ``d``'s sense."""
    a = max(axes, key=lambda x: abs(float(x @ d)))
    return a * np.sign(a @ d)


def on_axes(t: np.ndarray, axes: list, max_deg: float) -> bool:
    """Translation ``t`` [3] runs within ``max_deg`` of one of ``axes`` (True without axes or motion)."""
    n = float(np.linalg.norm(t))
    if n == 0 or not axes:
        return True
    return max(abs(float(a @ t)) for a in axes) >= n * np.cos(np.radians(max_deg))


def revolute_projection(T: np.ndarray, prismatic_below_deg: float) -> np.ndarray:
    """A rotation hypothesis as a 1-DoF revolute motion: drop the translation along the rotation axis
    (a hinge does not screw). Small rotations (prismatic family) are returned unchanged."""
    if _degrees(T) < prismatic_below_deg:
        return T
    g = joint_from_transform(T, np.zeros(3), np.radians(prismatic_below_deg))
    out = T.copy()
    out[:3, 3] -= (out[:3, 3] @ g.axis) * g.axis
    return out


def snap_to_axes(T: np.ndarray, axes: list, max_deg: float, center: np.ndarray, prismatic_below_deg: float):
    """``T`` with its joint axis replaced by the nearest of ``axes`` when within ``max_deg`` (same
    angle / pivot, or same slide length); None when no axis is that close or it already is one."""
    g = joint_from_transform(T, center, np.radians(prismatic_below_deg))
    if not axes:
        return None
    cos = [abs(float(g.axis @ a)) for a in axes]
    k = int(np.argmax(cos))
    if cos[k] < np.cos(np.radians(max_deg)) or cos[k] > 1 - 1e-9:
        return None
    a = axes[k] * np.sign(g.axis @ axes[k])
    out = np.eye(4)
    if g.type == "prismatic":
        out[:3, 3] = a * (T[:3, 3] @ a)
        return out
    return rotation_about_line(a, g.origin, g.amount)


def local_search(T, score, v: float, steps=(0.5, 0.25), max_rounds: int = 4):
    """Hill-climb the translation of ``T`` (26 neighbours, then the 6 face neighbours at the finer
    step, in voxels) by exact score."""
    best, T = score(T), T.copy()
    axis = None
    if _degrees(T) >= 10.0:  # revolute: moves stay perpendicular to the axis
        axis = joint_from_transform(T, np.zeros(3), 0.0).axis
    offs26 = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)])
    offs6 = np.concatenate([np.eye(3), -np.eye(3)])
    for si, step in enumerate(steps):
        offs = offs26 if si == 0 else offs6
        for _ in range(max_rounds):
            improved = False
            for o in offs:
                Tn = T.copy()
                Tn[:3, 3] += o * step * v
                if axis is not None:
                    Tn[:3, 3] -= (Tn[:3, 3] @ axis) * axis
                sc = score(Tn)
                if sc < best - 1e-9:
                    best, T, improved = sc, Tn, True
            if not improved:
                break
    return T


def sweep_collisions(T: np.ndarray, pts: np.ndarray, static_tree: cKDTree | None, v: float, sweep: SweepSettings,
                     prismatic_below_deg: float) -> np.ndarray:
    """[n] bool: points ``pts`` [n, 3] of the part that pass through the static body on the way from the
    canonical pose to ``T`` (the joint's own path: a straight slide, or the rotation about the hinge line).

    A point collides when a pose along the first ``sweep.until`` of the path comes within
    ``sweep.clearance`` voxels of a static point, unless it starts within a voxel of one or within
    two voxels of the hinge line (attachment zones).
    A half-turn read as a slide, or a slab flipped about the wrong line, sweeps through the body."""
    if static_tree is None or len(pts) == 0:
        return np.zeros(len(pts), dtype=bool)
    g = joint_from_transform(T, pts.mean(0), np.radians(prismatic_below_deg))
    if g.type == "prismatic":
        path = float(np.linalg.norm(T[:3, 3]))
    else:
        r = np.linalg.norm(np.cross(pts - g.origin, g.axis), axis=1).max()
        path = g.amount * r
    n = int(min(sweep.max_steps, max(2, np.ceil(path / (0.5 * v)))))
    exempt = static_tree.query(pts, k=1)[0] < v  # already touching the body (runners, hinge side)
    if g.type == "revolute":
        exempt |= np.linalg.norm(np.cross(pts - g.origin, g.axis), axis=1) < 2.0 * v  # hinge zone
    hit = np.zeros(len(pts), dtype=bool)
    # the last part of the path is left out: a part comes to rest against the body (a closed door)
    for lam in np.linspace(0.0, sweep.until, n + 1)[1:]:
        if g.type == "prismatic":
            q = pts + lam * T[:3, 3]
        else:
            Tl = rotation_about_line(g.axis, g.origin, lam * g.amount)
            q = pts @ Tl[:3, :3].T + Tl[:3, 3]
        hit |= static_tree.query(q, k=1)[0] < sweep.clearance * v
    return hit & ~exempt
