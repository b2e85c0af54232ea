"""Collision geometry per part, with hull-count and hull-vertex caps suitable for MuJoCo and PyBullet.

``collision = "coacd"`` (the default) follows the visual surface:

1. the cleaned part mesh (no decimation, no manifold re-meshing: both move the surface) is searched for
   thin planar panels, each fitted with a box (``twin.slabs``);
2. a handle (``Part.handle``) keeps hulls of its own (``twin.grip``): the part of the protrusion in front of the outer
   face, leaving the gap behind it free for fingers (a handle found from the surfels alone: a box of its size);
3. what neither explains is split into connected pieces; a piece whose convex hull lies on it within the
   plane tolerance is that hull; a closed piece is decomposed by CoACD (no manifold pre-processing, in a
   subprocess with a time limit; bisected when it fails, noted); an open piece (the usual leftover of a
   TSDF surface: CoACD without re-meshing stalls on those, and re-meshing inflates them) is bisected until
   each part's hull lies on it; pieces too small to matter are dropped, largest kept first within the
   hull cap.

Other methods: 'components' (one hull per closed piece: exact for parts made of convex primitives),
'convex_hull', 'none'. With ``slabs.enabled = false`` CoACD decomposes the whole part (decimated to
``coacd.max_faces``). Every degradation (CoACD timed out / failed / missing, pieces dropped) is logged
and returned as a note so the exporter can record it in ``ExportReport.degraded``.

CoACD itself runs in ``python -m twin.coacd_worker IN.npz OUT.npz PARAMS.json`` (a process that can be
killed at the time limit).
"""
from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import fast_simplification
import numpy as np
import trimesh

from twin.convex import convex_hull as hull_of
from twin.grip import handle_hulls
from twin.meshes import clean_mesh, decimate, solid_components
from twin.model import Handle
from twin.settings import ExportSettings
from twin.slabs import fit_slabs, slab_solid

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CollisionResult:
    """Hulls of one part and how they were made."""

    hulls: tuple = field(repr=False)
    """Convex ``trimesh.Trimesh`` pieces in the same frame as the input mesh: slab boxes first, then
    handle hulls, then the rest."""
    method: str
    """'slabs' (boxes + hulls + CoACD on the rest), 'coacd', 'components', 'convex_hull' or 'none'."""
    seconds: float
    """Wall time spent."""
    notes: tuple[str, ...] = ()
    """Degradations (CoACD fallbacks, boxes over the cap), human-readable."""
    info: tuple[str, ...] = ()
    """Routine notes (leftover pieces that got no hull within the cap), human-readable."""
    boxes: int = 0
    """How many of ``hulls`` are slab boxes."""
    handle_hulls: int = 0
    """How many of ``hulls`` (after the boxes) hold the handle."""


def part_collision(mesh: trimesh.Trimesh, settings: ExportSettings, name: str = "part",
                   handle: Handle | None = None) -> CollisionResult:
    """Collision hulls for one part mesh following ``settings.collision`` (see the module doc). ``handle``:
    the part's grasp in the mesh's frame, kept in hulls of its own. Hulls are capped to
    ``max_convex_hull`` and ``max_ch_vertex``."""
    t0 = time.perf_counter()
    if settings.collision == "none":
        return CollisionResult((), "none", 0.0)
    m = clean_mesh(mesh)
    if settings.collision == "coacd" and settings.slabs.enabled:
        return _slab_collision(m, settings, name, handle, t0)
    notes: list[str] = []
    method = settings.collision
    hulls: list = []
    if method == "coacd":
        src = m
        if len(m.faces) > settings.coacd.max_faces:  # CoACD time grows with faces
            src = decimate(m, settings.coacd.max_faces)
            log.info("%s: %d faces decimated to %d before CoACD", name, len(m.faces), len(src.faces))
        hulls, note = run_coacd_limited(src, settings)
        if note:
            notes.append(f"{name}: {note}; fell back to the convex hull")
            log.warning(notes[-1])
            method = "convex_hull"
    elif method == "components":
        hulls = [convex_hull(c) for c in solid_components(mesh) if len(c.faces) >= 4]
        hulls = [h for h in hulls if h.volume > 0]
        hulls.sort(key=lambda h: -h.volume)
    elif method != "convex_hull":
        raise ValueError(f"unknown collision method {method!r} (coacd | components | convex_hull | none)")
    if not hulls:
        hulls = [convex_hull(m)]
    cap = settings.max_convex_hull
    if cap > 0 and len(hulls) > cap:
        log.info("%s: %d hulls, the %d smallest merged into one", name, len(hulls), len(hulls) - cap + 1)
        rest = np.concatenate([np.asarray(h.vertices) for h in hulls[cap - 1:]])
        hulls = hulls[: cap - 1] + [convex_hull(_points_mesh(rest))]
    thin = FLAT_SHARE * settings.slabs.plane_tol * float(np.linalg.norm(m.extents))
    capped = [cap_hull_vertices(thicken_flat(h, thin), settings.max_ch_vertex) for h in hulls]
    return CollisionResult(tuple(capped), method, time.perf_counter() - t0, tuple(notes))


def _slab_collision(m: trimesh.Trimesh, settings: ExportSettings, name: str, handle: Handle | None,
                    t0: float) -> CollisionResult:
    """Boxes for the panels, hulls of their own for the handle, hulls or CoACD for each leftover piece."""
    s = settings.slabs
    tol = s.plane_tol * float(np.linalg.norm(m.extents))
    m = fine_mesh(m, 4.0 * tol)
    grip, grip_hulls = handle_hulls(m, handle, tol) if handle is not None else (np.zeros(len(m.faces), bool), [])
    fit = fit_slabs(m, s, exclude=grip)
    V = np.asarray(m.vertices) @ fit.frame  # [V, 3] frame coordinates
    boxes = [slab_solid(b, V, tol) for b in fit.slabs]
    cap = settings.max_convex_hull if settings.max_convex_hull > 0 else 10 ** 6
    notes: list[str] = []
    if len(boxes) + len(grip_hulls) > cap:
        notes.append(f"{name}: {len(boxes)} slab boxes and {len(grip_hulls)} handle hulls over the cap of {cap}; "
                     f"the {len(boxes) + len(grip_hulls) - cap} smallest boxes dropped")
        log.warning(notes[-1])
        boxes = boxes[: max(0, cap - len(grip_hulls))]
    deadline = t0 + settings.coacd.time_limit_s
    info = [f"{name}: the handle is not in the mesh (found from the surfels): a box of its measured size"] \
        if grip_hulls and not grip.any() else []
    rest = leftover_hulls(m, fit.leftover & ~grip, settings, cap - len(boxes) - len(grip_hulls), name, tol,
                          deadline, notes, info)
    hulls = boxes + grip_hulls + rest
    if not hulls:
        hulls = [convex_hull(m)]
        notes.append(f"{name}: no slab or piece found; the convex hull of the part")
    capped = [cap_hull_vertices(thicken_flat(h, FLAT_SHARE * tol), settings.max_ch_vertex) for h in hulls]
    return CollisionResult(tuple(capped), "slabs", time.perf_counter() - t0, tuple(notes), tuple(info), len(boxes),
                           len(grip_hulls))


def fine_mesh(m: trimesh.Trimesh, max_edge: float) -> trimesh.Trimesh:
    """The mesh with long edges subdivided to at most ``max_edge`` (the plane rasters of ``twin.planes``
    sample faces at their corners: a box of 12 triangles would leave its faces empty). Reconstructed
    meshes are already finer and come back unchanged."""
    edges = np.asarray(m.edges_unique_length)
    if not len(edges) or edges.max() <= max_edge:
        return m
    V, F = trimesh.remesh.subdivide_to_size(np.asarray(m.vertices), np.asarray(m.faces), max_edge, max_iter=12)
    return trimesh.Trimesh(V, F, process=True)


def leftover_hulls(m: trimesh.Trimesh, mask: np.ndarray, settings: ExportSettings, budget: int, name: str,
                   tol: float, deadline: float, notes: list[str], info: list[str]) -> list:
    """Hulls for the faces ``mask`` [F] no box explains: one per connected piece whose hull lies on the
    piece (90% of the hull's surface within 2 tol of it), CoACD for the others; pieces smaller than
    ``slabs.min_piece`` (of the diagonal squared) dropped; largest first, at most ``budget`` hulls.
    Fallbacks go to ``notes``, pieces left without a hull to ``info``."""
    if not mask.any():
        return []
    diag = float(np.linalg.norm(m.extents))
    sub = m.submesh([np.flatnonzero(mask)], append=True)
    pieces = sorted((p for p in sub.split(only_watertight=False) if p.area >= settings.slabs.min_piece * diag ** 2),
                    key=lambda p: -p.area)
    hulls: list = []
    for k, piece in enumerate(pieces):
        if len(hulls) >= budget:
            info.append(f"{name}: hull cap of {settings.max_convex_hull} reached; {len(pieces) - k} small "
                        "leftover surface pieces got no collision hull")
            log.info(info[-1])
            break
        hulls += _piece_hulls(piece, settings, budget - len(hulls), name, tol, deadline, notes)
    return hulls


def _piece_hulls(piece: trimesh.Trimesh, settings: ExportSettings, budget: int, name: str, tol: float,
                 deadline: float, notes: list[str]) -> list:
    """The piece's hull if it lies on the piece; else a closed piece goes to CoACD (time-limited; bisected when
    CoACD fails or its time is spent, noted) and an open one (the usual leftover of a TSDF surface, on which
    CoACD without manifold re-meshing stalls) is bisected until each part's hull lies on it."""
    try:
        hull = convex_hull(piece)
    except Exception:  # noqa: BLE001 - a flat or degenerate piece: nothing to collide with
        return []
    if hull.volume <= 0:
        return []
    if _hull_gap(hull, piece) <= 2 * tol or budget < 2 or len(piece.faces) < 8:
        return [hull]
    if not piece.is_watertight:
        return bisect_hulls(piece, tol, budget)
    left = min(deadline - time.perf_counter(), settings.coacd.piece_time_limit_s)
    note = "the CoACD time limit is spent"
    if left > 1.0:
        hulls, note = run_coacd_limited(piece, settings, limit=left, max_hulls=budget)
        if not note:
            return hulls[:budget]
    notes.append(f"{name}: {note} on a leftover piece of {len(piece.faces)} faces; bisected into hulls instead")
    log.info(notes[-1])
    return bisect_hulls(piece, tol, budget)


def bisect_hulls(piece: trimesh.Trimesh, tol: float, budget: int, depth: int = 6) -> list:
    """Hulls of a surface piece split in two across its longest direction (through its area centroid) until
    each part's hull lies on it within 2 tol, the part is tiny, or ``budget`` / ``depth`` run out. Needs
    no manifold input and adds no volume beyond each part's hull."""
    try:
        hull = convex_hull(piece)
    except Exception:  # noqa: BLE001 - flat or degenerate: no volume to collide with
        return []
    if depth == 0 or budget < 2 or len(piece.faces) < 8 or _hull_gap(hull, piece) <= 2 * tol:
        return [hull] if hull.volume > 0 else []
    c, w = np.asarray(piece.triangles_center), np.asarray(piece.area_faces)  # [F, 3], [F]
    n = np.asarray(piece.face_normals)
    mu = (w[:, None] * c).sum(0) / max(w.sum(), 1e-30)
    n_mean = (w[:, None] * n).sum(0) / max(w.sum(), 1e-30)
    bend, spread = _principal(n - n_mean, w)  # a curved piece: cut across the way its normals turn
    across, _ = _principal(c - mu, w)  # a flat one (an L, a ring): across its longest extent
    side = (c - mu) @ (bend if spread > 0.01 else across) > 0
    if side.all() or not side.any():
        return [hull] if hull.volume > 0 else []
    halves = [piece.submesh([np.flatnonzero(m)], append=True) for m in (side, ~side)]
    first = bisect_hulls(halves[0], tol, budget // 2, depth - 1)
    return first + bisect_hulls(halves[1], tol, budget - len(first), depth - 1)


def _principal(x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit direction of largest weighted spread of x [N, 3], its variance)."""
    _, sv, vt = np.linalg.svd(np.sqrt(w / max(w.sum(), 1e-30))[:, None] * x, full_matrices=False)
    return vt[0], float(sv[0] ** 2)


def _hull_gap(hull: trimesh.Trimesh, piece: trimesh.Trimesh, samples: int = 300) -> float:
    """90th percentile distance from points spread over the hull's surface to the piece's surface."""
    pts = np.asarray(trimesh.sample.sample_surface(hull, samples, seed=0)[0])
    if not len(pts):
        return 0.0
    near, _, _ = trimesh.proximity.closest_point(piece, pts)
    return float(np.percentile(np.linalg.norm(pts - near, axis=1), 90))


def _points_mesh(p: np.ndarray) -> trimesh.PointCloud:
    return trimesh.PointCloud(p)


def convex_hull(mesh) -> trimesh.Trimesh:
    """Convex hull of the mesh (or point cloud) vertices (qhull), outward facing."""
    return hull_of(np.asarray(mesh.vertices))


FLAT_SHARE = 0.25
"""A hull thinner than this share of the slab tolerance (``slabs.plane_tol`` × the part's diagonal) is given
that thickness (``thicken_flat``): enough for a simulator's qhull, too little to move the surface."""


def thicken_flat(hull: trimesh.Trimesh, min_thickness: float) -> trimesh.Trimesh:
    """The hull, or when it is flatter than ``min_thickness`` across its thinnest direction (a handle's
    front face, a sliver of surface), the hull of its vertices moved ``min_thickness`` / 2 either way
    along that direction: a simulator re-hulls the vertices and warns on (or rejects) a flat set."""
    v = np.asarray(hull.vertices, np.float64)  # [V, 3]
    if len(v) < 3:
        return hull
    _, _, vt = np.linalg.svd(v - v.mean(0), full_matrices=False)  # [3, 3] rows: widest to thinnest direction
    thin = [d for d in vt[1:] if float(np.ptp(v @ d)) < min_thickness]  # a sliver is thin two ways
    if not thin:
        return hull
    for d in thin:
        v = np.concatenate([v + 0.5 * min_thickness * d, v - 0.5 * min_thickness * d])
    return hull_of(v)


def cap_hull_vertices(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    """The hull re-made from at most ``max_vertices`` of its vertices (decimate, then re-hull)."""
    if max_vertices <= 0 or len(hull.vertices) <= max_vertices:
        return hull
    target = max(4, 2 * max_vertices - 4)  # a closed triangulated hull has F = 2V - 4
    for _ in range(6):
        # qhull merges coplanar facets, so a hull can have fewer faces than 2V - 4: the simplifier needs
        # a target below the face count
        target = min(target, len(hull.faces) - 1)
        if target < 4:
            break
        V, F = fast_simplification.simplify(np.asarray(hull.vertices), np.asarray(hull.faces), target_count=target)
        h = trimesh.convex.convex_hull(V)
        if len(h.vertices) <= max_vertices:
            h.fix_normals()
            return h
        target = max(4, int(target * 0.7))
    # last resort: farthest-point subset of the hull vertices
    pts = _farthest_points(np.asarray(hull.vertices), max_vertices)
    h = trimesh.convex.convex_hull(pts)
    h.fix_normals()
    return h


def _farthest_points(p: np.ndarray, k: int) -> np.ndarray:
    """[k, 3] greedy farthest-point subset of p [N, 3] (deterministic: starts at the lowest index)."""
    idx = [0]
    d = np.linalg.norm(p - p[0], axis=1)
    for _ in range(1, k):
        i = int(np.argmax(d))
        idx.append(i)
        d = np.minimum(d, np.linalg.norm(p - p[i], axis=1))
    return p[idx]


def coacd_params(settings: ExportSettings, max_hulls: int | None = None) -> dict:
    """The CoACD keyword arguments taken from the export settings (``max_hulls``: a smaller hull cap)."""
    c = settings.coacd
    return {
        "threshold": float(c.threshold),
        "max_convex_hull": int(settings.max_convex_hull if max_hulls is None else max_hulls),
        "preprocess_mode": str(c.preprocess_mode),
        "max_ch_vertex": int(settings.max_ch_vertex),
        "preprocess_resolution": int(c.preprocess_resolution),
        "resolution": int(c.resolution),
        "mcts_iterations": int(c.mcts_iterations),
        "mcts_nodes": int(c.mcts_nodes),
        "mcts_max_depth": int(c.mcts_max_depth),
        "seed": int(settings.seed),
    }


def run_coacd_limited(mesh: trimesh.Trimesh, settings: ExportSettings, limit: float | None = None,
                      max_hulls: int | None = None) -> tuple[list, str | None]:
    """CoACD in a child process killed after ``limit`` s (default ``settings.coacd.time_limit_s``).

    Returns (hulls, None) on success, or ([], reason) when it timed out / failed / is not installed."""
    limit = settings.coacd.time_limit_s if limit is None else limit
    with tempfile.TemporaryDirectory(prefix="coacd_") as tmp:
        src, dst, prm = (os.path.join(tmp, n) for n in ("in.npz", "out.npz", "params.json"))
        np.savez(src, vertices=np.asarray(mesh.vertices, np.float64), faces=np.asarray(mesh.faces, np.int64))
        with open(prm, "w") as f:
            json.dump(coacd_params(settings, max_hulls), f)
        cmd = [sys.executable, "-m", "twin.coacd_worker", src, dst, prm]
        env = dict(os.environ, OMP_NUM_THREADS=str(max(1, settings.coacd.threads)))
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=limit, env=env,
                                  cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        except subprocess.TimeoutExpired:
            return [], f"CoACD exceeded its time limit of {limit:g} s"
        if proc.returncode != 0 or not os.path.isfile(dst):
            tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-1:] or ["no output"]
            return [], f"CoACD failed (exit {proc.returncode}: {tail[0][:200]})"
        data = np.load(dst)
        hulls = []
        for i in range(int(data["count"])):
            h = trimesh.Trimesh(data[f"v{i}"], data[f"f{i}"], process=True)
            if len(h.faces) >= 4 and h.volume > 0:
                h.fix_normals()
                hulls.append(h)
        if not hulls:
            return [], "CoACD returned no usable hull"
        hulls.sort(key=lambda h: -h.volume)
        return hulls, None
