"""gear.em.spin: a panel that turned half round about its face normal is read as the slide that lands it in
the same place; a turn the data prefer, and a door's turn about an edge, stay turns."""
from __future__ import annotations

import numpy as np

from gear.em.settings import EMSettings, SpinSettings
from gear.em.spin import slide_for_spin
from gear.maths import rotation_about_line
from tests.test_em_split import _apply, _box, _cloud, _slide

PANEL = ((0.0, 0.0, 0.0), (0.6, 0.02, 0.8))
"""A sliding panel 0.6 wide, 2 cm thick, 0.8 high (thinnest along y)."""
HANDLE = ((0.05, -0.03, 0.3), (0.09, 0.0, 0.5))
"""A pull near its left edge, in front (y < 0)."""
SCALE = 1.2
RADII = EMSettings().icp.radii


def _part(boxes, motion, seed=0):
    """(points, normals of ``boxes`` in the canonical state; the other state's cloud after ``motion``)."""
    rng = np.random.default_rng(seed)
    src = [_box(lo, hi, rng=rng) for lo, hi in boxes]
    dst = [_apply(motion, *_box(lo, hi, rng=rng)) for lo, hi in boxes]
    return (np.concatenate([p for p, _ in src]), np.concatenate([n for _, n in src]),
            _cloud(np.concatenate([p for p, _ in dst]), np.concatenate([n for _, n in dst])))


HALF_TURN = rotation_about_line(np.array([0.0, 1.0, 0.0]), np.array([0.55, 0.0, 0.4]), np.pi)
"""Half a turn about the panel's normal through the middle of a 0.5 slide along x: the same landing."""


def test_a_symmetric_panel_turned_half_round_in_its_plane_is_read_as_a_slide():
    src, src_n, cloud = _part([PANEL], _slide(0.5))
    assert np.allclose(HALF_TURN[:3, :3] @ np.array([0.3, 0.01, 0.4]) + HALF_TURN[:3, 3], [0.8, 0.01, 0.4])
    slide, rec = slide_for_spin(src, src_n, cloud, HALF_TURN, SCALE, SpinSettings(), RADII)
    assert slide is not None and rec["decision"] == "slide fits as well"
    assert np.allclose(slide[:3, :3], np.eye(3)) and np.allclose(slide[:3, 3], [0.5, 0.0, 0.0], atol=2e-3)


def test_an_off_centre_handle_shows_which_it_was():
    src, src_n, cloud = _part([PANEL, HANDLE], _slide(0.5))  # it slid: the handle shows it
    slide, rec = slide_for_spin(src, src_n, cloud, HALF_TURN, SCALE, SpinSettings(), RADII)
    assert slide is not None and rec["cost_slide"] < rec["cost_turn"]
    src, src_n, cloud = _part([PANEL, HANDLE], HALF_TURN)  # it really turned: the slide misses the handle
    slide, rec = slide_for_spin(src, src_n, cloud, HALF_TURN, SCALE, SpinSettings(), RADII)
    assert slide is None and rec["decision"] == "the turn fits better"


def test_a_door_turning_about_its_edge_is_no_spin():
    door = rotation_about_line(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]), np.radians(90.0))
    src, src_n, cloud = _part([PANEL], door)
    slide, rec = slide_for_spin(src, src_n, cloud, door, SCALE, SpinSettings(), RADII)
    assert slide is None and rec["decision"] == "no panel spinning in its plane"
    assert rec["axis_to_normal_deg"] > 80.0
