"""Dual quaternion utilities: property tests against transforms we construct."""
import numpy as np
import torch
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gear.em import dualquat as dq
from gear.maths import rotation_about_line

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
    T = rotation_about_line(a, np.array([0.5, 0.2, 0.0]), np.radians(80.0))
    parts = torch.stack([dq.dq_identity(dtype=torch.float64), dq.dq_from_matrix(torch.tensor(T))])
    half = dq.dq_to_matrix(dq.dq_blend(torch.tensor([[0.5, 0.5]], dtype=torch.float64), parts))[0].numpy()
    np.testing.assert_allclose(half, rotation_about_line(a, np.array([0.5, 0.2, 0.0]), np.radians(40.0)), atol=1e-9)


def test_matrix_to_quat_half_turn():
    for axis in np.eye(3):
        R = Rotation.from_rotvec(np.pi * axis).as_matrix()
        q = dq.matrix_to_quat(torch.tensor(R))
        np.testing.assert_allclose(dq.quat_to_matrix(q).numpy(), R, atol=1e-12)
        assert abs(float(dq.quat_angle(q)) - np.pi) < 1e-9
