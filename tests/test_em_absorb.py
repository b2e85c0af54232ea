"""gear.em.absorb: a movable part that a touching part explains as well in the other state's views joins it;
a real part, which the static body cannot explain, stays."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from _surfel_helpers import toy_cabinet_scene
from gear.em.absorb import LocalComparer, PixelTolerances, absorb_parts, decision_views
from gear.em.data import make_viewset
from gear.em.dualquat import dq_from_matrix

SCALE = 1.0


@pytest.fixture(scope="module")
def toy():
    """The toy cabinet with its door open in the canonical state, closed in the other; the door's inner face
    (hidden behind the closed door) marked."""
    scene, g_open, labels, T_gt, _ = toy_cabinet_scene(angle_deg=70.0, size=48, n_train=10, n_test=2)
    from _surfel_helpers import toy_cabinet

    g_closed, _, _, _ = toy_cabinet()
    y = g_closed.means[:, 1].numpy()
    inner = (labels == 1) & (y > -0.2 - 0.005 - 0.004)  # the door's face towards the box
    other = scene.states[1]
    views = decision_views(make_viewset(other.test, 1.0), make_viewset(other.train, 1.0), 6)
    return g_open, labels, T_gt, inner, views


def _comparer(g, T_door, views, T_inner=None):
    T = np.stack([np.eye(4), T_door] + ([T_inner] if T_inner is not None else []))
    tol = PixelTolerances(rgb=0.1, alpha=0.3, depth=0.01 * SCALE)
    return LocalComparer(g, dq_from_matrix(torch.from_numpy(T)).float(), views, tol)


def test_a_hidden_face_given_a_motion_of_its_own_joins_the_door(toy):
    g, labels, T_gt, inner, views = toy
    lab = labels.copy()
    lab[inner] = 2  # left where it was: in the other state it hangs in the air the cameras see through
    means = g.means.numpy().astype(np.float64)
    out, rec, gone = absorb_parts(means, lab, 0.03, 3, _comparer(g, T_gt, views, np.eye(4)), 0.2)
    assert gone == [2] and rec[0]["into"] == 1 and rec[0]["ratio"] < 0.5
    assert inner.sum() > 100 and (out[inner] == 1).all()
    assert len(rec) == 1  # the door, now the last movable part, stays untested


def test_the_door_is_not_absorbed_into_the_static_body(toy):
    g, labels, T_gt, _, views = toy
    ea, eb, n = _comparer(g, T_gt, views)(labels, np.zeros_like(labels))
    assert n > 100 and eb > 3.0 * ea


def _fake(errors: dict):
    """errors(labels_a, labels_b) from a table {(part, into): (ea, eb, pixels)} on 1-surfel parts."""
    def f(a, b):
        k = int(np.flatnonzero(a != b)[0])
        return errors[(int(a[k]), int(b[k]))]
    return f


def test_smallest_first_into_the_neighbour_that_explains_it_best():
    means = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0], [-0.01, 0, 0]])
    labels = np.array([0, 1, 1, 2, 3])  # part 3 touches the static body only, part 2 part 1 only
    table = {(2, 1): (10.0, 50.0, 40),  # part 2 (tested first): its own motion is needed
             (3, 0): (10.0, 5.0, 50),  # part 3: the static body explains it better
             (1, 0): (10.0, 11.5, 40), (1, 2): (10.0, 11.0, 40)}  # part 1: both within 1.2, part 2 the better
    out, rec, gone = absorb_parts(means, labels, 0.015, 4, _fake(table), 0.2)
    assert [r["part"] for r in rec] == [2, 3, 1] and gone == [3, 1]
    assert rec[0]["reason"] == "own motion needed" and rec[1]["into"] == 0 and rec[2]["into"] == 2
    assert (out == [0, 2, 2, 2, 0]).all()


def test_a_part_no_view_tells_apart_is_kept():
    means = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0]])
    labels = np.array([0, 1, 1, 2])
    table = {(2, 1): (0.0, 0.0, 0), (1, 0): (5.0, 50.0, 9), (1, 2): (5.0, 40.0, 9)}
    _, rec, gone = absorb_parts(means, labels, 0.015, 3, _fake(table), 0.2)
    assert gone == [] and rec[0]["reason"] == "no view tells" and rec[1]["reason"] == "own motion needed"
