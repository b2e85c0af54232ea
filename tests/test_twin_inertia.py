"""twin.inertia: analytic box / cylinder inertia, parallel-axis shift, hull fallback for open meshes,
physical-validity clamp; exported inertials match the analytic values."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from gear_twin.config import apply_overrides, parse_set
from twin.export import export
from twin.inertia import is_physical, make_physical, part_inertial, shift_inertia, unit_density_properties
from twin.model import ArticulatedObject, Joint, Part
from twin.settings import ExportSettings, MassSettings


def box_inertia(m, a, b, c):
    return np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12.0


@pytest.mark.parametrize("scale", [0.1, 1.0, 4.0])
def test_box_mass_com_inertia_match_analytic(scale):
    a, b, c = 0.6 * scale, 0.3 * scale, 0.2 * scale
    m = trimesh.creation.box(extents=[a, b, c])
    m.apply_translation([scale, 2 * scale, -scale])
    ine = part_inertial(m, [], density=700.0)
    mass = 700.0 * a * b * c
    assert ine.source == "mesh" and ine.mass == pytest.approx(mass)
    np.testing.assert_allclose(ine.com, [scale, 2 * scale, -scale], atol=1e-9 * scale)
    np.testing.assert_allclose(ine.inertia, box_inertia(mass, a, b, c), rtol=1e-6, atol=1e-12)


def test_total_mass_overrides_density_and_parallel_axis():
    m = trimesh.creation.cylinder(radius=0.1, height=0.5, sections=128)
    ine = part_inertial(m, [], density=1.0, mass=2.0)
    assert ine.mass == 2.0
    Izz = 0.5 * 2.0 * 0.1 ** 2
    assert ine.inertia[2, 2] == pytest.approx(Izz, rel=2e-3)
    d = np.array([0.3, 0.0, 0.0])
    I_p = ine.about(ine.com + d)
    assert I_p[2, 2] == pytest.approx(Izz + 2.0 * 0.09, rel=2e-3)  # parallel axis: + m d^2
    assert I_p[0, 0] == pytest.approx(ine.inertia[0, 0], rel=1e-9)  # along the shift: unchanged


def test_open_mesh_falls_back_to_hulls_then_convex_hull():
    box = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:])  # one side missing: not watertight
    assert not open_box.is_watertight
    half = trimesh.creation.box(bounds=[[-0.5, -0.5, -0.5], [0.5, 0.5, 0.0]])
    ine = part_inertial(open_box, [half], density=10.0)
    assert ine.source == "hulls" and ine.mass == pytest.approx(5.0)
    np.testing.assert_allclose(ine.com, [0, 0, -0.25], atol=1e-9)
    ine2 = part_inertial(open_box, [], density=10.0)
    assert ine2.source == "convex_hull" and ine2.mass == pytest.approx(10.0)
    np.testing.assert_allclose(ine2.inertia, box_inertia(10.0, 1, 1, 1), atol=1e-9)


def test_make_physical_fixes_degenerate_and_violating_tensors():
    rod = np.diag([0.0, 1.0, 1.0])  # a line: zero moment about its axis
    assert not is_physical(rod)
    assert is_physical(make_physical(rod))
    bad = np.diag([0.1, 0.1, 1.0])  # violates A + B >= C
    fixed = make_physical(bad)
    assert is_physical(fixed)
    w = np.linalg.eigvalsh(fixed)
    assert w[2] == pytest.approx(1.0) and w[0] + w[1] >= w[2]
    good = box_inertia(3.0, 1, 2, 3)
    np.testing.assert_allclose(make_physical(good), good, rtol=1e-9)  # valid tensors are untouched


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=9, max_size=9))
def test_make_physical_always_valid(vals):
    A = np.asarray(vals).reshape(3, 3)
    I = A @ A.T  # any PSD matrix, possibly singular or violating the triangle inequality
    if np.abs(I).max() < 1e-6:
        I = I + np.eye(3) * 1e-3
    assert is_physical(make_physical(I), tol=1e-7)


def test_shift_inertia_is_symmetric_and_grows():
    I = box_inertia(1.0, 1, 1, 1)
    J = shift_inertia(I, 1.0, np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(J, J.T)
    assert np.all(np.linalg.eigvalsh(J - I) >= -1e-12)


def test_exported_inertial_matches_model(tmp_path):
    """A procedural door's MJCF inertial equals mass from volume × density and a physical tensor."""
    import mujoco

    from benchgen import procedural
    from twin.meshes import solid_components

    obj = procedural.make("cabinet_door", seed=0)
    paths = export(obj, str(tmp_path / "c"), ExportSettings(collision="convex_hull", mass=MassSettings(density=450.0)))
    model = mujoco.MjModel.from_xml_path(paths.mjcf)
    door = obj.parts[1]
    vol = sum(s.volume for s in solid_components(door.mesh))
    assert model.body_mass[model.body("door").id] == pytest.approx(450.0 * vol, rel=1e-6)
    for b in range(1, model.nbody):
        w = model.body_inertia[b]
        assert (w > 0).all() and w.sum() >= 2 * w.max() * (1 - 1e-6)


def test_union_of_overlapping_pieces_counts_shared_volume_once():
    """Slab boxes overlap where panels meet: pairs and triples are taken out (inclusion-exclusion)."""
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1.0, 0.1, 0.1]])  # three bars meeting at a corner cube
    b = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 1.0, 0.1]])
    c = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 1.0]])
    vol, com, I = unit_density_properties([a, b, c])
    assert vol == pytest.approx(3 * 0.01 - 3 * 0.001 + 0.001, rel=1e-9)
    union = trimesh.boolean.union([a, b, c], engine="manifold")  # the exact solid
    assert union.volume == pytest.approx(vol, rel=1e-6)
    np.testing.assert_allclose(com, union.center_mass, atol=1e-7)
    np.testing.assert_allclose(I, union.moment_inertia, rtol=1e-6, atol=1e-12)
    summed, _, _ = unit_density_properties([a, b, c], overlaps=False)
    assert summed == pytest.approx(0.03)


def _two_boxes():
    base = trimesh.creation.box(bounds=[[-0.5, -0.5, 0.0], [0.5, 0.5, 0.2]])  # 0.2 m^3
    lid = trimesh.creation.box(bounds=[[-0.5, -0.5, 0.2], [0.5, 0.5, 0.25]])  # 0.05 m^3
    j = Joint("lid_joint", "revolute", 0, 1, np.array([1.0, 0, 0]), np.array([0, 0.5, 0.2]), (0.0, 1.0),
              {"start": 0.0, "end": 1.0})
    meta = {"result_links": {"dynamic_1": "lid"}}
    return ArticulatedObject("box", (Part("base", base), Part("lid", lid)), (j,), meta=meta)


def test_mass_default_density_part_overrides_and_total(tmp_path):
    obj = _two_boxes()

    def masses(**kw):
        rep = export(obj, str(tmp_path / str(len(list(tmp_path.iterdir())))),
                     ExportSettings(collision="components", mass=MassSettings(**kw))).report.parts
        return rep["base"].mass, rep["lid"].mass, rep["lid"].mass_rule

    assert masses()[:2] == pytest.approx((0.2 * 600.0, 0.05 * 600.0))  # wood-like default
    assert masses(part_density="dynamic_1:200")[:2] == pytest.approx((120.0, 10.0))  # by the reconstruction's name
    b, l, rule = masses(part_mass="lid:3.5")
    assert (b, l, rule) == (pytest.approx(120.0), pytest.approx(3.5), "part_mass")
    b, l, _ = masses(total_mass=50.0)
    assert (b, l) == (pytest.approx(40.0), pytest.approx(10.0))  # shares by volume x density
    b, l, _ = masses(total_mass=50.0, part_mass="lid:5")
    assert (b, l) == (pytest.approx(45.0), pytest.approx(5.0))  # the rest of the total to the others
    with pytest.raises(ValueError, match="no part called 'door'.*base"):
        masses(part_mass="door:3")
    with pytest.raises(ValueError, match="part:value"):
        masses(part_density="lid=3")
    with pytest.raises(ValueError, match="leave nothing"):
        masses(total_mass=4.0, part_mass="lid:5")


def test_mass_settings_from_the_command_line():
    s = apply_overrides(ExportSettings(), parse_set(["export.mass.part_density=door_left:450,base:700",
                                                    "export.mass.total_mass=25"])["export"])
    assert s.mass.part_density == "door_left:450,base:700" and s.mass.total_mass == 25.0


def test_an_overlap_qhull_returns_empty_is_no_overlap(monkeypatch):
    """qhull can hand back an empty hull for a sliver overlap of two hulls (seen on a 64-hull export): the
    overlap counts as none instead of failing the export."""
    import trimesh as tm

    from twin import convex

    a, b = tm.creation.box((1.0, 1.0, 1.0)), tm.creation.box((1.0, 1.0, 1.0))
    b.apply_translation([0.5, 0.0, 0.0])
    assert convex.convex_intersection([convex.halfspaces(a), convex.halfspaces(b)]).volume == pytest.approx(0.5)
    monkeypatch.setattr(convex.trimesh.convex, "convex_hull", lambda pts: tm.Trimesh())
    assert convex.convex_intersection([convex.halfspaces(a), convex.halfspaces(b)]) is None
