"""gear.em.relabel: a surfel that its part's motion puts where the other state's cameras see through
moves to the nearest part whose motion does not; correctly labelled surfels stay (at any scale). A hinged
part's surfel that no motion shows takes the label of the nearest seen surfel."""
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


def _door(z0: float, z1: float, step: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Front (y = 0, seen) and back (y = 0.03, hidden) faces of a 1 m wide panel from z0 to z1: [P, 3] each."""
    x, z = np.meshgrid(np.arange(0.0, 1.0, step), np.arange(z0, z1, step))
    front = np.stack([x.ravel(), np.zeros(x.size), z.ravel()], 1)
    return front, front + [0.0, 0.03, 0.0]


def test_unseen_relabel_gives_a_hidden_face_the_label_of_its_own_seen_front():
    """Two doors on one hinge line: the bottom door's hidden inside face carries the top door's label (what
    the E-step's smoothness left there). Only the fronts are on the other state's depth, so the inside faces
    have no evidence; each takes the label of the nearest seen surfel, its own front."""
    from scipy.spatial import cKDTree

    from gear.em.icp import DepthCloud
    from gear.em.relabel import unseen_relabel

    fa, ba = _door(0.0, 0.5)
    fb, bb = _door(0.52, 1.0)
    means = np.concatenate([fa, ba, fb, bb])
    labels = np.concatenate([np.full(len(fa), 1), np.full(len(ba), 2), np.full(len(fb), 2), np.full(len(bb), 2)])
    T = np.stack([np.eye(4)] * 3)  # the bottom door stays; the top door is seen 2 m higher in the other state
    T[2, 2, 3] = 2.0
    fronts = np.concatenate([fa, fb + T[2, :3, 3]])  # the other state sees only the fronts
    cloud = DepthCloud(fronts, np.tile([0.0, -1.0, 0.0], (len(fronts), 1)), cKDTree(fronts), 0.02)
    hinged = np.array([False, True, True])
    out, rec = unseen_relabel(means, labels, T, cloud, radius=0.01, graph_radius=0.05, eligible=hinged)
    assert (out[len(fa):len(fa) + len(ba)] == 1).all()  # the bottom door's inside face is the bottom door's
    assert (out[len(fa) + len(ba):] == 2).all()  # the top door keeps its own
    assert (out[:len(fa)] == 1).all() and rec["moves"] == {"2->1": len(ba)}
    # a part that is not eligible (a drawer's box) keeps its labels, and gives none
    out, rec = unseen_relabel(means, labels, T, cloud, 0.01, 0.05, np.array([False, True, False]))
    assert (out == labels).all() and rec["relabelled"] == 0


def test_a_few_stray_labels_on_a_hidden_face_do_not_claim_it():
    """The same two doors, but three surfels of the bottom door's inside face are shown by the top door's
    motion (stray depth points of the other state). They keep their label; the face around them still
    follows the many seen surfels of its own front, not the nearest stray one."""
    from scipy.spatial import cKDTree

    from gear.em.icp import DepthCloud
    from gear.em.relabel import unseen_relabel

    fa, ba = _door(0.0, 0.5)
    fb, bb = _door(0.52, 1.0)
    means = np.concatenate([fa, ba, fb, bb])
    labels = np.concatenate([np.full(len(fa), 1), np.full(len(ba), 2), np.full(len(fb), 2), np.full(len(bb), 2)])
    T = np.stack([np.eye(4)] * 3)
    T[2, 2, 3] = 2.0
    stray = np.array([130, 600, 1000])  # indices into ba
    fronts = np.concatenate([fa, fb + T[2, :3, 3], ba[stray] + T[2, :3, 3]])
    cloud = DepthCloud(fronts, np.tile([0.0, -1.0, 0.0], (len(fronts), 1)), cKDTree(fronts), 0.02)
    out, rec = unseen_relabel(means, labels, T, cloud, 0.01, 0.05, np.array([False, True, True]))
    inside = out[len(fa):len(fa) + len(ba)]
    assert (inside[stray] == 2).all()
    assert (np.delete(inside, stray) == 1).mean() > 0.97, rec


def test_a_surfel_one_motion_decisively_shows_takes_that_part():
    """The bottom door's seen front, half of it labelled as the top door: the bottom door's motion puts it on
    the other state's depth and the top door's does not, so it goes back to the bottom door. Where the two
    motions agree to within the margin (a door edge both put on the depth), neither decides."""
    from scipy.spatial import cKDTree

    from gear.em.icp import DepthCloud
    from gear.em.relabel import unseen_relabel

    fa, _ = _door(0.0, 0.5)
    fb, _ = _door(0.52, 1.0)
    means = np.concatenate([fa, fb])
    wrong = np.arange(len(fa)) % 2 == 0
    labels = np.concatenate([np.where(wrong, 2, 1), np.full(len(fb), 2)])
    T = np.stack([np.eye(4)] * 3)
    T[2, 2, 3] = 2.0
    fronts = np.concatenate([fa, fb + T[2, :3, 3]])
    cloud = DepthCloud(fronts, np.tile([0.0, -1.0, 0.0], (len(fronts), 1)), cKDTree(fronts), 0.02)
    out, rec = unseen_relabel(means, labels, T, cloud, 0.01, 0.05, np.array([False, True, True]))
    assert (out[:len(fa)] == 1).all() and (out[len(fa):] == 2).all() and rec["moves"] == {"2->1": int(wrong.sum())}
    # the top door 1 cm higher in the other state: a margin of 2 cm leaves both fronts undecided, so
    # nothing is clamped and every label stays
    T[2, 2, 3] = 0.01
    out, rec = unseen_relabel(means, labels, T, cloud, 0.05, 0.05, np.array([False, True, True]), margin=0.02)
    assert (out == labels).all()
