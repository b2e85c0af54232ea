"""twin.from_result + `gear-twin export`: a result folder written from a procedural object (meshes at a
non-zero canonical state, vertex colours) comes back as the same model and exports a loadable asset."""
from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from gear.io.result import (ArticulationResult, HandleResult, JointResult, PartResult, load_result, mesh_relpath,
                            save_result)
from benchgen import procedural
from twin.from_result import load_articulated


def write_result(obj, out_dir: str, canonical: str = "end") -> str:
    """Save ``obj`` as an ArticulationResult: meshes posed at ``canonical`` with vertex colours."""
    other = [s for s in obj.states if s != canonical][0]
    posed = obj.posed_meshes(canonical)
    meshes, parts, joints = {}, [], []
    for k, m in enumerate(posed):
        m = m.copy()
        if m.visual.kind == "texture":
            m.visual = m.visual.to_color()  # texture -> per-vertex colours, like a TSDF mesh
        meshes[(k, canonical)] = m
        parts.append(PartResult(k, "static" if k == 0 else f"dynamic_{k}", 100, {canonical: mesh_relpath(k, canonical)}))
    for j in obj.joints:
        T = j.transform(j.state_values[other]) @ np.linalg.inv(j.transform(j.state_values[canonical]))
        joints.append(JointResult(j.child, j.type, tuple(j.axis), tuple(j.origin), dict(j.state_values),
                                  tuple(map(tuple, T))))
    res = ArticulationResult(canonical, tuple(parts), tuple(joints), source=f"/captures/{obj.name}")
    save_result(res, out_dir, meshes)
    return out_dir


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    obj = procedural.make("cabinet_door", seed=1)
    return obj, write_result(obj, str(tmp_path_factory.mktemp("res") / "cabinet"))


def test_load_articulated_recovers_q0_geometry_and_joints(result_dir):
    obj, rdir = result_dir
    back = load_articulated(rdir)
    assert back.states == ("start", "end") and len(back.parts) == len(obj.parts)
    for p, q in zip(obj.parts, back.parts):  # meshes moved back from 'end' to q = 0
        np.testing.assert_allclose(np.sort(q.mesh.vertices, axis=0), np.sort(p.mesh.vertices, axis=0), atol=1e-5)
    for j, k in zip(obj.joints, back.joints):
        assert j.type == k.type
        np.testing.assert_allclose(k.axis, j.axis, atol=1e-9)
        np.testing.assert_allclose(k.origin, j.origin, atol=1e-9)
        assert k.state_values == pytest.approx(j.state_values)
        lo, hi = min(j.state_values.values()), max(j.state_values.values())
        assert k.limits == pytest.approx((lo, hi))
    side = "right" if obj.joints[0].origin[0] > obj.parts[1].mesh.centroid[0] else "left"  # front faces -y
    assert [p.name for p in back.parts] == ["base", f"door_{side}"] and back.joints[0].name == f"door_{side}_joint"
    assert back.meta["result_links"] == {"static": "base", "dynamic_1": f"door_{side}"}


def _reversed_result(obj, out_dir: str, closed_state: str | None) -> str:
    """``obj``'s result with its joint written the other way round (axis flipped, the closed state at the
    larger value, q = 0 at the open 'end'), as a reconstruction may give it; a handle in the canonical frame."""
    rdir = write_result(obj, out_dir, canonical="end")
    res = load_result(rdir)
    j = obj.joints[0]
    q_open = j.state_values["end"]
    jr = replace(res.joints[0], axis=tuple(-np.asarray(j.axis)), state_values={"start": q_open, "end": 0.0},
                 closed_state=closed_state)
    h = obj.parts[1].handle
    T = j.transform(q_open)  # q = 0 (closed) -> the canonical 'end' pose
    hr = HandleResult(1, tuple(T[:3, :3] @ h.position + T[:3, 3]), tuple(T[:3, :3] @ h.approach),
                      tuple(T[:3, :3] @ h.axis), h.width, h.length, h.standoff, "protrusion")
    save_result(replace(res, joints=(jr,), handles=(hr,)), rdir)
    return rdir


@pytest.mark.parametrize("closed", [None, "start"])
def test_q0_is_closed_and_opening_is_positive(tmp_path, closed):
    """A joint whose closed state sits at its upper value comes back re-zeroed: q = 0 closed (the model's
    geometry at the closed pose), axis flipped, opening positive; decided from the meshes when the result
    does not say. The result's handle (canonical frame) moves to the closed pose with its part."""
    obj = procedural.make("cabinet_door", seed=1)
    back = load_articulated(_reversed_result(obj, str(tmp_path / "r"), closed))
    j, k = obj.joints[0], back.joints[0]
    np.testing.assert_allclose(k.axis, j.axis, atol=1e-9)
    assert k.state_values == pytest.approx(j.state_values) and k.limits == pytest.approx((0.0, j.state_values["end"]))
    np.testing.assert_allclose(np.sort(back.parts[1].mesh.vertices, 0), np.sort(obj.parts[1].mesh.vertices, 0), atol=1e-5)
    np.testing.assert_allclose(back.parts[1].handle.position, obj.parts[1].handle.position, atol=1e-6)
    np.testing.assert_allclose(back.parts[1].handle.approach, obj.parts[1].handle.approach, atol=1e-6)
    assert back.meta["closed_states"] == {"dynamic_1": "start"}


def _invoke(args):
    from gear_twin.cli import app

    if len(app.registered_commands) == 1 and app.registered_callback is None:
        args = args[1:]
    return CliRunner().invoke(app, args)


def test_cli_export_writes_loadable_asset(result_dir, tmp_path):
    import mujoco

    obj, rdir = result_dir
    urdf = tmp_path / "out" / "cab.urdf"
    r = _invoke(["export", rdir, "-o", str(urdf), "--set", "export.collision=convex_hull"])
    assert r.exit_code == 0, r.output
    for f in ("cab.urdf", "cab.xml", "scene.xml", "README.md", "export_report.json"):
        assert (tmp_path / "out" / f).is_file(), f
    pngs = [f for f in os.listdir(tmp_path / "out" / "assets") if f.endswith(".png")]
    assert len(pngs) == len(obj.parts)  # vertex colours baked into one texture per part
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "out" / "cab.xml"))
    jn = [j.name for j in load_articulated(rdir).joints][0]
    mj = model.joint(jn)
    np.testing.assert_allclose(model.jnt_axis[mj.id], obj.joints[0].axis, atol=1e-6)
    np.testing.assert_allclose(model.body_pos[model.jnt_bodyid[mj.id]], obj.joints[0].origin, atol=1e-6)
    readme = (tmp_path / "out" / "README.md").read_text()
    assert "/captures/cabinet_door" in readme and jn in readme
    again = _invoke(["export", rdir, "-o", str(urdf)])  # existing folder, no --overwrite
    assert again.exit_code == 2


def test_cli_export_renames_parts_by_the_results_names(result_dir, tmp_path):
    import mujoco

    _, rdir = result_dir
    urdf = tmp_path / "n" / "asset.urdf"
    r = _invoke(["export", rdir, "-o", str(urdf), "--set", "export.collision=none",
                 "--set", "export.names=dynamic_1:front_door"])
    assert r.exit_code == 0, r.output
    model = mujoco.MjModel.from_xml_path(str(urdf.with_suffix(".xml")))
    assert model.jnt_bodyid[model.joint("front_door_joint").id] == model.body("front_door").id
    bad = _invoke(["export", rdir, "-o", str(tmp_path / "m" / "asset.urdf"), "--set", "export.names=lid:x"])
    assert bad.exit_code != 0


def test_cli_export_recenter_records_transform(result_dir, tmp_path):
    import json

    import mujoco

    obj, rdir = result_dir
    urdf = tmp_path / "rc" / "asset.urdf"
    r = _invoke(["export", rdir, "-o", str(urdf), "--recenter", "--set", "export.collision=none"])
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rc" / "export_report.json").read_text())
    lo, hi = obj.parts[0].mesh.bounds
    t = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    np.testing.assert_allclose(np.asarray(rep["world_from_capture"])[:3, 3], t, atol=1e-9)
    model = mujoco.MjModel.from_xml_path(str(urdf.with_suffix(".xml")))
    b = model.jnt_bodyid[0]
    np.testing.assert_allclose(model.body_pos[b], np.asarray(obj.joints[0].origin) + t, atol=1e-6)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pts = []
    for g in range(model.ngeom):  # base visual vertices in the world
        if model.geom_bodyid[g] == model.body("base").id and model.geom_dataid[g] >= 0:
            m = model.geom_dataid[g]
            v = model.mesh_vert[model.mesh_vertadr[m]: model.mesh_vertadr[m] + model.mesh_vertnum[m]]
            pts.append(v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
    pts = np.concatenate(pts)
    assert pts[:, 2].min() == pytest.approx(0.0, abs=1e-6)  # base on the floor
    np.testing.assert_allclose((pts[:, :2].min(0) + pts[:, :2].max(0)) / 2, 0.0, atol=1e-6)  # centred
    assert "recentred" in (tmp_path / "rc" / "README.md").read_text()


def test_cli_export_rejects_missing_result(tmp_path):
    r = _invoke(["export", str(tmp_path / "nothing"), "-o", str(tmp_path / "o" / "asset.urdf")])
    assert r.exit_code == 2
    assert not (tmp_path / "o").exists()


def test_missing_canonical_mesh_uses_other_state_and_is_reported(tmp_path):
    """Part 1 has only its 'start' mesh (canonical is 'end'): it is moved back with the result's
    transform, lands on the true q = 0 geometry, and the export reports the substitution."""
    import json

    from twin.export import export
    from twin.settings import ExportSettings

    obj = procedural.make("drawer", seed=0)
    rdir = write_result(obj, str(tmp_path / "r"), canonical="end")
    other = obj.posed_meshes("start")[1]
    os.makedirs(os.path.join(rdir, "parts", "start"), exist_ok=True)
    other.export(os.path.join(rdir, mesh_relpath(1, "start")))
    os.remove(os.path.join(rdir, mesh_relpath(1, "end")))
    with open(os.path.join(rdir, "result.json")) as f:
        d = json.load(f)
    d["parts"][1]["meshes"] = {"start": mesh_relpath(1, "start")}
    with open(os.path.join(rdir, "result.json"), "w") as f:
        json.dump(d, f)
    back = load_articulated(rdir)
    np.testing.assert_allclose(back.parts[1].mesh.bounds, obj.parts[1].mesh.bounds, atol=1e-6)
    paths = export(back, str(tmp_path / "a"), ExportSettings(collision="none"))
    assert any("part 1" in n and "'start'" in n for n in paths.report.degraded)
