"""gear.metrics against analytic values."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import trimesh

from gear.metrics import (JointMotion, axis_angle_deg, axis_pos, chamfer_points, geodesic_deg, joint_errors,
                          match_joints, mesh_chamfer)
from gear.maths import rotation_matrix as rotation_about


def _rev(axis, origin, motion) -> JointMotion:
    return JointMotion("revolute", np.asarray(axis, float), np.asarray(origin, float), motion)


def _pri(axis, motion) -> JointMotion:
    return JointMotion("prismatic", np.asarray(axis, float), np.zeros(3), motion)


def _tilt(axis, deg: float) -> np.ndarray:
    """``axis`` rotated by ``deg`` about a perpendicular direction."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    return rotation_about(perp, math.radians(deg)) @ a


def test_gt_against_itself_is_zero():
    for j in (_rev([0.3, -0.2, 0.9], [0.1, 0.4, -0.2], 1.1), _pri([1.0, 2.0, 0.5], 0.37)):
        e = joint_errors(j, j)
        assert e["axis_ang"] == pytest.approx(0.0, abs=1e-6)
        assert e["geo_dist"] == pytest.approx(0.0, abs=1e-6)
        assert e["axis_pos"] is None if j.type == "prismatic" else e["axis_pos"] == pytest.approx(0.0, abs=1e-9)


def test_axis_angle_one_degree_and_sign_free():
    a = np.array([0.2, 0.5, -0.8])
    b = _tilt(a, 1.0)
    assert axis_angle_deg(a, b) == pytest.approx(1.0, abs=1e-6)
    assert axis_angle_deg(a, -b) == pytest.approx(1.0, abs=1e-6)  # min(theta, 180 - theta)
    assert axis_angle_deg([1, 0, 0], [0, 1, 0]) == pytest.approx(90.0)


def test_axis_pos_parallel_shift_and_skew():
    d = np.array([0.0, 0.0, 1.0])
    assert axis_pos([0.5, 0.2, 0.0], d, [0.5, 0.3, 7.0], -d) == pytest.approx(1.0, abs=1e-9)
    # skew lines: x axis and the line through (0, 0, 0.3) along y are 0.3 apart
    assert axis_pos([0, 0, 0], [1, 0, 0], [5, 0, 0.3], [0, 1, 0]) == pytest.approx(3.0, abs=1e-9)
    e = joint_errors(_rev(d, [0.5, 0.3, 0], 0.5), _rev(d, [0.5, 0.2, 0], 0.5))
    assert e["axis_pos"] == pytest.approx(1.0) and e["axis_ang"] == pytest.approx(0.0, abs=1e-6)


def test_geo_dist():
    ax = np.array([1.0, 1.0, 0.0])
    assert joint_errors(_rev(ax, [0, 0, 0], math.radians(30)), _rev(ax, [0, 0, 0], math.radians(40)))["geo_dist"] \
        == pytest.approx(10.0, abs=1e-6)
    # a flipped axis with a flipped angle is the same rotation
    assert joint_errors(_rev(-ax, [0, 0, 0], -0.7), _rev(ax, [0, 0, 0], 0.7))["geo_dist"] == pytest.approx(0.0, abs=1e-5)
    assert joint_errors(_pri([0, 0, 2.0], 0.10), _pri([0, 0, 1.0], 0.15))["geo_dist"] == pytest.approx(0.05)
    assert joint_errors(_pri([0, 0, -1.0], -0.15), _pri([0, 0, 1.0], 0.15))["geo_dist"] == pytest.approx(0.0, abs=1e-12)
    R = rotation_about([0.3, 0.1, 0.9], 0.4)
    assert geodesic_deg(R, np.eye(3)) == pytest.approx(math.degrees(0.4))


def _brute_force(preds, gts):
    best = None
    for perm in itertools.permutations(range(len(preds)), len(gts)):
        if any(preds[j].type != g.type for j, g in zip(perm, gts)):
            continue
        cost = sum(sum(v for v in joint_errors(preds[j], g).values() if v is not None) for j, g in zip(perm, gts))
        if best is None or cost < best[0]:
            best = (cost, perm)
    return best[1]


def test_matching_swapped_order():
    gts = [_rev([0, 0, 1], [0.5, 0, 0], 1.0), _pri([1, 0, 0], 0.3), _rev([0, 0, 1], [-0.5, 0, 0], -0.8),
           _rev([0, 1, 0], [0, 0, 0.4], 0.6)]
    rng = np.random.default_rng(0)
    noisy = [JointMotion(g.type, g.axis + 0.01 * rng.normal(size=3), g.origin + 0.01 * rng.normal(size=3),
                         g.motion * 1.02) for g in gts]
    order = [2, 3, 1, 0]
    preds = [noisy[i] for i in order]
    recs = match_joints(preds, gts)
    assert [r["pred"] for r in recs] == [order.index(i) for i in range(4)]
    assert tuple(r["pred"] for r in recs) == _brute_force(preds, gts)
    assert all(r["status"] == "matched" and r["axis_ang"] < 2.0 for r in recs)


def test_matching_type_mismatch_and_missing_are_failures():
    gts = [_rev([0, 0, 1], [0.5, 0, 0], 1.0), _pri([1, 0, 0], 0.3)]
    recs = match_joints([_pri([0, 0, 1], 0.2), _pri([1, 0, 0], 0.3)], gts)
    assert recs[0]["status"] == "type_mismatch" and recs[0]["pred"] is None and recs[0]["axis_ang"] is None
    assert recs[1]["status"] == "matched" and recs[1]["pred"] == 1 and recs[1]["geo_dist"] == pytest.approx(0.0)
    recs = match_joints([gts[1]], gts)
    assert [r["status"] for r in recs] == ["missing", "matched"]
    assert [r["status"] for r in match_joints([], gts)] == ["missing", "missing"]


def test_chamfer_points_exact_for_offset_grid():
    u, v = np.meshgrid(np.linspace(0, 1, 50), np.linspace(0, 1, 40))
    a = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1)
    d = 0.003  # far below the grid spacing: the nearest point is the one straight across
    assert chamfer_points(a, a + [0, 0, d]) == pytest.approx(2 * d * d, rel=1e-9)
    assert chamfer_points(a, a) == 0.0


def _plane(size: float, z: float) -> trimesh.Trimesh:
    s = size
    v = np.array([[0, 0, z], [s, 0, z], [s, s, z], [0, s, z]], float)
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def test_mesh_chamfer_shifted_plane_and_self():
    d = 0.2
    cd = mesh_chamfer(_plane(1.0, 0.0), _plane(1.0, d))
    assert cd == pytest.approx(2 * d * d * 1000, rel=0.01)  # 80; sampling adds ~1/(pi * 1e4) per side
    box = trimesh.creation.box([0.6, 0.4, 0.3])
    self_cd = mesh_chamfer(box, box)
    # independent samples: only the 2D Poisson nearest-neighbour floor E[r^2] = area / (pi n) per side
    floor = 2 * box.area / (math.pi * 10_000) * 1000
    assert 0.7 * floor < self_cd < 1.3 * floor
    assert self_cd < 1e-3 * 1000 * float(np.sum(box.extents**2))  # ~0 relative to the object's size
    assert mesh_chamfer(box, box, seeds=(5,)) == mesh_chamfer(box, box, seeds=(5,))  # deterministic


def test_mesh_chamfer_scales_quadratically():
    """Metric scale: the same scene in millimetres-as-units has 1e6 x the CD (no unit assumptions)."""
    a, b = _plane(1.0, 0.0), _plane(1.0, 0.05)
    big_a, big_b = a.copy(), b.copy()
    big_a.apply_scale(10.0)
    big_b.apply_scale(10.0)
    assert mesh_chamfer(big_a, big_b) == pytest.approx(100 * mesh_chamfer(a, b), rel=0.02)
