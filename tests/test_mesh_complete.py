"""Sweep completion of prismatic parts: a drawer's box hidden inside its carcass in both states is
recovered from depth alone (at any scale); a part whose continuation is seen as free space, and a
sliding panel fully in view, get nothing added."""
import numpy as np
import pytest
import trimesh

from _surfel_helpers import box_between as _box, depth_views_of as _depth_views, ring_cameras
from gear.freespace import seen_through
from gear.mesh.complete import complete_prismatic
from gear.mesh.tsdf import MeshSettings
from gear.metrics import mesh_chamfer


def _chest(a: float):
    """Carcass open at -y (W 0.8a, D 0.6a, H 0.4a) and an open-top drawer box the carcass depth long."""
    W, D, H, t = 0.8 * a, 0.6 * a, 0.4 * a, 0.02 * a
    carcass = trimesh.util.concatenate([
        _box([-W / 2, -D / 2, 0], [-W / 2 + t, D / 2, H]), _box([W / 2 - t, -D / 2, 0], [W / 2, D / 2, H]),
        _box([-W / 2, D / 2 - t, 0], [W / 2, D / 2, H]), _box([-W / 2, -D / 2, H - t], [W / 2, D / 2, H]),
        _box([-W / 2, -D / 2, 0], [W / 2, D / 2, t])])
    g = 0.005 * a
    xa, xb, za, zb, y0, y1 = -W / 2 + t + g, W / 2 - t - g, t + g, H - t - g, -D / 2, D / 2 - t - g
    drawer = trimesh.util.concatenate([
        _box([xa, y0, za], [xb, y0 + t, zb]), _box([xa, y0 + t, za], [xb, y1, za + t]),
        _box([xa, y0 + t, za], [xa + t, y1, 0.75 * zb]), _box([xb - t, y0 + t, za], [xb, y1, 0.75 * zb]),
        _box([xa + t, y1 - t, za], [xb - t, y1, 0.75 * zb])])
    return carcass, drawer, D


def _moved(mesh, T):
    m = mesh.copy()
    m.apply_transform(T)
    return m


@pytest.mark.parametrize("a", [0.4, 2.5])
def test_drawer_box_hidden_in_both_states_is_swept_back_to_the_carcass(a):
    carcass, drawer, D = _chest(a)
    pull_open, pull_closed = 0.35 * D, 0.0
    T_open = trimesh.transformations.translation_matrix([0, -pull_open, 0])
    T_closed = trimesh.transformations.translation_matrix([0, -pull_closed, 0])
    center = np.array([0, 0, 0.2 * a])
    cams = [c for el in (35, -15) for c in ring_cameras(center, 2.2 * a, 12, 96, elev_deg=el)]
    # canonical = open state; the other state is closed (the part moves +y by pull_open)
    views = (_depth_views([carcass, _moved(drawer, T_open)], cams), _depth_views([carcass, _moved(drawer, T_closed)], cams))
    T_other = trimesh.transformations.translation_matrix([0, pull_open - pull_closed, 0])
    full = _moved(drawer, T_open)
    seen = trimesh.intersections.slice_mesh_plane(full, [0, -1, 0], [0, -D / 2 + 0.02 * a, 0], cap=False)  # ends inside the slot
    static = trimesh.sample.sample_surface(carcass, 4000, seed=0)[0]
    scale = float(np.linalg.norm(carcass.extents))
    s = MeshSettings()
    voxel = 0.006 * scale
    out, record = complete_prismatic(seen, np.array([0, 1.0, 0]), T_other, views, static, scale, voxel, s)
    back = [r for r in record if r["direction"][1] > 0][0]
    front = [r for r in record if r["direction"][1] < 0][0]
    assert front["length"] == 0.0 and back["length"] > 0.0, record
    # closed, the swept box reaches the carcass back (the drawer's own back is t + g before it)
    y_back = _moved(out, T_other).vertices[:, 1].max()
    assert D / 2 - 0.025 * a - 2 * voxel <= y_back <= D / 2 + voxel, (y_back, D / 2)
    before, after = mesh_chamfer(seen, full) / scale ** 2, mesh_chamfer(out, full) / scale ** 2
    assert after < 0.1 * before, (before, after)


def test_nothing_is_added_where_the_continuation_is_seen():
    """A sliding panel in front of a back board: fully in view in both states, nothing to complete."""
    a = 1.0
    board = _box([-0.5, 0.05, 0], [0.5, 0.1, 0.6])
    panel = _box([-0.45, -0.02, 0.05], [-0.05, 0.0, 0.55])
    T_other = trimesh.transformations.translation_matrix([0.4, 0, 0])
    cams = [c for el in (30, -10) for c in ring_cameras([0, 0, 0.3], 2.0, 12, 96, elev_deg=el)]
    views = (_depth_views([board, panel], cams), _depth_views([board, _moved(panel, T_other)], cams))
    scale = float(np.linalg.norm(board.extents))
    out, record = complete_prismatic(panel, np.array([1.0, 0, 0]), T_other, views, board.vertices, scale,
                                     0.006 * scale, MeshSettings())
    assert all(r["length"] == 0.0 for r in record), record
    assert len(out.faces) == len(panel.faces)


def test_seen_through_counts_views_that_see_past_a_point():
    wall = _box([-1, 1.0, -1], [1, 1.1, 1])
    cams = ring_cameras([0, 0, 0], 3.0, 4, 64, elev_deg=0)  # at +x, +y, -x, -y
    front, back = cams[3], cams[1]  # the -y camera faces the wall's front, the +y camera its back
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 1.0 - 0.002, 0.0]])  # before, behind, on the wall
    assert seen_through(pts, _depth_views([wall], [front]), 0.01).tolist() == [1, 0, 0]
    assert seen_through(pts, _depth_views([wall], [back]), 0.01).tolist() == [0, 1, 0]
