"""`gear-twin build` end to end on a tiny synthesized cabinet door: the asset loads in MuJoCo and PyBullet,
the joint is revolute about the right axis (vs the ground truth we generated), everything a user needs is
written (report.html with its images, settings to repeat the run, check report), and same input + preset +
seed give the same joints (bitwise, CPU) and the same asset bytes."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from _build_helpers import CUT, leftovers, tiny_scene

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

def build_args(scene: str, out: str, *extra: str) -> list[str]:
    return ["build", scene, "-o", os.path.join(out, "asset.urdf"), "--preset", "fast", "--seed", "3", *CUT, *extra]


def invoke(args):
    from gear_twin.cli import app

    return CliRunner().invoke(app, args)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return tiny_scene(tmp_path_factory)


@pytest.fixture(scope="module")
def built(scene, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("build") / "out")
    res = invoke(build_args(scene, out))
    return scene, out, res


def _gt_axis(scene: str):
    from gear.io import load_gt

    gt = load_gt(scene)
    assert len(gt.joints) == 1
    return gt.joints[0]


def _angle_deg(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = abs(float(a @ b)) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, c)))


def test_build_end_to_end(built):
    scene, out, res = built
    assert res.exit_code in (0, 1), res.output
    for f in ("asset.urdf", "asset.xml", "scene.xml", "README.md", "report.html", "settings.json", "settings.toml",
              "build.json", "result/result.json", "check/report.json"):
        assert os.path.isfile(os.path.join(out, f)), f
    assert os.listdir(os.path.join(out, "assets"))
    status = json.load(open(os.path.join(out, "build.json")))
    check = json.load(open(os.path.join(out, "check/report.json")))
    passed = all(c["passed"] for c in check["checks"])
    # exit code, status file and FAILED marker all agree with the check
    assert (res.exit_code == 0) == passed == (status["status"] == "passed") == (not os.path.exists(os.path.join(out, "FAILED")))
    assert leftovers(os.path.dirname(out)) == []
    # the joint is right (vs our generated ground truth)
    result = json.load(open(os.path.join(out, "result/result.json")))
    gt = _gt_axis(scene)
    assert [j["type"] for j in result["joints"]] == ["revolute"]
    assert _angle_deg(result["joints"][0]["axis"], gt.axis) < 3.0
    assert check["asset"] == os.path.join(out, "asset.urdf")  # paths point at the final folder, not the temp one


def test_asset_loads_in_both_simulators(built):
    import mujoco
    import pybullet as p

    scene, out, _ = built
    gt = _gt_axis(scene)
    for f in ("asset.xml", "asset.urdf", "scene.xml"):
        m = mujoco.MjModel.from_xml_path(os.path.join(out, f))
        hinges = [m.joint(i) for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
        assert len(hinges) == 1, f
        d = mujoco.MjData(m)
        mujoco.mj_step(m, d)
        world_axis = d.xaxis[hinges[0].id]
        assert _angle_deg(world_axis, gt.axis) < 3.0, f
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(os.path.join(out, "asset.urdf"), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=cid)
        assert body >= 0
        joints = [p.getJointInfo(body, i, physicsClientId=cid) for i in range(p.getNumJoints(body, physicsClientId=cid))]
        rev = [j for j in joints if j[2] == p.JOINT_REVOLUTE]
        assert len(rev) == 1
        # world axis = the rotation axis of the link frame when the joint turns (frame conventions aside)
        from scipy.spatial.transform import Rotation

        def link_rot(q):
            p.resetJointState(body, rev[0][0], q, physicsClientId=cid)
            return Rotation.from_quat(p.getLinkState(body, rev[0][0], computeForwardKinematics=True,
                                                     physicsClientId=cid)[5])

        rotvec = (link_rot(0.3) * link_rot(0.0).inv()).as_rotvec()
        assert abs(np.linalg.norm(rotvec) - 0.3) < 1e-6
        assert _angle_deg(rotvec, gt.axis) < 3.0
    finally:
        p.disconnect(cid)


def test_report_html_is_complete(built):
    _, out, _ = built
    page = open(os.path.join(out, "report.html")).read()
    for section in ("Joints", "Joint axes over the object", "Input views", "Part segmentation per state",
                    "Simulation check", "What degraded", "Timings"):
        assert section in page, section
    srcs = re.findall(r'(?:src|href)="([^"]+)"', page)
    imgs = [s for s in srcs if s.endswith(".png")]
    assert any(s.startswith("report_files/axes_") for s in imgs) and any(s.startswith("report_files/input_") for s in imgs)
    assert any(s.startswith("result/renders/") for s in imgs) and any(s.startswith("check/") for s in imgs)
    for s in srcs:  # every relative link resolves inside the output folder
        assert not os.path.isabs(s) and os.path.exists(os.path.join(out, s)), s
    assert "revolute" in page and "door" in page.lower()


def test_axis_overlay_projects_the_joint(built):
    """The axis drawn in the report lies where the camera sees the ground-truth hinge."""
    from gear_twin.report import clip_segment, project
    from gear.io import load_scene

    scene, out, _ = built
    sc = load_scene(scene)
    cam = sc.states[0].train.cameras[0]
    gt = _gt_axis(scene)
    o, d = np.asarray(gt.origin), np.asarray(gt.axis)
    uv = clip_segment(cam, o - 0.1 * d, o + 0.1 * d, near=1e-6)
    uv_o, z = project(cam, o[None])
    assert z[0] > 0 and np.allclose(0.5 * (uv[0] + uv[1]), uv_o[0], atol=1.0)
    behind = cam.center - 2.0 * cam.c2w[:3, 2]  # a point behind the camera is clipped away
    assert clip_segment(cam, behind, behind - cam.c2w[:3, 2], near=1e-6) is None


def test_settings_toml_repeats_the_run(built):
    """settings.toml is a preset holding every effective field: loading it gives the same settings."""
    from gear_twin.build import resolve_settings

    _, out, _ = built
    saved = json.load(open(os.path.join(out, "settings.json")))
    again = resolve_settings(os.path.join(out, "settings.toml"), [], saved["run"]["seed"], None, "cpu")
    assert json.loads(json.dumps(again.sections())) == saved["settings"]
    assert saved["run"]["sets"] == [c.split("=", 1)[1] for c in CUT] and saved["settings"]["em"]["iterations"] == 10


def test_export_is_deterministic(built, tmp_path):
    """Cheap determinism check: re-exporting the built result gives byte-identical URDF / MJCF."""
    from twin.export import export
    from twin.from_result import result_to_object
    from gear_twin.build import resolve_settings
    from gear.io.result import load_result

    _, out, _ = built
    saved = json.load(open(os.path.join(out, "settings.json")))
    eff = resolve_settings(os.path.join(out, "settings.toml"), [], saved["run"]["seed"], None, "cpu")
    rdir = os.path.join(out, "result")
    obj = result_to_object(load_result(rdir), rdir, eff.export.name)
    obj = dataclasses.replace(obj, meta={**obj.meta, "result_dir": rdir})
    export(obj, str(tmp_path / "again"), eff.export)
    for f in ("asset.urdf", "asset.xml"):
        assert open(os.path.join(out, f), "rb").read() == open(tmp_path / "again" / f, "rb").read(), f


@pytest.mark.slow
def test_build_is_deterministic(built, tmp_path):
    """Same input, preset and seed: bitwise-equal joints and identical asset files (CPU)."""
    scene, out, _ = built
    out2 = str(tmp_path / "out2")
    res = invoke(build_args(scene, out2))
    assert res.exit_code in (0, 1), res.output
    j1 = json.load(open(os.path.join(out, "result/result.json")))["joints"]
    j2 = json.load(open(os.path.join(out2, "result/result.json")))["joints"]
    assert j1 == j2
    for f in ("asset.urdf", "asset.xml"):
        assert open(os.path.join(out, f), "rb").read() == open(os.path.join(out2, f), "rb").read(), f


def _replay(result_dir: str):
    """A stand-in for gear.reconstruct.reconstruct returning the module build's real output (saves a rerun)."""
    import trimesh

    from gear.io.result import load_result, part_mesh_path

    def replay(scene, settings, num_parts=None, out_dir=None, progress=None):
        res = load_result(result_dir)
        shutil.copytree(os.path.join(result_dir, "renders"), os.path.join(out_dir, "renders"))
        meshes = {(p.index, s): trimesh.load(part_mesh_path(result_dir, res, p.index, s), process=False)
                  for p in res.parts for s in p.meshes}
        return res, meshes

    return replay


def test_failed_check_writes_asset_marked_failed(built, tmp_path, monkeypatch):
    """A check that fails (an impossible IoU bound) -> exit 1, the asset is still written, marked FAILED;
    --overwrite replaces the previous folder only once the new one is complete."""
    import gear_twin.build

    scene, out, _ = built
    monkeypatch.setattr(gear_twin.build, "reconstruct", _replay(os.path.join(out, "result")))
    out3 = tmp_path / "out3"
    out3.mkdir()
    (out3 / "old.txt").write_text("previous build")
    res = invoke(build_args(scene, str(out3), "--set", "check.observed.iou_min=1.01", "--overwrite"))
    assert res.exit_code == 1, res.output
    assert "FAILED" in res.output and "iou" in res.output.lower()
    assert (out3 / "FAILED").is_file() and (out3 / "asset.urdf").is_file() and not (out3 / "old.txt").exists()
    assert json.load(open(out3 / "build.json"))["status"] == "failed"
    assert "FAILED" in (out3 / "report.html").read_text()
    assert leftovers(str(tmp_path)) == []


def test_view_serves_the_built_asset(built):
    """With the `viz` extra installed, `gear-twin view`'s server loads the asset with one slider per joint
    and knows the observed states."""
    pytest.importorskip("viser")
    import socket

    from gear_twin.viewer import _state_values, serve

    _, out, _ = built
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = serve(os.path.join(out, "asset.urdf"), port, "127.0.0.1")
    try:
        states = _state_values(os.path.join(out, "asset.urdf"))
        assert set(states) == {"start", "end"} and all(len(v) == 1 for v in states.values())
    finally:
        server.stop()


def _check_passing_from_call(n: int, monkeypatch):
    """gear_twin.build.validate replaced: the real check, with every failure dropped from call ``n`` on."""
    import gear_twin.build

    real, calls = gear_twin.build.validate, []

    def fake(*a, **k):
        rep = real(*a, **k)
        calls.append(rep.passed)
        if len(calls) >= n:
            rep = dataclasses.replace(rep, checks=tuple(c for c in rep.checks if c.passed))
        return rep

    monkeypatch.setattr(gear_twin.build, "validate", fake)
    return calls


@pytest.mark.parametrize("passes_on", [2, None])
def test_a_failed_check_is_retried_and_the_verdict_stays_honest(built, tmp_path, monkeypatch, passes_on):
    """The first asset fails its check -> the build tries the next strategy; it keeps the attempt that passes
    (exit 0), or, when none does, the one with the fewest failures, still FAILED (exit 1); build.json lists
    every attempt and no retry folder is left behind."""
    import gear_twin.build

    scene, out, _ = built
    monkeypatch.setattr(gear_twin.build, "reconstruct", _replay(os.path.join(out, "result")))
    calls = _check_passing_from_call(passes_on or 99, monkeypatch)
    res = invoke(build_args(scene, str(tmp_path / "o"), "--set", "check.observed.iou_min=1.01",
                            "--set", "build.retry=fewer_parts,budget"))
    info = json.load(open(tmp_path / "o" / "build.json"))
    strategies = [a["strategy"] for a in info["attempts"]]
    assert strategies == ["first", "budget"], strategies  # one part: fewer_parts does not apply
    assert len(calls) == 2 and calls[0] is False
    if passes_on:
        assert res.exit_code == 0, res.output
        assert [a["passed"] for a in info["attempts"]] == [False, True] and info["status"] == "passed"
        assert "kept budget" in info["retry"] and "retried" in res.output
    else:
        assert res.exit_code == 1, res.output
        assert info["status"] == "failed" and (tmp_path / "o" / "FAILED").is_file()
        assert not any(a["passed"] for a in info["attempts"]) and "kept first" in info["retry"]
    assert not [f for f in os.listdir(tmp_path / "o") if f.startswith(".attempt")]
    assert leftovers(str(tmp_path)) == []


def test_a_retry_that_breaks_keeps_the_first_asset_and_says_so(built, tmp_path, monkeypatch):
    """A retry that raises (a bug in a stage, not unusable input) must not cost the build the asset its
    first attempt made: the first asset is kept, still FAILED, and build.json and report.html name the
    broken retry and its error."""
    import gear_twin.build

    scene, out, _ = built
    replay = _replay(os.path.join(out, "result"))
    tries = []

    def flaky(scene, settings, num_parts=None, out_dir=None, progress=None):
        tries.append(out_dir)
        if len(tries) > 1:
            raise IndexError("index 1 is out of bounds for axis 0 with size 1")
        return replay(scene, settings, num_parts, out_dir, progress)

    monkeypatch.setattr(gear_twin.build, "reconstruct", flaky)
    res = invoke(build_args(scene, str(tmp_path / "o"), "--set", "check.observed.iou_min=1.01",
                            "--set", "build.retry=budget"))
    info = json.load(open(tmp_path / "o" / "build.json"))
    assert res.exit_code == 1, res.output
    assert len(tries) == 2 and [a["strategy"] for a in info["attempts"]] == ["first"]
    assert info["status"] == "failed" and (tmp_path / "o" / "asset.urdf").is_file()
    (note,) = [d for d in info["degraded"] if "retry budget" in d]
    assert "IndexError" in note and "index 1 is out of bounds" in note
    assert "retry budget" in (tmp_path / "o" / "report.html").read_text()
    assert not [f for f in os.listdir(tmp_path / "o") if f.startswith(".attempt")]
    assert leftovers(str(tmp_path)) == []


def test_failed_export_checks_alone_start_no_retry(built, tmp_path, monkeypatch):
    """Collision offsets, masses and dynamics come out the same from any reconstruction: when only the
    'interaction' rows fail, the build reports FAILED after one attempt."""
    import gear_twin.build

    scene, out, _ = built
    monkeypatch.setattr(gear_twin.build, "reconstruct", _replay(os.path.join(out, "result")))
    real = gear_twin.build.validate

    def only_interaction_fails(*a, **k):
        rep = real(*a, **k)
        rows = tuple(c for c in rep.checks if c.passed or c.group == "interaction")
        assert any(not c.passed for c in rows), "the test needs a failing interaction row"
        return dataclasses.replace(rep, checks=rows)

    monkeypatch.setattr(gear_twin.build, "validate", only_interaction_fails)
    res = invoke(build_args(scene, str(tmp_path / "o"), "--set", "check.interaction.push_tol=0",
                            "--set", "build.retry=fewer_parts,budget"))
    info = json.load(open(tmp_path / "o" / "build.json"))
    assert res.exit_code == 1, res.output
    assert [a["strategy"] for a in info["attempts"]] == ["first"] and info["status"] == "failed"
