"""EM refinement on an in-memory two-state toy cabinet rendered by our renderer (ground truth known):
the M-step (ICP warm start + render loss) recovers the door motion from a perturbed init, the E-step
repairs corrupted labels, and the schedule / classification / opacity rules behave as the seed says."""
import numpy as np
import pytest
import torch

from _surfel_helpers import rotation_about, toy_cabinet_scene
from gear.em.dualquat import dq_from_matrix, dq_to_matrix
from gear.maths import joint_from_transform
from gear.em.mstep import classify_parts, project_motions
from gear.em.prepare import prepare_em
from gear.em.schedule import _Appearance, _phases, run_em
from gear.em.settings import AppearanceSettings, EMSettings
from gear.em.state import EMInputs


def _rot_err_deg(T, T_gt):
    c = (np.trace(T[:3, :3] @ T_gt[:3, :3].T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def _boundary_band(means, labels, width):
    """Surfels within ``width`` of the other part: the labels a voxel init gets wrong."""
    from scipy.spatial import cKDTree

    d_to_door, _ = cKDTree(means[labels == 1]).query(means)
    d_to_body, _ = cKDTree(means[labels == 0]).query(means)
    return np.where(labels == 0, d_to_door < width, d_to_body < width)


@pytest.fixture(scope="module")
def toy():
    return toy_cabinet_scene(angle_deg=60.0, size=72, n_train=10, n_test=2)


def test_em_recovers_door_motion_and_repairs_labels(toy):
    scene, g0, labels, T_gt, _ = toy
    s = EMSettings(iterations=24, alternate_every=8, classify_at=8, first_step="M", seed=0)
    prep = prepare_em(scene, 0, 1.0, s)
    T0 = rotation_about([0.05, 0.0, 1.0], np.radians(5.0), [0.0, 0.0, 0.0]) @ T_gt  # 5° off, far pivot
    lab0 = labels.copy()
    flip = _boundary_band(g0.means.numpy(), labels, 0.12)
    lab0[flip] = 1 - lab0[flip]
    inp = EMInputs(g0, torch.from_numpy(lab0).long(), np.stack([np.eye(4), T0]), prep.train_at, prep.test,
                   prep.cloud_other, 1.0, prep.cloud_canonical)
    out = run_em(inp, s)
    T = dq_to_matrix(out.state.dqs[1].double()).numpy()
    assert _rot_err_deg(T0, T_gt) > 4.9
    assert _rot_err_deg(T, T_gt) < 0.5
    assert out.state.types[1] == "revolute"
    j = joint_from_transform(T, g0.means.numpy()[labels == 1].mean(0))
    assert abs(abs(j.axis[2]) - 1) < 1e-3 and abs(np.degrees(j.amount) - 60.0) < 0.5
    acc0, acc = (lab0 == labels).mean(), (out.state.labels.numpy() == labels).mean()
    assert acc > acc0 + 0.02, (acc0, acc)
    sel = out.selection
    assert sel["criterion"].startswith("held-out") and len(sel["checkpoints"]) >= 2
    chosen = sel["checkpoints"][sel["chosen"]]["heldout_loss"]
    assert chosen == min(c["heldout_loss"] for c in sel["checkpoints"])


def test_schedules_follow_the_seed():
    em = _phases(EMSettings(iterations=2000, alternate_every=500))
    assert [p[0] for p in em] == ["E", "M", "E", "M"] and em[-1] == ("M", 1500, 500)
    assert [p[0] for p in _phases(EMSettings(iterations=1000, alternate_every=500, first_step="M"))] == ["M", "E"]
    assert {p[0] for p in _phases(EMSettings(iterations=1000, alternate_every=500, schedule="joint"))} == {"J"}
    st = _phases(EMSettings(iterations=2000, alternate_every=500, schedule="staged"))
    assert st[0] == ("E", 0, 1000) and [p[0] for p in st[1:]] == ["M", "M"]


def test_classification_below_ten_degrees_is_prismatic_with_identity_rotation():
    T_small = rotation_about([0, 0, 1.0], np.radians(7.0), [0.3, 0, 0])
    T_small[:3, 3] += [0.0, -0.25, 0.0]
    T_big = rotation_about([1.0, 0, 0], np.radians(12.0), [0, 0.2, 0.1])
    dqs = dq_from_matrix(torch.tensor(np.stack([np.eye(4), T_small, T_big])))
    types, angles = classify_parts(dqs, 10.0)
    assert types == (None, "prismatic", "revolute") and abs(angles[1] - 7.0) < 1e-6
    fixed = dq_to_matrix(project_motions(dqs, types)).numpy()
    np.testing.assert_allclose(fixed[1, :3, :3], np.eye(3), atol=1e-9)
    np.testing.assert_allclose(fixed[1, :3, 3], T_small[:3, 3], atol=1e-9)
    np.testing.assert_allclose(fixed[2], T_big, atol=1e-9)


def test_opacity_reset_skips_small_parts():
    from gear.render import random_surfels

    g = random_surfels(3000, [0, 0, 0], 1.0)
    app = _Appearance(g, EMSettings(appearance=AppearanceSettings(train=True, opacity_reset_every=100,
                                                                  opacity_reset_min_surfels=2000)))
    labels = torch.zeros(3000, dtype=torch.long)
    labels[:500] = 1  # a small part (500 < 2000 surfels)
    before = torch.sigmoid(app.opacity_logit.detach()).clone()
    assert app.maybe_reset(50, labels) == []  # not at the interval
    assert app.maybe_reset(100, labels) == [1]
    after = torch.sigmoid(app.opacity_logit.detach())
    assert torch.allclose(after[:500], before[:500]) and float(after[500:].max()) <= 0.0101
