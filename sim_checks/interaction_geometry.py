"""Interaction-geometry stage of ``validate``: is the collision geometry where the visual surface is, and
is the mass plausible for the solid it describes?

Offset: rays are cast at the MJCF in its reference configuration (q = 0) against the visual geoms and,
separately, against the collision geoms (MuJoCo ``mj_ray``, which intersects mesh triangles and gives the
surface normal by the mesh's winding). Exterior rays come from ``directions`` directions spread over the
sphere, each an orthographic ``grid`` × ``grid`` bundle covering the object's bounding sphere (rays starting
below the floor the asset stands on, at its lowest point, are left out unless ``from_below``: they would see
the underside no camera saw); interior rays start at free points inside the object's cavities (enclosed by
the visual surface) and fan out over the sphere; one that starts inside a collision geom meets the collision
at once (a cavity the collision fills).

For every ray that hits both, the offset is the collision hit's distance from the visual surface's tangent
plane at the visual hit: |first collision hit − first visual hit| along the ray times |cos| of the angle
between the ray and the visual normal there (along the ray alone, a ray grazing a thin slab would turn a
millimetre off the surface into centimetres), as a fraction of the bounding diagonal. An interior ray whose
first visual hit is a back face (the normal along the ray) leaves the visual solid there: that wall's inner
face was never seen, everything before the exit is solid as far as the visual surface says, and a collision
that gives the wall its thickness is no error; for such a ray only a collision met beyond the exit counts
(max(0, t_collision − t_visual) in place of the absolute difference). The rows are the offsets' median and
95th percentile (per-body medians in the detail), and the share of rays that hit only one of the two (a
silhouette that grew or shrank).

Mass: each body's collision solid (the union of its convex collision geoms) is measured by Monte-Carlo
sampling, independently of the exporter; mass ÷ that volume is the implied density, which must lie in
[``density_min``, ``density_max``] (kg / m³: scene units are metres).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from gear.maths import perpendicular_basis
from sim_checks.report import Check, bound, flag
from sim_checks.settings import GeometrySettings

GROUP = "interaction"
VISUAL_GROUP, COLLISION_GROUP = 1, 4
"""Geom groups the private ray model puts visual and collision geoms in (mj_ray filters by group)."""


@dataclass(frozen=True)
class RayOffsets:
    """First-hit offsets of the collision geometry from the visual geometry along rays."""

    offsets: np.ndarray
    """[N] |t_collision − t_visual| × |cos| to the visual normal / diagonal, rays that hit both (module doc)."""
    body: np.ndarray
    """[N] body id of the first visual hit of each of those rays."""
    interior: np.ndarray
    """[N] bool: the ray started at an interior point."""
    points: np.ndarray
    """[N, 3] first visual hit of each of those rays (world frame at q = 0)."""
    directions: np.ndarray
    """[N, 3] unit direction of each of those rays."""
    one_sided: int
    """Rays that hit only one of the two geometries."""
    rays: int
    """Rays that hit either."""
    diagonal: float
    """The bounding diagonal the offsets are relative to."""
    exits: int = 0
    """Interior rays, among ``offsets``, whose first visual hit was a back face (see the module doc)."""


def geom_roles(model) -> tuple[np.ndarray, np.ndarray]:
    """(visual geom ids, collision geom ids): collision geoms collide (contype or conaffinity set); visual
    ones do not and are meshes (planes, e.g. a scene floor, are neither)."""
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)  # [G]
    not_plane = model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE
    return np.flatnonzero(~collides & not_plane & (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH)), \
        np.flatnonzero(collides & not_plane)


def ray_model(model):
    """A private copy with visual geoms in ``VISUAL_GROUP``, collision geoms in ``COLLISION_GROUP``, every
    other geom in group 5 and all opaque (mj_ray skips transparent geoms)."""
    m = copy.copy(model)
    vis, col = geom_roles(m)
    m.geom_group[:] = 5
    m.geom_group[vis] = VISUAL_GROUP
    m.geom_group[col] = COLLISION_GROUP
    m.geom_rgba[:, 3] = 1.0
    return m


def sphere_directions(n: int) -> np.ndarray:
    """[n, 3] unit vectors spread evenly over the sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5 ** 0.5) * k
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def exterior_rays(center: np.ndarray, radius: float, dirs: np.ndarray, grid: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(origins [R, 3], unit directions [R, 3]): per direction an orthographic grid × grid bundle of
    parallel rays (jittered within its cells) covering the disk of ``radius`` about ``center``."""
    origins, vecs = [], []
    u = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0  # [grid] cell centres in [-1, 1]
    for d in dirs:
        a, b = perpendicular_basis(d)
        uu, vv = np.meshgrid(u, u, indexing="ij")
        jit = (rng.random((2, grid, grid)) - 0.5) * (2.0 / grid)
        s, t = (uu + jit[0]).ravel(), (vv + jit[1]).ravel()  # [grid²]
        keep = s * s + t * t <= 1.0
        o = center - 1.5 * radius * d + radius * (s[keep, None] * a + t[keep, None] * b)
        origins.append(o)
        vecs.append(np.broadcast_to(d, o.shape))
    return np.concatenate(origins), np.concatenate(vecs)


def cast(model, data, origins: np.ndarray, vecs: np.ndarray, group: int,
         normals: bool = False) -> tuple[np.ndarray, ...]:
    """(t [R] first-hit distance, NaN for a miss; body [R] id of the body hit, -1 for a miss) against the
    geoms of ``group``; with ``normals`` also [R, 3] the surface normal at each hit (zero for a miss), which
    follows the mesh's winding: along the ray for a back face."""
    mask = np.zeros(6, np.uint8)
    mask[group] = 1
    gid = np.zeros(1, np.int32)
    nrm = np.zeros(3)
    t = np.full(len(origins), np.nan)
    body = np.full(len(origins), -1, np.int64)
    N = np.zeros((len(origins), 3))
    for i, (o, v) in enumerate(zip(origins, vecs)):
        d = mujoco.mj_ray(model, data, o, v, mask, 1, -1, gid, nrm)
        if d >= 0:
            t[i], body[i], N[i] = d, model.geom_bodyid[gid[0]], nrm
    return (t, body, N) if normals else (t, body)


def collision_hulls(model, data) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(body id, [n, 3] world vertices, [K, 4] half-space equations, n·x + c <= 0 inside) of every collision
    geom in the current configuration; mesh geoms by the convex hull of their vertices, primitives by their
    bounding box."""
    out = []
    for g in geom_roles(model)[1]:
        world = geom_vertices(model, data, g)  # [n, 3]
        try:
            out.append((int(model.geom_bodyid[g]), world, ConvexHull(world).equations))
        except Exception:  # noqa: BLE001 - a flat geom has no volume: it cannot contain a point
            continue
    return out


def inside_any(points: np.ndarray, hulls: list) -> np.ndarray:
    """[P] bool: inside at least one of the convex ``hulls`` (``collision_hulls`` entries)."""
    inside = np.zeros(len(points), bool)
    for _, verts, eq in hulls:
        box = np.flatnonzero(((points >= verts.min(0)) & (points <= verts.max(0))).all(1) & ~inside)
        inside[box[(points[box] @ eq[:, :3].T + eq[:, 3] <= 0).all(axis=1)]] = True
    return inside


def interior_origins(model, data, lo: np.ndarray, hi: np.ndarray, hulls, count: int, diag: float) -> np.ndarray:
    """[≤count, 3] points in the object's cavities, as the visual surface shows them: grid points of the
    bounds at least 2% of the diagonal from the visual surface in 26 probe directions, at least 24 of which
    hit it (enclosed), outside the collision extent of every movable body (a closed drawer's inside is its
    own box, which no camera saw); spread by farthest-point order. A point may lie inside a collision geom:
    then the collision fills the cavity there."""
    if count <= 0:
        return np.zeros((0, 3))
    ax = [np.linspace(lo[k], hi[k], 9)[1:-1] for k in range(3)]
    P = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)  # [343, 3]
    for b in {h[0] for h in hulls if model.body_parentid[h[0]] != 0 or model.body_jntnum[h[0]] > 0}:
        pts = np.concatenate([h[1] for h in hulls if h[0] == b])  # a movable body's collision extent
        P = P[~((P >= pts.min(0)) & (P <= pts.max(0))).all(1)]
    probes = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if x or y or z], float)
    probes /= np.linalg.norm(probes, axis=1, keepdims=True)  # [26, 3]
    keep = []
    for p in P:
        t, _ = cast(model, data, np.broadcast_to(p, probes.shape), probes, VISUAL_GROUP)
        hit = np.isfinite(t)
        if hit.sum() >= 24 and np.nanmin(t) > 0.02 * diag:
            keep.append(p)
    if not keep:
        return np.zeros((0, 3))
    K = np.asarray(keep)
    idx = [int(np.argmin(np.linalg.norm(K - K.mean(0), axis=1)))]
    dist = np.linalg.norm(K - K[idx[0]], axis=1)
    while len(idx) < min(count, len(K)):
        idx.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(K - K[idx[-1]], axis=1))
    return K[idx]


def ray_offsets(model, s: GeometrySettings, seed: int = 0) -> RayOffsets:
    """First-hit offsets of the collision geoms from the visual geoms at the reference configuration."""
    m = ray_model(model)
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    pts = np.concatenate([geom_vertices(m, data, g) for g in geom_roles(m)[0]])  # [P, 3]
    lo, hi = pts.min(0), pts.max(0)
    diag = float(np.linalg.norm(hi - lo))
    rng = np.random.default_rng(seed)
    O, V = exterior_rays(0.5 * (lo + hi), 0.5 * diag, sphere_directions(s.directions), s.grid, rng)
    if not s.from_below:  # the asset stands on a floor at its lowest point: nothing reaches it from below
        O, V = O[O[:, 2] >= lo[2]], V[O[:, 2] >= lo[2]]
    interior = np.zeros(len(O), bool)
    hulls = collision_hulls(m, data)
    pts = interior_origins(m, data, lo, hi, hulls, s.interior_points, diag)
    if len(pts):
        fan = sphere_directions(s.interior_rays)
        O = np.concatenate([O] + [np.broadcast_to(p, fan.shape) for p in pts])
        V = np.concatenate([V] + [fan] * len(pts))
        interior = np.concatenate([interior, np.ones(len(pts) * len(fan), bool)])
    tv, bv, nv = cast(m, data, O, V, VISUAL_GROUP, normals=True)  # nv [R, 3]
    tc, _ = cast(m, data, O, V, COLLISION_GROUP)
    tc[interior & inside_any(O, hulls)] = 0.0  # a ray starting inside a collision geom meets it at once
    both = np.isfinite(tv) & np.isfinite(tc)
    either = np.isfinite(tv) | np.isfinite(tc)
    exits = interior & ((nv * V).sum(axis=1) > 0)  # [R] left the visual solid: its inner face unseen
    along = np.where(exits, np.maximum(tc - tv, 0.0), np.abs(tc - tv))  # [R] along the ray
    gap = along * np.abs((nv * V).sum(axis=1))  # [R] from the visual surface's tangent plane at its hit
    return RayOffsets(gap[both] / diag, bv[both], interior[both], O[both] + tv[both, None] * V[both], V[both],
                      int((either & ~both).sum()), int(either.sum()), diag, int((exits & both).sum()))


def geom_vertices(model, data, g: int) -> np.ndarray:
    """[n, 3] world vertices of a mesh geom (the 8 corners of its local bounding box for a primitive)."""
    if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
        mid = model.geom_dataid[g]
        local = model.mesh_vert[model.mesh_vertadr[mid]:model.mesh_vertadr[mid] + model.mesh_vertnum[mid]]
    else:
        c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = c + h * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return np.asarray(local, np.float64) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]


def union_volumes(model, data, samples: int, seed: int = 0) -> dict[int, float]:
    """Body id -> volume of the union of its collision geoms' convex hulls (Monte Carlo over each body's
    bounding box, ``samples`` points per body)."""
    per_body: dict[int, list] = {}
    for h in collision_hulls(model, data):
        per_body.setdefault(h[0], []).append(h)
    rng = np.random.default_rng(seed)
    out = {}
    for b, hulls in per_body.items():
        verts = np.concatenate([h[1] for h in hulls])
        lo, hi = verts.min(0), verts.max(0)
        P = lo + rng.random((samples, 3)) * (hi - lo)  # [S, 3]
        out[b] = float(inside_any(P, hulls).mean() * np.prod(hi - lo))
    return out


def offset_rows(r: RayOffsets, s: GeometrySettings, names: dict[int, str]) -> list[Check]:
    """Median and 95th-percentile offset rows and the one-sided share row."""
    if not len(r.offsets):
        return [bound(GROUP, "collision-offset/median", float("nan"), s.offset_median, unit="rel",
                      detail="no ray hit both the visual and the collision geometry")]
    per = ", ".join(f"{names.get(int(b), b)} {np.median(r.offsets[r.body == b]):.2%}" for b in np.unique(r.body))
    where = f"{len(r.offsets)} rays ({int(r.interior.sum())} from inside); median by body: {per}"
    out = [
        bound(GROUP, "collision-offset/median", float(np.median(r.offsets)), s.offset_median, unit="rel", detail=where),
        bound(GROUP, "collision-offset/p95", float(np.percentile(r.offsets, 95)), s.offset_p95, unit="rel",
              detail=f"max {r.offsets.max():.2%} of the diagonal {r.diagonal:.4g}"),
        bound(GROUP, "collision-offset/one-sided", r.one_sided / max(r.rays, 1), s.one_sided_max, unit="of rays",
              detail=f"{r.one_sided} of {r.rays} rays hit only one of visual / collision"),
    ]
    if r.interior.any():  # the cavities on their own: inner walls, shelves, the back of a door
        inner = r.offsets[r.interior]
        out.append(bound(GROUP, "collision-offset/inside-median", float(np.median(inner)), s.offset_median, unit="rel",
                         detail=f"{len(inner)} rays from inside ({r.exits} left the visual solid first, its inner face "
                                f"unseen); 95th percentile {np.percentile(inner, 95):.2%}"))
    return out


def mass_rows(model, s: GeometrySettings, seed: int = 0) -> list[Check]:
    """One implied-density row per body with collision geometry."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rows = []
    for b, vol in sorted(union_volumes(model, data, s.volume_samples, seed).items()):
        mass = float(model.body_mass[b])
        rho = mass / vol if vol > 0 else float("inf")
        low = rho < s.density_min  # the row shows the bound it is nearer to breaking
        rows.append(bound(GROUP, f"mass/{model.body(b).name}/density", rho, s.density_min if low else s.density_max,
                          ">=" if low else "<=", "kg/m^3", f"mass {mass:.4g} kg / collision solid {vol:.4g} m^3; "
                          f"plausible [{s.density_min:g}, {s.density_max:g}]"))
    return rows


def run(model, s: GeometrySettings, checks: list[Check], seed: int = 0) -> RayOffsets | None:
    """The stage: offset and mass rows for the compiled MJCF ``model`` (None: the MJCF did not load)."""
    if model is None:
        checks.append(flag(GROUP, "collision-offset", False, "MJCF did not load: no interaction-geometry checks"))
        return None
    r = ray_offsets(model, s, seed)
    checks.extend(offset_rows(r, s, {b: model.body(b).name for b in range(model.nbody)}))
    checks.extend(mass_rows(model, s, seed))
    return r
