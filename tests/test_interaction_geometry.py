"""sim_checks.interaction_geometry: the collision-to-visual offset along rays and the mass plausibility rows,
on a procedural cabinet exported with the default collision (slab boxes on its panels: on the surface) and
with one convex hull per part (far off it: the cavity is filled), and their place in ``validate``."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from benchgen import procedural
from sim_checks import interaction_geometry as ig
from sim_checks.settings import CheckSettings, GeometrySettings, KinematicsSettings, PhysicsSettings
from sim_checks.validate import validate
from twin.export import export
from twin.settings import ExportSettings

QUICK = GeometrySettings(directions=48, grid=16, interior_points=3, interior_rays=128, volume_samples=50000)


@pytest.fixture(scope="module")
def cabinet(tmp_path_factory):
    """The procedural cabinet exported twice: default collision, and a convex hull per part."""
    obj = procedural.make("cabinet_door", seed=0)
    root = tmp_path_factory.mktemp("ig")
    return obj, export(obj, str(root / "slabs"), ExportSettings()), \
        export(obj, str(root / "hull"), ExportSettings(collision="convex_hull"))


def rows(path: str) -> dict:
    checks: list = []
    ig.run(mujoco.MjModel.from_xml_path(path), QUICK, checks)
    return {c.name: c for c in checks}


def test_default_collision_lies_on_the_visual_surface(cabinet):
    _, paths, _ = cabinet
    assert paths.report.parts["base"].collision == "slabs" and paths.report.parts["base"].boxes >= 5
    r = rows(paths.mjcf)
    assert r["collision-offset/median"].passed and r["collision-offset/median"].value < 1e-4
    assert r["collision-offset/p95"].passed and r["collision-offset/one-sided"].passed
    assert r["collision-offset/inside-median"].passed
    assert "from inside" in r["collision-offset/median"].detail and "base" in r["collision-offset/median"].detail
    for part in ("base", "door"):
        rho = r[f"mass/{part}/density"]
        assert rho.passed and rho.value == pytest.approx(600.0, rel=0.05)  # mass / collision solid = the density


def test_convex_hulls_stand_off_the_surface_and_fail(cabinet):
    _, _, paths = cabinet
    r = rows(paths.mjcf)
    assert r["collision-offset/median"].value < 1e-3  # outside, the box-shaped cabinet is its own hull
    assert not r["collision-offset/p95"].passed  # inside, the hull fills the cavity
    assert not r["collision-offset/inside-median"].passed and r["collision-offset/inside-median"].value > 0.05
    rho = r["mass/base/density"]  # the mass comes from the watertight mesh, the hull holds the cavity too
    assert rho.passed and rho.value < 0.8 * 600.0


def test_interior_rays_start_in_the_cavity(cabinet):
    _, paths, _ = cabinet
    m = ig.ray_model(mujoco.MjModel.from_xml_path(paths.mjcf))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    pts = np.concatenate([ig.geom_vertices(m, d, g) for g in ig.geom_roles(m)[0]])
    hulls = ig.collision_hulls(m, d)
    P = ig.interior_origins(m, d, pts.min(0), pts.max(0), hulls, 4, float(np.linalg.norm(np.ptp(pts, 0))))
    assert len(P) >= 1 and not ig.inside_any(P, hulls).any()  # the slab boxes leave the cavity free
    lo, hi = pts.min(0), pts.max(0)
    assert ((P > lo) & (P < hi)).all()


def test_validate_reports_the_interaction_geometry_rows(cabinet):
    _, _, paths = cabinet
    s = CheckSettings(geometry=QUICK, physics=PhysicsSettings(sim_seconds=0.2),
                      kinematics=KinematicsSettings(ramp_s=0.2, settle_s=0.2))
    rep = validate(paths, None, s)
    names = {c.name for c in rep.group("interaction")}
    assert {"collision-offset/median", "collision-offset/p95", "mass/base/density"} <= names
    assert "interaction_geometry" in rep.timings


def _shell_model(tmp_path, fill: bool):
    """A 1 m box whose visual is its outer sheet only (the inner faces of its walls never seen), its collision
    six 0.1 m walls lining that sheet from inside, or (``fill``) one solid box 0.1 m inside it."""
    import trimesh
    trimesh.creation.box((1.0, 1.0, 1.0)).export(tmp_path / "shell.obj")
    walls = [] if fill else [(k, sgn) for k in range(3) for sgn in (-1, 1)]
    geoms = []
    for k, sgn in walls:
        size, pos = [0.5, 0.5, 0.5], [0.0, 0.0, 0.0]
        size[k], pos[k] = 0.05, sgn * 0.45
        geoms.append(f'<geom type="box" size="{size[0]} {size[1]} {size[2]}" pos="{pos[0]} {pos[1]} {pos[2]}"/>')
    if fill:
        geoms.append('<geom type="box" size="0.4 0.4 0.4"/>')
    xml = f"""<mujoco><asset><mesh name="shell" file="{tmp_path / 'shell.obj'}"/></asset><worldbody>
      <body name="base"><geom type="mesh" mesh="shell" contype="0" conaffinity="0"/>{''.join(geoms)}</body>
    </worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def test_a_wall_whose_inner_face_was_never_seen_may_have_thickness(tmp_path):
    """Rays from inside the shell leave the visual solid through its back faces: collision walls lining the
    sheet are the walls' thickness, not an offset; a solid that fills the shell still stands off the sheet
    from outside (the exterior rays) and is not excused."""
    r = ig.ray_offsets(_shell_model(tmp_path, fill=False), QUICK)
    assert r.interior.any() and r.exits == int(r.interior.sum())  # every interior ray exits through a back face
    assert np.allclose(r.offsets[r.interior], 0.0)
    r = ig.ray_offsets(_shell_model(tmp_path, fill=True), QUICK)
    assert np.median(r.offsets[~r.interior]) >= 0.99 * 0.1 / np.sqrt(3.0)  # the solid stands 0.1 m inside the sheet
    assert not ig.offset_rows(r, QUICK, {})[0].passed
