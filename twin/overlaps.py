"""Cut apart the collision hulls of parts that run into each other at an observed state
(``twin.settings.OverlapSettings``).

Each part's collision is made on its own (``twin.collision``), from a mesh completed behind what the cameras
saw: a drawer's swept box, a door's back. Two such parts can overlap where the real object has a gap, and the
asset then starts in penetration (``gear-twin check`` fails ``*/penetration``; a robot that pulls one drawer
drags the other). The observed states are free space, so at each of them the written MJCF is compiled with
its contact excludes removed and parent-child filtering off; for every contact between two parts that are
not parent and child (the pairs the check tests) deeper than ``depth`` × the bounding diagonal, both hulls
are clipped by one plane, ``gap`` apart: of the planes normal to a face of either hull or to the contact
normal, each halving the span where the two overlap along it, the one that cuts the least volume from the
two (``best_cut``; the contact normal alone can slice a thin door panel along its face). A convex hull
clipped by a half-space is convex, so the cut hull is still one collision geom. The cut is made in the body
frame, so it moves with the part at the other states. A hull clipped away entirely, or to a sliver thinner
than ``gap``, is dropped.
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace

import mujoco
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from twin.convex import convex_hull
from twin.headroom import relaxed_model
from twin.layout import AssetLayout
from twin.meshes import write_obj_plain
from twin.mjcf import write_mjcf
from twin.settings import OverlapSettings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OverlapReport:
    """What the cuts did."""

    cuts: int
    """Hull clips made, over all rounds."""
    dropped: tuple[str, ...]
    """Collision files clipped away entirely or to a sliver (removed from the asset)."""
    pairs: tuple[str, ...]
    """'part_a/part_b at state: depth m' of every overlap found in the first round."""
    left: float
    """The deepest overlap left after the last round (m; 0: none deeper than ``depth``)."""


def _set_state(model, data, layout: AssetLayout, state: str) -> None:
    data.qpos[:] = 0.0
    for ja in layout.joints:
        data.qpos[model.jnt_qposadr[model.joint(ja.name).id]] = float(ja.state_values.get(state, 0.0))
    mujoco.mj_forward(model, data)


def _world_hull(model, data, g: int) -> tuple[np.ndarray, np.ndarray]:
    """(world vertices [V, 3], outward unit face normals [F, 3]) of collision mesh geom ``g``."""
    mid = model.geom_dataid[g]
    local = model.mesh_vert[model.mesh_vertadr[mid]: model.mesh_vertadr[mid] + model.mesh_vertnum[mid]]
    V = np.asarray(local, np.float64) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
    return V, ConvexHull(V).equations[:, :3]


def _inside_samples(V: np.ndarray, rng: np.random.Generator, count: int) -> np.ndarray:
    """[≤count, 3] points spread uniformly inside the convex hull of ``V`` (rejection from its box); its
    vertices when too few land inside (a sliver)."""
    eq = ConvexHull(V).equations  # [F, 4]
    lo, hi = V.min(0), V.max(0)
    P = lo + rng.random((count, 3)) * (hi - lo)
    P = P[(P @ eq[:, :3].T + eq[:, 3] <= 0).all(axis=1)]
    return P if len(P) >= 16 else V


def best_cut(VA: np.ndarray, NA: np.ndarray, VB: np.ndarray, NB: np.ndarray, hint: np.ndarray, gap: float,
             rng: np.random.Generator, samples: int = 1500) -> tuple[np.ndarray, float]:
    """The plane (n [3], c) that separates hulls A and B (A keeps n·x <= c − gap/2, B keeps n·x >= c + gap/2):
    along each candidate normal (the face normals of both hulls and ``hint``, the contact normal from A to B,
    each either way round) the plane halves the span where the two overlap (nothing says which part owns
    it), and the normal that cuts the least volume from the two together wins (volume counted on points
    spread inside each hull)."""
    volA, volB = ConvexHull(VA).volume, ConvexHull(VB).volume
    SA, SB = _inside_samples(VA, rng, samples), _inside_samples(VB, rng, samples)  # [SA, 3], [SB, 3]
    N = np.concatenate([NA, -NA, NB, -NB, hint[None], -hint[None]])  # [C, 3]
    N = N[np.unique(np.round(N, 4), axis=0, return_index=True)[1]]
    pa, pb = SA @ N.T, SB @ N.T  # [SA, C], [SB, C]
    lo, hi = (VB @ N.T).min(0), (VA @ N.T).max(0)  # [C]: A's top and B's bottom along each normal
    mid = 0.5 * (lo + hi)  # [C] the overlap split evenly: nothing says which part owns it
    cost = volA * (pa > mid - 0.5 * gap).mean(0) + volB * (pb < mid + 0.5 * gap).mean(0)  # [C]
    k = int(np.argmin(np.where(hi > lo, cost, np.inf)))
    return N[k], float(mid[k])


def find_cuts(layout: AssetLayout, mjcf_path: str, depth: float, gap: float, seed: int = 0
              ) -> tuple[dict[str, list[tuple[np.ndarray, float]]], list[str], float]:
    """(collision geom name -> half-spaces (n [3], d) in its body frame, keep n·x <= d; 'a/b at s: depth'
    per overlapping body pair; the deepest overlap) over the observed states of the asset ``mjcf_path``.
    Each overlapping hull pair is cut by ``best_cut``."""
    model = relaxed_model(mjcf_path)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    collision = {f[: -len(".obj")] for pa in layout.parts for f in pa.collisions}
    adjacent = {frozenset((pa.parent, pa.name)) for pa in layout.parts if pa.parent is not None}
    cuts: dict[str, list] = {}
    pairs: dict[str, float] = {}
    deepest = 0.0
    for state in layout.states:
        _set_state(model, data, layout, state)
        done = set()
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            n1, n2 = model.body(b1).name, model.body(b2).name
            names = model.geom(g1).name, model.geom(g2).name
            if b1 == b2 or frozenset((n1, n2)) in adjacent or not all(n in collision for n in names):
                continue
            pen = float(-c.dist)
            if pen <= depth or (g1, g2) in done:
                continue
            done.add((g1, g2))
            deepest = max(deepest, pen)
            key = f"{n1}/{n2} at {state}"
            pairs[key] = max(pairs.get(key, 0.0), pen)
            hint = np.asarray(c.frame[:3], np.float64)  # [3] contact normal, geom1 to geom2 (world)
            try:
                (VA, NA), (VB, NB) = _world_hull(model, data, g1), _world_hull(model, data, g2)
                n, mid = best_cut(VA, NA, VB, NB, hint, gap, rng)  # world
            except Exception:  # noqa: BLE001 - qhull rejects a flat hull: cut at the contact's own plane
                n, mid = hint, float(hint @ np.asarray(c.pos, np.float64))
            for name, b, sign in ((names[0], b1, 1.0), (names[1], b2, -1.0)):
                R, x0 = data.xmat[b].reshape(3, 3), data.xpos[b]
                nl = R.T @ (sign * n)  # keep nl · x <= dl (body frame)
                cuts.setdefault(name, []).append((nl, sign * (mid - float(n @ x0)) - 0.5 * gap))
    return cuts, [f"{k}: {v:.4g} m" for k, v in pairs.items()], deepest


def clip_hull(vertices: np.ndarray, planes: list[tuple[np.ndarray, float]],
              min_thickness: float = 0.0) -> trimesh.Trimesh | None:
    """The convex hull of ``vertices`` [V, 3] clipped by the half-spaces n·x <= d (None: nothing with volume
    is left, or a sliver thinner than ``min_thickness`` across its thinnest direction, which a simulator's
    qhull warns on)."""
    hull = convex_hull(vertices)
    for n, d in planes:
        if hull is None:
            return None
        if (np.asarray(hull.vertices) @ n <= d).all():
            continue
        hull = trimesh.intersections.slice_mesh_plane(hull, plane_normal=-n, plane_origin=n * d, cap=True)
        if hull is None or len(hull.vertices) < 4:
            return None
        try:
            hull = convex_hull(np.asarray(hull.vertices))
        except Exception:  # noqa: BLE001 - qhull rejects a flat remainder: it has no volume
            return None
        if hull.volume <= 0:
            return None
    v = np.asarray(hull.vertices)
    if min_thickness > 0 and float(np.ptp((v - v.mean(0)) @ np.linalg.svd(v - v.mean(0))[2][-1])) < min_thickness:
        return None
    return hull


def clear_overlaps(layout: AssetLayout, mjcf_path: str, assets_dir: str, s: OverlapSettings
                   ) -> tuple[AssetLayout, OverlapReport]:
    """Cut the overlapping hulls of the written asset (module doc); rewrites the cut OBJ files and the MJCF
    (``mjcf_path``) and returns the layout without any hull clipped away."""
    depth, gap = s.depth * layout.diagonal, s.gap * layout.diagonal
    total, dropped, first, left = 0, [], None, 0.0
    for _ in range(max(1, s.rounds)):
        cuts, pairs, left = find_cuts(layout, mjcf_path, depth, gap)
        first = pairs if first is None else first
        if not cuts:
            left = 0.0
            break
        for name, planes in cuts.items():
            path = os.path.join(assets_dir, f"{name}.obj")
            hull = clip_hull(np.asarray(trimesh.load(path, force="mesh", process=False).vertices), planes, gap)
            total += 1
            if hull is None:
                dropped.append(f"{name}.obj")
                os.remove(path)
            else:
                write_obj_plain(path, hull)
        if dropped:
            gone = set(dropped)
            layout = replace(layout, parts=tuple(
                replace(pa, collisions=tuple(f for f in pa.collisions if f not in gone)) for pa in layout.parts))
        write_mjcf(layout, mjcf_path)
    else:
        left = find_cuts(layout, mjcf_path, depth, gap)[2]
    rep = OverlapReport(total, tuple(dropped), tuple(first or ()), left)
    if rep.pairs:
        log.info("collision overlaps cut (%d hull clips, %d dropped): %s", rep.cuts, len(rep.dropped),
                 "; ".join(rep.pairs))
    return layout, rep
