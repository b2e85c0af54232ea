"""gear.metrics.evaluate and `gear-twin eval` on a small GT object written with save_gt."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from gear.io import GTJoint, load_gt, save_gt
from gear.io.result import ArticulationResult, JointResult, PartResult, mesh_relpath, save_result
from gear.maths import rotation_matrix as rotation_about
from gear.metrics import evaluate

SAMPLES = 2000  # keep the tests fast; the CD definition does not depend on it


def _floor(area: float) -> float:
    """CD x 1000 of a surface with itself from independent samples: 2 * area / (pi n) * 1000."""
    return 2.0 * area / (math.pi * SAMPLES) * 1000.0


def _motion(j: GTJoint, q: float) -> np.ndarray:
    T = np.eye(4)
    if j.type == "prismatic":
        T[:3, 3] = q * np.asarray(j.axis)
    else:
        R = rotation_about(j.axis, q)
        T[:3, :3], T[:3, 3] = R, np.asarray(j.origin) - R @ np.asarray(j.origin)
    return T


def _object():
    """Static cabinet body + a revolute door (about a vertical hinge) + a prismatic drawer."""
    body = trimesh.creation.box([0.8, 0.5, 1.0])
    door = trimesh.creation.box([0.38, 0.02, 0.45])
    door.apply_translation([-0.2, -0.27, 0.25])
    drawer = trimesh.creation.box([0.7, 0.4, 0.3])
    drawer.apply_translation([0.0, -0.1, -0.3])
    joints = [GTJoint("revolute", (0.0, 0.0, 1.0), (-0.39, -0.27, 0.0), 0.0, math.radians(70.0)),
              GTJoint("prismatic", (0.0, -1.0, 0.0), (0.0, -0.1, -0.3), 0.0, 0.25)]
    rest = [body, door, drawer]
    meshes = {}
    for state in ("start", "end"):
        posed = [body.copy()]
        for j, m in zip(joints, rest[1:]):
            mm = m.copy()
            mm.apply_transform(_motion(j, j.start if state == "start" else j.end))
            posed.append(mm)
        meshes[state] = posed
    return joints, meshes


@pytest.fixture(scope="module")
def obj_dir(tmp_path_factory) -> str:
    d = str(tmp_path_factory.mktemp("obj"))
    joints, meshes = _object()
    save_gt(d, joints, meshes)
    return d


def _result(out: str, joints: list[GTJoint], meshes: dict, order=(0, 1), types=None) -> str:
    """A reconstruction whose joint i is GT joint order[i] (part i+1), optionally with other types."""
    parts = [PartResult(0, "static", meshes={s: mesh_relpath(0, s) for s in meshes})]
    jr, mesh_files = [], {}
    for i, g in enumerate(order):
        j = joints[g]
        parts.append(PartResult(i + 1, f"dynamic_{i + 1}", meshes={s: mesh_relpath(i + 1, s) for s in meshes}))
        jr.append(JointResult(i + 1, (types or {}).get(g, j.type), j.axis, j.origin, {"start": j.start, "end": j.end},
                              tuple(map(tuple, _motion(j, j.end - j.start)))))
        for s in meshes:
            mesh_files[i + 1, s] = meshes[s][g + 1]
    for s in meshes:
        mesh_files[0, s] = meshes[s][0]
    save_result(ArticulationResult("start", tuple(parts), tuple(jr)), out, mesh_files)
    return out


def test_load_gt_round_trip(obj_dir):
    joints, _ = _object()
    gt = load_gt(obj_dir)
    assert gt.missing == () and gt.num_movable == 2
    for a, b in zip(gt.joints, joints):
        assert a.type == b.type and np.allclose(a.axis, b.axis) and np.allclose(a.origin, b.origin)
        assert a.start == pytest.approx(b.start) and a.end == pytest.approx(b.end)
    with open(os.path.join(obj_dir, "gt", "trans.json")) as f:
        info = json.load(f)["trans_info"]
    assert info[0]["type"] == "rotate" and info[0]["rotate"]["r"] == pytest.approx(70.0)
    assert info[1]["type"] == "translate" and info[1]["translate"]["r"] == pytest.approx(0.25)
    assert os.path.isfile(gt.mesh_path("end", 2)) and gt.mesh_path("end", 2).endswith("end_dynamic_1_rotate.ply")


def test_perfect_result_scores_zero_in_any_order(obj_dir, tmp_path):
    joints, meshes = _object()
    for order in ((0, 1), (1, 0)):
        m = evaluate(_result(str(tmp_path / f"r{order}"), joints, meshes, order), obj_dir, n_samples=SAMPLES)
        assert m["failures"] == [] and m["num_failed"] == 0
        assert m["axis_ang"] == pytest.approx(0.0, abs=1e-6) and m["axis_pos"] == pytest.approx(0.0, abs=1e-9)
        assert m["geo_dist"] == pytest.approx(0.0, abs=1e-6)
        assert [j["pred_part"] for j in m["joints"]] == [order.index(0) + 1, order.index(1) + 1]
        floors = {"cd_s": _floor(meshes["start"][0].area), "cd_w": _floor(sum(x.area for x in meshes["start"])),
                  "cd_m": np.mean([_floor(x.area) for x in meshes["start"][1:]])}
        for key, floor in floors.items():  # identical meshes: only the sampling floor remains
            assert 0.0 < m[key]["mean"] < 1.3 * floor, (key, m[key], floor)


def test_errors_and_chamfer_detect_a_wrong_result(obj_dir, tmp_path):
    joints, meshes = _object()
    door = joints[0]
    tilted = rotation_about([1.0, 0.0, 0.0], math.radians(5.0)) @ np.asarray(door.axis)
    bad = [GTJoint("revolute", tuple(tilted), (door.origin[0] + 0.02, door.origin[1], 0.0), 0.0, math.radians(60.0)),
           joints[1]]
    shifted = {s: [meshes[s][0], meshes[s][1].copy(), meshes[s][2]] for s in meshes}
    for s in shifted:
        shifted[s][1].apply_translation(0.05 * np.asarray(meshes[s][1].face_normals[np.argmax(meshes[s][1].area_faces)]))
    m = evaluate(_result(str(tmp_path / "bad"), bad, shifted), obj_dir, n_samples=SAMPLES)
    j0 = m["joints"][0]
    assert j0["axis_ang"] == pytest.approx(5.0, abs=1e-6)
    assert j0["axis_pos"] == pytest.approx(0.2, abs=1e-6)  # parallel-ish offset 0.02 x 10 (origins on z = 0)
    assert j0["geo_dist"] > 9.0  # 60 vs 70 degrees about axes 5 degrees apart
    # the door moved 0.05 along its own normal (most of its area): CD ~ 2 * 0.05^2 * 1000 = 5
    assert 3.0 < m["cd_parts"][0]["mean"] < 5.5
    assert m["cd_parts"][1]["mean"] < 1.3 * _floor(meshes["start"][2].area)  # the drawer is untouched


def test_type_mismatch_is_reported_not_raised(obj_dir, tmp_path):
    joints, meshes = _object()
    m = evaluate(_result(str(tmp_path / "tm"), joints, meshes, types={0: "prismatic"}), obj_dir, n_samples=SAMPLES)
    assert m["joints"][0]["status"] == "type_mismatch" and m["joints"][1]["status"] == "matched"
    assert any("type mismatch" in f for f in m["failures"])
    assert m["axis_pos"] is None and m["axis_ang"] == pytest.approx(0.0, abs=1e-6)
    door_cd = m["cd_parts"][0]
    assert door_cd["pairing"] == "geometry" and door_cd["pred_part"] == 1 and door_cd["mean"] < 1.3 * _floor(meshes["start"][1].area)


def test_missing_mesh_is_a_failure(obj_dir, tmp_path):
    joints, meshes = _object()
    out = _result(str(tmp_path / "mm"), joints, meshes)
    os.remove(os.path.join(out, mesh_relpath(2, "end")))
    m = evaluate(out, obj_dir, n_samples=SAMPLES)
    assert m["cd_parts"][1]["end"] is None and m["cd_m"]["mean"] is None
    assert any("CD of GT part 2" in f for f in m["failures"])


def _invoke(args: list[str]):
    from gear_twin.cli import app

    if len(app.registered_commands) == 1 and app.registered_callback is None:  # typer collapses a 1-command app
        args = args[1:]
    return CliRunner().invoke(app, args)


def test_cli_eval_writes_metrics_json(obj_dir, tmp_path):
    joints, meshes = _object()
    out = _result(str(tmp_path / "cli"), joints, meshes, (1, 0))
    r = _invoke(["eval", out, obj_dir, "--samples", str(SAMPLES), "--seeds", "1"])
    assert r.exit_code == 0, r.output
    assert "Axis Ang" in r.output and "CD-w" in r.output
    with open(os.path.join(out, "metrics.json")) as f:
        m = json.load(f)
    assert m["axis_ang"] == pytest.approx(0.0, abs=1e-6) and m["settings"]["seeds"] == [0]
    r = _invoke(["eval", str(tmp_path / "nothing"), obj_dir])
    assert r.exit_code == 2 and "no result.json" in r.output


def test_invalid_prediction_matches_nothing(obj_dir, tmp_path):
    joints, meshes = _object()
    broken = [GTJoint("revolute", (0.0, 0.0, 0.0), joints[0].origin, 0.0, 1.0), joints[1]]
    with np.errstate(invalid="ignore"):  # the helper's 4x4 transform of a zero axis is NaN, as a broken result's
        out = _result(str(tmp_path / "inv"), broken, meshes)
    m = evaluate(out, obj_dir, n_samples=SAMPLES, seeds=(0,))
    assert m["joints"][0]["status"] == "missing" and m["joints"][1]["status"] == "matched"
    assert any("is invalid" in f for f in m["failures"])


def test_handle_error_against_the_true_handles(tmp_path):
    """gt/handles.json -> per-part handle errors: the distance from the predicted grasp point (canonical
    frame) to the true handle's centre line and centre, through the joint pairing; a matched part
    without a predicted handle is a failure."""
    import dataclasses

    from gear.io.gt import GTGrasp, GTHandle
    from gear.io.result import HandleResult, load_result

    joints, meshes = _object()
    bars = [((-0.33, -0.31, 0.25), (1.0, 0.0, 0.0), 0.2), ((0.0, -0.33, -0.3), (0.0, 0.0, 1.0), 0.3)]  # centre, across, length
    gt_handles, points = [], {}
    for k, (j, (c, across, length)) in enumerate(zip(joints, bars)):
        states = {}
        for state in ("start", "end"):
            T = _motion(j, j.start if state == "start" else j.end)
            R = T[:3, :3]
            states[state] = GTGrasp(tuple(R @ c + T[:3, 3]), tuple(R @ [0.0, 1.0, 0.0]), tuple(R @ across),
                                    0.012, length, 0.04)
        gt_handles.append(GTHandle(f"p{k}", k + 1, "bar", states))
    d = str(tmp_path / "obj")
    save_gt(d, joints, meshes, handles=gt_handles)
    assert load_gt(d).handles == tuple(gt_handles)
    out = _result(str(tmp_path / "r"), joints, meshes, (1, 0))  # predicted part 1 is GT part 2 (the drawer)
    door, drawer = (gt_handles[i].states["start"] for i in (0, 1))
    along = np.cross(door.approach, door.axis)
    preds = [HandleResult(2, tuple(np.add(door.position, 0.05 * along)), door.approach, door.axis, 0.01, 0.2, 0.03,
                          "protrusion"),  # 5 cm along the door's bar: on its centre line
             HandleResult(1, tuple(np.add(drawer.position, 0.02 * np.asarray(drawer.axis))), drawer.approach,
                          drawer.axis, 0.01, 0.2, 0.03, "protrusion")]  # 2 cm across the drawer's bar
    r = load_result(out)
    save_result(dataclasses.replace(r, handles=tuple(preds)), out)
    m = evaluate(out, d, n_samples=SAMPLES, seeds=(0,))
    by_gt = {h["gt_part"]: h for h in m["handles"]}
    assert by_gt[1]["pred_part"] == 2 and by_gt[1]["error"] == pytest.approx(0.0, abs=1e-9)
    assert by_gt[1]["centre_error"] == pytest.approx(0.05)
    assert by_gt[2]["pred_part"] == 1 and by_gt[2]["error"] == pytest.approx(0.02)
    assert m["handle_error"] == pytest.approx(0.01) and m["handle_error_max"] == pytest.approx(0.02)
    assert m["failures"] == []
    save_result(dataclasses.replace(r, handles=tuple(preds[:1])), out)
    m = evaluate(out, d, n_samples=SAMPLES, seeds=(0,))
    assert m["failures"] == ["handle of GT part 2: no predicted handle"] and m["handle_error"] == pytest.approx(0.0)
