"""Thin-panel collision: boxes fitted to the planar slabs of a part mesh.

Furniture is made of panels. A reconstructed (TSDF) panel is a thin shell: two large parallel faces with
opposite outward normals a few centimetres apart, and narrow edges. A convex decomposition of such a shell
either needs very many hulls or bridges the cavities between panels, and stands proud of the surface.
Here the part's own dominant planes give its frame, in which the faces whose normals follow an axis are
grouped into planar patches (``twin.planes``); a patch facing +k and one
facing −k a panel's thickness apart, overlapping in plane, make a slab, and a large patch with no partner
(a panel seen from one side only, e.g. the unseen underside of a bottom panel) makes a one-sided slab of
the part's typical panel thickness. A slab becomes a box only where its faces cover the box's faces
(``SlabSettings.coverage``), so a frame of narrow edges never becomes a solid plate. Every length is a
fraction of the part's diagonal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from twin.convex import convex_hull, convex_intersection, halfspaces
from twin.planes import AXES, Patch, all_patches, dominant_frame, refine_frame
from twin.settings import SlabSettings


@dataclass(frozen=True)
class Slab:
    """A box in the part's frame: ``frame @ x`` for x in [lo, hi] is the box in body coordinates."""

    frame: np.ndarray
    """[3, 3] rotation, columns = the part's frame axes in body coordinates."""
    lo: np.ndarray
    """[3] lower corner in frame coordinates."""
    hi: np.ndarray
    """[3] upper corner in frame coordinates."""
    axis: int
    """The thickness axis."""
    sides: int
    """2: both faces seen; 1: one face seen, the thickness assumed."""

    def mesh(self) -> trimesh.Trimesh:
        """The box as a closed, outward-facing triangle mesh in body coordinates."""
        T = np.eye(4)
        T[:3, :3] = self.frame
        T[:3, 3] = self.frame @ (0.5 * (self.lo + self.hi))
        return trimesh.creation.box(extents=self.hi - self.lo, transform=T)


def slab_solid(slab: Slab, V: np.ndarray, tol: float) -> trimesh.Trimesh:
    """The slab's collision solid: its box, cut down (two-sided slabs) to the convex hull of the mesh
    vertices within ``tol`` of it, so the box's corners follow the surface where it rounds off. V [V, 3]
    in frame coordinates. A one-sided slab has points on one face only and stays a box."""
    box = slab.mesh()
    if slab.sides < 2:
        return box
    near = V[((V >= slab.lo - tol) & (V <= slab.hi + tol)).all(1)]
    if len(near) < 8:
        return box
    try:
        hull = convex_hull(near @ slab.frame.T)
    except Exception:  # noqa: BLE001 - qhull on a flat set: nothing to trim with
        return box
    cut = convex_intersection([halfspaces(box), halfspaces(hull)])
    return cut if cut is not None and cut.volume > 0.5 * box.volume else box


@dataclass(frozen=True)
class SlabFit:
    """The slabs of a part and the faces they leave unexplained."""

    slabs: tuple[Slab, ...]
    """Accepted boxes, largest first."""
    leftover: np.ndarray
    """[F] bool: faces farther than the plane tolerance from every box."""
    frame: np.ndarray
    """[3, 3] the part's frame (columns)."""


def fit_slabs(mesh: trimesh.Trimesh, s: SlabSettings, exclude: np.ndarray | None = None) -> SlabFit:
    """Boxes for the planar slabs of ``mesh`` (body frame) and the faces they leave unexplained.
    ``exclude`` [F] bool: faces kept out of the fit (a handle's), always left over."""
    F = len(mesh.faces)
    diag = float(np.linalg.norm(mesh.extents))
    tol, t_min, t_max = s.plane_tol * diag, s.min_thickness * diag, s.max_thickness * diag
    min_area = s.min_area * diag * diag
    use = np.ones(F, bool) if exclude is None else ~np.asarray(exclude, bool)
    normals, areas = np.asarray(mesh.face_normals), np.asarray(mesh.area_faces)
    good = use & np.isfinite(normals).all(1) & (areas > 0)
    R = dominant_frame(normals[good], areas[good], s.angle_deg) if good.sum() >= 4 else np.eye(3)
    patches = all_patches(mesh, R, good, s.angle_deg, tol, min_area)
    R = refine_frame(R, patches, np.asarray(mesh.triangles_center), areas, 10 * tol)  # normals tilt; planes do not
    patches = all_patches(mesh, R, good, s.angle_deg, tol, min_area)
    V = np.asarray(mesh.vertices) @ R  # [V, 3] frame coordinates
    cen = V[np.asarray(mesh.faces)].mean(1)  # [F, 3]
    slabs = _pair(patches, R, V, tol, t_min, t_max, s.coverage)
    used = {id(p) for sl, pair in slabs for p in pair}
    thick = [sl.hi[sl.axis] - sl.lo[sl.axis] for sl, _ in slabs]
    t_one = float(np.clip(np.median(thick), t_min, t_max)) if thick else t_min
    boxes = [sl for sl, _ in slabs]
    inside_box = near_boxes(cen, boxes, tol)
    big = max(4.0 * min_area, s.one_sided_area * max((p.area for p in patches), default=0.0))
    for p in sorted(patches, key=lambda p: -p.area):  # one-sided panels: a large face nothing explains yet
        if p.area < big:
            break
        if id(p) in used or inside_box[p.faces].mean() > 0.5 or _backed(p, patches, t_max):
            continue
        sl = _one_sided(p, R, V, t_one, tol, s.coverage)
        if sl is not None and _overlap(sl, boxes) < 0.5:  # not a ripple of a panel already boxed
            boxes.append(sl)
            inside_box |= near_boxes(cen, [sl], tol)
    boxes.sort(key=lambda b: -float(np.prod(b.hi - b.lo)))
    leftover = ~near_boxes(cen, boxes, tol) | ~use
    return SlabFit(tuple(boxes), leftover, R)


def _pair(patches: list[Patch], R, V, tol, t_min, t_max, coverage) -> list[tuple[Slab, tuple[Patch, Patch]]]:
    """Greedy pairing of opposite patches (+k above -k, thickness in [t_min, t_max], overlapping in plane by
    at least half the smaller one, each filling its own rectangle), largest overlap first; each patch in
    one slab, whose in-plane extent is the union of the two. Then a face still unpaired whose partner is
    taken (a compartment's inner wall at another level than its neighbour's) makes a slab with that
    partner over its own extent."""
    cands = []
    for a in patches:
        for b in patches:
            if a.axis != b.axis or a.sign != 1 or b.sign != -1 or not t_min <= a.offset - b.offset <= t_max:
                continue
            ov = np.prod(np.maximum(0.0, np.minimum(a.hi, b.hi) - np.maximum(a.lo, b.lo)))
            small = min(np.prod(a.hi - a.lo), np.prod(b.hi - b.lo))
            if ov >= 0.5 * small > 0:
                cands.append((ov, a, b))
    cands = [c for c in sorted(cands, key=lambda c: -c[0]) if min(c[1].fill, c[2].fill) >= coverage]
    used: set[int] = set()
    out = []
    for _, a, b in cands:
        if id(a) in used or id(b) in used:
            continue
        lo2, hi2 = np.minimum(a.lo, b.lo), np.maximum(a.hi, b.hi)
        if _other_level(patches, a, b, t_max):  # the smaller face goes on at another level: no union
            lo2, hi2 = np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi)
        lo, hi = _grow_edges(V, a.axis, *_box(a.axis, b.offset, a.offset, lo2, hi2), tol)
        used |= {id(a), id(b)}
        out.append((Slab(R, lo, hi, a.axis, 2), (a, b)))
    for _, a, b in cands:  # a face left over whose partner is taken: one side of a panel at two levels
        if (id(a) in used) == (id(b) in used):
            continue
        free, taken = (a, b) if id(b) in used else (b, a)
        lo2, hi2 = np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi)
        if np.prod(hi2 - lo2) < 0.5 * np.prod(free.hi - free.lo):  # the free face must lie within its partner
            continue
        lo, hi = _box(a.axis, b.offset, a.offset, lo2, hi2)
        used.add(id(free))
        out.append((Slab(R, lo, hi, a.axis, 2), (a, b)))
    return out


def _other_level(patches: list[Patch], a: Patch, b: Patch, t_max: float) -> bool:
    """Whether the smaller face of the pair continues, over most of its partner's rectangle beyond its own,
    as patches behind it (the panel gets thinner there, e.g. a drawer's bottom and the thin swept floor
    behind it): then the slab covers only where both faces are. Otherwise the larger face's extent is the panel's
    (a side panel's inner face stops where the top and bottom panels join it; a thicker stretch gets a
    slab of its own)."""
    small, big = (a, b) if np.prod(a.hi - a.lo) <= np.prod(b.hi - b.lo) else (b, a)

    def common(p: Patch, q: Patch) -> float:
        return float(np.prod(np.maximum(0.0, np.minimum(p.hi, q.hi) - np.maximum(p.lo, q.lo))))

    beyond = float(np.prod(big.hi - big.lo)) - common(small, big)  # the big face's area the small one lacks
    thinner = 0.0
    for p in patches:
        recess = small.sign * (small.offset - p.offset)  # > 0: p lies behind the face, the panel is thinner there
        if p is not small and p.axis == small.axis and p.sign == small.sign and 0 < recess <= t_max:
            thinner += common(p, big) - common(p, small)
    return beyond > 0 and thinner >= 0.5 * beyond


def _backed(p: Patch, patches: list[Patch], t_max: float) -> bool:
    """Whether an opposite face lies behind the patch beyond a panel's thickness, over half of it: then the
    part is a thick block there (seen from both sides), not a panel seen from one side."""
    for q in patches:
        behind = p.sign * (p.offset - q.offset)
        if q.axis == p.axis and q.sign == -p.sign and behind > t_max:
            ov = np.prod(np.maximum(0.0, np.minimum(p.hi, q.hi) - np.maximum(p.lo, q.lo)))
            if ov >= 0.5 * np.prod(p.hi - p.lo):
                return True
    return False


def _one_sided(p: Patch, R, V, t: float, tol: float, coverage: float) -> Slab | None:
    """A box of thickness ``t`` behind the patch (against its outward normal), if its faces cover it."""
    if p.fill < coverage:
        return None
    lo_k, hi_k = (p.offset - t, p.offset) if p.sign > 0 else (p.offset, p.offset + t)
    lo, hi = _grow_edges(V, p.axis, *_box(p.axis, lo_k, hi_k, p.lo, p.hi), tol)
    return Slab(R, lo, hi, p.axis, 1)


def _box(k: int, lo_k: float, hi_k: float, lo2: np.ndarray, hi2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3-D corners of a box [lo_k, hi_k] along k and [lo2, hi2] in the plane."""
    lo, hi = np.zeros(3), np.zeros(3)
    lo[k], hi[k] = lo_k, hi_k
    lo[list(AXES[k])], hi[list(AXES[k])] = lo2, hi2
    return lo, hi


def _grow_edges(V: np.ndarray, k: int, lo: np.ndarray, hi: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The box's in-plane edges moved out, by steps of tol / 2 up to 3 tol, while the mesh vertices inside
    its thickness fill at least half of the step's strip along the edge (planar patches stop where a
    panel's edge starts to round off; a stray bump along one stretch of the edge does not count)."""
    lo, hi = lo.copy(), hi.copy()
    step, cell = 0.5 * tol, 2.0 * tol
    slab = V[(V[:, k] >= lo[k] - tol) & (V[:, k] <= hi[k] + tol)]
    for j in AXES[k]:
        o = 3 - k - j  # the other in-plane axis
        along = slab[(slab[:, o] >= lo[o]) & (slab[:, o] <= hi[o])]
        n_cells = max(1, int(np.ceil((hi[o] - lo[o]) / cell)))
        for end in (-1, 1):
            for _ in range(6):
                edge = lo[j] if end < 0 else hi[j]
                x = along[:, j] * end
                strip = along[(x > edge * end) & (x <= edge * end + step)]
                filled = len(np.unique(np.floor((strip[:, o] - lo[o]) / cell).astype(int)))
                if filled < 0.5 * n_cells:
                    break
                if end < 0:
                    lo[j] -= step
                else:
                    hi[j] += step
    return lo, hi


def _overlap(b: Slab, boxes) -> float:
    """Share of box ``b``'s volume inside the other boxes (same frame; pairwise, overlaps among them ignored)."""
    vol = float(np.prod(b.hi - b.lo))
    inter = sum(float(np.prod(np.maximum(0.0, np.minimum(b.hi, o.hi) - np.maximum(b.lo, o.lo)))) for o in boxes)
    return inter / vol if vol > 0 else 1.0


def near_boxes(points: np.ndarray, boxes, tol: float) -> np.ndarray:
    """[P] bool: points (frame coordinates) within ``tol`` of at least one box (inside counts)."""
    out = np.zeros(len(points), bool)
    for b in boxes:
        out |= ((points >= b.lo - tol) & (points <= b.hi + tol)).all(1)
    return out
