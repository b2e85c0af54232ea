"""gear.em.relabel: a surfel that its part's motion puts where the other state's cameras see through
moves to the nearest part whose motion does not; correctly labelled surfels stay (at any scale)."""
import numpy as np
import pytest
import trimesh

from _surfel_helpers import box_between, depth_views_of, ring_cameras
from gear.em.relabel import free_space_relabel


@pytest.mark.parametrize("scale", [0.3, 3.0])
def test_surfels_in_seen_through_space_move_to_the_part_that_explains_them(scale):
    a = scale
    floor = box_between([-1.5 * a, -1.5 * a, -0.05 * a], [1.5 * a, 1.5 * a, 0.0])
    # two blocks side by side, moved (canonical -> other) by 0.2 a and by 0.5 a along x
    b1 = box_between([-0.6 * a, 0.05 * a, 0.0], [-0.2 * a, 0.45 * a, 0.3 * a])
    b2 = box_between([-0.6 * a, -0.45 * a, 0.0], [-0.2 * a, -0.05 * a, 0.3 * a])
    T = np.stack([np.eye(4), np.eye(4), np.eye(4)])
    T[1, 0, 3], T[2, 0, 3] = 0.2 * a, 0.5 * a
    cams = [c for el in (40, 70) for c in ring_cameras([0, 0, 0.1 * a], 3.0 * a, 12, 96, elev_deg=el)]
    moved = [b1.copy(), b2.copy()]
    moved[0].apply_translation([0.2 * a, 0, 0])
    moved[1].apply_translation([0.5 * a, 0, 0])
    other = depth_views_of([floor] + moved, cams)
    p1 = trimesh.sample.sample_surface(b1, 600, seed=1)[0]
    p2 = trimesh.sample.sample_surface(b2, 600, seed=2)[0]
    means = np.concatenate([p1, p2])
    truth = np.repeat([1, 2], 600)
    labels = truth.copy()
    top2 = np.flatnonzero((truth == 2) & (means[:, 2] > 0.29 * a))  # block 2's top face, labelled as block 1
    labels[top2] = 1
    out, rec = free_space_relabel(means, labels, T, other, 0.01 * a, 2)
    # block 1's motion lands those with x < -0.32 a over bare floor (seen through); the rest land on
    # block 2's moved top, where the depth cannot tell, and may stay
    over_floor = top2[means[top2, 0] + 0.2 * a < -0.12 * a]
    assert len(over_floor) > 0.5 * len(top2) and (out[over_floor] == 2).mean() > 0.9, rec
    untouched = np.setdiff1d(np.arange(len(labels)), top2)
    assert (out[untouched] == truth[untouched]).mean() > 0.98, rec
    assert rec["moves"].get("1->2", 0) >= 0.9 * len(over_floor)
