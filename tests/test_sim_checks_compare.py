"""Pure parts of sim_checks: motion errors, kinematic chains, silhouettes, depth, schedules, reports."""
from __future__ import annotations

import json

import numpy as np
import pytest

from gear.maths import joint_transform as screw
from sim_checks.compare import (RefJoint, chain_motions, depth_mae, disagreement_region, inv, motion_error, pose,
                                silhouette_iou)
from sim_checks.report import CheckReport, bound, flag, save_report


def _rot(axis, deg):
    return screw("revolute", np.asarray(axis, float), np.zeros(3), np.radians(deg))


def test_motion_error_rotation_and_centre_translation():
    M_ref = screw("revolute", np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), 0.7)
    assert motion_error(M_ref, M_ref, np.array([0.3, 0.2, 0.1])) == pytest.approx((0.0, 0.0), abs=1e-12)
    shift = np.eye(4)
    shift[:3, 3] = [0, 0.1, 0]
    r, t = motion_error(shift @ M_ref, M_ref, np.array([0.3, 0.2, 0.1]))
    assert r == pytest.approx(0.0, abs=1e-9) and t == pytest.approx(0.1, abs=1e-12)
    # a 1 deg error about the part centre itself moves the centre by nothing
    c = np.array([0.5, -0.2, 0.3])
    p = M_ref[:3, :3] @ c + M_ref[:3, 3]
    E = screw("revolute", np.array([0, 1.0, 0]), p, np.radians(1.0))
    r, t = motion_error(E @ M_ref, M_ref, c)
    assert r == pytest.approx(1.0, abs=1e-9) and t == pytest.approx(0.0, abs=1e-12)


def test_pose_from_quaternion_matches_rotation():
    q = np.array([np.cos(0.3), 0, 0, np.sin(0.3)])  # 0.6 rad about z
    T = pose([1, 2, 3], q)
    assert np.allclose(T[:3, :3], _rot([0, 0, 1], np.degrees(0.6))[:3, :3]) and np.allclose(T[:3, 3], [1, 2, 3])
    assert np.allclose(inv(T) @ T, np.eye(4))


@pytest.mark.parametrize("name", ["fridge", "table_drawers"])
def test_chain_motions_match_model_part_transforms(name):
    from benchgen.procedural import make

    obj = make(name)
    joints = [RefJoint(j.name, j.type, obj.parts[j.parent].name, obj.parts[j.child].name, j.axis, j.origin)
              for j in obj.joints]
    for state in obj.states:
        got = chain_motions(joints, obj.qpos(state))
        want = obj.part_transforms(state)
        for i, part in enumerate(obj.parts[1:], start=1):
            assert np.allclose(got[part.name], want[i], atol=1e-12)


def test_silhouette_iou_and_depth_error():
    a = np.zeros((10, 10))
    b = np.zeros((10, 10))
    a[:, :6] = 1
    b[:, 3:9] = 1  # overlap 3 columns, union 9
    assert silhouette_iou(a, b) == pytest.approx(3 / 9)
    assert silhouette_iou(np.zeros((4, 4)), np.zeros((4, 4))) == 1.0
    d_obs = np.where(a > 0, 2.0, 0.0)
    d_sim = np.where(b > 0, 2.5, 0.0)
    mae, n = depth_mae(d_obs, d_sim, b)
    assert n == 30 and mae == pytest.approx(0.5)
    assert np.isnan(depth_mae(d_obs, np.zeros_like(d_sim), np.zeros_like(b))[0])


def test_disagreement_region_is_the_largest_connected_wrong_region():
    a = np.zeros((40, 40))
    a[5:35, 5:35] = 1  # both see a 30 x 30 square: union 900 px
    d_obs = np.where(a > 0, 2.0, 0.0)
    d_sim = d_obs.copy()
    assert disagreement_region(a, d_obs, a, d_sim, 0.05) == 0.0
    d_sim[10:20, 10:20] = 2.5  # a 10 x 10 patch 0.5 deeper
    d_sim[25:29, 25:29] = 2.5  # and a smaller one apart from it
    assert disagreement_region(a, d_obs, a, d_sim, 0.05) == pytest.approx(100 / 900)
    assert disagreement_region(a, d_obs, a, d_sim, 0.6) == 0.0  # within the tolerance
    seam = a.copy()
    seam[5:35, 34] = 0  # the render's silhouette one column short, and a one-pixel depth seam
    d_seam = np.where(seam > 0, 2.0, 0.0)
    d_seam[5:35, 20] = 3.0
    assert disagreement_region(a, d_obs, seam, d_seam, 0.05) == 0.0  # the opening removes thin seams
    assert disagreement_region(a, d_obs, seam, d_seam, 0.05, open_px=0) == pytest.approx(30 / 900)
    grown = np.zeros((40, 40))
    grown[5:35, 5:40] = 1  # the render sticks out 5 columns (a drawer the capture has shut)
    assert disagreement_region(a, d_obs, grown, np.where(grown > 0, 2.0, 0.0), 0.05) == pytest.approx(150 / 1050)
    assert disagreement_region(np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4)), 0.1) == 0.0


def test_resize_obs_averages_measured_depth_only():
    from sim_checks.observed import resize_obs

    depth = np.zeros((4, 4), np.float32)
    depth[:2, :2] = [[1.0, 3.0], [0.0, 2.0]]  # one hole in the top-left block
    rgb = np.zeros((4, 4, 3), np.float32)
    _, a, d = resize_obs(rgb, (depth > 0).astype(np.float32), depth, 2, 2)
    assert d[0, 0] == pytest.approx(2.0) and d[1, 1] == 0.0 and a[0, 0] == pytest.approx(0.75)


def test_random_schedule_is_seeded_and_inside_limits():
    from sim_checks.physics import random_schedule

    lim = {"a": (0.0, 1.5), "b": (-0.2, 0.3)}
    f, g = random_schedule(["a", "b"], lim, 10.0, 1.0, seed=3), random_schedule(["a", "b"], lim, 10.0, 1.0, seed=3)
    ts = np.linspace(0, 10, 101)
    vals = np.array([[f(t)[k] for k in "ab"] for t in ts])
    assert np.array_equal(vals, np.array([[g(t)[k] for k in "ab"] for t in ts]))
    assert np.all(vals[:, 0] >= 0) and np.all(vals[:, 0] <= 1.5) and np.all(vals[:, 1] >= -0.2) and np.all(vals[:, 1] <= 0.3)
    assert np.ptp(vals[:, 0]) > 0.5  # it really moves


def test_report_verdicts_and_json(tmp_path):
    rows = (flag("load", "x", True), bound("kinematics", "r", 0.5, 1.0, unit="deg"),
            bound("observed", "iou", float("nan"), 0.9, ">="), bound("observed", "iou2", 0.95, 0.9, ">="))
    rep = CheckReport("a.urdf", "obs", "mjcf", 1.0, rows)
    assert not rep.passed and [c.name for c in rep.failures] == ["iou"]  # NaN never passes
    assert "FAIL observed:iou" in rep.summary()
    d = json.load(open(save_report(rep, str(tmp_path))))
    assert d["passed"] is False and d["checks"][2]["value"] == "nan"
    assert CheckReport("a", "", "mjcf", 1.0, (rows[0], rows[3])).passed
    assert not CheckReport("a", "", "mjcf", 1.0, ()).passed  # no checks run is not a pass


def test_depth_edges_mark_jumps_and_silhouette_border_only():
    from sim_checks.compare import depth_edges

    d = np.zeros((8, 8), np.float32)
    a = np.zeros((8, 8), np.float32)
    a[1:7, 1:7] = 1
    d[1:7, 1:4], d[1:7, 4:7] = 1.0, 1.5  # a 0.5 step between columns 3 and 4
    f = 100.0  # window width at z = 1: 2 px / 100 = 0.02 scene units
    e = depth_edges(d, a, 1, 4.0, f)  # jumps above 0.08 are edges
    assert e[3, 3] and e[3, 4] and not e[3, 2] and not e[3, 5]  # both sides of the step
    assert e[1, 2] and e[3, 1]  # next to the background
    assert not e[0, 0]  # background itself is never a depth pixel
    assert not depth_edges(d, a, 1, 30.0, f)[3, 3]  # a step below slope x width is a steep surface, kept
    slanted = np.where(a > 0, 1.0 + 0.01 * np.arange(8)[None, :], 0).astype(np.float32)  # 0.01 per px
    assert not depth_edges(slanted, a, 1, 4.0, f)[3, 3]  # a moderately slanted plane is no edge
    assert not depth_edges(d, a, 0, 4.0, f).any()


def test_screw_pitch_is_the_slide_along_the_rotation_axis():
    from sim_checks.compare import screw_pitch

    M = screw("revolute", np.array([0, 0, 1.0]), np.array([0.3, 0.1, 0]), 0.9)
    assert screw_pitch(M) == pytest.approx(0.0, abs=1e-12)
    M[:3, 3] += [0, 0, 0.02]
    assert screw_pitch(M) == pytest.approx(0.02, abs=1e-12)
    assert screw_pitch(screw("prismatic", np.array([1.0, 0, 0]), np.zeros(3), 0.5)) == 0.0


def test_geom_boxes_of_a_mesh_are_its_vertices_box():
    """An L of two bars: MuJoCo keeps the mesh in its principal frame, turned ~20 deg off the world's, and
    the corners of the box in that frame enclose far more than the L. The body's box must be the vertices'."""
    import mujoco

    from sim_checks.mujoco import geom_boxes

    bar_x = np.array([[x, y, z] for x in (0, 1.0) for y in (0, 0.1) for z in (0, 0.1)])
    bar_y = np.array([[x, y, z] for x in (0, 0.1) for y in (0.1, 0.5) for z in (0, 0.1)])
    verts = np.concatenate([bar_x, bar_y])
    xml = f"""<mujoco><asset><mesh name="l" vertex="{' '.join(map(str, verts.ravel()))}"/></asset>
      <worldbody><body name="b" pos="0.3 -0.2 0.5"><geom type="mesh" mesh="l"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    box = geom_boxes(model, data)["b"]
    assert np.allclose(box, [verts.min(0) + [0.3, -0.2, 0.5], verts.max(0) + [0.3, -0.2, 0.5]], atol=1e-6)
    c, h = model.geom_aabb[0, :3], model.geom_aabb[0, 3:]  # the principal-frame box the old code turned
    corners = (c + np.array([[a, b, d] for a in (-1, 1) for b in (-1, 1) for d in (-1, 1)]) * h) \
        @ data.geom_xmat[0].reshape(3, 3).T + data.geom_xpos[0]
    assert np.linalg.norm(np.ptp(corners, 0)) > 1.05 * np.linalg.norm(np.ptp(box, 0))
