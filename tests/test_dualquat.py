"""Dual quaternion utilities and joint extraction: property tests against transforms we construct."""
import numpy as np
import torch
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gear.em import dualquat as dq
from gear.em.joints import extract_joint, joint_limits, joint_motion, rotation_angle_deg

vec3 = st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=3, max_size=3)
quat = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)


def _rigid(q, t):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.roll(np.asarray(q) / np.linalg.norm(q), -1)).as_matrix()  # scipy: xyzw
    T[:3, 3] = t
    return T


@settings(max_examples=60, deadline=None)
@given(quat, vec3)
def test_matrix_roundtrip(q, t):
    T = _rigid(q, t)
    back = dq.dq_to_matrix(dq.dq_from_matrix(torch.tensor(T))).numpy()
    np.testing.assert_allclose(back, T, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(quat, vec3, vec3)
def test_apply_matches_matrix_and_composition(q, t, p):
    T = _rigid(q, t)
    d = dq.dq_from_matrix(torch.tensor(T))
    pts = torch.tensor([p, [0.3, -0.1, 0.7]], dtype=torch.float64)
    moved = dq.dq_apply_points(d[None], pts).numpy()
    np.testing.assert_allclose(moved, pts.numpy() @ T[:3, :3].T + T[:3, 3], atol=1e-9)
    T2 = _rigid([0.2, 0.5, -0.3, 0.8], [0.1, 0.0, -0.4])
    comp = dq.dq_to_matrix(dq.dq_mul(dq.dq_from_matrix(torch.tensor(T2)), d)).numpy()
    np.testing.assert_allclose(comp, T2 @ T, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=8, max_size=8).filter(lambda v: np.linalg.norm(v[:4]) > 0.1))
def test_normalize_gives_unit_dual_quaternion(v):
    n = dq.dq_normalize(torch.tensor(v, dtype=torch.float64))
    assert abs(float(n[:4].norm()) - 1) < 1e-12
    assert abs(float((n[:4] * n[4:]).sum())) < 1e-12
    T = dq.dq_to_matrix(n).numpy()
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(quat.filter(lambda q: abs(q[0]) / np.linalg.norm(q) > 0.05), vec3, st.floats(0.0, 1.0))
def test_blend_endpoints_and_sign_invariance(q, t, w):
    # (an exact half-turn blended with the identity has two equally short paths: excluded)
    T = torch.tensor(_rigid(q, t))
    parts = torch.stack([dq.dq_identity(dtype=torch.float64), dq.dq_from_matrix(T)])
    weights = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1 - w, w]], dtype=torch.float64)
    b = dq.dq_blend(weights, parts)
    np.testing.assert_allclose(dq.dq_to_matrix(b[0]).numpy(), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(dq.dq_to_matrix(b[1]).numpy(), T.numpy(), atol=1e-9)
    flipped = dq.dq_blend(weights, parts * torch.tensor([[1.0], [-1.0]], dtype=torch.float64))  # q ~ -q
    np.testing.assert_allclose(dq.dq_to_matrix(flipped).numpy(), dq.dq_to_matrix(b).numpy(), atol=1e-9)


def test_blend_halfway_is_half_the_screw():
    a = np.array([0.0, 0.0, 1.0])
    T = joint_motion_ref(np.radians(80.0), a, np.array([0.5, 0.2, 0.0]))
    parts = torch.stack([dq.dq_identity(dtype=torch.float64), dq.dq_from_matrix(torch.tensor(T))])
    half = dq.dq_to_matrix(dq.dq_blend(torch.tensor([[0.5, 0.5]], dtype=torch.float64), parts))[0].numpy()
    np.testing.assert_allclose(half, joint_motion_ref(np.radians(40.0), a, np.array([0.5, 0.2, 0.0])), atol=1e-9)


def test_matrix_to_quat_half_turn():
    for axis in np.eye(3):
        R = Rotation.from_rotvec(np.pi * axis).as_matrix()
        q = dq.matrix_to_quat(torch.tensor(R))
        np.testing.assert_allclose(dq.quat_to_matrix(q).numpy(), R, atol=1e-12)
        assert abs(float(dq.quat_angle(q)) - np.pi) < 1e-9


def joint_motion_ref(angle, axis, pivot):
    T = np.eye(4)
    R = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
    T[:3, :3], T[:3, 3] = R, pivot - R @ pivot
    return T


@settings(max_examples=60, deadline=None)
@given(vec3.filter(lambda v: np.linalg.norm(v) > 0.1), vec3, vec3, st.floats(11.0, 180.0))
def test_revolute_extraction(axis, pivot, center, angle_deg):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    T = joint_motion_ref(np.radians(angle_deg), axis, np.asarray(pivot))
    j = extract_joint(T, np.asarray(center))
    assert j.type == "revolute"
    assert abs(j.rotation_deg - angle_deg) < 1e-6
    assert abs(abs(j.axis @ axis) - 1) < 1e-9
    # pivot lies on the true axis and is the point of it closest to the centre
    off = j.origin - pivot
    assert np.linalg.norm(off - (off @ axis) * axis) < 1e-6
    assert abs((np.asarray(center) - j.origin) @ axis) < 1e-6
    np.testing.assert_allclose(joint_motion(j), T, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(vec3.filter(lambda v: np.linalg.norm(v) > 1e-3), vec3, st.floats(0.0, 9.0))
def test_prismatic_below_threshold(t, center, small_deg):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians(small_deg) * np.array([0.0, 1.0, 0.0])).as_matrix()
    T[:3, 3] = t
    j = extract_joint(T, np.asarray(center), threshold_deg=10.0)
    assert j.type == "prismatic"
    assert abs(j.amount - np.linalg.norm(t)) < 1e-9
    np.testing.assert_allclose(j.axis * j.amount, t, atol=1e-9)
    assert abs(rotation_angle_deg(T) - small_deg) < 1e-6


def test_limits_span_states():
    assert joint_limits([0.0, -1.2]) == (-1.2, 0.0)
    lo, hi = joint_limits([0.3, 0.0], margin=0.1)
    assert abs(lo + 0.1) < 1e-12 and abs(hi - 0.4) < 1e-12
