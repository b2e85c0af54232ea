"""gear.maths: rotations, joints <-> transforms and the object's scale, against motions we construct."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gear.maths import (geodesic, joint_from_transform, joint_transform, line_angle, object_scale, robust_bounds,
                        rotation_about_line, rotation_angle, rotation_matrix)

vec3 = st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=3, max_size=3)


def _scipy_turn(axis, angle, pivot):
    T = np.eye(4)
    R = Rotation.from_rotvec(angle * np.asarray(axis) / np.linalg.norm(axis)).as_matrix()
    T[:3, :3], T[:3, 3] = R, np.asarray(pivot) - R @ np.asarray(pivot)
    return T


@pytest.mark.parametrize("deg", [0.001, 1.0, 45.0, 179.9, 180.0])
def test_rotation_angle_is_exact_near_zero_and_half_turn(deg):
    R = rotation_matrix([1, 2, 3], np.radians(deg))
    assert np.degrees(rotation_angle(R)) == pytest.approx(deg, abs=1e-7)


@settings(max_examples=60, deadline=None)
@given(vec3.filter(lambda v: np.linalg.norm(v) > 0.1), vec3, st.floats(-3.1, 3.1))
def test_rodrigues_matches_scipy(axis, pivot, angle):
    np.testing.assert_allclose(rotation_about_line(axis, pivot, angle), _scipy_turn(axis, angle, pivot), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(vec3.filter(lambda v: np.linalg.norm(v) > 0.1), vec3, vec3, st.floats(11.0, 180.0))
def test_revolute_extraction(axis, pivot, center, angle_deg):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    T = _scipy_turn(axis, np.radians(angle_deg), pivot)
    j = joint_from_transform(T, np.asarray(center))
    assert j.type == "revolute"
    assert abs(np.degrees(j.rotation) - angle_deg) < 1e-6 and j.amount == pytest.approx(j.rotation)
    assert abs(abs(j.axis @ axis) - 1) < 1e-9
    # the pivot lies on the true axis and is the point of it closest to the centre
    off = j.origin - np.asarray(pivot)
    assert np.linalg.norm(off - (off @ axis) * axis) < 1e-6
    assert abs((np.asarray(center) - j.origin) @ axis) < 1e-6
    assert abs(j.screw) < 1e-9
    np.testing.assert_allclose(j.transform(), T, atol=1e-6)
    np.testing.assert_allclose(joint_transform("revolute", j.axis, j.origin, j.amount), T, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(vec3.filter(lambda v: np.linalg.norm(v) > 1e-3), vec3, st.floats(0.0, 9.0))
def test_prismatic_below_threshold(t, center, small_deg):
    T = _scipy_turn([0.0, 1.0, 0.0], np.radians(small_deg), [0.0, 0.0, 0.0])
    T[:3, 3] = t
    j = joint_from_transform(T, np.asarray(center), np.radians(10.0))
    assert j.type == "prismatic"
    assert abs(j.amount - np.linalg.norm(t)) < 1e-9
    np.testing.assert_allclose(j.axis * j.amount, t, atol=1e-9)
    assert abs(np.degrees(j.rotation) - small_deg) < 1e-6


def test_screw_is_what_a_hinge_cannot_explain():
    T = rotation_about_line([0, 0, 1.0], [0.3, 0.1, 0.0], 0.9)
    T[:3, 3] += [0.0, 0.0, 0.02]  # slide along the axis
    j = joint_from_transform(T, np.zeros(3), kind="revolute")
    assert j.screw == pytest.approx(0.02, abs=1e-12)
    with pytest.raises(ValueError, match="no rotation"):
        joint_from_transform(np.eye(4), np.zeros(3), kind="revolute")
    with pytest.raises(ValueError, match="unknown joint type"):
        joint_transform("ball", [0, 0, 1], [0, 0, 0], 0.1)


def test_geodesic_and_line_angle():
    R = rotation_matrix([0.3, 0.1, 0.9], 0.4)
    assert geodesic(R, np.eye(3)) == pytest.approx(0.4)
    assert np.degrees(line_angle([1, 0, 0], [-1, 1e-3, 0])) == pytest.approx(np.degrees(1e-3), rel=1e-4)
    assert np.degrees(line_angle([1, 0, 0], [0, 1, 0])) == pytest.approx(90.0)


def test_object_scale_ignores_a_few_strays():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 1.0, (20000, 3))
    strays = np.concatenate([pts, [[50.0, 50.0, 50.0]] * 5])
    assert object_scale(strays) == pytest.approx(np.sqrt(3.0), rel=0.01)
    assert object_scale(strays, trim=0.0) > 80.0  # exact bounds see them
    np.testing.assert_allclose(robust_bounds(pts[:10]), np.stack([pts[:10].min(0), pts[:10].max(0)]))


def test_a_half_turn_keeps_the_path_that_does_not_swing_through_the_body():
    """A lid flipped over by 180 degrees reaches the same pose turning either way; the joint turns it up and
    over the back, not down through its box, whichever way the motion's axis came out."""
    from gear.maths import half_turn_path, joint_from_transform, rotation_about_line

    rng = np.random.default_rng(0)
    box = rng.uniform([-0.3, -0.2, 0.0], [0.3, 0.2, 0.4], (3000, 3))  # [N, 3] the static body
    lid = rng.uniform([-0.3, -0.2, 0.4], [0.3, 0.2, 0.42], (800, 3))  # [M, 3] resting on it
    hinge = np.array([0.0, 0.2, 0.41])  # its back edge
    for sign in (1.0, -1.0):
        T = rotation_about_line(np.array([sign, 0.0, 0.0]), hinge, np.pi)
        fit, ev = half_turn_path(joint_from_transform(T, lid.mean(0), kind="revolute"), lid, box)
        mid = fit.transform(0.5 * fit.amount)  # a quarter turn along the kept path
        assert (lid @ mid[:3, :3].T + mid[:3, 3])[:, 2].min() > 0.39  # stands up behind the box, not in it
        assert np.allclose(fit.transform(), T, atol=1e-9)  # the same end pose
        assert ev["intrusion"] < 0.05 < ev["other_way"] or ev["turned_round"]
    quarter = joint_from_transform(rotation_about_line(np.array([1.0, 0.0, 0.0]), hinge, np.pi / 2), lid.mean(0))
    assert half_turn_path(quarter, lid, box) == (quarter, None)  # not a half-turn: the motion says which way
