"""twin.slabs / twin.planes / twin.collision: thin panels of a reconstruction-like (open, rippled) cabinet
become boxes on its surface, in the part's own frame; a handle keeps a hull of its own with a gap behind
it; a leftover open piece is bisected into hulls that lie on it, and so is a closed one CoACD fails on."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from twin.collision import bisect_hulls, part_collision
from twin.inertia import part_inertial
from twin.model import Handle
from twin.planes import dominant_frame
from twin.settings import CoacdSettings, ExportSettings, SlabSettings
from twin.slabs import fit_slabs

T = 0.02  # panel thickness (m)
PANELS = {  # an open-front cabinet 0.6 x 0.4 x 0.8 m: name -> (lo, hi)
    "left": ([-0.3, -0.2, 0.0], [-0.3 + T, 0.2, 0.8]), "right": ([0.3 - T, -0.2, 0.0], [0.3, 0.2, 0.8]),
    "bottom": ([-0.3 + T, -0.2, 0.0], [0.3 - T, 0.2, T]), "top": ([-0.3 + T, -0.2, 0.8 - T], [0.3 - T, 0.2, 0.8]),
    "back": ([-0.3 + T, 0.2 - T, T], [0.3 - T, 0.2, 0.8 - T]),
}


def rippled(mesh: trimesh.Trimesh, amp: float = 0.001, edge: float = 0.012, seed: int = 0) -> trimesh.Trimesh:
    """The mesh subdivided to ``edge`` and its vertices moved by up to ``amp`` along their normals (a TSDF
    surface's ripple)."""
    V, F = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, edge, max_iter=12)
    m = trimesh.Trimesh(V, F, process=True)
    m.vertices += np.random.default_rng(seed).uniform(-amp, amp, (len(m.vertices), 1)) * m.vertex_normals
    return m


def cabinet(drop_bottom_underside: bool = True) -> trimesh.Trimesh:
    """The panels as one open surface; the bottom panel's underside removed (no camera saw it)."""
    parts = []
    for name, (lo, hi) in PANELS.items():
        box = trimesh.creation.box(bounds=np.array([lo, hi]))
        if name == "bottom" and drop_bottom_underside:
            box.update_faces(box.face_normals[:, 2] > -0.9)
        parts.append(box)
    return rippled(trimesh.util.concatenate(parts))


def true_volume() -> float:
    return float(sum(np.prod(np.subtract(hi, lo)) for lo, hi in PANELS.values()))


def test_panels_become_boxes_on_the_surface():
    mesh = cabinet()
    fit = fit_slabs(mesh, SlabSettings())
    assert np.allclose(fit.frame, np.eye(3), atol=5e-3)
    for name, (lo, hi) in PANELS.items():  # each panel lies in a box of its thickness (to 3 mm)
        k = int(np.argmin(np.subtract(hi, lo)))
        fits = [b for b in fit.slabs if b.axis == k and abs((b.hi - b.lo)[k] - T) < 0.003
                and (b.lo <= np.add(lo, 0.003)).all() and (b.hi >= np.subtract(hi, 0.003)).all()]
        assert fits, name
    assert all((b.lo >= -0.303).all() and (b.hi <= [0.303, 0.203, 0.803]).all() for b in fit.slabs)
    assert fit.leftover.mean() < 0.05  # nearly every face lies on a box


def test_rotated_part_gets_its_own_frame_and_the_same_boxes():
    R = trimesh.transformations.rotation_matrix(np.radians(20.0), [0, 0, 1])
    mesh = cabinet()
    mesh.apply_transform(R)
    frame = dominant_frame(mesh.face_normals, mesh.area_faces)
    assert np.degrees(np.arccos(np.clip(abs(frame[:, 0] @ R[:3, 0]), -1, 1))) < 1.0
    fit = fit_slabs(mesh, SlabSettings())
    assert abs(abs(fit.frame[:, 0] @ R[:3, 0]) - 1.0) < 1e-4  # refined on the planes: well under 1 degree
    assert len([b for b in fit.slabs if b.sides == 2]) >= 4


def test_collision_follows_the_panels_and_mass_comes_from_their_union():
    mesh = cabinet()
    r = part_collision(mesh, ExportSettings(), "base")
    assert r.method == "slabs" and r.boxes >= 5 and not r.notes
    vol = part_inertial(mesh, r.hulls, 600.0).volume  # the open surface: the union of the pieces
    assert vol == pytest.approx(true_volume(), rel=0.1)
    pts, _ = trimesh.sample.sample_surface_even(trimesh.util.concatenate(list(r.hulls[: r.boxes])), 3000, seed=0)
    d = np.abs(trimesh.proximity.signed_distance(mesh, pts))
    assert np.median(d) < 0.002 and (d < 0.003).mean() > 0.8  # the boxes' faces lie on the surface (the rest
    # is inside the union, where panels meet)


def door_with_handle(standoff: float = 0.04, bar: float = 0.012) -> tuple[trimesh.Trimesh, Handle]:
    """A 0.5 x 0.02 x 0.7 m door (front face y = -0.02) with a vertical bar handle on two legs."""
    door = trimesh.creation.box(bounds=[[-0.25, -0.02, 0.0], [0.25, 0.0, 0.7]])
    x0, z0, zl = -0.18, 0.35, 0.2
    bar_m = trimesh.creation.box(bounds=[[x0 - bar / 2, -0.02 - standoff, z0 - zl / 2], [x0 + bar / 2, -0.02 - standoff + bar, z0 + zl / 2]])
    legs = [trimesh.creation.box(bounds=[[x0 - bar / 2, -0.02 - standoff + bar, z - bar / 2], [x0 + bar / 2, -0.02, z + bar / 2]])
            for z in (z0 - zl / 2 + bar / 2, z0 + zl / 2 - bar / 2)]
    mesh = rippled(trimesh.util.concatenate([door, bar_m] + legs), amp=0.0005)
    h = Handle(np.array([x0, -0.02 - standoff + bar / 2, z0]), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]),
               bar, zl, standoff, "model")
    return mesh, h


def test_handle_keeps_its_own_hull_with_a_gap_behind_it():
    mesh, h = door_with_handle()
    r = part_collision(mesh, ExportSettings(), "door", handle=h)
    assert r.handle_hulls == 1 and r.boxes >= 1
    grip = r.hulls[r.boxes]
    assert grip.bounds[1, 1] < -0.02 - 0.01  # at least 1 cm of free space in front of the door face
    assert grip.bounds[0, 1] == pytest.approx(-0.06, abs=0.003)  # reaches the bar's front
    door_box = r.hulls[0]
    assert door_box.bounds[0, 1] == pytest.approx(-0.02, abs=0.003)  # the door's box is not swallowed by the handle
    without = part_collision(mesh, ExportSettings(), "door")
    assert without.handle_hulls == 0


def test_a_handle_missing_from_the_mesh_gets_a_box_of_its_measured_size():
    """A handle found from the surfels (a thin bar the fusion smoothed away) is not in the mesh: it gets a
    box of its measured width x length over the front half of its standoff, with the gap behind it."""
    _, h = door_with_handle()
    door = rippled(trimesh.creation.box(bounds=[[-0.25, -0.02, 0.0], [0.25, 0.0, 0.7]]), amp=0.0005)
    r = part_collision(door, ExportSettings(), "door", handle=h)
    assert r.handle_hulls == 1 and any("not in the mesh" in n for n in r.info)
    lo, hi = r.hulls[r.boxes].bounds
    assert hi[1] < -0.02 - 0.01 and lo[1] == pytest.approx(h.position[1], abs=1e-6)  # the front half, a gap behind
    assert hi[0] - lo[0] == pytest.approx(h.width, abs=0.003) and hi[2] - lo[2] == pytest.approx(h.length, abs=0.003)
    flat = Handle(h.position, h.approach, h.axis, h.width, 0.0, 0.0, "far_edge")  # nothing to hold: no box
    assert part_collision(door, ExportSettings(), "door", handle=flat).handle_hulls == 0


def test_open_pieces_are_bisected_and_closed_ones_fall_back_to_it():
    a = np.linspace(0, np.pi, 40)
    z = np.linspace(0, 0.5, 20)
    A, Z = np.meshgrid(a, z, indexing="ij")
    V = np.stack([0.2 * np.cos(A), 0.2 * np.sin(A), Z], -1).reshape(-1, 3)  # an open half-cylinder sheet
    idx = np.arange(40 * 20).reshape(40, 20)
    F = np.concatenate([np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:]], -1).reshape(-1, 3),
                        np.stack([idx[:-1, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 3)])
    sheet = trimesh.Trimesh(V, F)
    tol = 0.004 * float(np.linalg.norm(sheet.extents))
    hulls = bisect_hulls(sheet, tol, budget=16)
    assert 2 <= len(hulls) <= 16
    pts, _ = trimesh.sample.sample_surface_even(trimesh.util.concatenate(hulls), 2000, seed=0)
    d, _, _ = trimesh.proximity.closest_point(sheet, pts)
    assert np.percentile(np.linalg.norm(pts - d, axis=1), 90) < 3 * tol
    r = part_collision(sheet, ExportSettings(), "sheet")  # open: bisected, not a degradation
    assert len(r.hulls) >= 2 and not r.notes
    ring = trimesh.creation.torus(0.2, 0.03, major_sections=48, minor_sections=16)  # closed, concave, no planes
    s = ExportSettings(coacd=CoacdSettings(piece_time_limit_s=0.05))  # CoACD cannot finish in 0.05 s
    r = part_collision(ring, s, "ring")
    assert r.boxes == 0 and len(r.hulls) >= 4 and any("bisected" in n for n in r.notes)


def test_a_handle_measured_thinner_than_the_tolerance_still_gets_a_box():
    """A bar the surfels measure 2 mm wide (under 2 × the plane tolerance) is still a bar a finger meets: its
    box is made that wide, not dropped."""
    _, h = door_with_handle()
    door = rippled(trimesh.creation.box(bounds=[[-0.25, -0.02, 0.0], [0.25, 0.0, 0.7]]), amp=0.0005)
    thin = Handle(h.position, h.approach, h.axis, 0.002, h.length, h.standoff, "protrusion")
    r = part_collision(door, ExportSettings(), "door", handle=thin)
    assert r.handle_hulls == 1
    lo, hi = r.hulls[r.boxes].bounds
    tol = ExportSettings().slabs.plane_tol * float(np.linalg.norm(door.extents))
    assert hi[0] - lo[0] == pytest.approx(2 * tol, rel=0.05) and hi[1] < -0.02 - 0.01


def test_a_handle_seen_only_in_part_gets_its_measured_box():
    """Only one leg of the bar is in the mesh (the fusion lost the rest): its hull is off the line a finger
    comes in along, so the handle gets the box of its measured size, which that line meets."""
    door = trimesh.creation.box(bounds=[[-0.25, -0.02, 0.0], [0.25, 0.0, 0.7]])
    x0, z0, zl, bar, standoff = -0.18, 0.35, 0.2, 0.012, 0.04
    leg = trimesh.creation.box(bounds=[[x0 - bar / 2, -0.02 - standoff, z0 + zl / 2 - bar],
                                       [x0 + bar / 2, -0.02, z0 + zl / 2]])
    mesh = rippled(trimesh.util.concatenate([door, leg]), amp=0.0005)
    h = Handle(np.array([x0, -0.02 - standoff + bar / 2, z0]), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]),
               bar, zl, standoff, "protrusion")
    r = part_collision(mesh, ExportSettings(), "door", handle=h)
    assert r.handle_hulls == 1
    lo, hi = r.hulls[r.boxes].bounds
    assert lo[2] < z0 < hi[2] and lo[0] < x0 < hi[0]  # the finger's line through the site meets it
    assert hi[2] - lo[2] == pytest.approx(zl, abs=0.003)
