"""Collision geometry per part: CoACD approximate convex decomposition (in a subprocess with a time
limit) or the plain convex hull, with hull-count and hull-vertex caps suitable for MuJoCo and PyBullet.

Every degradation (CoACD timed out / failed / missing) is logged and returned as a
note so the exporter can record it in ``ExportReport.degraded``.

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

from twin.meshes import clean_mesh, decimate, solid_components
from twin.settings import ExportSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CollisionResult:
    """Hulls of one part and how they were made."""

    hulls: tuple = field(repr=False)
    """Convex ``trimesh.Trimesh`` pieces in the same frame as the input mesh."""
    method: str
    """'coacd', 'convex_hull' or 'none'."""
    seconds: float
    """Wall time spent."""
    notes: tuple[str, ...] = ()
    """Degradations (fallbacks, caps applied), human-readable."""


def part_collision(mesh: trimesh.Trimesh, settings: ExportSettings, name: str = "part") -> CollisionResult:
    """Collision hulls for one part mesh following ``settings.collision``:

    - 'coacd': CoACD decomposition (time-limited subprocess; convex hull on failure, noted);
    - 'components': one hull per closed piece (exact for parts made of convex primitives);
    - 'convex_hull': one hull of the whole part;
    - 'none': no collision geometry.
    Hulls are capped to ``max_convex_hull`` (the smallest merged into one hull) and ``max_ch_vertex``."""
    t0 = time.perf_counter()
    if settings.collision == "none":
        return CollisionResult((), "none", 0.0)
    m = clean_mesh(mesh)
    notes: list[str] = []
    method = settings.collision
    hulls: list = []
    if method == "coacd":
        src = m
        if len(m.faces) > settings.coacd.max_faces:  # collision needs no fine detail; CoACD time grows with faces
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
    capped = [cap_hull_vertices(h, settings.max_ch_vertex) for h in hulls]
    return CollisionResult(tuple(capped), method, time.perf_counter() - t0, tuple(notes))


def _points_mesh(p: np.ndarray) -> trimesh.PointCloud:
    return trimesh.PointCloud(p)


def convex_hull(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Convex hull of the mesh vertices (qhull), outward facing."""
    h = trimesh.convex.convex_hull(np.asarray(mesh.vertices))
    h.fix_normals()
    return h


def cap_hull_vertices(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    """The hull re-made from at most ``max_vertices`` of its vertices (decimate, then re-hull)."""
    if max_vertices <= 0 or len(hull.vertices) <= max_vertices:
        return hull
    target = max(4, 2 * max_vertices - 4)  # a closed triangulated hull has F = 2V - 4
    for _ in range(6):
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


def coacd_params(settings: ExportSettings) -> dict:
    """The CoACD keyword arguments taken from the export settings."""
    c = settings.coacd
    return {
        "threshold": float(c.threshold),
        "max_convex_hull": int(settings.max_convex_hull),
        "max_ch_vertex": int(settings.max_ch_vertex),
        "preprocess_resolution": int(c.preprocess_resolution),
        "resolution": int(c.resolution),
        "mcts_iterations": int(c.mcts_iterations),
        "mcts_nodes": int(c.mcts_nodes),
        "mcts_max_depth": int(c.mcts_max_depth),
        "seed": int(settings.seed),
    }


def run_coacd_limited(mesh: trimesh.Trimesh, settings: ExportSettings) -> tuple[list, str | None]:
    """CoACD in a child process killed after ``settings.coacd.time_limit_s``.

    Returns (hulls, None) on success, or ([], reason) when it timed out / failed / is not installed."""
    limit = settings.coacd.time_limit_s
    with tempfile.TemporaryDirectory(prefix="coacd_") as tmp:
        src, dst, prm = (os.path.join(tmp, n) for n in ("in.npz", "out.npz", "params.json"))
        np.savez(src, vertices=np.asarray(mesh.vertices, np.float64), faces=np.asarray(mesh.faces, np.int64))
        with open(prm, "w") as f:
            json.dump(coacd_params(settings), f)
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
