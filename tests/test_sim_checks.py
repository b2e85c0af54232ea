"""sim_checks.validate on procedural objects exported straight from their GT model (must pass tightly) and
on broken assets (must fail for the right reason). Captures are synthesized at 8 views, 64 px."""
from __future__ import annotations

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest
from lxml import etree

from sim_checks import CheckSettings, validate
from sim_checks.settings import KinematicsSettings, ObservedSettings, PhysicsSettings

TIGHT = CheckSettings(kinematics=KinematicsSettings(rot_tol_deg=0.01, trans_tol=1e-4),
                      observed=ObservedSettings(iou_min=0.98, depth_tol=0.005, part_depth_tol=0.005, images_per_state=2))
"""The issue's bounds for GT-exported assets: 0.01 deg / 1e-4 of the diagonal, IoU 0.98, depth 0.5 %."""
FAST = dataclasses.replace(TIGHT, physics=PhysicsSettings(sim_seconds=2.0))
"""For the broken-asset tests (the physics runs are not what they test)."""
DEFAULT_OBJECTS = ("cabinet_door", "drawer")
ALL_OBJECTS = ("cabinet_door", "drawer", "laptop", "fridge", "oven", "washer", "table_drawers", "storage_multi",
               "drawers_flush", "box_flip")


def synth_capture(name: str, root) -> str:
    from benchgen.synth import SynthSettings, synthesize

    out = os.path.join(root, f"obs_{name}")
    synthesize(name, out, SynthSettings(views=8, test_views=1, res=64, seed=0))
    return out


def export_gt(obj, out: str, **kw) -> str:
    from twin.export import export
    from twin.settings import ExportSettings

    export(obj, out, ExportSettings(collision="components", **kw))
    return out


@pytest.fixture(scope="module")
def cabinet(tmp_path_factory):
    from benchgen.procedural import make

    root = tmp_path_factory.mktemp("cabinet")
    obj = make("cabinet_door")
    return obj, synth_capture("cabinet_door", root), export_gt(obj, os.path.join(root, "asset")), root


def _edit(src: str, dst: str, mjcf=None, urdf=None) -> str:
    """Copy an asset folder and apply element edits to its MJCF / URDF (lxml root -> None)."""
    shutil.copytree(src, dst)
    for fname, fn in (("asset.xml", mjcf), ("asset.urdf", urdf)):
        if fn is not None:
            tree = etree.parse(os.path.join(dst, fname))
            fn(tree.getroot())
            tree.write(os.path.join(dst, fname))
    return dst


def _rotate(v: np.ndarray, deg: float) -> np.ndarray:
    """Rotate unit vector v by ``deg`` about an axis perpendicular to it."""
    v = np.asarray(v, float)
    perp = np.cross(v, [1.0, 0, 0]) if abs(v[0]) < 0.9 else np.cross(v, [0, 1.0, 0])
    perp /= np.linalg.norm(perp)
    t = np.radians(deg)
    return v * np.cos(t) + np.cross(perp, v) * np.sin(t)


def _gt_result(obj, out: str, meshes: bool = False) -> str:
    """An ArticulationResult holding the GT model's own motion (the 'reconstruction' of a GT export); with
    ``meshes``, named and laid out as reconstruction writes it (static / dynamic_i + parts/*.ply)."""
    from gear.io.result import ArticulationResult, HandleResult, JointResult, PartResult, mesh_relpath, save_result

    joints = tuple(JointResult(j.child, j.type, tuple(j.axis), tuple(j.origin), dict(j.state_values),
                               tuple(map(tuple, j.transform(j.state_values["end"]) @ np.linalg.inv(
                                   j.transform(j.state_values["start"])))))
                   for j in obj.joints)
    if not meshes:
        parts = tuple(PartResult(i, p.name) for i, p in enumerate(obj.parts))
        save_result(ArticulationResult("start", parts, joints), out)
        return out
    parts = tuple(PartResult(i, "static" if i == 0 else f"dynamic_{i}", meshes={s: mesh_relpath(i, s) for s in obj.states})
                  for i in range(len(obj.parts)))
    posed = {s: obj.posed_meshes(s) for s in obj.states}
    Ts = obj.part_transforms("start")  # the canonical state: handles move with their parts
    handles = tuple(HandleResult(i, tuple(Ts[i][:3, :3] @ p.handle.position + Ts[i][:3, 3]),
                                 tuple(Ts[i][:3, :3] @ p.handle.approach), tuple(Ts[i][:3, :3] @ p.handle.axis),
                                 p.handle.width, p.handle.length, p.handle.standoff, "protrusion")
                    for i, p in enumerate(obj.parts) if p.handle is not None)
    save_result(ArticulationResult("start", parts, joints, source="test", handles=handles), out,
                {(i, s): posed[s][i] for i in range(len(obj.parts)) for s in obj.states})
    return out


def _failed(report) -> set[str]:
    return {c.name for c in report.failures}


def _assert_gt_pass(report):
    assert report.passed, report.summary()
    kin = [c for c in report.checks if c.group in ("kinematics", "agreement") and c.value is not None]
    assert len(kin) >= 16  # 3 loaders x qpos + 2 servo, rot + trans, and the agreement rows
    for c in kin:
        assert c.value <= (0.01 if c.unit == "deg" else 1e-4), c
    for st in ("start", "end"):
        assert report.get(f"{st}/iou").value >= 0.98
        assert report.get(f"{st}/depth").value <= 0.005
        assert len(report.per_view[st]) == 9


def test_gt_export_passes_and_writes_report(cabinet, tmp_path):
    obj, obs, asset, _ = cabinet
    out = str(tmp_path / "check")
    report = validate(asset, obs, TIGHT, out_dir=out)
    _assert_gt_pass(report)
    assert report.reference.startswith("export_report.json")
    assert abs(report.diagonal - obj.diagonal()) < 0.02 * obj.diagonal()  # hull + visual boxes ~ the mesh's
    saved = json.load(open(os.path.join(out, "report.json")))
    assert saved["passed"] is True and len(saved["checks"]) == len(report.checks)
    assert len(report.images) == 4 and all(os.path.isfile(os.path.join(out, p)) for p in report.images)
    from PIL import Image

    w, h = Image.open(os.path.join(out, report.images[0])).size
    assert (w, h) == (3 * 64 + 2, 64)  # observed | simulated | error
    from sim_checks import html_section

    assert "PASS" in html_section(report, out) and report.images[0] in html_section(report, out)


def _translated(obj, t):
    """The same object moved by ``t`` [3] (meshes, handles and joint origins)."""
    T = np.eye(4)
    T[:3, 3] = t
    parts = []
    for p in obj.parts:
        m = p.mesh.copy()
        m.apply_transform(T)
        h = p.handle and dataclasses.replace(p.handle, position=np.asarray(p.handle.position) + t)
        parts.append(dataclasses.replace(p, mesh=m, handle=h))
    joints = tuple(dataclasses.replace(j, origin=np.asarray(j.origin) + t) for j in obj.joints)
    return dataclasses.replace(obj, parts=tuple(parts), joints=joints)


def test_drawer_gt_export_recentred_passes(tmp_path):
    """A recentred asset (frame moved off the capture's) is compared through export's world_from_capture."""
    from benchgen.synth import SynthSettings, synthesize
    from benchgen.procedural import make

    obj = _translated(make("drawer"), np.array([0.4, -0.3, 0.2]))
    obs = str(tmp_path / "obs")
    synthesize(obj, obs, SynthSettings(views=8, test_views=1, res=64, seed=0))
    asset = export_gt(obj, str(tmp_path / "asset"), recenter=True)
    W = np.asarray(json.load(open(os.path.join(asset, "export_report.json")))["world_from_capture"])
    assert np.allclose(W[:3, 3], [-0.4, 0.3, -0.2])
    _assert_gt_pass(validate(asset, obs, TIGHT))


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_every_procedural_gt_export_passes(name, tmp_path):
    from benchgen.procedural import make

    obs = synth_capture(name, tmp_path)
    _assert_gt_pass(validate(export_gt(make(name), str(tmp_path / "asset")), obs, TIGHT))


@pytest.mark.slow
def test_gt_export_passes_defaults_against_a_realistic_noisy_capture(cabinet, tmp_path):
    """Depth noise growing with distance, edge dropout, 1 px mask jitter, camera-pose error, a lighting
    change: a perfect asset still passes the default thresholds at 256 px."""
    from benchgen.synth import SynthSettings, synthesize

    _, _, asset, _ = cabinet
    obs = str(tmp_path / "noisy")
    synthesize("cabinet_door", obs, SynthSettings(views=8, test_views=1, res=256, seed=0, noise="realistic"))
    report = validate(asset, obs, CheckSettings())
    assert report.passed, report.summary()
    assert report.get("end/iou").value < 0.99  # the noise is really there


def test_axis_rotated_5deg_fails(cabinet, tmp_path):
    _, obs, asset, _ = cabinet

    def mj(r):
        j = r.find(".//joint")
        j.set("axis", " ".join(map(str, _rotate(np.array(j.get("axis").split(), float), 5.0))))

    def ur(r):
        a = r.find(".//joint/axis")
        a.set("xyz", " ".join(map(str, _rotate(np.array(a.get("xyz").split(), float), 5.0))))

    report = validate(_edit(asset, str(tmp_path / "a"), mj, ur), obs, FAST)
    failed = _failed(report)
    for loader in ("mujoco-mjcf/qpos", "mujoco-urdf/qpos", "pybullet-urdf/qpos", "mujoco-mjcf/servo",
                   "pybullet-urdf/servo"):
        assert f"{loader}/rot" in failed
        assert report.get(f"{loader}/rot").value > 4.0  # a 5 deg tilt over a ~87 deg swing: ~6.9 deg
    assert not any(c.group in ("load", "agreement") for c in report.failures)  # both files agree: wrong together
    assert "end/depth-parts" in failed and "start/iou" not in failed and "start/depth" not in failed


def test_limit_short_of_observed_state_fails(cabinet, tmp_path):
    obj, obs, asset, _ = cabinet
    end = obj.joints[0].state_values["end"]

    def mj(r):
        r.find(".//joint").set("range", f"0 {0.7 * end}")

    def ur(r):
        r.find(".//joint/limit").set("upper", str(0.7 * end))

    report = validate(_edit(asset, str(tmp_path / "l"), mj, ur), obs, FAST)
    lim = report.get("limits/door_hinge")
    assert not lim.passed and "end value" in lim.detail and "MJCF" in lim.detail and "URDF" in lim.detail
    failed = _failed(report)
    assert {"mujoco-mjcf/servo/rot", "pybullet-urdf/servo/rot"} <= failed  # the servos stop at the limit
    assert report.get("mujoco-mjcf/servo/rot").value > 10.0
    assert not {"mujoco-mjcf/qpos/rot", "pybullet-urdf/qpos/rot", "end/iou"} & failed  # set qpos ignores limits


def test_pivot_shifted_5pct_fails(cabinet, tmp_path):
    obj, obs, _, _ = cabinet
    j = obj.joints[0]
    side = np.cross(j.axis, _rotate(j.axis, 90.0))
    moved = dataclasses.replace(j, origin=np.asarray(j.origin) + 0.05 * obj.diagonal() * side / np.linalg.norm(side))
    bad = export_gt(dataclasses.replace(obj, joints=(moved,)), str(tmp_path / "p"))
    report = validate(bad, obs, FAST, result=_gt_result(obj, str(tmp_path / "result")))
    assert report.reference.startswith("result:")
    failed = _failed(report)
    assert {"mujoco-mjcf/qpos/trans", "pybullet-urdf/qpos/trans", "mujoco-mjcf/servo/trans"} <= failed
    assert "mujoco-mjcf/qpos/rot" not in failed  # a pivot shift keeps the rotation
    assert report.get("mujoco-mjcf/qpos/trans").value > 0.03
    assert {"end/iou", "end/depth-parts"} <= failed and "start/iou" not in failed


def _merged_into_base(obj, child: int):
    """``obj`` with part ``child`` welded to the base at its 'start' pose: the model a reconstruction gives
    when it misses that part (one joint fewer, the part's surface part of the static body)."""
    import trimesh

    m = obj.parts[child].mesh.copy()
    m.apply_transform(obj.part_transforms("start")[child])
    base = dataclasses.replace(obj.parts[0], mesh=trimesh.util.concatenate([obj.parts[0].mesh, m]))
    keep = [i for i in range(len(obj.parts)) if i != child]
    new = {old: k for k, old in enumerate(keep)}
    joints = tuple(dataclasses.replace(j, parent=new[j.parent], child=new[j.child]) for j in obj.joints
                   if j.child != child)
    return dataclasses.replace(obj, parts=(base,) + tuple(obj.parts[i] for i in keep[1:]), joints=joints)


def test_a_missing_drawer_fails_the_region_row(tmp_path):
    """Four drawers and two doors, one drawer (out 11% of the diagonal in 'end') left in the base: the mean
    depth rows barely move (the drawer is a small share of every view), the largest disagreeing region
    does."""
    from benchgen.procedural import make

    obj = make("storage_multi")
    obs = synth_capture("storage_multi", tmp_path)
    full = validate(export_gt(obj, str(tmp_path / "full")), obs, FAST)
    assert full.passed, full.summary()
    assert full.get("start/region").value <= 0.005 and full.get("end/region").value <= 0.005
    child = next(j.child for j in obj.joints if j.name == "drawer_1_slide")
    short = validate(export_gt(_merged_into_base(obj, child), str(tmp_path / "short")), obs, FAST)
    failed = _failed(short)
    assert "end/region" in failed and "start/region" not in failed, short.summary()
    assert short.get("end/region").value > 10 * full.get("end/region").value


def test_missing_mesh_fails(cabinet, tmp_path):
    _, obs, asset, _ = cabinet
    bad = _edit(asset, str(tmp_path / "m"))
    os.remove(os.path.join(bad, "assets", "door_visual.obj"))
    report = validate(bad, obs, FAST)
    assert not report.passed
    for loader in ("mujoco-mjcf", "pybullet-urdf"):
        c = report.get(loader)
        assert not c.passed and "door_visual.obj" in c.detail
    assert not report.get("render").passed  # nothing to render without the MJCF
    assert any("door_visual.obj" in m for m in report.messages)


def test_gt_result_reference_passes(cabinet):
    obj, obs, asset, root = cabinet
    report = validate(asset, None, TIGHT, result=_gt_result(obj, str(root / "gt_result")))
    assert report.reference.startswith("result:")
    assert all(c.passed for c in report.checks if c.group in ("kinematics", "agreement", "load", "physics"))
    assert not report.passed and _failed(report) == {"capture"}  # no capture given: that is a failure


def test_asset_exported_from_a_result_is_checked_against_its_motion(cabinet, tmp_path):
    """twin.from_result -> export records the result folder; validate finds it and holds the links to the
    result's part transforms, so a result whose motion the joint cannot reproduce fails kinematics."""
    from twin.from_result import load_articulated

    obj, obs, _, _ = cabinet
    rdir = _gt_result(obj, str(tmp_path / "result"), meshes=True)
    asset = export_gt(load_articulated(rdir), str(tmp_path / "asset"))
    report = validate(asset, obs, FAST)
    assert report.reference == f"result:{rdir}", report.reference
    assert report.passed, report.summary()
    d = json.load(open(os.path.join(rdir, "result.json")))  # a motion with a 5 deg wobble off the hinge
    j = obj.joints[0]
    wobble = np.eye(4)
    wobble[:3, :3] = _axis_angle(_rotate(j.axis, 90.0), 5.0)
    d["joints"][0]["transform"] = (wobble @ np.asarray(d["joints"][0]["transform"])).tolist()
    json.dump(d, open(os.path.join(rdir, "result.json"), "w"))
    report = validate(asset, obs, FAST)
    failed = _failed(report)
    assert {"mujoco-mjcf/qpos/rot", "pybullet-urdf/qpos/rot"} <= failed
    assert report.get("mujoco-mjcf/qpos/rot").value == pytest.approx(5.0, abs=0.01)
    assert not [c for c in report.failures if c.group in ("observed", "load", "physics", "agreement")]


def _axis_angle(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.radians(deg)
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def test_unstable_joint_fails_physics(cabinet, tmp_path):
    _, _, asset, _ = cabinet

    def mj(r):  # a stiff spring pulling far outside the range: explicit integration blows up
        r.find(".//joint").attrib.update({"stiffness": "1e9", "springref": "3"})

    report = validate(_edit(asset, str(tmp_path / "s"), mj), None, FAST)
    failed = _failed(report)
    assert {"mujoco/free/finite", "mujoco/free/speed", "mujoco/free/limits"} <= failed
    assert "BADQACC" in report.get("mujoco/free/finite").detail
    assert "pybullet/free/speed" not in failed  # the URDF has no such spring


def test_cli_check_exit_codes(cabinet, tmp_path):
    from typer.testing import CliRunner

    from gear_twin.cli import app

    _, obs, asset, _ = cabinet
    runner = CliRunner()
    sets = ["--set", "check.physics.sim_seconds=1", "--set", "check.observed.views=test", "--set",
            "check.observed.iou_min=0.98"]
    ok = runner.invoke(app, ["check", os.path.join(asset, "asset.urdf"), "--observed", obs, "-o", str(tmp_path / "ok"), *sets])
    assert ok.exit_code == 0, ok.output
    assert "PASS" in ok.output and os.path.isfile(tmp_path / "ok" / "report.json")
    assert os.path.isfile(tmp_path / "ok" / "check.html")
    bad = _edit(asset, str(tmp_path / "b"), lambda r: r.find(".//joint").set("range", "0 0.5"))
    res = runner.invoke(app, ["check", bad, "--observed", obs, "-o", str(tmp_path / "bad"), *sets])
    assert res.exit_code == 1 and "FAIL" in res.output
    saved = json.load(open(tmp_path / "bad" / "report.json"))
    assert any(f.startswith("kinematics:limits/door_hinge") for f in saved["failures"])
    assert runner.invoke(app, ["check", str(tmp_path / "nothing.urdf")]).exit_code == 2
    assert runner.invoke(app, ["check", bad, "--set", "check.no_such_field=1"]).exit_code == 2


def test_the_servo_drive_reaches_a_hinge_with_dry_friction():
    """A lid on a hinge with stiff dry friction (the exporter's friction constraint): the drive still puts
    the lid where the joint value says; the friction would stall the servo short of it."""
    import mujoco

    from sim_checks import mujoco as mj
    xml = """<mujoco><option timestep="0.002"/><worldbody><body name="base">
      <body name="lid" pos="0 0 0.1"><joint name="hinge" type="hinge" axis="1 0 0" frictionloss="1.6"
          damping="0.04" armature="0.01" solreffriction="0.004 1" solimpfriction="0.99 0.999 0.001"/>
        <geom type="box" size="0.2 0.15 0.01" pos="0 0.15 0" mass="0.5"/></body></body></worldbody></mujoco>"""
    spec = mujoco.MjSpec.from_string(xml)
    mj.add_servos(spec, ["hinge"])
    model = spec.compile()
    X, _ = mj.drive(model, {"hinge": 0.0}, {"hinge": 2.9}, ["lid"], omega=2 * np.pi * 25, ramp_s=1.0,
                    settle_s=1.0, feedforward=True)
    d = mujoco.MjData(model)
    mj.set_q(model, d, {"hinge": 2.9})
    want = mj.link_poses(model, d, ["lid"])["lid"]
    assert float(model.dof_frictionloss[0]) == 1.6  # the caller's model keeps its friction
    assert np.allclose(X["lid"], want, atol=1e-5)
