"""The faces a part's handle is searched on (gear.mesh.handles): the outer face along a direction (the
highest flat level facing that way, refined by a seeded RANSAC to the largest flat patch), which sides of
the part are free of the static body, and whether the part is a sliding panel. Every threshold is a
fraction of the part's size."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gear.io.result import JointResult
from gear.maths import object_scale, unit
from gear.mesh.handle_settings import HandleSettings

_RANSAC_TRIES = 300  # plane hypotheses per outer face (seeded: the same mesh gives the same face)


@dataclass(frozen=True)
class OuterFace:
    """The plane of a part's outer face and its extent."""

    normal: np.ndarray
    """[3] unit outward normal n (away from the static body)."""
    level: float
    """Height of the face along n (the plane is {x: x . n = level})."""
    points: np.ndarray
    """[M, 3] mesh vertices on the face (within two histogram bins of the level, one connected piece)."""
    size: float
    """The part's size (diagonal of its robust bounds)."""
    area: float
    """Area of the mesh facing along n at the face's level (scene units squared)."""


def outer_face(mesh: trimesh.Trimesh, n0: np.ndarray, s: HandleSettings = HandleSettings()) -> OuterFace:
    """The outer face of ``mesh`` seen along ``n0``: its normal that of the flat patch of largest area
    among the vertices facing along n0 (``face_normal``), its level the highest histogram peak of their
    heights, its extent the largest connected piece of mesh at that level."""
    v = np.asarray(mesh.vertices, np.float64)  # [V, 3]
    size = object_scale(v)
    bin_ = s.face_bin_frac * size
    N = np.asarray(mesh.vertex_normals, np.float64)  # [V, 3]
    area = vertex_area(mesh)  # [V]
    cos = np.cos(np.radians(s.face_angle_deg))
    facing = np.abs(N @ n0) > cos  # [V] either orientation (front and back faces)
    if facing.sum() < 3:
        facing = np.ones(len(v), bool)
    n = face_normal(v[facing], area[facing], unit(n0), cos, 0.5 * bin_)
    facing = np.abs(N @ n) > cos
    if facing.sum() < 3:
        facing = np.ones(len(v), bool)
    level = _top_level(v[facing] @ n, area[facing], bin_, s.face_peak_share)
    piece = _largest_piece(mesh, facing & (np.abs(v @ n - level) < 2.0 * bin_), area)
    return OuterFace(n, level, v[piece], size, float(area[piece].sum()))


def face_normal(p: np.ndarray, area: np.ndarray, n0: np.ndarray, cos: float, band: float,
                tries: int = _RANSAC_TRIES) -> np.ndarray:
    """[3] unit normal (towards ``n0``) of the plane through the most area of the points ``p`` [F, 3]
    (weights ``area`` [F]) within ``band`` of it, among planes within acos(``cos``) of n0: a seeded RANSAC
    over area-weighted triples, then a least-squares fit to the winner's points. A flat front is found
    even when a smeared edge or a mislabelled patch of another part tilts the mean of the normals."""
    if len(p) < 3 or area.sum() <= 0:
        return n0
    rng = np.random.default_rng(0)
    best, best_n = 0.0, n0
    for i in rng.choice(len(p), size=(tries, 3), p=area / area.sum()):  # [3] a triple
        n = np.cross(p[i[1]] - p[i[0]], p[i[2]] - p[i[0]])
        if np.linalg.norm(n) < 1e-12:
            continue
        n = unit(n) * np.sign(unit(n) @ n0)
        if n @ n0 < cos:
            continue
        score = float(area[np.abs((p - p[i[0]]) @ n) < band].sum())
        if score > best:
            best, best_n, at = score, n, np.abs((p - p[i[0]]) @ n) < band
    if best <= 0:
        return n0
    q = p[at] - np.average(p[at], axis=0, weights=area[at])
    n = np.linalg.eigh((q * area[at, None]).T @ q)[1][:, 0]  # [3] least-spread direction of the inliers
    n = n * np.sign(n @ n0)
    return n if n @ n0 >= cos else best_n


def _largest_piece(mesh: trimesh.Trimesh, keep: np.ndarray, area: np.ndarray) -> np.ndarray:
    """[V] bool: the connected piece (along mesh edges) of the ``keep`` vertices with the largest area."""
    if keep.sum() == 0:
        return keep
    e = np.asarray(mesh.edges_unique)  # [E, 2]
    e = e[keep[e[:, 0]] & keep[e[:, 1]]]
    n = len(keep)
    _, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    sizes = np.bincount(lab[keep], weights=area[keep], minlength=lab.max() + 1)  # [C]
    return keep & (lab == int(np.argmax(sizes)))


def _top_level(h: np.ndarray, area: np.ndarray, bin_: float, share: float) -> float:
    """The height of the highest histogram peak of ``h`` [F] (area-weighted by ``area`` [F]) holding at least
    ``share`` of the largest peak: the outermost face, not a small protrusion's."""
    counts, edges = np.histogram(h, bins=max(3, int(np.ceil((h.max() - h.min()) / bin_)) + 1), weights=area)  # the
    # smoothing below needs 3 bins (a perfectly flat face fits in one)
    smooth = np.convolve(counts, [1, 2, 1], mode="same")  # [B] fusion noise spreads a plane over bins
    k = int(np.flatnonzero(smooth >= share * smooth.max()).max())
    centre = 0.5 * (edges[k] + edges[k + 1])
    near = np.abs(h - centre) < 1.5 * bin_
    return float(np.average(h[near], weights=area[near])) if area[near].sum() > 0 else float(centre)


def vertex_area(mesh: trimesh.Trimesh) -> np.ndarray:
    """[V] a third of the area of the triangles around each vertex."""
    area = np.zeros(len(mesh.vertices))
    np.add.at(area, np.asarray(mesh.faces).ravel(), np.repeat(np.asarray(mesh.area_faces) / 3.0, 3))
    return area


def in_face_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane orthogonal to ``n``."""
    u = unit(np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))]))
    return u, np.cross(n, u)


def panel_normal(v: np.ndarray, joint: JointResult, s: HandleSettings) -> np.ndarray | None:
    """[3] the thin direction of a part ``v`` [V, 3] that is a panel sliding in its own plane (thinner than
    ``panel_frac`` of its middle extent, its slide within 20° of the plane; a drawer slides along its
    front's normal), or None."""
    if joint.type != "prismatic" or len(v) < 10:
        return None
    c = v - v.mean(0)
    dirs = np.linalg.svd(c, full_matrices=False)[2]  # [3, 3] rows: principal directions, widest first
    ext = [float(np.subtract(*np.quantile(c @ d, [0.99, 0.01]))) for d in dirs]
    thin = dirs[2]
    along = abs(float(thin @ unit(np.asarray(joint.axis, np.float64))))  # the slide's share off the plane
    if ext[2] > s.panel_frac * ext[1] or along > np.sin(np.radians(20.0)):
        return None
    return thin


def blocked(v: np.ndarray, static: np.ndarray, c: np.ndarray, tol: float) -> float:
    """Share of the ``static`` [S, 3] points in front of the part ``v`` [V, 3] along ``c``: beyond the part's
    extent by more than ``tol`` and within its outline seen along ``c``."""
    basis = np.stack(in_face_basis(c), 1)  # [3, 2]
    lo, hi = np.quantile(v @ basis, [0.01, 0.99], axis=0)
    uv = static @ basis  # [S, 2]
    ahead = static @ c > np.quantile(v @ c, 0.99) + tol
    return float(np.mean(ahead & np.all((uv >= lo) & (uv <= hi), axis=1)))


def _side_directions(face: OuterFace, joint: JointResult) -> list[np.ndarray]:
    """Two in-face directions along the part's sides: for a hinged part the hinge axis and the direction
    across it, else the edges of the face's smallest enclosing rectangle."""
    n = face.normal
    if joint.type == "revolute":
        a = unit(np.asarray(joint.axis, np.float64) - (np.asarray(joint.axis, np.float64) @ n) * n)
        return [unit(np.cross(n, a)), a]
    u, w = in_face_basis(n)
    uv = face.points @ np.stack([u, w], 1)  # [M, 2]
    R = trimesh.bounds.oriented_bounds_2D(uv)[0][:2, :2] if len(uv) >= 3 else np.eye(2)  # [2, 2] rows: edges
    return [unit(a * u + b * w) for a, b in R]


def candidate_faces(mesh: trimesh.Trimesh, joint: JointResult, n0: np.ndarray, static: np.ndarray,
                    s: HandleSettings, sides: bool = True) -> list[OuterFace]:
    """The outer face along ``n0`` (turned round when the static body is in front of it and not behind),
    then, with ``sides``, the part's other free sides that are real faces, larger first (see the module
    docstring). A sliding panel gets no sides: they are its thin edges."""
    v = np.asarray(mesh.vertices, np.float64)  # [V, 3]
    tol = s.face_bin_frac * object_scale(v)
    if blocked(v, static, n0, tol) > max(blocked(v, static, -n0, tol), s.free_share):
        n0 = -n0
    first = outer_face(mesh, n0, s)
    if not sides:
        return [first]
    dirs = _side_directions(first, joint)
    ext = [float(np.ptp(v @ d)) for d in dirs]
    thick = float(np.ptp(v @ first.normal))
    order = [(ext[1 - i] * thick, sg * d) for i, d in enumerate(dirs) for sg in (1.0, -1.0)]
    order.sort(key=lambda t: -t[0])
    faces = [first]
    for _, c in order:
        if blocked(v, static, c, tol) >= s.free_share:
            continue
        face = outer_face(mesh, c, s)
        side = 0.1 * face.size  # a side holds a handle only when it is a real face, square to its direction
        if face.normal @ c >= np.cos(np.radians(0.4 * s.face_angle_deg)) and face.area >= side * side:
            faces.append(face)
    return faces
