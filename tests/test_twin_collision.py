"""twin.collision: CoACD decomposition of a whole part (slab boxes off; in a killable subprocess), its
time-limit fallback and report entry, per-piece hulls, hull vertex caps, mesh clean-up. The slab path
(boxes for panels, handle hulls, leftover pieces) is tested in test_twin_slabs.py."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from lxml import etree

from twin.collision import cap_hull_vertices, part_collision
from twin.export import export
from twin.inertia import part_inertial
from twin.meshes import clean_mesh
from twin.model import ArticulatedObject, Joint, Part
from twin.settings import CoacdSettings, ExportSettings, SlabSettings

WHOLE = SlabSettings(enabled=False)  # CoACD on the whole part


def l_shape(s: float = 1.0) -> trimesh.Trimesh:
    """Two overlapping bars forming an L (true volume 0.072 s^3, convex hull 0.136 s^3)."""
    a = trimesh.creation.box(bounds=np.array([[0, 0, 0], [1, 0.2, 0.2]]) * s)
    b = trimesh.creation.box(bounds=np.array([[0, 0, 0], [0.2, 1, 0.2]]) * s)
    m = trimesh.util.concatenate([a, b])
    return trimesh.Trimesh(m.vertices, m.faces)


def two_part_object(child_mesh) -> ArticulatedObject:
    base = trimesh.creation.box(bounds=[[-0.1, -0.1, -0.3], [0.1, 0.1, -0.05]])
    j = Joint("arm_hinge", "revolute", 0, 1, np.array([0.0, 0.0, 1.0]), np.array([0.1, 0.1, 0.0]), (0.0, 1.0),
              {"start": 0.0, "end": 0.8})
    return ArticulatedObject("lobj", (Part("base", base), Part("arm", child_mesh)), (j,))


def _collisions(urdf_path: str, link: str) -> int:
    root = etree.parse(urdf_path).getroot()
    return len(root.findall(f"link[@name='{link}']/collision"))


def test_coacd_decomposes_concave_part_and_urdf_has_one_collision_per_hull(tmp_path):
    import mujoco

    s = ExportSettings(collision="coacd", max_ch_vertex=32, coacd=CoacdSettings(preprocess_resolution=20), slabs=WHOLE)
    L = l_shape(0.5)
    r = part_collision(L, s, "arm")
    assert r.method == "coacd" and not r.notes
    assert len(r.hulls) >= 2
    vol = sum(h.volume for h in r.hulls)
    assert 0.9 * 0.072 * 0.125 <= vol < 0.8 * L.convex_hull.volume  # tighter than the hull, covers the L
    assert all(len(h.vertices) <= 32 and h.is_watertight for h in r.hulls)
    paths = export(two_part_object(L), str(tmp_path / "a"), s)
    n = paths.report.parts["arm"].hulls
    assert n >= 2 and paths.report.parts["arm"].collision == "coacd"
    assert _collisions(paths.urdf, "arm") == n
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    arm = model.body("arm").id
    assert sum(1 for g in range(model.ngeom) if model.geom_bodyid[g] == arm and model.geom_group[g] == 3) == n
    assert paths.report.degraded == ()


def test_coacd_time_limit_falls_back_to_hull_and_is_reported(tmp_path, caplog):
    s = ExportSettings(collision="coacd", coacd=CoacdSettings(time_limit_s=0.05), slabs=WHOLE)
    with caplog.at_level("WARNING"):
        paths = export(two_part_object(l_shape(0.5)), str(tmp_path / "t"), s)
    deg = paths.report.degraded
    assert len(deg) == 2 and all("time limit" in d and "convex hull" in d for d in deg)
    assert {d.split(":")[0] for d in deg} == {"base", "arm"}
    assert paths.report.parts["arm"].collision == "convex_hull" and paths.report.parts["arm"].hulls == 1
    assert _collisions(paths.urdf, "arm") == 1
    assert any("time limit" in rec.getMessage() for rec in caplog.records)
    assert "time limit" in open(paths.readme).read()


def test_components_give_one_exact_hull_per_closed_piece():
    boxes = [trimesh.creation.box(bounds=[[i, 0, 0], [i + 0.5, 0.3, 0.2]]) for i in range(3)]
    m = trimesh.util.concatenate(boxes)
    r = part_collision(m, ExportSettings(collision="components"), "p")
    assert len(r.hulls) == 3
    assert sum(h.volume for h in r.hulls) == pytest.approx(3 * 0.5 * 0.3 * 0.2, rel=1e-6)
    capped = part_collision(m, ExportSettings(collision="components", max_convex_hull=2), "p")
    assert len(capped.hulls) == 2  # the two smallest merged into one hull


def test_hull_vertex_cap_keeps_shape():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    h = trimesh.convex.convex_hull(sphere.vertices)
    c = cap_hull_vertices(h, 32)
    assert len(c.vertices) <= 32 and c.is_watertight
    assert 0.75 * h.volume < c.volume <= h.volume * (1 + 1e-6)


def test_clean_mesh_merges_duplicates_and_drops_degenerate_faces():
    box = trimesh.creation.box(extents=[2.0, 1.0, 0.5])
    V = np.concatenate([box.vertices, box.vertices])  # every vertex twice
    F = np.concatenate([box.faces, box.faces + 8, [[0, 0, 1], [1, 2, 1]]])  # copies + 2 degenerate faces
    dirty = trimesh.Trimesh(V, F, process=False)
    clean = clean_mesh(dirty)
    assert len(clean.vertices) == 8 and len(clean.faces) == 12
    assert clean.is_watertight and clean.volume == pytest.approx(1.0)


def test_default_collision_boxes_a_flat_l_and_decomposes_a_thick_one(tmp_path):
    """With slab boxes on (the default) a flat L's two plates are boxes (the union is the L, nothing proud);
    a thick L is no panel: CoACD decomposes it, no shell of thin plates."""
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1.0, 0.2, 0.03]])
    b = trimesh.creation.box(bounds=[[0, 0, 0], [0.2, 1.0, 0.03]])
    flat = trimesh.util.concatenate([a, b])
    r = part_collision(flat, ExportSettings(), "plate")
    assert r.method == "slabs" and r.boxes >= 1 and len(r.hulls) == 2 and not r.notes
    assert part_inertial(flat, r.hulls, 1.0).volume == pytest.approx(0.36 * 0.03, rel=0.02)  # the L, not its square
    thick = part_collision(l_shape(0.5), ExportSettings(), "arm")
    assert thick.boxes == 0 and len(thick.hulls) >= 2
    assert sum(h.volume for h in thick.hulls) >= 0.9 * 0.072 * 0.125
    paths = export(two_part_object(flat), str(tmp_path / "s"), ExportSettings())
    rec = paths.report.parts["arm"]
    assert rec.collision == "slabs" and rec.boxes >= 1 and _collisions(paths.urdf, "arm") == rec.hulls


def test_hull_vertex_cap_with_fewer_faces_than_a_triangulated_hull():
    """A hull with more vertices than the cap but fewer faces than 2V - 4 (qhull merged coplanar facets,
    or an open fan) is still capped: the simplifier's target stays below its face count."""
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    h = trimesh.convex.convex_hull(sphere.vertices)
    few = trimesh.Trimesh(h.vertices, h.faces[: 2 * 40 - 10], process=False)  # 162 vertices, 70 faces
    c = cap_hull_vertices(few, 40)
    assert len(c.vertices) <= 40 and c.is_watertight and c.volume > 0


def test_a_flat_hull_is_given_thickness():
    """A flat set of hull points (a handle's front face) becomes a slab ``min_thickness`` thick; a solid
    hull is left as it is."""
    from twin.collision import thicken_flat

    flat = trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]), [[0, 1, 2], [1, 3, 2]])
    slab = thicken_flat(flat, 0.01)
    assert slab.is_watertight and np.ptp(slab.vertices[:, 2]) == pytest.approx(0.01)
    assert slab.volume == pytest.approx(0.01, rel=1e-6)
    box = trimesh.creation.box(extents=[1.0, 1.0, 0.5])
    assert thicken_flat(box, 0.01) is box


def test_a_sliver_hull_is_given_thickness_both_ways():
    """Collinear hull points (a sliver) are thickened across both thin directions, so qhull takes them."""
    from twin.collision import thicken_flat

    line = trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, 0]]), [[0, 1, 2]], process=False)
    slab = thicken_flat(line, 0.01)
    assert slab.is_watertight and slab.volume == pytest.approx(1e-4, rel=1e-6)
