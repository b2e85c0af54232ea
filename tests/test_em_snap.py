"""gear.em.snap: a joint axis near the static frame is aligned with it when the depth agrees, an
oblique joint keeps its own axis, and the frame is read off the static body's planes."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud
from gear.em.settings import AxisSnapSettings, EMSettings, ICPSettings
from gear.em.snap import fit_on_axis, nearest_direction, snap_joints, static_frame
from gear.maths import JointFit, joint_from_transform, rotation_about_line

SETTINGS = EMSettings(axis_snap=AxisSnapSettings(angle_deg=15.0, rmse_tol=0.25, min_common=0.5, loss_tol=0.05),
                      icp=ICPSettings(radii=(0.02, 0.01, 0.005), iters=15), prismatic_threshold_deg=10.0)


def _box(lo, hi, step, rng):
    """Points [N, 3] and outward normals [N, 3] on the surface of an axis-aligned box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    P, N = [], []
    for ax in range(3):
        for side, val in ((-1, lo[ax]), (1, hi[ax])):
            o = [a for a in range(3) if a != ax]
            g = np.stack(np.meshgrid(*[np.arange(lo[a], hi[a], step) for a in o], indexing="ij"), -1).reshape(-1, 2)
            p = np.zeros((len(g), 3))
            p[:, o], p[:, ax] = g, val
            n = np.zeros_like(p)
            n[:, ax] = side
            P.append(p)
            N.append(n)
    P = np.concatenate(P) + rng.normal(0, 0.1 * step, (sum(len(p) for p in P), 3))
    return P, np.concatenate(N)


def _scene(scale, axis_tilt_deg=0.0):
    """Cabinet body + a thick door hinged at the front-left edge, opened 60° (canonical) and closed
    (other state, the cloud). The true hinge is vertical, tilted by ``axis_tilt_deg`` about x."""
    rng = np.random.default_rng(0)
    step = 0.01 * scale
    body, body_n = _box([0, 0, 0], [scale, 0.6 * scale, 0.8 * scale], step, rng)
    door, door_n = _box([0, -0.04 * scale, 0], [0.98 * scale, -0.005 * scale, 0.8 * scale], step, rng)
    t = np.radians(axis_tilt_deg)
    axis = np.array([0.0, -np.sin(t), np.cos(t)])
    pivot = np.array([0.0, -0.005 * scale, 0.0])
    T_open = rotation_about_line(axis, pivot, np.radians(-60.0))  # closed -> open
    T_true = np.linalg.inv(T_open)  # canonical (open) -> other (closed)
    door_open = door @ T_open[:3, :3].T + T_open[:3, 3]
    door_open_n = door_n @ T_open[:3, :3].T
    pts = np.concatenate([body, door])
    cloud = DepthCloud(pts, np.concatenate([body_n, door_n]), cKDTree(pts), step, None)
    src = np.concatenate([body, door_open])
    src_n = np.concatenate([body_n, door_open_n])
    labels = np.repeat([0, 1], [len(body), len(door)])
    return src, src_n, labels, cloud, T_true, axis


def _tilt(T, deg, center):
    """T followed by a small rotation about x through ``center`` (an estimate that drifted)."""
    return rotation_about_line(np.array([1.0, 0, 0]), center, np.radians(deg)) @ T


def test_static_frame_reads_the_box_planes():
    src, _, labels, cloud, _, _ = _scene(1.0)
    dirs, planes = static_frame(src[labels == 0], cloud.spacing)
    assert len(planes) >= 3
    for e in np.eye(3):
        d, ang = nearest_direction(e, dirs)
        assert ang < 0.2, (e, dirs)


def test_drifted_axis_is_aligned_at_any_scale():
    for scale in (0.4, 2.5):
        src, src_n, labels, cloud, T_true, axis = _scene(scale)
        center = src[labels == 1].mean(0)
        T_free = _tilt(T_true, 0.4, center)
        T, rec = snap_joints(src, src_n, labels, np.stack([np.eye(4), T_free]), (None, "revolute"), cloud,
                             1.5 * scale, SETTINGS, lambda Ts: 1.0)
        est = joint_from_transform(T[1], center, np.radians(10.0), "revolute")
        assert rec["parts"][0]["accepted"], rec
        assert np.degrees(np.arccos(min(1.0, abs(est.axis @ axis)))) < 0.02
        assert abs(np.degrees(est.amount) - 60.0) < 0.05


@pytest.mark.parametrize("tilt", [1.5, 8.0])
def test_oblique_joint_keeps_its_axis(tilt):
    src, src_n, labels, cloud, T_true, axis = _scene(1.0, axis_tilt_deg=tilt)
    T, rec = snap_joints(src, src_n, labels, np.stack([np.eye(4), T_true]), (None, "revolute"), cloud, 1.5,
                         SETTINGS, lambda Ts: 1.0)
    assert not rec["parts"][0]["accepted"], rec
    assert np.allclose(T[1], T_true)


def test_heldout_loss_vetoes_the_alignment():
    src, src_n, labels, cloud, T_true, _ = _scene(1.0)
    T_free = _tilt(T_true, 0.4, src[labels == 1].mean(0))
    calls = iter([1.0, 1.1])  # before, aligned: the views say no
    T, rec = snap_joints(src, src_n, labels, np.stack([np.eye(4), T_free]), (None, "revolute"), cloud, 1.5,
                         SETTINGS, lambda Ts: next(calls))
    assert not rec["parts"][0]["accepted"] and np.allclose(T[1], T_free)


def test_fit_on_axis_prismatic_distance():
    src, src_n, labels, cloud, _, _ = _scene(1.0)
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.0]
    shift = np.array([0.0, -0.2, 0.0])  # the other state: the body pulled out along -y (as a "drawer")
    moved = src[labels == 0] + shift
    c2 = DepthCloud(moved, src_n[labels == 0], cKDTree(moved), cloud.spacing, None)
    est = JointFit("prismatic", np.array([0.01, -1.0, 0.0]) / np.linalg.norm([0.01, -1.0, 0.0]),
                        np.zeros(3), 0.19, 0.0, 0.0)
    out = fit_on_axis(src[labels == 0], src_n[labels == 0], c2, est, np.array([0.0, -1.0, 0.0]), 1.5,
                      (0.05, 0.02, 0.01))
    assert abs(out.amount - 0.2) < 1e-3 and np.allclose(out.axis, [0, -1, 0])


def test_orthogonal_triad_averages_the_faces():
    from scipy.spatial.transform import Rotation

    from gear.em.snap import orthogonal_triad

    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    rng = np.random.default_rng(0)
    n = np.concatenate([R.T, -R.T[:2]]) + rng.normal(0, 1e-3, (5, 3))  # five noisy faces of a rotated box
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    F = orthogonal_triad(n, np.array([5, 3, 2, 1, 1.0]))
    err = np.degrees(np.arccos(np.clip(np.abs(np.sum(F * R.T, axis=1)), 0, 1)))
    assert err.max() < 0.05 and np.allclose(F @ F.T, np.eye(3), atol=1e-9)
    assert orthogonal_triad(n[:1], np.ones(1)) is None
    tilted = np.stack([[0, 0, 1.0], [0, np.sin(0.5), np.cos(0.5)]])  # no perpendicular pair
    assert orthogonal_triad(tilted, np.ones(2)) is None


def _split_door(split: bool):
    """The door of ``_scene`` as two halves (parts 1, 2) that a split left on one drifted hinge line (0.4°
    off), run through gear.em.selection.snap_pieces with the split's record saying it was kept or not."""
    from types import SimpleNamespace

    import torch

    from gear.em.dualquat import dq_from_matrix
    from gear.em.selection import snap_pieces
    from gear.em.state import EMState, logits_from_labels

    src, src_n, labels, cloud, T_true, axis = _scene(1.0)
    labels = labels.copy()
    labels[(labels == 1) & (src[:, 0] > 0.25)] = 2  # the door's far half is the split's new piece
    T_free = _tilt(T_true, 0.4, src[labels > 0].mean(0))
    dqs = dq_from_matrix(torch.from_numpy(np.stack([np.eye(4), T_free, T_free])))
    state = EMState(logits_from_labels(torch.from_numpy(labels).long(), 3, 10.0), dqs, (None, "revolute", "revolute"),
                    [])
    ctx = SimpleNamespace(src=(src, src_n, np.arange(len(src))), s=SETTINGS,
                          inp=SimpleNamespace(cloud_other=cloud, cloud_canonical=cloud, scale=1.5),
                          heldout=lambda lab, T, dtype: 1.0)
    rec = [{"part": 1, "split": split, **({"new_part": 2} if split else {})}]
    out, rec = snap_pieces(ctx, state, rec)
    return out.transforms(), rec, T_free, axis, src[labels > 0].mean(0)


def test_the_pieces_of_a_kept_split_are_snapped_again():
    T, rec, _, axis, center = _split_door(True)
    assert [e["part"] for e in rec[0]["axis_snap"]] == [1, 2] and all(e["accepted"] for e in rec[0]["axis_snap"])
    for k in (1, 2):
        est = joint_from_transform(T[k], center, np.radians(10.0), "revolute")
        assert np.degrees(np.arccos(min(1.0, abs(est.axis @ axis)))) < 0.02


def test_without_a_kept_split_nothing_is_snapped_again():
    T, rec, T_free, _, _ = _split_door(False)
    assert "axis_snap" not in rec[0] and np.allclose(T[1], T_free, atol=1e-6) and np.allclose(T[2], T_free, atol=1e-6)


def test_a_plane_a_little_off_the_frame_is_no_direction_of_its_own():
    """A seventh plane inside the body, its normal 1.7° off the y axis (a warped shelf, a noisy face): it
    votes for y and is not a frame direction, so a drawer's slide drifted 6.9° towards it snaps onto y."""
    rng = np.random.default_rng(1)
    step = 0.01
    body, body_n = _box([0, 0, 0], [1.0, 0.6, 0.8], step, rng)
    g = np.stack(np.meshgrid(np.arange(0.3, 0.7, step), np.arange(0.2, 0.6, step), indexing="ij"), -1).reshape(-1, 2)
    t = np.radians(1.7)
    patch = np.stack([g[:, 0], 0.3 + np.sin(t) * (g[:, 1] - 0.4), g[:, 1]], -1)  # normal (0, cos t, -sin t)
    patch_n = np.tile([0.0, np.cos(t), -np.sin(t)], (len(patch), 1))
    dirs, planes = static_frame(np.concatenate([body, patch]), step, np.concatenate([body_n, patch_n]))
    assert any(abs(abs(p["normal"][1]) - np.cos(t)) < 1e-3 for p in planes)  # the patch was found as a plane
    for d in dirs:
        ang = np.degrees(np.arccos(np.clip(np.abs(d), 0.0, 1.0).max()))
        assert ang < 0.2 or ang > 5.0, d
    drift = np.array([0.0, np.cos(np.radians(6.9)), -np.sin(np.radians(6.9))])
    d, ang = nearest_direction(drift, dirs)
    assert abs(d[1]) > np.cos(np.radians(0.2)) and abs(ang - 6.9) < 0.3
