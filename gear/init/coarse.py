"""Coarse part / joint initialization from the two states' surfel centres (GEAR's voxel module).

Seed: voxelize both states in one grid, static = D(V0 ∩ V1), dynamic = V_s minus static, connected
components, the K largest as parts, transforms by a registration maximizing voxel overlap, planar
parts (PCA aspect > 3) rotate about the intersection line of their planes in the two states.
Beyond the seed (see gear.init.selection): K is estimated when not given, one component holding
several rigid motions is split (flush drawers), and 180° rotations compete with translations on
equal terms (both are in the exhaustive rotation × translation search, gear.init.hypotheses, and are
scored with free space, normals and shading-invariant colours, gear.init.scoring), so a half-turn is
not mistaken for a slide. The search weights are colour-gated per cluster (gear.init.colour), and a
part must cover some of the other state's dynamic voxels (see gear.init.selection).

Module order (imports run one way): settings, voxels -> clusters, planes, registration, colour ->
scoring -> hypotheses -> selection, panels -> parallel -> coarse.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from gear.init import colour, panels, parallel, registration, scoring, voxels
from gear.init import hypotheses as hyp
from gear.init.clusters import components
from gear.init.scoring import ClusterPoints
from gear.init.selection import DynamicCluster, Selection, select_with_splits
from gear.init.settings import InitSettings
from gear.maths import joint_from_transform, robust_bounds

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CoarseInit:
    """Initial part masks and motions on the canonical state."""

    canonical: int
    """Index (0 = 'start', 1 = 'end') of the canonical state: the one with more dynamic voxels, unless no
    motion explains those (then the other; ``evidence['canonical_switched']``)."""
    labels: np.ndarray = field(repr=False)
    """[N_c] int64 per canonical input point: 0 static, 1..K movable part."""
    transforms: np.ndarray = field(repr=False)
    """[K, 4, 4] float64 rigid motion of each part, canonical state -> other state."""
    joint_types: tuple[str, ...]
    """Guessed 'revolute' / 'prismatic' per part."""
    axes: np.ndarray = field(repr=False)
    """[K, 3] unit joint axes (revolute: rotation axis; prismatic: direction) in the canonical frame."""
    origins: np.ndarray = field(repr=False)
    """[K, 3] a point on each axis (revolute pivot nearest the part centre)."""
    amounts: np.ndarray = field(repr=False)
    """[K] motion amount: radians (revolute) / scene units (prismatic)."""
    voxel_size: float
    """Voxel edge used (scene units)."""
    evidence: dict
    """Everything the decisions rest on: voxel counts, components, hypotheses, acceptance log."""

    @property
    def num_parts(self) -> int:
        return len(self.joint_types)


@dataclass(frozen=True)
class Cloud:
    """Points of one state with optional unoriented normals and colours."""

    points: np.ndarray = field(repr=False)
    """[N, 3]."""
    normals: np.ndarray | None = field(default=None, repr=False)
    """[N, 3] or None."""
    colors: np.ndarray | None = field(default=None, repr=False)
    """[N, 3] in [0, 1] or None."""


def _np(x):
    if x is None:
        return None
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def as_cloud(x, normals=None, colors=None) -> Cloud:
    """A Cloud from an [N, 3] array / tensor, a Cloud, or a Surfels-like object (``means``, and
    ``normals()`` / ``colors`` when present)."""
    if isinstance(x, Cloud):
        return x
    if hasattr(x, "means"):
        pts = _np(x.means)
        if normals is None and callable(getattr(x, "normals", None)):
            normals = x.normals()
        if colors is None and getattr(x, "colors", None) is not None:
            colors = x.colors
    else:
        pts = _np(x)
    if pts is None or pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 10:
        raise ValueError(f"coarse_init needs [N, 3] points with N >= 10, got {None if pts is None else pts.shape}")
    n, c = _np(normals), _np(colors)
    if c is not None:
        c = np.clip(c.reshape(len(pts), -1)[:, :3], 0.0, 1.0)
    return Cloud(pts, None if n is None else n.reshape(len(pts), 3), c)


def _normals(cloud: Cloud, radius: float) -> np.ndarray:
    if cloud.normals is not None:
        n = cloud.normals
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    import open3d as o3d  # slow: 1-2 s import, only states given without normals need it

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(cloud.points)))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    return np.asarray(pc.normals)


def _other_state(cloud: Cloud, normals: np.ndarray, grid: voxels.VoxelGrid, dyn: np.ndarray, both: np.ndarray,
                 free: np.ndarray, bounds: np.ndarray) -> scoring.OtherState:
    """Representatives of the other state on a half-voxel grid over ``bounds`` [2, 3], with a nearest-point
    lookup (distance transform); ``dyn`` / ``both`` / ``free`` [X, Y, Z] its dynamic voxels, the voxels
    occupied in both states and its free space."""
    lo = bounds[0] - 2.0 * grid.size
    shape = tuple(int(n) for n in np.ceil((bounds[1] - bounds[0] + 4.0 * grid.size) / (grid.size / 2.0)))
    fine = voxels.VoxelGrid(lo, grid.size / 2.0, shape)  # type: ignore[arg-type]
    keys, pts, (nrm, col), _ = voxels.voxel_downsample(fine, cloud.points, normals, cloud.colors)
    if nrm is not None:
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    empty = np.ones(fine.shape, dtype=bool)
    empty[keys[:, 0], keys[:, 1], keys[:, 2]] = False
    owner = np.zeros(fine.shape, dtype=np.int64)
    owner[keys[:, 0], keys[:, 1], keys[:, 2]] = np.arange(len(keys))
    ind = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
    nearest = owner[ind[0], ind[1], ind[2]]
    idx = grid.index(pts)
    ok = grid.inside(idx)
    lin = np.full(len(idx), -1, dtype=np.int64)
    lin[ok] = np.ravel_multi_index(idx[ok].T, grid.shape)
    in_dyn = np.zeros(len(idx), dtype=bool)
    in_dyn[ok] = dyn[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
    on_static = np.zeros(len(idx), dtype=bool)
    on_static[ok] = both[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
    return scoring.OtherState(pts, nrm, col, np.where(in_dyn, lin, -1), free, fine, nearest, on_static)


def _search_axes(static_pts: np.ndarray) -> list[np.ndarray]:
    """World axes plus the principal axes of the static body (joints follow the object's frame)."""
    if len(static_pts) < 10:
        return list(np.eye(3))
    _, V = np.linalg.eigh(np.cov((static_pts - static_pts.mean(0)).T))
    return registration.unique_directions(list(np.eye(3)) + [V[:, i] for i in range(3)], 10.0)


def coarse_init(points0, points1, num_parts: int | None = None, settings: InitSettings = InitSettings(), *,
                views0=None, views1=None, normals0=None, normals1=None, colors0=None, colors1=None) -> CoarseInit:
    """Initial part labels and motions from the two states' points (surfel centres or depth points).

    ``points0`` / ``points1``: [N, 3] arrays / tensors or Surfels of state 0 ('start') and 1 ('end').
    ``views0`` / ``views1``: the states' train ``gear.io.Views`` (cameras, depth, alpha); they give the
    free space that tells a moved part from one that is merely hidden in the other state. Without them
    free space is approximated as 'far from every other-state point' (logged, recorded in evidence).
    ``num_parts``: K when known; otherwise estimated. Deterministic.
    """
    s = settings
    clouds = [as_cloud(points0, normals0, colors0), as_cloud(points1, normals1, colors1)]
    b = robust_bounds(np.concatenate([c.points for c in clouds]), s.grid.bounds_trim)  # [2, 3]
    diag = float(np.linalg.norm(b[1] - b[0]))
    v = s.grid.voxel_frac * diag
    grid = voxels.make_grid([c.points for c in clouds], v, s.grid.pad_frac, s.grid.bounds_trim)
    occ = [voxels.occupancy(grid, c.points) for c in clouds]
    static, dyn0, dyn1 = voxels.dynamic_sets(occ[0], occ[1], s.grid.dilation)
    dyn = [dyn0, dyn1]
    nrm = [_normals(c, 2.0 * v) for c in clouds]
    canon = 0 if dyn0.sum() >= dyn1.sum() else 1
    out = _solve(canon, clouds, nrm, grid, occ, dyn, [views0, views1], b, num_parts, s)
    if out.num_parts == 0 and dyn[1 - canon].any():
        # the state with more dynamic voxels may owe them to surface the other state only hides (the
        # inside a slid panel uncovers, behind a panel the other state sees from the front): none of
        # them is seen to have moved, so the motion is sought from the other state's side
        alt = _solve(1 - canon, clouds, nrm, grid, occ, dyn, [views0, views1], b, num_parts, s)
        if alt.num_parts:
            msg = (f"no motion explains state {canon}'s dynamic voxels (the larger set); "
                   f"state {1 - canon} is canonical instead")
            log.info(msg)
            alt.evidence["canonical_switched"] = msg
            return alt
    if out.num_parts == 0 and s.accept.unseen_moved_frac is not None:
        return _moved_out_of_sight(out, canon, clouds, nrm, grid, occ, dyn, [views0, views1], b, num_parts, s)
    return out


def _moved_out_of_sight(none: CoarseInit, canon: int, clouds: list[Cloud], nrm: list[np.ndarray],
                        grid: voxels.VoxelGrid, occ: list[np.ndarray], dyn: list[np.ndarray], views: list,
                        b: np.ndarray, num_parts: int | None, s: InitSettings) -> CoarseInit:
    """The coarse init when no motion passes with either state canonical: the selection again without the
    coverage test, but only for motions of voxels the other state sees through almost everywhere
    (``accept.unseen_moved_frac``), with the larger dynamic set's state canonical first. A part that left
    its place for where the other state cannot see (a sliding panel run behind its neighbour, whose strip
    lands on the panel's own static overlap or out of sight) covers no other-state dynamic voxel, however
    right its motion. Recorded as a degradation (the motion rests on the observed departure alone); returns
    ``none`` (no part) when this finds nothing either."""
    a = dataclasses.replace(s.accept, min_coverage_frac=0.0, min_moved_frac=s.accept.unseen_moved_frac)
    waived = dataclasses.replace(s, accept=a)
    for c in (canon, 1 - canon):
        got = _solve(c, clouds, nrm, grid, occ, dyn, views, b, num_parts, waived)
        if got.num_parts:
            msg = (f"the coarse init found no motion that lands a part on surface the other state sees; "
                   f"{got.num_parts} part(s) the other state sees through were accepted without that test "
                   f"(state {c} canonical): moved out of sight, their motion rests on where they left")
            log.warning(msg)
            got.evidence["degraded"].append(msg)
            got.evidence["moved_out_of_sight"] = msg
            return got
    return none


def _solve(canon: int, clouds: list[Cloud], nrm: list[np.ndarray], grid: voxels.VoxelGrid, occ: list[np.ndarray],
           dyn: list[np.ndarray], views: list, b: np.ndarray, num_parts: int | None, s: InitSettings) -> CoarseInit:
    """The coarse init with state ``canon`` canonical: the other state's free space and observations, the
    canonical dynamic clusters, their hypotheses and the part selection. ``clouds`` / ``nrm`` the two
    states' points and normals, ``occ`` / ``dyn`` [X, Y, Z] their occupied and dynamic voxels, ``views``
    their train views (or None), ``b`` [2, 3] the robust bounds."""
    o = 1 - canon
    diag, v = float(np.linalg.norm(b[1] - b[0])), grid.size
    ev: dict = dict(diagonal=diag, voxel_size=v, grid_shape=list(grid.shape),
                    occupied=[int(x.sum()) for x in occ], static=int((occ[0] & occ[1]).sum()),
                    dynamic=[int(dyn[0].sum()), int(dyn[1].sum())], canonical=canon, degraded=[])
    free = _free(grid, occ[o], views[o], b, ev, s)
    other = _other_state(clouds[o], nrm[o], grid, dyn[o], occ[0] & occ[1], free, b)
    keys, cent, (kn, kc), inverse = voxels.voxel_downsample(grid, clouds[canon].points, nrm[canon], clouds[canon].colors)
    if kn is not None:
        kn = kn / np.maximum(np.linalg.norm(kn, axis=1, keepdims=True), 1e-12)
    ctx = _context(grid, occ, dyn[o], free, other, clouds[o], nrm[o], o, ev, s, clouds[canon].points)
    lab_grid, comps = components(dyn[canon], max(3, int(s.grid.min_cluster_frac * len(keys))))
    key_lab = lab_grid[keys[:, 0], keys[:, 1], keys[:, 2]]  # [M] component of each canonical voxel
    rng = np.random.default_rng(0)
    hyps, clusters = [], []
    for ci, cl in enumerate(comps):
        r = np.flatnonzero(key_lab == cl.id)
        full = ClusterPoints(cent[r], None if kn is None else kn[r], None if kc is None else kc[r])
        raw = clouds[canon].points[np.isin(inverse, r)]  # [R, 3] input points for ICP
        if len(raw) > s.icp.points:
            raw = raw[rng.choice(len(raw), s.icp.points, replace=False)]
        ident = scoring.evaluate(np.eye(4), full, other, grid, s.support, s.costs)[0]
        if np.mean(ident >= s.costs.violating) >= 0.5 * s.accept.min_moved_frac:  # else hidden, not moved
            hyps += hyp.hypotheses(ctx, ci, full, full, raw)
        clusters.append(DynamicCluster(r, full, ident))
    sel = select_with_splits(ctx, hyps, clusters, clouds[canon].points, inverse, num_parts, ev["degraded"])
    min_vox = max(s.accept.min_part_voxels, int(s.accept.min_part_frac * sum(len(c.rows) for c in clusters)))
    pts_c = clouds[canon].points
    sel = parallel.prefer_parallel(ctx, sel, clusters, hyps, min_vox, num_parts,
                                   raw_of=lambda c, m: pts_c[np.isin(inverse, c.rows[m])])
    sel, extra = _panels(sel, clusters, ClusterPoints(cent, kn, kc), other, grid, s, ev, ctx.axes)
    ev["clusters"] = [dict(id=cl.id, voxels=len(c.rows), size_frac=round(float(cl.size_frac), 4),
                           identity_violating=round(float(np.mean(c.identity >= s.costs.violating)), 3))
                      for cl, c in zip(comps, clusters)]
    ev["decisions"] = sel.decisions
    ev["num_parts_estimated"] = len(sel.parts) if num_parts is None else None
    return _assemble(canon, inverse, clusters, sel, v, ev, s, extra)


def _panels(sel: Selection, clusters: list[DynamicCluster], every: ClusterPoints, other: scoring.OtherState,
            grid: voxels.VoxelGrid, s: InitSettings, ev: dict, axes: list[np.ndarray]) -> tuple[Selection, dict[int, tuple]]:
    """The selection with motions that carry a planar strip across coplanar static surface re-read as panels
    sliding (gear.init.panels), and the canonical voxels (rows, centroids) each re-read part (1-based) takes in
    addition."""
    rows = [np.concatenate([c.rows[lab == k] for c, lab in zip(clusters, sel.labels)])
            for k in range(1, len(sel.parts) + 1)]
    got = panels.regrow([p.T for p in sel.parts], rows, every, other, grid, s, axes)
    ev["panels"] = [g.record for g in got]
    if not got:
        return sel, {}
    parts = list(sel.parts)
    for g in got:
        parts[g.part] = dataclasses.replace(parts[g.part], T=g.T, source=parts[g.part].source + "+panel")
    return dataclasses.replace(sel, parts=tuple(parts)), {g.part + 1: (g.rows, every.points[g.rows]) for g in got}


def _free(grid: voxels.VoxelGrid, occ_o: np.ndarray, views_o, bounds: np.ndarray, ev: dict,
          s: InitSettings) -> np.ndarray:
    """[X, Y, Z] bool free space of the other state (from its views ``views_o``, else approximated from its
    occupancy ``occ_o``; recorded in ``ev``)."""
    v, fs = grid.size, s.free_space
    if views_o is not None:
        free = voxels.free_space(grid, views_o, fs.margin * v, fs.min_views, bounds)
        free &= ~occ_o
        if fs.erosion > 0:  # voxels touching non-free space may hold an unobserved surface
            free = ndimage.binary_erosion(free, structure=voxels.ball(1), iterations=fs.erosion, border_value=1)
    else:
        msg = "no views of the other state: free space approximated as 'farther than 2 voxels from its points'"
        log.warning(msg)
        ev["degraded"].append(msg)
        free = ~ndimage.binary_dilation(occ_o, structure=voxels.ball(1), iterations=2)
    ev["free_voxels"] = int(free.sum())
    return free


def _colour_support(grid: voxels.VoxelGrid, cg: voxels.VoxelGrid, occ_o: np.ndarray, fine_w: np.ndarray,
                    cloud_o: Cloud, s: InitSettings) -> colour.ColourSupport | None:
    """The other state's colour-gated search support (None without colours or without the colour test);
    ``fine_w`` [X, Y, Z] the overlap weights."""
    if cloud_o.colors is None or s.support.color_angle_deg is None:
        return None
    keys, _, (col,), _ = voxels.voxel_downsample(grid, cloud_o.points, cloud_o.colors)
    free_w = np.where(occ_o, 0.0, fine_w)
    clash = 0.0 if s.costs.clash is None else s.costs.neutral - s.costs.clash
    return colour.ColourSupport(keys, fine_w[keys[:, 0], keys[:, 1], keys[:, 2]], colour.unit(col), clash,
                                ndimage.gaussian_filter(voxels.pool(free_w, cg, s.search.factor),
                                                        sigma=s.search.weight_blur))


def _context(grid: voxels.VoxelGrid, occ: list[np.ndarray], dyn_o: np.ndarray, free: np.ndarray,
             other: scoring.OtherState, cloud_o: Cloud, nrm_o: np.ndarray, o: int, ev: dict, s: InitSettings,
             pts_static: np.ndarray) -> hyp.SearchContext:
    """What the motion search needs: coarse weights, rotations, ICP target, hinge prior, static tree.

    ``occ`` the two states' occupancy, ``o`` the other state's index, ``pts_static`` [N, 3] the canonical
    points (those in voxels occupied in both states make the static body of the sweep check)."""
    cg = voxels.coarse_grid(grid, s.search.factor)
    both_occ = occ[0] & occ[1]  # [X, Y, Z]
    fine_w = hyp.overlap_weights(occ[o], dyn_o, both_occ, free, s.costs)  # [X, Y, Z]
    # [X', Y', Z'] blurred: aliasing-tolerant
    w = ndimage.gaussian_filter(voxels.pool(fine_w, cg, s.search.factor), sigma=s.search.weight_blur)
    support = _colour_support(grid, cg, occ[o], fine_w, cloud_o, s)
    st_pts = grid.origin + (np.argwhere(both_occ) + 0.5) * grid.size
    axes = _search_axes(st_pts)
    ev["search_axes"] = [np.round(a, 4).tolist() for a in axes]
    target = registration.target_cloud(cloud_o.points, nrm_o, 2.0 * grid.size).voxel_down_sample(grid.size)
    st_idx = grid.index(pts_static)
    ok = grid.inside(st_idx)
    both = np.zeros(len(pts_static), dtype=bool)
    both[ok] = both_occ[st_idx[ok, 0], st_idx[ok, 1], st_idx[ok, 2]]
    tree = cKDTree(pts_static[both]) if both.sum() >= 10 else None
    return hyp.SearchContext(grid, cg, w, registration.rotation_set(axes, s.search.rotation_step_deg), other, target,
                             hyp.near_object(occ[0] | occ[1], s.search.hinge_max_dist), s, tree, axes, support,
                             hyp.near_object(both_occ, s.search.hinge_max_dist) if s.search.hinge_at_body else None)


def _assemble(canon: int, inverse: np.ndarray, clusters: list[DynamicCluster], sel: Selection, v: float, ev: dict,
              s: InitSettings, extra: dict[int, tuple[np.ndarray, np.ndarray]]) -> CoarseInit:
    """Per-point labels (``inverse`` [N] each canonical point's voxel row) and the joint reading of every
    selected part; ``extra`` maps a part (1-based) to the voxels outside the dynamic clusters it also holds
    (rows [m], centroids [m, 3])."""
    key_part = np.zeros(int(inverse.max()) + 1 if len(inverse) else 0, dtype=np.int64)
    for c, lab in zip(clusters, sel.labels):
        key_part[c.rows] = lab
    for k, (r, _) in extra.items():
        key_part[r] = k
    labels = np.where(inverse >= 0, key_part[np.maximum(inverse, 0)], 0)
    Ts, types, axes, origins, amounts = [], [], [], [], []
    for k, p in enumerate(sel.parts, start=1):
        mine = np.concatenate([c.voxels.points[lab == k] for c, lab in zip(clusters, sel.labels)]
                              + ([extra[k][1]] if k in extra else []))
        g = joint_from_transform(p.T, mine.mean(0), np.radians(s.prismatic_below_deg))
        Ts.append(p.T)
        types.append(g.type)
        axes.append(g.axis)
        origins.append(g.origin)
        amounts.append(g.amount)
    ev["parts"] = [dict(type=t, amount=round(float(a), 4), gain=round(float(p.gain), 2), source=p.source,
                        clusters=[int(c) for c in p.clusters], voxels=int((labels == k).sum()))
                   for k, (t, a, p) in enumerate(zip(types, amounts, sel.parts), start=1)]
    K = len(sel.parts)
    return CoarseInit(canonical=canon, labels=labels, transforms=np.array(Ts).reshape(K, 4, 4),
                      joint_types=tuple(types), axes=np.array(axes).reshape(K, 3),
                      origins=np.array(origins).reshape(K, 3), amounts=np.array(amounts).reshape(K),
                      voxel_size=v, evidence=ev)
