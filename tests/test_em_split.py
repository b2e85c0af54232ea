"""gear.em.split: one part holding two bodies moved by different amounts along its joint is split."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gear.em.icp import DepthCloud
from gear.em.settings import SplitSettings
from gear.em.split import neighbour_graph, propose_split, split_parts
from gear.maths import joint_from_transform, rotation_about_line

H = 0.01  # sample spacing of the synthetic surfaces


def _box(lo, hi, h=H, rng=None):
    """Points [N, 3] on the six faces of the axis-aligned box lo..hi, outward normals [N, 3]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts, nrm = [], []
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        gu = np.arange(lo[u] + h / 2, hi[u], h)
        gv = np.arange(lo[v] + h / 2, hi[v], h)
        U, V = np.meshgrid(gu, gv, indexing="ij")
        for side, val in ((-1.0, lo[ax]), (1.0, hi[ax])):
            p = np.zeros((U.size, 3))
            p[:, u], p[:, v], p[:, ax] = U.ravel(), V.ravel(), val
            n = np.zeros_like(p)
            n[:, ax] = side
            pts.append(p)
            nrm.append(n)
    p = np.concatenate(pts)
    if rng is not None:  # a half-sample jitter: the two states are sampled at different places
        p = p + rng.uniform(-0.5 * h, 0.5 * h, p.shape) * (np.concatenate(nrm) == 0)
        p = p + rng.normal(0.0, 0.0003, p.shape)
    return p, np.concatenate(nrm)


def _apply(T, p, n):
    return p @ T[:3, :3].T + T[:3, 3], n @ T[:3, :3].T


def _cloud(p, n):
    return DepthCloud(p, n, cKDTree(p), H)


def _slide(d):
    T = np.eye(4)
    T[0, 3] = d
    return T


# two drawers of one stack (0.4 deep, 0.5 wide, 0.3 high, 1 cm apart), pulled along +x
DRAWERS = [((0.0, 0.0, 0.0), (0.4, 0.5, 0.3)), ((0.0, 0.0, 0.31), (0.4, 0.5, 0.61))]
SCALE = float(np.linalg.norm(np.array([0.4, 0.5, 0.61])))


def _two_bodies(boxes, motions, seed=0):
    """(canonical points, normals, body index [N], other-state DepthCloud) of ``boxes`` moved by ``motions``."""
    rng = np.random.default_rng(seed)
    src, src_n, body, dst, dst_n = [], [], [], [], []
    for i, ((lo, hi), T) in enumerate(zip(boxes, motions)):
        p, n = _box(lo, hi, rng=rng)
        src.append(p)
        src_n.append(n)
        body.append(np.full(len(p), i))
        q, m = _box(lo, hi, rng=rng)
        q, m = _apply(T, q, m)
        dst.append(q)
        dst_n.append(m)
    return np.concatenate(src), np.concatenate(src_n), np.concatenate(body), _cloud(np.concatenate(dst),
                                                                                     np.concatenate(dst_n))


def _agreement(piece, body):
    """Share of points whose piece matches their body (either way round)."""
    a = float(np.mean(piece == (body == 1)))
    return max(a, 1.0 - a)


def test_two_drawers_pulled_a_centimetre_apart_are_two_parts():
    src, src_n, body, cloud = _two_bodies(DRAWERS, [_slide(0.15), _slide(0.16)])
    p = propose_split(src, src_n, cloud, _slide(0.155), False, SCALE, SplitSettings())
    assert p is not None and p.ok, p and p.record
    assert _agreement(p.piece, body) > 0.95
    got = sorted([p.T_stay[0, 3], p.T_new[0, 3]])
    assert got == pytest.approx([0.15, 0.16], abs=1e-3)
    for T in (p.T_stay, p.T_new):  # the pieces slide along the part's joint only
        assert np.allclose(T[:3, :3], np.eye(3)) and np.allclose(T[1:3, 3], 0.0, atol=1e-9)


def test_two_drawers_pulled_alike_stay_one_part():
    src, src_n, _, cloud = _two_bodies(DRAWERS, [_slide(0.15), _slide(0.15)])
    p = propose_split(src, src_n, cloud, _slide(0.153), False, SCALE, SplitSettings())
    assert p is None or not p.ok, p.record


def _turn(angle):
    return rotation_about_line(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]), angle)


# two doors on one hinge line (the z axis through the origin): 0.5 wide, 2 cm thick, one above the other
DOORS = [((0.0, -0.02, 0.0), (0.5, 0.0, 0.6)), ((0.0, -0.02, 0.61), (0.5, 0.0, 1.21))]


def test_two_doors_on_one_hinge_opened_a_little_differently_are_two_parts():
    a, b = np.radians(80.0), np.radians(82.0)
    src, src_n, body, cloud = _two_bodies(DOORS, [_turn(a), _turn(b)])
    p = propose_split(src, src_n, cloud, _turn(0.5 * (a + b)), True, SCALE, SplitSettings())
    assert p is not None and p.ok, p and p.record
    assert _agreement(p.piece, body) > 0.95
    got = sorted(joint_from_transform(T, src.mean(0), kind="revolute").amount for T in (p.T_stay, p.T_new))
    assert got == pytest.approx([a, b], abs=np.radians(0.1))


def test_a_door_left_behind_by_its_neighbours_motion_is_found_by_the_scan():
    """The part's motion fits one door exactly; the other opened 8° less is off by more than the fit's
    reach over most of it, so no opposite offsets seed the pieces: the scan along the hinge finds it."""
    a, b = np.radians(80.0), np.radians(72.0)
    src, src_n, body, cloud = _two_bodies(DOORS, [_turn(a), _turn(b)])
    p = propose_split(src, src_n, cloud, _turn(a), True, SCALE, SplitSettings())
    assert p is not None and p.ok and p.record["seeded_by"] == "scan", p and p.record
    assert _agreement(p.piece, body) > 0.95
    got = sorted(joint_from_transform(T, src.mean(0), kind="revolute").amount for T in (p.T_stay, p.T_new))
    assert got == pytest.approx([b, a], abs=np.radians(0.1))


def test_a_single_door_a_little_off_is_refit_not_split():
    a = np.radians(80.0)
    src, src_n, _, cloud = _two_bodies(DOORS, [_turn(a), _turn(a)])
    p = propose_split(src, src_n, cloud, _turn(a + np.radians(1.0)), True, SCALE, SplitSettings())
    assert p is None or not p.ok, p.record


def test_split_parts_adds_a_part_and_the_heldout_views_can_veto_it():
    src, src_n, body, cloud = _two_bodies(DRAWERS, [_slide(0.15), _slide(0.16)])
    means = src[::2]  # surfels: every other depth point
    _, surf = cKDTree(means).query(src)
    labels = np.ones(len(means), dtype=np.int64)
    T = np.stack([np.eye(4), _slide(0.155)])
    types = (None, "prismatic")
    lab, Ts, ty, rec = split_parts(means, labels, T, types, (src, src_n, surf), cloud, SCALE, SplitSettings())
    assert ty == (None, "prismatic", "prismatic") and Ts.shape == (3, 4, 4)
    assert rec[0]["split"] and rec[0]["new_part"] == 2
    assert set(np.unique(lab)) == {1, 2}
    assert _agreement(lab == 2, body[::2]) > 0.95
    assert sorted([Ts[1, 0, 3], Ts[2, 0, 3]]) == pytest.approx([0.15, 0.16], abs=1e-3)
    # the two pieces are tested again and stay whole
    assert [r["part"] for r in rec] == [1, 1, 2] and not any(r["split"] for r in rec[1:])

    def worse(labels, transforms):
        return float(transforms.shape[0])  # more parts render worse

    lab, Ts, ty, rec = split_parts(means, labels, T, types, (src, src_n, surf), cloud, SCALE, SplitSettings(), worse)
    assert ty == types and (lab == 1).all() and rec[0]["rejected_for"] == ["heldout"]
    # switched off in settings: the selection pass does not run it (gear.em.selection), and max_new = 0 adds none
    lab, Ts, ty, _ = split_parts(means, labels, T, types, (src, src_n, surf), cloud, SCALE,
                                 dataclasses.replace(SplitSettings(), max_new=0))
    assert ty == types


def test_neighbour_graph_is_symmetric():
    p = np.random.default_rng(0).random((200, 3))
    g = neighbour_graph(p, 6)
    assert (abs(g - g.T) > 1e-12).nnz == 0 and g.shape == (200, 200)


def test_a_hinged_part_that_did_not_turn_has_no_joint_line_to_split_along():
    src, src_n, _, cloud = _two_bodies(DOORS, [np.eye(4), np.eye(4)])
    assert propose_split(src, src_n, cloud, np.eye(4), True, SCALE, SplitSettings()) is None


def test_two_drawers_split_when_their_boxes_land_near_other_surfaces():
    """Closed, a drawer's box sits inside the carcass: part of its top lands 1.2 cm above a surface the
    other state sees (facing the same way), a match within the fit's radius but off. Those points make the
    pieces' mean residual large; the separation is judged against the typical (median) one, which the
    drawers' fronts set."""
    rng = np.random.default_rng(0)
    src, src_n, body = [], [], []
    dst, dst_n = [], []
    for i, ((lo, hi), d) in enumerate(zip(DRAWERS, (0.15, 0.16))):
        p, n = _box(lo, hi, rng=rng)
        src.append(p)
        src_n.append(n)
        body.append(np.full(len(p), i))
        q, m = _box(lo, hi, rng=rng)
        front = m[:, 0] > 0.5  # the closed state sees only the fronts ...
        dst.append(q[front] + [d, 0.0, 0.0])
        dst_n.append(m[front])
        U, V = np.meshgrid(np.arange(d + H / 2, d + 0.15, H), np.arange(H / 2, 0.5, H), indexing="ij")
        shelf = np.stack([U.ravel(), V.ravel(), np.full(U.size, hi[2] - 0.012)], 1)  # ... and a shelf under each
        dst.append(shelf)
        dst_n.append(np.tile([0.0, 0.0, 1.0], (len(shelf), 1)))
    src, src_n, body = np.concatenate(src), np.concatenate(src_n), np.concatenate(body)
    cloud = _cloud(np.concatenate(dst), np.concatenate(dst_n))
    p = propose_split(src, src_n, cloud, _slide(0.155), False, SCALE, SplitSettings())
    assert p is not None and p.ok, p and p.record
    assert p.record["split_cost_rel"] * SplitSettings().separation > p.record["separation_rel"]  # the mean would veto
    assert _agreement(p.piece, body) > 0.95
    assert sorted([p.T_stay[0, 3], p.T_new[0, 3]]) == pytest.approx([0.15, 0.16], abs=1e-3)
